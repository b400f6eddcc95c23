//! Plain-text clouds: one point per line, values separated by whitespace, commas or
//! semicolons; `#` starts a comment (also after values), and lines starting with `//` are
//! comments too.
//!
//! Columns are named by an optional header line (`x y z nx ny nz red green blue ...`, any case,
//! quotes stripped), which may also be the last comment line before the data as CloudCompare
//! writes it (`//X,Y,Z,R,G,B`). Without a header the first three columns are x y z and the rest
//! become scalars `col4`, `col5`, ...; `.pts` files (Leica) skip their leading point-count line
//! and read `x y z intensity [r g b]`; Open3D's `.xyzn` and `.xyzrgb` are `x y z nx ny nz` and
//! `x y z r g b` with colours in 0..1. Colour columns elsewhere are taken as 0..1 when every
//! value is at most 1 and some value is fractional, as 0..255 otherwise.

use super::layout::{ColorScale, Layout, Num, Rec, Role, Sink};
use super::text::{self, fault, number, show, tokens};
use super::{At, Fault, NonFinite, Parsed, ReadOptions, non_finite_fault};
use crate::cloud::PointCloud;

/// How the columns of a text file are named when it has no header line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Columns {
    /// `.xyz`, `.txt`, `.csv`: x y z, then `colN` scalars.
    Header,
    /// `.pts`: a point-count line, then x y z intensity [r g b].
    Pts,
    /// `.xyzn`: x y z nx ny nz.
    Xyzn,
    /// `.xyzrgb`: x y z r g b, colours 0..1.
    Xyzrgb,
}

/// The text of a line without its comment.
fn content(line: &[u8]) -> &[u8] {
    let t = line.trim_ascii_start();
    if t.starts_with(b"//") {
        return &[];
    }
    match line.iter().position(|&b| b == b'#') {
        Some(i) => &line[..i],
        None => line,
    }
}

fn comment_text(line: &[u8]) -> Option<&[u8]> {
    let t = line.trim_ascii_start();
    t.strip_prefix(b"//").or_else(|| t.strip_prefix(b"#"))
}

fn name_of(tok: &[u8]) -> String {
    String::from_utf8_lossy(tok)
        .trim_matches(|c| c == '"' || c == '\'')
        .to_ascii_lowercase()
}

fn is_xyz_header(names: &[String]) -> bool {
    ["x", "y", "z"].iter().all(|c| names.iter().any(|n| n == c))
}

