//! PCD, PCL's point-cloud format (v0.7; v0.5/v0.6 headers read where the difference is
//! harmless: `COLUMNS` for `FIELDS`, a missing `TYPE` meaning float, a missing `COUNT` meaning
//! 1, a missing `POINTS` meaning `WIDTH * HEIGHT`).
//!
//! `DATA ascii`, `binary` (little endian, point after point) and `binary_compressed` (two
//! little-endian u32 sizes, then LZF of the fields stored one after another, as PCL writes
//! it). Fields `x y z`, `normal_x normal_y normal_z` and a packed `rgb`/`rgba` (a float or
//! unsigned int holding `0xAARRGGBB`) become positions, normals and colours; other fields with
//! `COUNT 1` become f32 scalars; fields with `COUNT > 1` (histograms such as `fpfh`) and PCL's
//! `_` padding are skipped and listed in the report. Organised clouds (`HEIGHT > 1`) are read
//! as a list; their NaN points are dropped and counted like any other.

use std::collections::HashMap;

use rayon::prelude::*;

use super::layout::{Layout, Num, Rec, Role, Sink, xyz_f32_offset};
use super::lzf;
use super::ply::packed_from_text;
use super::text::{self, fault, number, show, tokens};
use super::{At, Fault, NonFinite, Parsed, ReadOptions, non_finite_fault};
use crate::cloud::PointCloud;

const CHUNK: usize = 1 << 16;

/// How the point data is stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Data {
    Ascii,
    Binary,
    BinaryCompressed,
}

impl Data {
    fn name(self) -> &'static str {
        match self {
            Data::Ascii => "ascii",
            Data::Binary => "binary",
            Data::BinaryCompressed => "binary_compressed",
        }
    }
}

#[derive(Debug, Clone)]
struct Field {
    name: String,
    size: usize,
    ty: u8,
    count: usize,
}

impl Field {
    fn num(&self) -> Option<Num> {
        Some(match (self.ty, self.size) {
            (b'F', 4) => Num::F32,
            (b'F', 8) => Num::F64,
            (b'I', 1) => Num::I8,
            (b'I', 2) => Num::I16,
            (b'I', 4) => Num::I32,
            (b'I', 8) => Num::I64,
            (b'U', 1) => Num::U8,
            (b'U', 2) => Num::U16,
            (b'U', 4) => Num::U32,
            (b'U', 8) => Num::U64,
            _ => return None,
        })
    }

    fn bytes(&self) -> usize {
        self.size * self.count
    }
}

struct Header {
    version: String,
    fields: Vec<Field>,
    width: u64,
    height: u64,
    points: u64,
    data: Data,
    body: usize,
    body_line: usize,
}

