//! Curves as CSV: the format of `truth.csv`, `seam.csv` and `keypoints.csv`.
//!
//! - A header row naming the columns; `x`, `y`, `z` (mm, case-insensitive, any order) are
//!   required, other columns are ignored except the normals `n1x,n1y,n1z` (main pipe) and
//!   `n2x,n2y,n2z` (branch pipe), read into the polyline when all three are present, and
//!   the flags `observed` (a seam point measured on both surfaces, 1/0) and `visible` (a
//!   truth point the sensor saw on both sides, 1/0; [`VISIBLE`]) and `segment` (0, 1, ...
//!   non-decreasing: an "observed only" seam's separate stretches, each its own open curve).
//!   A file whose first row is numeric is read as headerless `x,y,z[,...]`.
//! - Separator: `,` (or `;`, tab, or spaces when the header has no comma).
//! - Lines starting with `#` are comments; `# closed: true` / `# closed: false` states
//!   whether the curve is a loop.
//! - Closed curves: without that comment, a curve whose last row repeats the first (within
//!   1e-6 of its size) is closed and the repeat is dropped. [`write_curve_csv`] writes a closed
//!   curve that way, so every plotting tool draws the loop and reading it back round-trips.

use seamflow_core::value::attributes::{N1, N2, OBSERVED, SEGMENT};
use std::path::Path;

use nalgebra::{Point3, Vector3};
use seamflow_core::value::Polyline;

use super::EvalError;

/// The truth files' per-point visibility flag (synthetic single views write it).
pub const VISIBLE: &str = "visible";

/// Whether a curve read from CSV is a closed loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ClosedMode {
    /// From a `# closed:` comment, else from a repeated first point.
    #[default]
    Auto,
    Open,
    Closed,
}

/// Read a curve (see the module doc for the format).
pub fn read_curve_csv(path: &Path) -> Result<Polyline, EvalError> {
    read_curve_csv_with(path, ClosedMode::Auto)
}

/// Read a curve, deciding closedness as `mode` says.
pub fn read_curve_csv_with(path: &Path, mode: ClosedMode) -> Result<Polyline, EvalError> {
    let text = seamflow_core::fsutil::read_to_string(path).map_err(|e| EvalError::io(path, e))?;
    parse_curve_csv(&text, path, mode)
}