/// Parse a text cloud held in memory.
pub(crate) fn parse(data: &[u8], cols: Columns, opts: &ReadOptions) -> Result<Parsed, Fault> {
    // Find the first data line, remembering the comment just before it and a header line.
    let mut pos = 0;
    let mut line = 0;
    let mut last_comment: Option<Vec<String>> = None;
    let mut header: Option<Vec<String>> = None;
    let mut count_line = false;
    let (first_data, first_len) = loop {
        let Some((l, next)) = text::next_line(data, pos) else {
            let what = if data.is_empty() {
                "an empty file"
            } else {
                "no data lines"
            };
            return Err(Fault::new(
                At::File,
                "at least one line of x y z values",
                what,
            ));
        };
        line += 1;
        let c = content(l);
        if text::is_blank(c) {
            if let Some(ct) = comment_text(l) {
                last_comment = Some(tokens(ct, true).map(name_of).collect());
            }
            pos = next;
            continue;
        }
        let toks: Vec<&[u8]> = tokens(c, true).collect();
        if toks.iter().any(|t| number(t).is_none()) {
            if header.is_some() {
                let bad = toks
                    .iter()
                    .find(|t| number(t).is_none())
                    .copied()
                    .unwrap_or_default();
                return Err(fault(line, "numbers", show(bad)));
            }
            let names: Vec<String> = toks.iter().map(|t| name_of(t)).collect();
            if !is_xyz_header(&names) {
                return Err(fault(
                    line,
                    "a header naming columns x, y and z, or numbers",
                    show(c.trim_ascii()),
                ));
            }
            header = Some(names);
            pos = next;
            continue;
        }
        if cols == Columns::Pts && toks.len() == 1 && !count_line && header.is_none() {
            count_line = true;
            pos = next;
            continue;
        }
        break (line, toks.len());
    };
    let names: Vec<String> = match header {
        Some(h) => h,
        None => match last_comment.filter(|n| is_xyz_header(n) && n.len() == first_len) {
            Some(h) => h,
            None => default_names(cols, first_len),
        },
    };
    if names.len() < 3 {
        return Err(fault(
            first_data,
            "at least 3 values per line (x y z)",
            format!("{}", names.len()),
        ));
    }
    let props: Vec<(String, Option<Num>)> =
        names.iter().map(|n| (n.clone(), Some(Num::F32))).collect();
    let mut layout = Layout::new(&props)
        .map_err(|e| fault(first_data, e, format!("columns {}", names.join(" "))))?;
    // Colours are read raw into extra scalars and scaled once their range is known.
    let mut raw_colour = [usize::MAX; 3];
    if layout.colors {
        for role in layout.roles.iter_mut() {
            if let Role::Color(c, _) = *role {
                raw_colour[c as usize % 3] = layout.scalar_names.len();
                *role = Role::Scalar(layout.scalar_names.len());
                layout.scalar_names.push(format!("\0colour{c}"));
            }
        }
        layout.colors = false;
    }
    let ncols = names.len();
    let fail = opts.non_finite == NonFinite::Fail;
    let parts = text::par_lines(data, pos, data.len(), first_data, |block, first| {
        let mut sink = Sink::new(&layout, block.len() / (2 * ncols) + 1, opts.scale);
        for (line, l) in text::lines(block, first) {
            let c = content(l);
            if text::is_blank(c) {
                continue;
            }
            let mut rec = Rec::default();
            let mut k = 0;
            for tok in tokens(c, true) {
                let Some(role) = layout.roles.get(k) else {
                    return Err(fault(
                        line,
                        format!("{ncols} values ({})", names.join(" ")),
                        format!("more, starting with {}", show(tok)),
                    ));
                };
                let v = number(tok).ok_or_else(|| {
                    fault(line, format!("a number for `{}`", names[k]), show(tok))
                })?;
                sink.set(&mut rec, *role, v);
                k += 1;
            }
            if k < ncols {
                return Err(fault(
                    line,
                    format!("{ncols} values ({})", names.join(" ")),
                    format!("{k}"),
                ));
            }
            if !sink.finish(&rec) && fail {
                return Err(non_finite_fault(At::Line(line), sink.last_point()));
            }
        }
        Ok(sink)
    });
    let mut sink = Sink::concat(parts)?;
    if raw_colour[0] != usize::MAX {
        let chans: Vec<Vec<f32>> = raw_colour
            .iter()
            .map(|&k| std::mem::take(&mut sink.scalars[k]))
            .collect();
        let all = || chans.iter().flatten();
        let unit = cols == Columns::Xyzrgb
            || (all().all(|v| *v <= 1.0) && all().any(|v| v.fract() != 0.0));
        let scale = if unit {
            ColorScale::Unit
        } else {
            ColorScale::Byte
        };
        sink.colors = (0..sink.len())
            .map(|i| [0, 1, 2].map(|c| scale.byte(chans[c].get(i).copied().unwrap_or(0.0) as f64)))
            .collect();
        // Drop the raw columns (they are the last three scalars).
        sink.scalars.truncate(layout.scalar_names.len() - 3);
        layout.scalar_names.truncate(layout.scalar_names.len() - 3);
        layout.colors = true;
        sink.enable_colors();
    }
    let cloud = sink
        .into_cloud(&layout)
        .map_err(|e| Fault::new(At::File, "consistent attributes", e.to_string()))?;
    Ok(Parsed {
        format: format!("text, {} points ({})", cloud.len(), layout.describe()),
        cloud,
        ignored: layout.ignored.clone(),
    })
}

fn default_names(cols: Columns, n: usize) -> Vec<String> {
    let fixed: &[&str] = match (cols, n) {
        (Columns::Xyzn, _) => &["x", "y", "z", "nx", "ny", "nz"],
        (Columns::Xyzrgb, _) => &["x", "y", "z", "r", "g", "b"],
        (Columns::Pts, 4) => &["x", "y", "z", "intensity"],
        (Columns::Pts, 6) => &["x", "y", "z", "r", "g", "b"],
        (Columns::Pts, 7) => &["x", "y", "z", "intensity", "r", "g", "b"],
        _ => &["x", "y", "z"],
    };
    (0..n)
        .map(|i| {
            fixed
                .get(i)
                .map_or_else(|| format!("col{}", i + 1), |s| s.to_string())
        })
        .collect()
}

/// Text of `cloud`: x y z [nx ny nz] [red green blue] [scalars], one point per line, with a
/// header line when there is more than x y z (always for CSV).
pub(crate) fn write(cloud: &PointCloud, sep: u8) -> Vec<u8> {
    let mut names: Vec<String> = vec!["x".into(), "y".into(), "z".into()];
    if cloud.normals().is_some() {
        names.extend(["nx", "ny", "nz"].map(String::from));
    }
    if cloud.colors().is_some() {
        names.extend(["red", "green", "blue"].map(String::from));
    }
    names.extend(cloud.scalar_names().map(|n| {
        n.replace(
            |c: char| c.is_whitespace() || c == ',' || c == ';' || c == '#',
            "_",
        )
    }));
    let mut out = Vec::with_capacity(cloud.len() * 40);
    if names.len() > 3 || sep == b',' {
        out.extend_from_slice(names.join(&(sep as char).to_string()).as_bytes());
        out.push(b'\n');
    }
    super::ply::write_ascii_rows(cloud, sep, &mut out);
    out
}