fn parse_header(data: &[u8]) -> Result<Header, Fault> {
    if data.is_empty() {
        return Err(Fault::new(At::File, "a PCD header", "an empty file"));
    }
    let mut pos = 0;
    let mut line = 0;
    let mut version = String::from("(none)");
    let mut names: Option<(usize, Vec<String>)> = None;
    let mut sizes: Option<(usize, Vec<usize>)> = None;
    let mut types: Option<(usize, Vec<u8>)> = None;
    let mut counts: Option<(usize, Vec<usize>)> = None;
    let (mut width, mut height, mut points) = (None, None, None);
    let data_kind = loop {
        let Some((l, next)) = text::next_line(data, pos) else {
            return Err(fault(
                line + 1,
                "a `DATA ascii|binary|binary_compressed` line",
                "the end of the file",
            ));
        };
        line += 1;
        pos = next;
        let mut t = tokens(l, false);
        let Some(key) = t.next() else { continue };
        if key.starts_with(b"#") {
            continue;
        }
        let rest: Vec<&[u8]> = t.collect();
        let uint = |tok: &[u8], what: &str| -> Result<u64, Fault> {
            std::str::from_utf8(tok)
                .ok()
                .and_then(|s| s.parse::<u64>().ok())
                .ok_or_else(|| fault(line, format!("{what} (a whole number)"), show(tok)))
        };
        let one = |what: &str| -> Result<u64, Fault> {
            match rest.as_slice() {
                [v] => uint(v, what),
                _ => Err(fault(
                    line,
                    format!("one value after {}", show(key)),
                    format!("{}", rest.len()),
                )),
            }
        };
        match key.to_ascii_uppercase().as_slice() {
            b"VERSION" => {
                version = rest
                    .first()
                    .map(|v| String::from_utf8_lossy(v).into_owned())
                    .unwrap_or_default()
            }
            b"FIELDS" | b"COLUMNS" => {
                names = Some((
                    line,
                    rest.iter()
                        .map(|n| String::from_utf8_lossy(n).into_owned())
                        .collect(),
                ))
            }
            b"SIZE" => {
                let v = rest
                    .iter()
                    .map(|s| uint(s, "a field size").map(|v| v as usize))
                    .collect::<Result<_, _>>()?;
                sizes = Some((line, v));
            }
            b"TYPE" => {
                let v = rest
                    .iter()
                    .map(|s| match s {
                        [c @ (b'F' | b'I' | b'U' | b'f' | b'i' | b'u')] => {
                            Ok(c.to_ascii_uppercase())
                        }
                        _ => Err(fault(line, "a field type F, I or U", show(s))),
                    })
                    .collect::<Result<_, _>>()?;
                types = Some((line, v));
            }
            b"COUNT" => {
                let v = rest
                    .iter()
                    .map(|s| uint(s, "a field count").map(|v| v as usize))
                    .collect::<Result<_, _>>()?;
                counts = Some((line, v));
            }
            b"WIDTH" => width = Some(one("WIDTH")?),
            b"HEIGHT" => height = Some(one("HEIGHT")?),
            b"POINTS" => points = Some(one("POINTS")?),
            b"VIEWPOINT" => {}
            b"DATA" => {
                let kind = rest.first().copied().unwrap_or_default();
                break match kind.to_ascii_lowercase().as_slice() {
                    b"ascii" => Data::Ascii,
                    b"binary" => Data::Binary,
                    b"binary_compressed" => Data::BinaryCompressed,
                    _ => {
                        return Err(fault(
                            line,
                            "DATA ascii, binary or binary_compressed",
                            show(kind),
                        ));
                    }
                };
            }
            _ => {
                return Err(fault(
                    line,
                    "a PCD header line (VERSION, FIELDS, SIZE, TYPE, COUNT, WIDTH, HEIGHT, VIEWPOINT, POINTS, DATA)",
                    show(l),
                ));
            }
        }
    };
    let Some((fline, names)) = names else {
        return Err(fault(line, "a FIELDS line before DATA", "none"));
    };
    let n = names.len();
    let check = |what: &str, got: Option<(usize, usize)>| -> Result<(), Fault> {
        match got {
            Some((l, k)) if k != n => Err(fault(
                l,
                format!("{n} {what} values, one per field"),
                format!("{k}"),
            )),
            _ => Ok(()),
        }
    };
    check("SIZE", sizes.as_ref().map(|(l, v)| (*l, v.len())))?;
    check("TYPE", types.as_ref().map(|(l, v)| (*l, v.len())))?;
    check("COUNT", counts.as_ref().map(|(l, v)| (*l, v.len())))?;
    let Some((sline, sizes)) = sizes else {
        return Err(fault(fline, "a SIZE line for the fields", "none"));
    };
    let tline = types.as_ref().map_or(sline, |(l, _)| *l);
    let mut fields = Vec::with_capacity(n);
    for (i, name) in names.into_iter().enumerate() {
        let f = Field {
            name,
            size: sizes[i],
            ty: types.as_ref().map_or(b'F', |(_, t)| t[i]),
            count: counts.as_ref().map_or(1, |(_, c)| c[i]),
        };
        // A field cannot hold more values than the file has bytes; this also keeps
        // SIZE × COUNT (and the record size, their sum) from overflowing.
        if f.count > data.len() {
            let cline = counts.as_ref().map_or(fline, |(l, _)| *l);
            return Err(fault(
                cline,
                format!(
                    "for field `{}`: a COUNT no larger than the file ({} bytes)",
                    f.name,
                    data.len()
                ),
                format!("COUNT {}", f.count),
            ));
        }
        if f.num().is_none() {
            return Err(fault(
                tline,
                format!(
                    "for field `{}`: TYPE F with SIZE 4 or 8, or TYPE I/U with SIZE 1, 2, 4 or 8",
                    f.name
                ),
                format!("TYPE {} SIZE {}", f.ty as char, f.size),
            ));
        }
        fields.push(f);
    }
    let (width, height, points) = match (width, height.unwrap_or(1), points) {
        (_, h, Some(p)) => (width.unwrap_or(p), h, p),
        (Some(w), h, None) => (w, h, w.saturating_mul(h)),
        (None, _, None) => return Err(fault(line, "WIDTH or POINTS before DATA", "neither")),
    };
    Ok(Header {
        version,
        fields,
        width,
        height,
        points,
        data: data_kind,
        body: pos,
        body_line: line + 1,
    })
}