/// Parse CSV text; `path` only names the source in errors.
pub fn parse_curve_csv(text: &str, path: &Path, mode: ClosedMode) -> Result<Polyline, EvalError> {
    let err = |line: usize, msg: String| EvalError::Parse {
        path: path.to_path_buf(),
        line,
        msg,
    };
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut directive: Option<bool> = None;
    let mut header: Option<Header> = None;
    let mut points = Vec::new();
    let mut n1 = Vec::new();
    let mut n2 = Vec::new();
    let mut observed = Vec::new();
    let mut visible = Vec::new();
    let mut segment: Vec<f64> = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line_no = i + 1;
        let line = raw.trim();
        if line.is_empty() {
            continue;
        }
        if let Some(c) = line.strip_prefix('#') {
            if let Some(v) = closed_directive(c) {
                directive = Some(v.map_err(|m| err(line_no, m))?);
            }
            continue;
        }
        let h = match &header {
            Some(h) => h,
            None => {
                let (h, is_data) = Header::parse(line).map_err(|m| err(line_no, m))?;
                header = Some(h);
                if !is_data {
                    continue;
                }
                header.as_ref().expect("just set")
            }
        };
        let fields = h.split(line);
        if fields.len() != h.width {
            return Err(err(
                line_no,
                format!(
                    "{} field(s), but the header has {} column(s)",
                    fields.len(),
                    h.width
                ),
            ));
        }
        let num = |col: usize| -> Result<f64, EvalError> {
            let f = fields[col];
            let v: f64 = f.parse().map_err(|_| {
                err(
                    line_no,
                    format!("column `{}`: `{f}` is not a number", h.names[col]),
                )
            })?;
            if !v.is_finite() {
                return Err(err(
                    line_no,
                    format!("column `{}`: non-finite value `{f}`", h.names[col]),
                ));
            }
            Ok(v)
        };
        points.push(Point3::new(num(h.xyz[0])?, num(h.xyz[1])?, num(h.xyz[2])?));
        if let Some(c) = h.n1 {
            n1.push(Vector3::new(num(c[0])?, num(c[1])?, num(c[2])?));
        }
        if let Some(c) = h.n2 {
            n2.push(Vector3::new(num(c[0])?, num(c[1])?, num(c[2])?));
        }
        if let Some(c) = h.observed {
            observed.push(num(c)?);
        }
        if let Some(c) = h.visible {
            visible.push(num(c)?);
        }
        if let Some(c) = h.segment {
            let v = num(c)?;
            if v < 0.0 || v.fract() != 0.0 {
                return Err(err(
                    line_no,
                    format!(
                        "column `{SEGMENT}`: `{}` is not a whole number >= 0",
                        fields[c]
                    ),
                ));
            }
            if let Some(&last) = segment.last()
                && v < last
            {
                return Err(err(
                    line_no,
                    format!(
                        "column `{SEGMENT}`: {v} after {last}: segments must not decrease \
                         along the curve"
                    ),
                ));
            }
            segment.push(v);
        }
    }
    let Some(h) = header else {
        return Err(EvalError::File {
            path: path.to_path_buf(),
            msg: "no header and no data (expected a header row `x,y,z`)".into(),
        });
    };
    if points.is_empty() {
        return Err(EvalError::File {
            path: path.to_path_buf(),
            msg: "no data rows after the header".into(),
        });
    }
    // several segments are open curves: a repeated point across them closes nothing
    let repeated = points.len() > 2 && segment.first() == segment.last() && {
        let size = crate::curves::extent(&points).max(1.0);
        (points[0] - points[points.len() - 1]).norm() <= 1e-6 * size
    };
    let closed = match mode {
        ClosedMode::Open => false,
        ClosedMode::Closed => true,
        ClosedMode::Auto => directive.unwrap_or(repeated),
    };
    if closed && repeated {
        points.pop();
        n1.pop();
        n2.pop();
        observed.pop();
        visible.pop();
        segment.pop();
    }
    let mut poly = Polyline::new(points, closed);
    poly.attrs.set_vectors_opt(N1, h.n1.map(|_| n1));
    poly.attrs.set_vectors_opt(N2, h.n2.map(|_| n2));
    if h.observed.is_some() {
        poly.attrs.set_scalars(OBSERVED, observed);
    }
    if h.visible.is_some() {
        poly.attrs.set_scalars(VISIBLE, visible);
    }
    if h.segment.is_some() {
        poly.attrs.set_scalars(SEGMENT, segment);
    }
    Ok(poly)
}

/// `closed: true|false` in a comment; `None` when the comment is not a directive.
fn closed_directive(comment: &str) -> Option<Result<bool, String>> {
    let c = comment.trim().to_ascii_lowercase();
    let rest = c.strip_prefix("closed")?.trim_start();
    let rest = rest
        .strip_prefix(':')
        .or_else(|| rest.strip_prefix('='))?
        .trim();
    Some(match rest {
        "true" | "yes" | "1" => Ok(true),
        "false" | "no" | "0" => Ok(false),
        other => Err(format!("`# closed:` expects true or false, got `{other}`")),
    })
}

struct Header {
    sep: Sep,
    names: Vec<String>,
    width: usize,
    xyz: [usize; 3],
    n1: Option<[usize; 3]>,
    n2: Option<[usize; 3]>,
    /// The `observed` flag column (1/0), if any.
    observed: Option<usize>,
    /// The `visible` flag column of a truth file (1/0), if any.
    visible: Option<usize>,
    /// The `segment` column (0, 1, ...), if any.
    segment: Option<usize>,
}

