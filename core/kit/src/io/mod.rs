//! Point-cloud files: PLY, PCD and XYZ/CSV text, read and written.
//!
//! [`read_cloud`] picks the reader by extension, decodes the whole file from one bulk read
//! (binary payloads are decoded from slices, in parallel chunks for big files), applies a
//! [`ReadOptions::scale`] (scans in metres become millimetres), and drops (and counts) or
//! refuses points with NaN/inf coordinates. Every error names the file and where in it (line
//! for text, byte offset and element index for binary data), what was expected and what was
//! found; no input makes a reader panic.
//!
//! [`write_cloud`] writes binary PLY, PCD (binary, binary_compressed or ascii) or XYZ/CSV text,
//! always into a temporary file beside the target that is renamed into place when complete,
//! so no reader ever sees a half-written file.
//!
//! The readers are our own rather than the `ply-rs-bw` / `pcd-rs` crates: on 1M points with
//! normals and colours the crates need 2x (typed ply-rs-bw) to 7x (pcd-rs) our CPU time, over
//! the 100 ms budget on their own (see `BENCHMARKS.md`, `examples/io_compare.rs`). Binary
//! data is decoded one property at a time, as a tight typed loop over the bytes, in parallel
//! chunks written straight into the cloud's arrays.

mod layout;
pub mod lzf;
pub mod pcd;
pub mod ply;
mod text;
pub mod xyz;

use std::fmt;
use std::path::{Path, PathBuf};

use crate::cloud::{CloudError, PointCloud};

/// What to do with points whose coordinates are NaN or infinite (organised PCL clouds mark
/// missing pixels so).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum NonFinite {
    /// Drop them and count them in [`ReadReport::dropped_non_finite`].
    #[default]
    Drop,
    /// Refuse the file, naming the first such point.
    Fail,
}

impl NonFinite {
    /// Parse `"drop"` or `"fail"`.
    pub fn parse(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "drop" => Ok(NonFinite::Drop),
            "fail" => Ok(NonFinite::Fail),
            _ => Err(format!("expected `drop` or `fail`, found `{s}`")),
        }
    }
}

/// How to read a file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReadOptions {
    /// Multiplies every coordinate (not normals, colours or scalars): 1000 reads metres as
    /// millimetres. See [`unit_scale`].
    pub scale: f64,
    pub non_finite: NonFinite,
}

impl Default for ReadOptions {
    fn default() -> Self {
        Self {
            scale: 1.0,
            non_finite: NonFinite::Drop,
        }
    }
}

/// A file read.
#[derive(Debug, Clone)]
pub struct ReadReport {
    pub cloud: PointCloud,
    /// Points dropped because a coordinate was NaN or infinite.
    pub dropped_non_finite: usize,
    /// What was read, e.g. `PLY binary_little_endian 1.0, 300 vertices (x y z, normals, colours)`.
    pub format: String,
    /// Properties, fields or elements present in the file but not loaded.
    pub ignored: Vec<String>,
}

/// Scale from a length unit to millimetres: `mm` 1, `cm` 10, `m` 1000, `in` 25.4.
pub fn unit_scale(unit: &str) -> Result<f64, UnknownUnit> {
    match unit.trim().to_ascii_lowercase().as_str() {
        "mm" | "millimetre" | "millimeter" => Ok(1.0),
        "cm" | "centimetre" | "centimeter" => Ok(10.0),
        "m" | "metre" | "meter" => Ok(1000.0),
        "in" | "inch" => Ok(25.4),
        _ => Err(UnknownUnit(unit.to_string())),
    }
}

/// A length unit [`unit_scale`] does not know.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("unknown length unit `{0}`: expected mm, cm, m or in")]
pub struct UnknownUnit(pub String);

/// Where in a file something went wrong.
#[derive(Debug, Clone, PartialEq)]
pub enum At {
    /// Nowhere in particular (an empty file, the file as a whole).
    File,
    /// A line of a text file or of a header (1-based).
    Line(usize),
    /// A byte offset in binary data, and the record there (`"vertex 37"`).
    Byte { offset: u64, record: String },
    /// A record of data that has no file offset (decompressed PCD data): `"point 37"`.
    Record(String),
}

impl fmt::Display for At {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            At::File => Ok(()),
            At::Line(l) => write!(f, "line {l}: "),
            At::Byte { offset, record } if record.is_empty() => write!(f, "byte {offset}: "),
            At::Byte { offset, record } => write!(f, "byte {offset} ({record}): "),
            At::Record(r) => write!(f, "{r}: "),
        }
    }
}

/// A parse fault before the path is attached (the parsers work on bytes).
#[derive(Debug, Clone, PartialEq)]
pub struct Fault {
    pub at: At,
    pub expected: String,
    pub found: String,
}