/// Parse a PCD file held in memory.
pub(crate) fn parse(data: &[u8], opts: &ReadOptions) -> Result<Parsed, Fault> {
    let h = parse_header(data)?;
    let props: Vec<(String, Option<Num>)> = h
        .fields
        .iter()
        .map(|f| (f.name.clone(), if f.count == 1 { f.num() } else { None }))
        .collect();
    let layout = Layout::new(&props).map_err(|expected| {
        Fault::new(
            At::File,
            format!("fields with {}", expected.trim_start_matches("properties ")),
            format!(
                "FIELDS {}",
                h.fields
                    .iter()
                    .map(|f| if f.count == 1 {
                        f.name.clone()
                    } else {
                        format!("{}[{}]", f.name, f.count)
                    })
                    .collect::<Vec<_>>()
                    .join(" ")
            ),
        )
    })?;
    let multi: HashMap<&str, usize> = h
        .fields
        .iter()
        .rev()
        .filter(|f| f.count != 1)
        .map(|f| (f.name.as_str(), f.count))
        .collect();
    let ignored: Vec<String> = layout
        .ignored
        .iter()
        .map(|n| match multi.get(n.as_str()) {
            Some(c) => format!("{n}[{c}]"),
            None => n.clone(),
        })
        .collect();
    let sink = match h.data {
        Data::Ascii => ascii(data, &h, &layout, opts)?,
        Data::Binary => {
            let rec: usize = h.fields.iter().map(Field::bytes).sum();
            check_size(
                data.len().saturating_sub(h.body),
                h.points,
                rec,
                h.body,
                "binary point data",
            )?;
            // Point after point: field f of point i at body + i * rec + offset(f).
            let mut off = h.body;
            let ops: Vec<_> = h
                .fields
                .iter()
                .zip(&layout.roles)
                .map(|(f, r)| {
                    let op = (off, rec, f, *r);
                    off += f.bytes();
                    op
                })
                .collect();
            decode(data, &ops, h.points as usize, &layout, opts, |i| {
                Some((h.body + i * rec) as u64)
            })?
        }
        Data::BinaryCompressed => {
            let soa = decompress(data, &h)?;
            // Field after field: field f of point i at start(f) + i * bytes(f).
            let n = h.points as usize;
            let mut off = 0;
            let ops: Vec<_> = h
                .fields
                .iter()
                .zip(&layout.roles)
                .map(|(f, r)| {
                    let op = (off, f.bytes(), f, *r);
                    off += n * f.bytes();
                    op
                })
                .collect();
            decode(&soa, &ops, n, &layout, opts, |_| None)?
        }
    };
    let cloud = sink
        .into_cloud(&layout)
        .map_err(|e| Fault::new(At::File, "consistent attributes", e.to_string()))?;
    let shape = if h.height > 1 {
        format!(", organised {}×{}", h.width, h.height)
    } else {
        String::new()
    };
    Ok(Parsed {
        format: format!(
            "PCD {} DATA {}, {} points{shape} ({})",
            h.version,
            h.data.name(),
            cloud.len(),
            layout.describe()
        ),
        cloud,
        ignored,
    })
}

