//! PLY (Turk 1994; the format Paul Bourke documents): ascii, binary_little_endian and
//! binary_big_endian, any of the eight numeric types under either spelling (`float` /
//! `float32`, `uchar` / `uint8`, ...).
//!
//! The point element is `vertex` (or, failing that, the first element with x, y, z). Its
//! `x y z`, `nx ny nz` and `red green blue` (uchar, ushort, or float 0..1 as Open3D writes
//! them) become positions, normals and colours; every other numeric vertex property becomes an
//! f32 scalar of the same name; list properties are skipped. Elements before the vertex
//! element (faces, PCL's `camera`, ...) are skipped by their declared sizes, list properties
//! included; elements after it are not read at all. In ascii files each element instance is
//! one line, as every writer puts it.

use rayon::prelude::*;

use super::layout::{Layout, Num, Rec, Role, Sink, xyz_f32_offset};
use super::text::{self, fault, number, show, tokens};
use super::{At, Fault, NonFinite, Parsed, ReadOptions, non_finite_fault};
use crate::cloud::PointCloud;

/// Records decoded per parallel task in binary files.
const CHUNK: usize = 1 << 16;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Encoding {
    Ascii,
    Little,
    Big,
}

impl Encoding {
    fn name(self) -> &'static str {
        match self {
            Encoding::Ascii => "ascii",
            Encoding::Little => "binary_little_endian",
            Encoding::Big => "binary_big_endian",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum PropType {
    Scalar(Num),
    List { count: Num, item: Num },
}

#[derive(Debug, Clone)]
struct Element {
    name: String,
    count: u64,
    props: Vec<(String, PropType)>,
}

impl Element {
    /// Bytes per record when no property is a list.
    fn fixed_size(&self) -> Option<usize> {
        self.props.iter().try_fold(0usize, |acc, (_, t)| match t {
            PropType::Scalar(n) => Some(acc + n.size()),
            PropType::List { .. } => None,
        })
    }

    fn has_xyz(&self) -> bool {
        ["x", "y", "z"]
            .iter()
            .all(|c| self.props.iter().any(|(n, _)| n == c))
    }
}

struct Header {
    encoding: Encoding,
    version: String,
    elements: Vec<Element>,
    /// Offset of the first byte after `end_header`'s line end.
    body: usize,
    /// Line number of the first body line (ascii).
    body_line: usize,
}

/// A PLY type name, under either of its spellings.
fn num_type(name: &[u8]) -> Option<Num> {
    Some(match name {
        b"char" | b"int8" => Num::I8,
        b"uchar" | b"uint8" => Num::U8,
        b"short" | b"int16" => Num::I16,
        b"ushort" | b"uint16" => Num::U16,
        b"int" | b"int32" => Num::I32,
        b"uint" | b"uint32" => Num::U32,
        b"float" | b"float32" => Num::F32,
        b"double" | b"float64" => Num::F64,
        _ => return None,
    })
}

const TYPES: &str = "a PLY type (char uchar short ushort int uint float double, or int8 uint8 int16 uint16 int32 uint32 float32 float64)";

fn parse_header(data: &[u8]) -> Result<Header, Fault> {
    let Some((first, mut pos)) = text::next_line(data, 0) else {
        return Err(Fault::new(
            At::File,
            "a PLY file (first line `ply`)",
            "an empty file",
        ));
    };
    if first.trim_ascii() != b"ply" {
        return Err(fault(1, "`ply` on the first line", show(first)));
    }
    let mut line = 1;
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    loop {
        let Some((l, next)) = text::next_line(data, pos) else {
            return Err(fault(line + 1, "`end_header`", "the end of the file"));
        };
        line += 1;
        pos = next;
        let mut t = tokens(l, false);
        let Some(key) = t.next() else { continue };
        match key {
            b"end_header" => break,
            b"comment" | b"obj_info" => {}
            b"format" => {
                let enc = t.next().unwrap_or_default();
                let encoding = match enc {
                    b"ascii" => Encoding::Ascii,
                    b"binary_little_endian" => Encoding::Little,
                    b"binary_big_endian" => Encoding::Big,
                    _ => {
                        return Err(fault(
                            line,
                            "format ascii, binary_little_endian or binary_big_endian",
                            show(enc),
                        ));
                    }
                };
                let version = String::from_utf8_lossy(t.next().unwrap_or(b"1.0")).into_owned();
                format = Some((encoding, version));
            }
            b"element" => {
                let (Some(name), Some(count)) = (t.next(), t.next()) else {
                    return Err(fault(line, "`element NAME COUNT`", show(l)));
                };
                let count = std::str::from_utf8(count)
                    .ok()
                    .and_then(|c| c.parse::<u64>().ok())
                    .ok_or_else(|| fault(line, "an element count (a whole number)", show(count)))?;
                elements.push(Element {
                    name: String::from_utf8_lossy(name).into_owned(),
                    count,
                    props: Vec::new(),
                });
            }
            b"property" => {
                let Some(el) = elements.last_mut() else {
                    return Err(fault(line, "`element` before its properties", show(l)));
                };
                let ty = t.next().unwrap_or_default();
                let prop = if ty == b"list" {
                    let (Some(c), Some(i)) = (t.next(), t.next()) else {
                        return Err(fault(
                            line,
                            "`property list COUNT_TYPE ITEM_TYPE NAME`",
                            show(l),
                        ));
                    };
                    let count = num_type(c).ok_or_else(|| fault(line, TYPES, show(c)))?;
                    if count.is_float() {
                        return Err(fault(line, "an integer list count type", show(c)));
                    }
                    let item = num_type(i).ok_or_else(|| fault(line, TYPES, show(i)))?;
                    PropType::List { count, item }
                } else {
                    PropType::Scalar(num_type(ty).ok_or_else(|| fault(line, TYPES, show(ty)))?)
                };
                let Some(name) = t.next() else {
                    return Err(fault(line, "a property name", "the end of the line"));
                };
                el.props
                    .push((String::from_utf8_lossy(name).into_owned(), prop));
            }
            _ => {
                return Err(fault(
                    line,
                    "a header line (format, element, property, comment, obj_info, end_header)",
                    show(l),
                ));
            }
        }
    }
    let Some((encoding, version)) = format else {
        return Err(fault(line, "a `format` line before `end_header`", "none"));
    };
    Ok(Header {
        encoding,
        version,
        elements,
        body: pos,
        body_line: line + 1,
    })
}

/// Parse a PLY file held in memory.
pub(crate) fn parse(data: &[u8], opts: &ReadOptions) -> Result<Parsed, Fault> {
    let h = parse_header(data)?;
    let vi = h
        .elements
        .iter()
        .position(|e| e.name == "vertex")
        .or_else(|| h.elements.iter().position(Element::has_xyz))
        .ok_or_else(|| {
            Fault::new(
                At::File,
                "an element `vertex` with properties x, y, z",
                describe_elements(&h.elements),
            )
        })?;
    let vertex = &h.elements[vi];
    let props: Vec<(String, Option<Num>)> = vertex
        .props
        .iter()
        .map(|(n, t)| {
            let num = match t {
                PropType::Scalar(n) => Some(*n),
                PropType::List { .. } => None,
            };
            (n.clone(), num)
        })
        .collect();
    let layout = Layout::new(&props).map_err(|expected| {
        Fault::new(
            At::File,
            format!("{expected} on element `{}`", vertex.name),
            format!(
                "properties {}",
                vertex
                    .props
                    .iter()
                    .map(|(n, _)| n.as_str())
                    .collect::<Vec<_>>()
                    .join(" ")
            ),
        )
    })?;
    let mut ignored: Vec<String> = layout.ignored.clone();
    ignored.extend(
        h.elements
            .iter()
            .enumerate()
            .filter(|(i, _)| *i != vi)
            .map(|(_, e)| format!("element {} ({})", e.name, e.count)),
    );
    let last = vi + 1 == h.elements.len();
    let sink = match h.encoding {
        Encoding::Ascii => {
            let (mut pos, mut line) = (h.body, h.body_line);
            for e in &h.elements[..vi] {
                (pos, line) = text::skip_records(data, pos, line, e.count).map_err(|found| {
                    fault(
                        line,
                        format!("{} lines of element `{}`", e.count, e.name),
                        format!("{found} before the end of the file"),
                    )
                })?;
            }
            ascii_vertices(data, pos, line, vertex, &layout, opts, last)?
        }
        Encoding::Little | Encoding::Big => {
            let big = h.encoding == Encoding::Big;
            let mut pos = h.body;
            for e in &h.elements[..vi] {
                pos = skip_binary(data, pos, e, big)?;
            }
            let (sink, mut end) = binary_vertices(data, pos, vertex, &layout, opts, big)?;
            for e in &h.elements[vi + 1..] {
                end = skip_binary(data, end, e, big)?;
            }
            check_length(data.len(), end, vertex, &mut ignored)?;
            sink
        }
    };
    let cloud = sink
        .into_cloud(&layout)
        .map_err(|e| Fault::new(At::File, "consistent attributes", e.to_string()))?;
    Ok(Parsed {
        format: format!(
            "PLY {} {}, {} vertices ({})",
            h.encoding.name(),
            h.version,
            cloud.len(),
            layout.describe()
        ),
        cloud,
        ignored,
    })
}

fn describe_elements(elements: &[Element]) -> String {
    if elements.is_empty() {
        return "no elements".into();
    }
    elements
        .iter()
        .map(|e| {
            let p: Vec<&str> = e.props.iter().map(|(n, _)| n.as_str()).collect();
            format!("element {} ({})", e.name, p.join(" "))
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// Capacity to reserve for `n` records of at least `min_bytes` each in `avail` bytes, so a
/// header that lies about its count cannot make us allocate terabytes.
fn capacity(n: u64, avail: usize, min_bytes: usize) -> usize {
    (n.min((avail / min_bytes.max(1)) as u64 + 1)) as usize
}

fn ascii_vertices(
    data: &[u8],
    start: usize,
    first_line: usize,
    el: &Element,
    layout: &Layout,
    opts: &ReadOptions,
    last: bool,
) -> Result<Sink, Fault> {
    // When other elements follow, find where the vertex lines end first.
    let end = if last {
        data.len()
    } else {
        match text::skip_records(data, start, first_line, el.count) {
            Ok((end, _)) => end,
            Err(_) => data.len(), // reported below with the exact count
        }
    };
    let fail = opts.non_finite == NonFinite::Fail;
    let parts = text::par_lines(data, start, end, first_line, |block, first| {
        let cap = capacity(el.count, block.len(), 2 * el.props.len());
        let mut sink = Sink::new(layout, cap, opts.scale);
        for (line, l) in text::lines(block, first) {
            if text::is_blank(l) {
                continue;
            }
            let mut rec = Rec::default();
            let mut t = tokens(l, false);
            let mut got = 0usize;
            for ((name, ty), role) in el.props.iter().zip(&layout.roles) {
                let missing = || {
                    fault(
                        line,
                        format!("a value for `{name}` (value {} of the vertex)", got + 1),
                        "the end of the line",
                    )
                };
                match ty {
                    PropType::Scalar(num) => {
                        let tok = t.next().ok_or_else(missing)?;
                        let v = number(tok).ok_or_else(|| {
                            fault(
                                line,
                                format!("a number ({:?}) for `{name}`", num),
                                show(tok),
                            )
                        })?;
                        if *role == Role::Packed {
                            sink.set_packed(&mut rec, packed_from_text(v, *num));
                        } else {
                            sink.set(&mut rec, *role, v);
                        }
                        got += 1;
                    }
                    PropType::List { .. } => {
                        let tok = t.next().ok_or_else(missing)?;
                        let n = number(tok)
                            .filter(|n| *n >= 0.0 && n.fract() == 0.0)
                            .ok_or_else(|| {
                                fault(line, format!("a list length for `{name}`"), show(tok))
                            })?;
                        for k in 0..n as u64 {
                            let item = t.next().ok_or_else(|| {
                                fault(line, format!("{n} items in list `{name}`"), format!("{k}"))
                            })?;
                            number(item).ok_or_else(|| {
                                fault(line, format!("a number in list `{name}`"), show(item))
                            })?;
                        }
                        got += 1;
                    }
                }
            }
            if let Some(extra) = t.next() {
                return Err(fault(
                    line,
                    format!(
                        "{} values per vertex ({})",
                        el.props.len(),
                        el.props
                            .iter()
                            .map(|(n, _)| n.as_str())
                            .collect::<Vec<_>>()
                            .join(" ")
                    ),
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
    let n = sink.len() as u64;
    if n < el.count {
        let line = first_line + data[start..end].iter().filter(|&&b| b == b'\n').count();
        return Err(fault(
            line + 1,
            format!("{} vertex lines (the header's count)", el.count),
            format!("{n} before the end of the file"),
        ));
    }
    if n > el.count {
        // Only when the vertex element is last: point at the first extra line.
        let (pos, line) = text::skip_records(data, start, first_line, el.count).unwrap_or_default();
        let mut line = line;
        let mut pos = pos;
        while let Some((l, next)) = text::next_line(data, pos) {
            if !text::is_blank(l) {
                return Err(fault(
                    line,
                    format!(
                        "the end of the data after {} vertices (the header's count)",
                        el.count
                    ),
                    show(l),
                ));
            }
            pos = next;
            line += 1;
        }
    }
    Ok(sink)
}

/// A packed colour written as text: an integer is the bits themselves (PCL writes `rgb` so),
/// a float is reinterpreted.
pub(crate) fn packed_from_text(v: f64, num: Num) -> u32 {
    if num.is_float() && !(v.fract() == 0.0 && v >= 1.0 && v <= u32::MAX as f64) {
        (v as f32).to_bits()
    } else {
        v as u32
    }
}

fn record_name(el: &Element, i: u64) -> String {
    format!("{} {i}", el.name)
}

/// A binary file must end where its header says. A few stray bytes are tolerated (and
/// reported); a surplus of at least a byte per vertex means the header does not describe the
/// records (PCL 1.13's PLY writer does this for uint32 `rgb` and double normals), and decoding
/// would have produced garbage.
fn check_length(
    len: usize,
    end: usize,
    vertex: &Element,
    ignored: &mut Vec<String>,
) -> Result<(), Fault> {
    let extra = len.saturating_sub(end);
    if extra == 0 {
        return Ok(());
    }
    if extra as u64 >= vertex.count.max(1) {
        let per = extra as f64 / vertex.count.max(1) as f64;
        return Err(Fault::new(
            At::Byte {
                offset: end as u64,
                record: "end of the data".into(),
            },
            format!("the file to end at byte {end}, as the header's elements describe"),
            format!(
                "{len} bytes, {extra} more ({per:.2} per vertex): the header does not describe the data \
                 (a property missing or of the wrong type?)"
            ),
        ));
    }
    ignored.push(format!("{extra} trailing bytes"));
    Ok(())
}

/// Skip a binary element; returns the offset after it.
fn skip_binary(data: &[u8], start: usize, el: &Element, big: bool) -> Result<usize, Fault> {
    if let Some(size) = el.fixed_size() {
        let need = (el.count as u128) * size as u128;
        let avail = data.len().saturating_sub(start) as u128;
        if need > avail {
            return Err(truncated(data, start, el, size));
        }
        return Ok(start + need as usize);
    }
    let mut pos = start;
    for i in 0..el.count {
        pos = skip_record(data, pos, el, i, big)?;
    }
    Ok(pos)
}

/// Skip one record with list properties.
fn skip_record(
    data: &[u8],
    mut pos: usize,
    el: &Element,
    i: u64,
    big: bool,
) -> Result<usize, Fault> {
    let at = |pos: usize| At::Byte {
        offset: pos as u64,
        record: record_name(el, i),
    };
    for (name, ty) in &el.props {
        match ty {
            PropType::Scalar(n) => pos += n.size(),
            PropType::List { count, item } => {
                let n = count.read(data, pos, big).ok_or_else(|| {
                    Fault::new(
                        at(pos),
                        format!("the length of list `{name}`"),
                        "the end of the file",
                    )
                })?;
                if n < 0.0 {
                    return Err(Fault::new(
                        at(pos),
                        format!("a list length for `{name}`"),
                        format!("{n}"),
                    ));
                }
                pos += count.size() + n as usize * item.size();
            }
        }
        if pos > data.len() {
            return Err(Fault::new(
                at(data.len()),
                format!("the rest of `{name}` in {}", record_name(el, i)),
                "the end of the file",
            ));
        }
    }
    Ok(pos)
}

fn truncated(data: &[u8], start: usize, el: &Element, size: usize) -> Fault {
    let avail = data.len().saturating_sub(start);
    let k = avail / size.max(1);
    Fault::new(
        At::Byte {
            offset: data.len() as u64,
            record: record_name(el, k as u64),
        },
        format!(
            "{} `{}` records of {size} bytes ({} bytes) after byte {start}",
            el.count,
            el.name,
            el.count as u128 * size as u128
        ),
        format!(
            "{avail} bytes: the file ends inside record {k} (truncated, or the header's count is too large)"
        ),
    )
}

fn binary_vertices(
    data: &[u8],
    start: usize,
    el: &Element,
    layout: &Layout,
    opts: &ReadOptions,
    big: bool,
) -> Result<(Sink, usize), Fault> {
    let fail = opts.non_finite == NonFinite::Fail;
    let Some(stride) = el.fixed_size() else {
        // Lists inside the vertex element: walk record by record.
        let mut sink = Sink::new(
            layout,
            capacity(el.count, data.len() - start.min(data.len()), 1),
            opts.scale,
        );
        let mut pos = start;
        for i in 0..el.count {
            let begin = pos;
            let mut rec = Rec::default();
            for ((name, ty), role) in el.props.iter().zip(&layout.roles) {
                match ty {
                    PropType::Scalar(num) => {
                        put(&mut sink, &mut rec, *role, *num, data, pos, big).ok_or_else(|| {
                            Fault::new(
                                At::Byte {
                                    offset: pos as u64,
                                    record: record_name(el, i),
                                },
                                format!("`{name}` of {} of {}", record_name(el, i), el.count),
                                "the end of the file",
                            )
                        })?;
                        pos += num.size();
                    }
                    PropType::List { .. } => {
                        // Reuse the skipping logic for just this property.
                        let one = Element {
                            name: el.name.clone(),
                            count: 1,
                            props: vec![(name.clone(), *ty)],
                        };
                        pos = skip_record(data, pos, &one, i, big)?;
                    }
                }
            }
            if !sink.finish(&rec) && fail {
                return Err(non_finite_fault(
                    At::Byte {
                        offset: begin as u64,
                        record: record_name(el, i),
                    },
                    sink.last_point(),
                ));
            }
        }
        return Ok((sink, pos));
    };
    let n = el.count as usize;
    if (el.count as u128) * stride as u128 > data.len().saturating_sub(start) as u128 {
        return Err(truncated(data, start, el, stride));
    }
    // (offset in record, type, role) of every property that is loaded.
    let mut ops = Vec::new();
    let mut off = 0;
    for ((_, ty), role) in el.props.iter().zip(&layout.roles) {
        if let PropType::Scalar(num) = ty {
            if *role != Role::Skip {
                ops.push((off, *num, *role));
            }
            off += num.size();
        }
    }
    // x, y, z as three consecutive floats: one fused pass for the positions.
    let xyz = xyz_f32_offset(ops.iter().copied());
    if xyz.is_some() {
        ops.retain(|&(_, _, r)| !matches!(r, Role::Pos(_)));
    }
    let mut sink = Sink::zeroed(layout, n, opts.scale);
    let done: Vec<Result<(), Fault>> = sink
        .views(CHUNK)
        .into_par_iter()
        .enumerate()
        .map(|(c, mut view)| {
            let lo = c * CHUNK;
            let base = start + lo * stride;
            if let Some(off) = xyz {
                view.positions_f32(data, base + off, stride, big)
                    .map_err(|_| truncated(data, start, el, stride))?;
            }
            for &(off, num, role) in &ops {
                view.column(data, base + off, stride, num, role, big)
                    .map_err(|_| truncated(data, start, el, stride))?;
            }
            if fail && let Some(k) = view.first_non_finite() {
                return Err(non_finite_fault(
                    At::Byte {
                        offset: (base + k * stride) as u64,
                        record: record_name(el, (lo + k) as u64),
                    },
                    view.point(k),
                ));
            }
            Ok(())
        })
        .collect();
    done.into_iter().collect::<Result<(), Fault>>()?;
    Ok((sink, start + n * stride))
}

/// Decode one binary value into the record; `None` past the end of the data.
#[inline]
pub(crate) fn put(
    sink: &mut Sink,
    rec: &mut Rec,
    role: Role,
    num: Num,
    data: &[u8],
    pos: usize,
    big: bool,
) -> Option<()> {
    match role {
        Role::Skip => {}
        Role::Packed => sink.set_packed(rec, Num::read_bits32(data, pos, big)?),
        _ => sink.set(rec, role, num.read(data, pos, big)?),
    }
    Some(())
}

/// Binary little-endian (or ascii) PLY of `cloud`: float x y z, float nx ny nz, uchar red
/// green blue, one float property per scalar.
pub(crate) fn write(cloud: &PointCloud, ascii: bool) -> Vec<u8> {
    let names: Vec<String> = cloud.scalar_names().map(property_name).collect();
    let mut h = String::from("ply\n");
    h += if ascii {
        "format ascii 1.0\n"
    } else {
        "format binary_little_endian 1.0\n"
    };
    h += "comment written by seamflow\n";
    h += &format!("element vertex {}\n", cloud.len());
    for c in ["x", "y", "z"] {
        h += &format!("property float {c}\n");
    }
    if cloud.normals().is_some() {
        for c in ["nx", "ny", "nz"] {
            h += &format!("property float {c}\n");
        }
    }
    if cloud.colors().is_some() {
        for c in ["red", "green", "blue"] {
            h += &format!("property uchar {c}\n");
        }
    }
    for n in &names {
        h += &format!("property float {n}\n");
    }
    h += "end_header\n";
    let mut out = Vec::with_capacity(h.len() + cloud.len() * bytes_per_point(cloud));
    out.extend_from_slice(h.as_bytes());
    if ascii {
        write_ascii_rows(cloud, b' ', &mut out);
    } else {
        write_binary_rows(cloud, &mut out);
    }
    out
}

/// Bytes of one point in the binary layout.
pub(crate) fn bytes_per_point(cloud: &PointCloud) -> usize {
    12 + cloud.normals().map_or(0, |_| 12)
        + cloud.colors().map_or(0, |_| 3)
        + 4 * cloud.scalars().len()
}

/// x y z [nx ny nz] [r g b] [scalars...], little endian, point after point.
fn write_binary_rows(cloud: &PointCloud, out: &mut Vec<u8>) {
    let scalars: Vec<&[f32]> = cloud.scalars().values().map(|v| &v[..]).collect();
    let (normals, colors) = (cloud.normals(), cloud.colors());
    for (i, p) in cloud.points().iter().enumerate() {
        for v in [p.x, p.y, p.z] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        if let Some(n) = normals.and_then(|n| n.get(i)) {
            for v in [n.x, n.y, n.z] {
                out.extend_from_slice(&v.to_le_bytes());
            }
        }
        if let Some(c) = colors.and_then(|c| c.get(i)) {
            out.extend_from_slice(c);
        }
        for s in &scalars {
            out.extend_from_slice(&s.get(i).copied().unwrap_or(f32::NAN).to_le_bytes());
        }
    }
}

/// One text line per point: x y z [nx ny nz] [r g b] [scalars...] separated by `sep`; floats
/// in their shortest form that reads back to the same f32.
pub(crate) fn write_ascii_rows(cloud: &PointCloud, sep: u8, out: &mut Vec<u8>) {
    use std::io::Write as _;
    let scalars: Vec<&[f32]> = cloud.scalars().values().map(|v| &v[..]).collect();
    let (normals, colors) = (cloud.normals(), cloud.colors());
    let sep = sep as char;
    for (i, p) in cloud.points().iter().enumerate() {
        // Writing into a Vec cannot fail.
        let _ = write!(out, "{}{sep}{}{sep}{}", p.x, p.y, p.z);
        if let Some(n) = normals.and_then(|n| n.get(i)) {
            let _ = write!(out, "{sep}{}{sep}{}{sep}{}", n.x, n.y, n.z);
        }
        if let Some(c) = colors.and_then(|c| c.get(i)) {
            let _ = write!(out, "{sep}{}{sep}{}{sep}{}", c[0], c[1], c[2]);
        }
        for s in &scalars {
            let _ = write!(out, "{sep}{}", s.get(i).copied().unwrap_or(f32::NAN));
        }
        out.push(b'\n');
    }
}

/// A scalar's name as a PLY property name (no whitespace).
fn property_name(name: &str) -> String {
    let n: String = name
        .chars()
        .map(|c| if c.is_whitespace() { '_' } else { c })
        .collect();
    if n.is_empty() { "scalar".into() } else { n }
}