impl Fault {
    /// A fault; `expected` and `found` are cut to size ([`crate::message::clip`]): they may
    /// quote names and lists from the file.
    pub fn new(at: At, expected: impl Into<String>, found: impl Into<String>) -> Self {
        let cut = |s: String| match crate::message::clip(&s) {
            std::borrow::Cow::Borrowed(_) => s,
            std::borrow::Cow::Owned(c) => c,
        };
        Self {
            at: match at {
                At::Record(r) => At::Record(cut(r)),
                At::Byte { offset, record } => At::Byte {
                    offset,
                    record: cut(record),
                },
                other => other,
            },
            expected: cut(expected.into()),
            found: cut(found.into()),
        }
    }

    fn in_file(self, path: &Path) -> IoError {
        IoError::Parse {
            path: path.to_path_buf(),
            at: self.at,
            expected: self.expected,
            found: self.found,
        }
    }
}

/// A point-cloud file could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum IoError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: {at}expected {expected}, found {found}", path.display())]
    Parse {
        path: PathBuf,
        at: At,
        expected: String,
        found: String,
    },
    #[error(
        "{}: unknown point-cloud format {}: expected a file ending in .ply, .pcd, .xyz, .xyzn, .xyzrgb, .txt, .csv or .pts",
        path.display(),
        if ext.is_empty() { "(no extension)".to_string() } else { format!("`.{ext}`") }
    )]
    UnknownFormat { path: PathBuf, ext: String },
    #[error("{}: {source}", path.display())]
    Cloud { path: PathBuf, source: CloudError },
}

/// The file formats, by what a reader must do.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Ply,
    Pcd,
    Text(xyz::Columns),
}

impl Kind {
    /// The format of `path`, by its extension (case-insensitive).
    pub fn of(path: &Path) -> Result<Self, IoError> {
        let ext = path
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase())
            .unwrap_or_default();
        Ok(match ext.as_str() {
            "ply" => Kind::Ply,
            "pcd" => Kind::Pcd,
            "xyz" | "txt" | "csv" | "asc" => Kind::Text(xyz::Columns::Header),
            "pts" => Kind::Text(xyz::Columns::Pts),
            "xyzn" => Kind::Text(xyz::Columns::Xyzn),
            "xyzrgb" => Kind::Text(xyz::Columns::Xyzrgb),
            _ => {
                return Err(IoError::UnknownFormat {
                    path: path.to_path_buf(),
                    ext,
                });
            }
        })
    }
}

/// What a parser hands back (before non-finite points are dropped).
pub(crate) struct Parsed {
    pub cloud: PointCloud,
    pub format: String,
    pub ignored: Vec<String>,
}

/// Read a point-cloud file; the format follows the extension (`.ply`, `.pcd`, `.xyz`, `.txt`,
/// `.csv`, `.pts`, `.xyzn`, `.xyzrgb`).
pub fn read_cloud(path: impl AsRef<Path>, opts: &ReadOptions) -> Result<ReadReport, IoError> {
    let path = path.as_ref();
    let kind = Kind::of(path)?;
    let data = crate::fsutil::read(path).map_err(|source| IoError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    read_bytes(&data, kind, opts).map_err(|e| match e {
        ReadFault::Parse(f) => f.in_file(path),
        ReadFault::Cloud(source) => IoError::Cloud {
            path: path.to_path_buf(),
            source,
        },
    })
}

/// Why [`read_bytes`] failed.
#[derive(Debug)]
pub enum ReadFault {
    Parse(Fault),
    Cloud(CloudError),
}

impl From<Fault> for ReadFault {
    fn from(f: Fault) -> Self {
        ReadFault::Parse(f)
    }
}

/// Read a cloud from bytes already in memory (what [`read_cloud`] does after reading the file).
pub fn read_bytes(data: &[u8], kind: Kind, opts: &ReadOptions) -> Result<ReadReport, ReadFault> {
    if !opts.scale.is_finite() || opts.scale <= 0.0 {
        return Err(ReadFault::Parse(Fault::new(
            At::File,
            "a positive, finite scale",
            format!("{}", opts.scale),
        )));
    }
    let parsed = match kind {
        Kind::Ply => ply::parse(data, opts)?,
        Kind::Pcd => pcd::parse(data, opts)?,
        Kind::Text(cols) => xyz::parse(data, cols, opts)?,
    };
    check_magnitude(&parsed.cloud)?;
    let (cloud, dropped) = parsed.cloud.drop_non_finite();
    // Fail mode is enforced by the parsers (they know the line); this is a safety net.
    if opts.non_finite == NonFinite::Fail && dropped > 0 {
        parsed.cloud.check_finite().map_err(ReadFault::Cloud)?;
    }
    Ok(ReadReport {
        cloud,
        dropped_non_finite: dropped,
        format: parsed.format,
        ignored: parsed.ignored,
    })
}

/// The largest coordinate magnitude a reader accepts, in mm (a million km; an `f32` there
/// resolves only ~65 m, and geocentric scans in mm stay far below it). Beyond it a value is a
/// corrupt file (the fuzzer's 3.4e38), refused here with the file and point instead of
/// failing a stage later with neither named.
pub const MAX_COORDINATE_MM: f32 = 1e12;

fn check_magnitude(cloud: &PointCloud) -> Result<(), Fault> {
    use rayon::prelude::*;
    let huge = |p: &nalgebra::Point3<f32>| {
        p.iter()
            .any(|v| v.abs() > MAX_COORDINATE_MM && v.is_finite())
    };
    let first = if cloud.len() > 1 << 16 {
        cloud.points().par_iter().position_first(huge)
    } else {
        cloud.points().iter().position(huge)
    };
    match first {
        None => Ok(()),
        Some(i) => {
            let p = cloud.points()[i];
            Err(Fault::new(
                At::Record(format!("point {i}")),
                format!(
                    "coordinates within ±{MAX_COORDINATE_MM:e} mm (after the unit scale; a corrupt value?)"
                ),
                format!("({}, {}, {})", p.x, p.y, p.z),
            ))
        }
    }
}

/// The message for a non-finite point in fail mode.
pub(crate) fn non_finite_fault(at: At, p: [f64; 3]) -> Fault {
    Fault::new(
        at,
        "finite coordinates (non-finite points are refused by on_non_finite = fail)",
        format!("({}, {}, {})", p[0], p[1], p[2]),
    )
}

/// File formats the writers produce.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WriteFormat {
    /// PLY, binary little endian (float x y z, float nx ny nz, uchar red green blue, float
    /// scalars).
    Ply,
    /// PLY, ascii.
    PlyAscii,
    /// PCD v0.7, DATA binary.
    Pcd,
    /// PCD v0.7, DATA binary_compressed (LZF).
    PcdCompressed,
    /// PCD v0.7, DATA ascii.
    PcdAscii,
    /// Space-separated text with a header line when there is more than x y z.
    Xyz,
    /// Comma-separated text with a header line.
    Csv,
}