fn check_size(avail: usize, points: u64, rec: usize, body: usize, what: &str) -> Result<(), Fault> {
    let need = points as u128 * rec as u128;
    if need > avail as u128 {
        let k = avail / rec.max(1);
        return Err(Fault::new(
            At::Byte {
                offset: (body + avail) as u64,
                record: format!("point {k}"),
            },
            format!("{points} points of {rec} bytes ({need} bytes of {what}) after byte {body}"),
            format!(
                "{avail} bytes: the file ends inside point {k} (truncated, or POINTS is too large)"
            ),
        ));
    }
    Ok(())
}

fn decompress(data: &[u8], h: &Header) -> Result<Vec<u8>, Fault> {
    let at = |offset: usize, record: &str| At::Byte {
        offset: offset as u64,
        record: record.to_string(),
    };
    let word = |pos: usize| Num::read_bits32(data, pos, false);
    let (Some(csize), Some(usize_)) = (word(h.body), word(h.body + 4)) else {
        return Err(Fault::new(
            at(data.len(), ""),
            "two 4-byte sizes (compressed, uncompressed) after DATA binary_compressed",
            format!("{} bytes", data.len().saturating_sub(h.body)),
        ));
    };
    let (csize, usize_) = (csize as usize, usize_ as usize);
    let rec: usize = h.fields.iter().map(Field::bytes).sum();
    let need = h.points as u128 * rec as u128;
    if need != usize_ as u128 {
        return Err(Fault::new(
            at(h.body + 4, "uncompressed size"),
            format!(
                "{} points of {rec} bytes = {need} bytes uncompressed (from the header)",
                h.points
            ),
            format!("{usize_} bytes"),
        ));
    }
    let start = h.body + 8;
    let avail = data.len().saturating_sub(start);
    if csize > avail {
        return Err(Fault::new(
            at(data.len(), "compressed data"),
            format!("{csize} bytes of compressed data after byte {start}"),
            format!("{avail} bytes (the file is truncated)"),
        ));
    }
    // LZF expands at most ~88x (a 3-byte match makes 264 bytes); refuse sizes that could only
    // be lies before allocating for them.
    if usize_ > csize.saturating_mul(100) + 1024 {
        return Err(Fault::new(
            at(h.body, "sizes"),
            format!("an uncompressed size LZF can reach from {csize} bytes"),
            format!("{usize_} bytes"),
        ));
    }
    let limit = crate::budget::limit();
    if usize_ as u64 > limit {
        return Err(Fault::new(
            at(h.body + 4, "uncompressed size"),
            format!(
                "an uncompressed size within the memory budget of {} (raise it with --max-memory or {})",
                crate::budget::human(limit as u128),
                crate::budget::ENV
            ),
            format!("{usize_} bytes"),
        ));
    }
    if usize_ == 0 {
        return Ok(Vec::new());
    }
    lzf::decompress(&data[start..start + csize], usize_).map_err(|e| {
        Fault::new(
            at(start + e.at, "compressed data"),
            "a valid LZF stream",
            e.msg,
        )
    })
}

/// Decode `n` points; `ops[f] = (offset of point 0, step per point, field, role)`.
/// `record_at(i)` gives the file offset of point `i` for messages (`None` in decompressed data).
fn decode(
    data: &[u8],
    ops: &[(usize, usize, &Field, Role)],
    n: usize,
    layout: &Layout,
    opts: &ReadOptions,
    record_at: impl Fn(usize) -> Option<u64> + Sync,
) -> Result<Sink, Fault> {
    let fail = opts.non_finite == NonFinite::Fail;
    let ops: Vec<(usize, usize, Num, Role)> = ops
        .iter()
        .filter(|(_, _, _, r)| *r != Role::Skip)
        .filter_map(|(o, s, f, r)| Some((*o, *s, f.num()?, *r)))
        .collect();
    // x, y, z as three consecutive floats of one record: one fused pass for the positions
    // (not in decompressed data, where each field is a column of its own).
    let step0 = ops.first().map_or(0, |o| o.1);
    let xyz = xyz_f32_offset(ops.iter().map(|&(o, _, n, r)| (o, n, r)))
        .filter(|_| ops.iter().all(|o| o.1 == step0));
    let ops: Vec<_> = ops
        .into_iter()
        .filter(|&(_, _, _, r)| xyz.is_none() || !matches!(r, Role::Pos(_)))
        .collect();
    let mut sink = Sink::zeroed(layout, n, opts.scale);
    let done: Vec<Result<(), Fault>> = sink
        .views(CHUNK)
        .into_par_iter()
        .enumerate()
        .map(|(c, mut view)| {
            let lo = c * CHUNK;
            let truncated = |k: usize| {
                Fault::new(
                    At::Record(format!("point {}", lo + k)),
                    "point data",
                    "the end of the data",
                )
            };
            if let Some(off) = xyz {
                view.positions_f32(data, off + lo * step0, step0, false)
                    .map_err(truncated)?;
            }
            for &(off, step, num, role) in &ops {
                view.column(data, off + lo * step, step, num, role, false)
                    .map_err(truncated)?;
            }
            if fail && let Some(k) = view.first_non_finite() {
                let record = format!("point {}", lo + k);
                let at = match record_at(lo + k) {
                    Some(offset) => At::Byte { offset, record },
                    None => At::Record(record),
                };
                return Err(non_finite_fault(at, view.point(k)));
            }
            Ok(())
        })
        .collect();
    done.into_iter().collect::<Result<(), Fault>>()?;
    Ok(sink)
}