#[derive(Clone, Copy)]
enum Sep {
    Char(char),
    Whitespace,
}

impl Header {
    /// The header from the first non-comment line; `true` if that line is data (headerless).
    fn parse(line: &str) -> Result<(Self, bool), String> {
        let sep = if line.contains(',') {
            Sep::Char(',')
        } else if line.contains(';') {
            Sep::Char(';')
        } else if line.contains('\t') {
            Sep::Char('\t')
        } else {
            Sep::Whitespace
        };
        let fields = split(sep, line);
        if fields.len() >= 3 && fields.iter().all(|f| f.parse::<f64>().is_ok()) {
            let names: Vec<String> = (0..fields.len())
                .map(|i| match i {
                    0 => "x".to_string(),
                    1 => "y".to_string(),
                    2 => "z".to_string(),
                    i => format!("column {}", i + 1),
                })
                .collect();
            let h = Header {
                sep,
                width: names.len(),
                names,
                xyz: [0, 1, 2],
                n1: None,
                n2: None,
                observed: None,
                visible: None,
                segment: None,
            };
            return Ok((h, true));
        }
        let names: Vec<String> = fields
            .iter()
            .map(|f| f.trim_matches('"').trim().to_ascii_lowercase())
            .collect();
        for (i, n) in names.iter().enumerate() {
            if names[..i].contains(n) {
                return Err(format!("column `{n}` appears twice in the header"));
            }
        }
        let find = |n: &str| names.iter().position(|c| c == n);
        let (Some(x), Some(y), Some(z)) = (find("x"), find("y"), find("z")) else {
            return Err(format!(
                "the header must name columns `x`, `y`, `z` (found: {})",
                names.join(", ")
            ));
        };
        let triple = |p: &str| -> Result<Option<[usize; 3]>, String> {
            let c = [
                find(&format!("{p}x")),
                find(&format!("{p}y")),
                find(&format!("{p}z")),
            ];
            match c {
                [Some(a), Some(b), Some(c)] => Ok(Some([a, b, c])),
                [None, None, None] => Ok(None),
                _ => Err(format!(
                    "columns `{p}x`, `{p}y`, `{p}z` must appear together"
                )),
            }
        };
        let h = Header {
            sep,
            width: names.len(),
            n1: triple("n1")?,
            n2: triple("n2")?,
            observed: find("observed"),
            visible: find("visible"),
            segment: find(SEGMENT),
            names,
            xyz: [x, y, z],
        };
        Ok((h, false))
    }

    fn split<'a>(&self, line: &'a str) -> Vec<&'a str> {
        split(self.sep, line)
    }
}

fn split(sep: Sep, line: &str) -> Vec<&str> {
    match sep {
        Sep::Char(c) => line.split(c).map(str::trim).collect(),
        Sep::Whitespace => line.split_whitespace().collect(),
    }
}