impl WriteFormat {
    /// The names a graph file uses: `ply`, `ply_ascii`, `pcd`, `pcd_compressed`, `pcd_ascii`,
    /// `xyz`, `csv`.
    pub const NAMES: &'static [&'static str] = &[
        "ply",
        "ply_ascii",
        "pcd",
        "pcd_compressed",
        "pcd_ascii",
        "xyz",
        "csv",
    ];

    pub fn parse(name: &str) -> Result<Self, String> {
        Ok(match name.to_ascii_lowercase().as_str() {
            "ply" => WriteFormat::Ply,
            "ply_ascii" => WriteFormat::PlyAscii,
            "pcd" => WriteFormat::Pcd,
            "pcd_compressed" => WriteFormat::PcdCompressed,
            "pcd_ascii" => WriteFormat::PcdAscii,
            "xyz" => WriteFormat::Xyz,
            "csv" => WriteFormat::Csv,
            _ => {
                return Err(format!(
                    "expected auto or one of {}, found `{name}`",
                    Self::NAMES.join(", ")
                ));
            }
        })
    }

    /// The default format for a path's extension: binary PLY / binary PCD / text.
    pub fn for_path(path: &Path) -> Result<Self, IoError> {
        let csv = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("csv"));
        Ok(match Kind::of(path)? {
            Kind::Ply => WriteFormat::Ply,
            Kind::Pcd => WriteFormat::Pcd,
            Kind::Text(_) if csv => WriteFormat::Csv,
            Kind::Text(_) => WriteFormat::Xyz,
        })
    }
}

/// Write `cloud` to `path` in `format` (see [`WriteFormat::for_path`] to pick by extension),
/// through a temporary file beside `path` renamed into place when complete.
pub fn write_cloud(
    path: impl AsRef<Path>,
    cloud: &PointCloud,
    format: WriteFormat,
) -> Result<(), IoError> {
    let path = path.as_ref();
    let bytes = encode(cloud, format);
    write_atomic(path, &bytes)
}

/// The bytes of `cloud` written in `format`.
pub fn encode(cloud: &PointCloud, format: WriteFormat) -> Vec<u8> {
    match format {
        WriteFormat::Ply => ply::write(cloud, false),
        WriteFormat::PlyAscii => ply::write(cloud, true),
        WriteFormat::Pcd => pcd::write(cloud, pcd::Data::Binary),
        WriteFormat::PcdCompressed => pcd::write(cloud, pcd::Data::BinaryCompressed),
        WriteFormat::PcdAscii => pcd::write(cloud, pcd::Data::Ascii),
        WriteFormat::Xyz => xyz::write(cloud, b' '),
        WriteFormat::Csv => xyz::write(cloud, b','),
    }
}

/// Write `bytes` to a temporary file beside `path`, sync it, and rename it over `path`
/// ([`crate::fsutil::write_atomic`] with this module's error).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), IoError> {
    crate::fsutil::write_atomic(path, bytes).map_err(|source| IoError::Io {
        path: path.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests;