fn ascii(data: &[u8], h: &Header, layout: &Layout, opts: &ReadOptions) -> Result<Sink, Fault> {
    let fail = opts.non_finite == NonFinite::Fail;
    let values: usize = h.fields.iter().map(|f| f.count).sum();
    let names = || {
        h.fields
            .iter()
            .map(|f| f.name.as_str())
            .collect::<Vec<_>>()
            .join(" ")
    };
    let parts = text::par_lines(data, h.body, data.len(), h.body_line, |block, first| {
        let cap = (h.points as usize).min(block.len() / (2 * values.max(1)) + 1);
        let mut sink = Sink::new(layout, cap, opts.scale);
        for (line, l) in text::lines(block, first) {
            if text::is_blank(l) {
                continue;
            }
            let mut t = tokens(l, false);
            let mut rec = Rec::default();
            for (f, role) in h.fields.iter().zip(&layout.roles) {
                for k in 0..f.count {
                    let tok = t.next().ok_or_else(|| {
                        fault(
                            line,
                            format!("{values} values per point ({})", names()),
                            format!("the line ends before `{}`", f.name),
                        )
                    })?;
                    let v = number(tok).ok_or_else(|| {
                        fault(line, format!("a number for `{}`", f.name), show(tok))
                    })?;
                    if k > 0 {
                        continue;
                    }
                    match role {
                        Role::Packed => sink
                            .set_packed(&mut rec, packed_from_text(v, f.num().unwrap_or(Num::F32))),
                        r => sink.set(&mut rec, *r, v),
                    }
                }
            }
            if let Some(extra) = t.next() {
                return Err(fault(
                    line,
                    format!("{values} values per point ({})", names()),
                    format!("more, starting with {}", show(extra)),
                ));
            }
            if !sink.finish(&rec) && fail {
                return Err(non_finite_fault(At::Line(line), sink.last_point()));
            }
        }
        Ok(sink)
    });
    let sink = Sink::concat(parts)?;
    let got = sink.len() as u64;
    if got != h.points {
        let lines = data[h.body..].iter().filter(|&&b| b == b'\n').count();
        if got < h.points {
            return Err(fault(
                h.body_line + lines,
                format!("{} point lines (POINTS)", h.points),
                format!("{got} before the end of the file"),
            ));
        }
        let (pos, mut line) =
            text::skip_records(data, h.body, h.body_line, h.points).unwrap_or_default();
        let mut pos = pos;
        while let Some((l, next)) = text::next_line(data, pos) {
            if !text::is_blank(l) {
                return Err(fault(
                    line,
                    format!("the end of the data after {} points (POINTS)", h.points),
                    show(l),
                ));
            }
            pos = next;
            line += 1;
        }
    }
    Ok(sink)
}