/// Write `curve` as CSV (`x,y,z`, plus `n1x..n2z` when it carries normals and `observed`
/// when it carries that; a closed curve repeats its first row at the end), to a temporary
/// file renamed into place.
pub fn write_curve_csv(path: &Path, curve: &Polyline) -> Result<(), EvalError> {
    curve
        .attrs
        .check(curve.points.len(), "point")
        .map_err(|msg| EvalError::File {
            path: path.to_path_buf(),
            msg,
        })?;
    // the same text as the pipeline's seam writer, with the closing row repeated
    let s = crate::torch::writers::curve_csv(curve, true, true);
    seamflow_core::fsutil::write_atomic(path, s.as_bytes()).map_err(|e| EvalError::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Polyline, EvalError> {
        parse_curve_csv(text, Path::new("t.csv"), ClosedMode::Auto)
    }

    #[test]
    fn header_order_extra_columns_comments_and_closedness() {
        let p = parse("# made by hand\nid,Z,y,x,w\n0,3,2,1,9\n\n1,6,5,4,9\n2,9,8,7,9\n").unwrap();
        assert_eq!(p.points.len(), 3);
        assert_eq!(p.points[1], Point3::new(4.0, 5.0, 6.0));
        assert!(!p.closed);
        // repeated first row → closed, repeat dropped
        let p = parse("x,y,z\n0,0,0\n1,0,0\n1,1,0\n0,0,0\n").unwrap();
        assert!(p.closed);
        assert_eq!(p.points.len(), 3);
        // the directive wins
        let p = parse("# closed: true\nx,y,z\n0,0,0\n1,0,0\n1,1,0\n").unwrap();
        assert!(p.closed && p.points.len() == 3);
        let p = parse("#closed=false\nx,y,z\n0,0,0\n1,0,0\n1,1,0\n0,0,0\n").unwrap();
        assert!(!p.closed && p.points.len() == 4);
        // headerless, whitespace-separated
        let p = parse("0 0 0\n1 2 3\n").unwrap();
        assert_eq!(p.points[1], Point3::new(1.0, 2.0, 3.0));
        // semicolons, quoted names
        let p = parse("\"x\";\"y\";\"z\"\n1;2;3\n4;5;6\n").unwrap();
        assert_eq!(p.points[0], Point3::new(1.0, 2.0, 3.0));
    }

    #[test]
    fn bad_files_name_the_line() {
        let e = parse("x,y,z\n1,2,3\n4,five,6\n").unwrap_err().to_string();
        assert_eq!(e, "t.csv:3: column `y`: `five` is not a number");
        let e = parse("x,y,z\n1,2,3\n4,5\n").unwrap_err().to_string();
        assert!(e.starts_with("t.csv:3: 2 field(s)"), "{e}");
        let e = parse("a,b,c\n1,2,3\n").unwrap_err().to_string();
        assert!(e.contains("t.csv:1:") && e.contains("`x`, `y`, `z`"), "{e}");
        let e = parse("x,y,z\n1,nan,3\n").unwrap_err().to_string();
        assert!(e.contains("t.csv:2:") && e.contains("non-finite"), "{e}");
        let e = parse("# just a comment\n").unwrap_err().to_string();
        assert!(e.contains("no header"), "{e}");
        let e = parse("x,y,z\n").unwrap_err().to_string();
        assert!(e.contains("no data rows"), "{e}");
        let e = parse("x,y,z,x\n1,2,3,4\n").unwrap_err().to_string();
        assert!(e.contains("twice"), "{e}");
        let e = parse("x,y,z,n1x,n1y\n1,2,3,4,5\n").unwrap_err().to_string();
        assert!(e.contains("together"), "{e}");
        let e = parse("# closed: maybe\nx,y,z\n1,2,3\n")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("t.csv:1:"), "{e}");
        let missing = read_curve_csv(Path::new("/nonexistent/seam.csv")).unwrap_err();
        assert!(missing.to_string().starts_with("/nonexistent/seam.csv: "));
    }

    #[test]
    fn write_then_read_round_trips_exactly() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("seam.csv");
        let pts = vec![
            Point3::new(0.1, 1.0 / 3.0, -2.5e-7),
            Point3::new(10.0, 0.2, 1e6),
            Point3::new(-3.0, 7.7, 0.0),
        ];
        let mut c = Polyline::new(pts, true);
        c.attrs
            .set_vectors(N1, vec![Vector3::x(), Vector3::y(), Vector3::z()]);
        write_curve_csv(&path, &c).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.starts_with("x,y,z,n1x,n1y,n1z\n"));
        assert_eq!(text.lines().count(), 5);
        let back = read_curve_csv(&path).unwrap();
        assert_eq!(back, c);
        // no temporary left behind
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        c.closed = false;
        c.attrs.remove(N1);
        write_curve_csv(&path, &c).unwrap();
        assert_eq!(read_curve_csv(&path).unwrap(), c);
    }
}