/// PCD v0.7 of `cloud`: fields x y z, normal_x normal_y normal_z, rgb (PCL's packed
/// `0xFFRRGGBB`: a float in binary data, an unsigned integer in ascii), then one float field
/// per scalar.
pub(crate) fn write(cloud: &PointCloud, data: Data) -> Vec<u8> {
    let mut names: Vec<String> = vec!["x".into(), "y".into(), "z".into()];
    if cloud.normals().is_some() {
        names.extend(["normal_x", "normal_y", "normal_z"].map(String::from));
    }
    if cloud.colors().is_some() {
        names.push("rgb".into());
    }
    names.extend(cloud.scalar_names().map(field_name));
    let k = names.len();
    let n = cloud.len();
    let rep = |s: &str| vec![s; k].join(" ");
    // PCL's convention: the packed colour is a float in binary data; its ascii writer prints
    // the bits as an integer and declares the field `U` (Open3D's ascii reader relies on that).
    let rgb = cloud.colors().map(|_| 3 + cloud.normals().map_or(0, |_| 3));
    let types: Vec<&str> = (0..k)
        .map(|j| {
            if Some(j) == rgb && data == Data::Ascii {
                "U"
            } else {
                "F"
            }
        })
        .collect();
    let header = format!(
        "# .PCD v0.7 - Point Cloud Data file format (written by seamflow)\nVERSION 0.7\nFIELDS {}\nSIZE {}\nTYPE {}\nCOUNT {}\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {}\n",
        names.join(" "),
        rep("4"),
        types.join(" "),
        rep("1"),
        data.name()
    );
    let mut out = header.into_bytes();
    // Every field is 4 bytes: the columns as u32 bit patterns.
    let columns = columns(cloud);
    match data {
        Data::Ascii => {
            use std::io::Write as _;
            for i in 0..n {
                for (j, col) in columns.iter().enumerate() {
                    let bits = col.get(i).copied().unwrap_or(0);
                    let sep = if j + 1 == k { '\n' } else { ' ' };
                    // Like PCL: the packed colour as an integer (its float is often NaN).
                    let _ = if Some(j) == rgb {
                        write!(out, "{bits}{sep}")
                    } else {
                        write!(out, "{}{sep}", f32::from_bits(bits))
                    };
                }
            }
        }
        Data::Binary => {
            out.reserve(n * k * 4);
            for i in 0..n {
                for col in &columns {
                    out.extend_from_slice(&col.get(i).copied().unwrap_or(0).to_le_bytes());
                }
            }
        }
        Data::BinaryCompressed => {
            let mut soa = Vec::with_capacity(n * k * 4);
            for col in &columns {
                for v in col {
                    soa.extend_from_slice(&v.to_le_bytes());
                }
            }
            let packed = lzf::compress(&soa);
            out.extend_from_slice(&(packed.len() as u32).to_le_bytes());
            out.extend_from_slice(&(soa.len() as u32).to_le_bytes());
            out.extend_from_slice(&packed);
        }
    }
    out
}

/// The cloud's fields as columns of 32-bit patterns, in header order.
fn columns(cloud: &PointCloud) -> Vec<Vec<u32>> {
    let p = cloud.points();
    let mut cols: Vec<Vec<u32>> = vec![
        p.iter().map(|p| p.x.to_bits()).collect(),
        p.iter().map(|p| p.y.to_bits()).collect(),
        p.iter().map(|p| p.z.to_bits()).collect(),
    ];
    if let Some(nr) = cloud.normals() {
        cols.push(nr.iter().map(|n| n.x.to_bits()).collect());
        cols.push(nr.iter().map(|n| n.y.to_bits()).collect());
        cols.push(nr.iter().map(|n| n.z.to_bits()).collect());
    }
    if let Some(c) = cloud.colors() {
        cols.push(
            c.iter()
                .map(|c| 0xff00_0000 | (c[0] as u32) << 16 | (c[1] as u32) << 8 | c[2] as u32)
                .collect(),
        );
    }
    for s in cloud.scalars().values() {
        cols.push(s.iter().map(|v| v.to_bits()).collect());
    }
    cols
}

/// A scalar's name as a PCD field name (no whitespace).
fn field_name(name: &str) -> String {
    let n: String = name
        .chars()
        .map(|c| if c.is_whitespace() { '_' } else { c })
        .collect();
    if n.is_empty() { "scalar".into() } else { n }
}
