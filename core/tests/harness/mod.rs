//! The fuzzing harness shared by `tests/fuzz.rs` (proptest, seconds, in CI) and
//! `examples/fuzz.rs` (long runs that save what they find).
//!
//! Seeds are valid files of every format the readers take (written by our own writers, plus
//! hand-made headers) and RON graphs; [`Op`]s break them the ways the issue lists: bit flips,
//! truncation, lying counts (0, 2^31, 2^40, 2^64−1), wrong SIZE/TYPE/COUNT, duplicated or
//! missing header lines, huge `binary_compressed` sizes, NaN/inf/1e308, non-UTF-8, lines of
//! megabytes, deep RON nesting. [`check`] runs a target on the bytes and says whether the
//! outcome is acceptable: a clean result or an error of bounded length; a panic, an
//! unbounded message or a result that breaks the cloud's invariants is a finding.

#![allow(dead_code)] // each includer uses part of it

use std::collections::BTreeMap;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;

use nalgebra::{Point3, Vector3};
use seamflow_core::PointCloud;
use seamflow_core::graph::{LoadedGraph, Overrides, Plan};
use seamflow_core::io::{self, Kind, ReadOptions, WriteFormat, xyz::Columns};
use seamflow_core::registry::Registry;
use seamflow_core::rng::{Random, SplitMix64};

/// What a case is fed to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Target {
    Ply,
    Pcd,
    Text(Columns),
    /// A RON graph file (parse, variants, variables, planning).
    Graph,
    /// A plugin declaration's `params_json` and `core_version` checks.
    PluginMeta,
}

impl Target {
    pub fn name(self) -> &'static str {
        match self {
            Target::Ply => "ply",
            Target::Pcd => "pcd",
            Target::Text(Columns::Header) => "xyz",
            Target::Text(Columns::Pts) => "pts",
            Target::Text(Columns::Xyzn) => "xyzn",
            Target::Text(Columns::Xyzrgb) => "xyzrgb",
            Target::Graph => "ron",
            Target::PluginMeta => "json",
        }
    }
}

/// The largest message a target may return: errors quote tokens, never pages of input.
pub const MAX_MESSAGE: usize = 6000;

/// The memory budget the harness runs under: lying sizes below it are decoded for real
/// (cheaply), sizes above it must be refused by the budget check.
pub const BUDGET: u64 = 256 << 20;

pub fn init() {
    seamflow_core::budget::set_limit(BUDGET);
}

fn sample_cloud(n: usize) -> PointCloud {
    let pts: Vec<Point3<f32>> = (0..n)
        .map(|i| Point3::new(i as f32 * 0.5, -(i as f32) / 3.0, 1e-3 * i as f32))
        .collect();
    let normals: Vec<Vector3<f32>> = (0..n)
        .map(|i| Vector3::new((i as f32).cos(), (i as f32).sin(), 0.0))
        .collect();
    let colors: Vec<[u8; 3]> = (0..n).map(|i| [i as u8, 255 - i as u8, 7]).collect();
    PointCloud::from_points(pts)
        .with_normals(normals)
        .unwrap()
        .with_colors(colors)
        .unwrap()
        .with_scalar("beta", (0..n).map(|i| i as f32 * 0.25).collect())
        .unwrap()
}

const GRAPH: &str = r#"Graph(
    name: "fuzz",
    vars: {"input": "scan.ply", "dir": "$input"},
    nodes: [
        Node(id: "read", stage: ReadCloud(path: "$input", units: "mm")),
        Node(id: "voxel", stage: VoxelGrid(leaf: 0.5), inputs: {"cloud": "read.cloud"}),
        Node(id: "merge", stage: Merge(), inputs: {"clouds": ["read.cloud", "voxel"]}),
        Node(id: "write", stage: WriteCloud(path: "clean.ply"), inputs: {"cloud": "merge"}),
    ],
)"#;

const VARIANT: &str = r#"Variant(
    base: "base.ron",
    name: "fuzz_variant",
    replace: {"voxel": VoxelGrid(leaf: 0.3)},
    set: {"voxel.leaf": 1.5, "read.units": "m"},
    add: [Node(id: "extra", stage: Merge(), inputs: {"clouds": ["voxel"]})],
    remove: ["write"],
    rewire: {"merge.clouds": ["read", "extra"]},
    vars: {"input": "other.ply"},
)"#;

const PARAMS: &str = r#"[{"name":"k","ty":"usize","default":16,"unit":"","doc":"neighbours"},{"name":"radius","ty":"f64","default":2.5,"unit":"mm","doc":"r"},{"name":"mode","ty":"string","default":"knn","unit":"","doc":"m"},{"name":"axis","ty":"[f64; 3]","default":[0,0,1],"unit":"","doc":"a"}]"#;

/// Valid inputs of every target, to mutate.
pub fn seeds() -> Vec<(Target, &'static str, Vec<u8>)> {
    let c = sample_cloud(40);
    let small = sample_cloud(3);
    let mut v = vec![
        (Target::Ply, "binary.ply", io::encode(&c, WriteFormat::Ply)),
        (
            Target::Ply,
            "ascii.ply",
            io::encode(&c, WriteFormat::PlyAscii),
        ),
        (Target::Pcd, "binary.pcd", io::encode(&c, WriteFormat::Pcd)),
        (
            Target::Pcd,
            "compressed.pcd",
            io::encode(&c, WriteFormat::PcdCompressed),
        ),
        (
            Target::Pcd,
            "ascii.pcd",
            io::encode(&c, WriteFormat::PcdAscii),
        ),
        (
            Target::Text(Columns::Header),
            "cloud.xyz",
            io::encode(&small, WriteFormat::Xyz),
        ),
        (
            Target::Text(Columns::Header),
            "cloud.csv",
            io::encode(&small, WriteFormat::Csv),
        ),
        (
            Target::Text(Columns::Xyzn),
            "cloud.xyzn",
            b"1 2 3 0 0 1\n4 5 6 0 1 0\n".to_vec(),
        ),
        (
            Target::Text(Columns::Xyzrgb),
            "cloud.xyzrgb",
            b"1 2 3 255 0 0\n4 5 6 0 255 0\n".to_vec(),
        ),
        (Target::Graph, "graph.ron", GRAPH.as_bytes().to_vec()),
        (Target::Graph, "variant.ron", VARIANT.as_bytes().to_vec()),
        (
            Target::PluginMeta,
            "params.json",
            PARAMS.as_bytes().to_vec(),
        ),
    ];
    // Big-endian PLY with a face element before the vertices and a list inside them.
    v.push((
        Target::Ply,
        "mesh_be.ply",
        {
            let mut f = b"ply\nformat binary_big_endian 1.0\nelement face 1\nproperty list uchar int vertex_indices\nelement vertex 2\nproperty double x\nproperty double y\nproperty double z\nproperty list uchar float extra\nproperty ushort red\nproperty ushort green\nproperty ushort blue\nend_header\n".to_vec();
            f.push(3);
            for i in 0..3i32 {
                f.extend_from_slice(&i.to_be_bytes());
            }
            for k in 0..2 {
                for c in 0..3 {
                    f.extend_from_slice(&((k * 3 + c) as f64).to_be_bytes());
                }
                f.push(1);
                f.extend_from_slice(&1.5f32.to_be_bytes());
                for c in 0..3u16 {
                    f.extend_from_slice(&(c * 1000).to_be_bytes());
                }
            }
            f
        },
    ));
    // PCD with every type, a multi-count field and packed rgb.
    v.push((
        Target::Pcd,
        "types.pcd",
        b"VERSION .7\nFIELDS x y z rgb i u h _\nSIZE 4 4 4 4 1 2 8 1\nTYPE F F F U I U F U\nCOUNT 1 1 1 1 1 1 3 1\nWIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA ascii\n1 2 3 16711680 -4 9 1 2 3 0\n4 5 6 255 5 10 4 5 6 0\n"
            .to_vec(),
    ));
    v
}

/// The values a lying header count or size takes.
pub const LIES: &[&str] = &[
    "0",
    "1",
    "-1",
    "2147483648",
    "4294967295",
    "4294967296",
    "1099511627776",
    "18446744073709551615",
    "18446744073709551616",
    "99999999999999999999999",
    "NaN",
    "nan",
    "inf",
    "-inf",
    "1e308",
    "-1e308",
    "1e400",
    "3.4e38",
    "0x10",
    "",
];

/// Words a header may be given instead of its own: types, sizes, keywords, field names.
pub const WORDS: &[&str] = &[
    "F",
    "I",
    "U",
    "X",
    "f",
    "char",
    "uchar",
    "short",
    "int",
    "uint",
    "float",
    "double",
    "int64",
    "list",
    "ascii",
    "binary",
    "binary_compressed",
    "binary_big_endian",
    "x",
    "y",
    "z",
    "rgb",
    "rgba",
    "_",
    "nx",
    "red",
    "vertex",
    "face",
    "property",
    "element",
    "end_header",
    "FIELDS",
    "SIZE",
    "TYPE",
    "COUNT",
    "WIDTH",
    "POINTS",
    "DATA",
    "Graph",
    "Variant",
    "Node",
    "base",
    "replace",
    "set",
    "vars",
    "inputs",
    "$input",
    "$$",
    "${",
    "None",
    "Some(",
    "[",
    "]",
    "(",
    ")",
    "{",
    "}",
    ":",
    ",",
    "\"",
];

/// One way of breaking an input. Positions and indices are taken modulo the input's size, so
/// any `Op` applies to any input (and proptest can shrink them freely).
#[derive(Debug, Clone)]
pub enum Op {
    FlipBit {
        pos: usize,
        bit: u8,
    },
    SetByte {
        pos: usize,
        byte: u8,
    },
    Truncate {
        len: usize,
    },
    Delete {
        pos: usize,
        len: usize,
    },
    Insert {
        pos: usize,
        bytes: Vec<u8>,
    },
    Duplicate {
        pos: usize,
        len: usize,
    },
    /// Replace the k-th number of the first 4 KiB (the header) by a lie.
    Lie {
        k: usize,
        lie: usize,
    },
    /// Replace the k-th word of the first 4 KiB by another header word.
    Word {
        k: usize,
        word: usize,
    },
    /// Duplicate or drop the k-th line of the first 4 KiB.
    DupLine {
        k: usize,
    },
    DropLine {
        k: usize,
    },
    /// Overwrite the two sizes after `DATA binary_compressed`.
    CompressedSizes {
        csize: u32,
        usize_: u32,
    },
    /// Insert a line of `len` copies of a byte.
    LongLine {
        pos: usize,
        len: usize,
        byte: u8,
    },
    /// Wrap the k-th `(`/`[` of a graph in `depth` levels of nesting.
    Nest {
        k: usize,
        depth: usize,
    },
}

fn spans(data: &[u8], limit: usize, pred: impl Fn(u8) -> bool) -> Vec<(usize, usize)> {
    let end = data.len().min(limit);
    let mut out = Vec::new();
    let mut i = 0;
    while i < end {
        if pred(data[i]) {
            let s = i;
            while i < end && pred(data[i]) {
                i += 1;
            }
            out.push((s, i));
        } else {
            i += 1;
        }
    }
    out
}

fn replace(data: &mut Vec<u8>, (s, e): (usize, usize), with: &[u8]) {
    data.splice(s..e, with.iter().copied());
}

/// Apply `op` to `data`.
pub fn apply(op: &Op, data: &mut Vec<u8>) {
    let n = data.len();
    let at = |p: usize| if n == 0 { 0 } else { p % (n + 1) };
    match *op {
        Op::FlipBit { pos, bit } if n > 0 => data[pos % n] ^= 1 << (bit % 8),
        Op::SetByte { pos, byte } if n > 0 => data[pos % n] = byte,
        Op::Truncate { len } => data.truncate(at(len)),
        Op::Delete { pos, len } => {
            let s = at(pos);
            let e = (s + len).min(n);
            data.drain(s..e);
        }
        Op::Insert { pos, ref bytes } => {
            let s = at(pos);
            data.splice(s..s, bytes.iter().copied());
        }
        Op::Duplicate { pos, len } => {
            let s = at(pos);
            let e = (s + len).min(n);
            let piece = data[s..e].to_vec();
            data.splice(e..e, piece);
        }
        Op::Lie { k, lie } => {
            let nums = spans(data, 4096, |b| {
                b.is_ascii_digit() || b == b'.' || b == b'-' || b == b'e'
            });
            let nums: Vec<_> = nums
                .into_iter()
                .filter(|&(s, e)| data[s..e].iter().any(u8::is_ascii_digit))
                .collect();
            if !nums.is_empty() {
                replace(
                    data,
                    nums[k % nums.len()],
                    LIES[lie % LIES.len()].as_bytes(),
                );
            }
        }
        Op::Word { k, word } => {
            let words = spans(data, 4096, |b| b.is_ascii_alphabetic() || b == b'_');
            if !words.is_empty() {
                replace(
                    data,
                    words[k % words.len()],
                    WORDS[word % WORDS.len()].as_bytes(),
                );
            }
        }
        Op::DupLine { k } | Op::DropLine { k } => {
            let lines = spans(data, 4096, |b| b != b'\n');
            if !lines.is_empty() {
                let (s, e) = lines[k % lines.len()];
                let e = (e + 1).min(n);
                if matches!(op, Op::DupLine { .. }) {
                    let piece = data[s..e].to_vec();
                    data.splice(e..e, piece);
                } else {
                    data.drain(s..e);
                }
            }
        }
        Op::CompressedSizes { csize, usize_ } => {
            let key = b"DATA binary_compressed\n";
            if let Some(i) = data.windows(key.len()).position(|w| w == key) {
                let p = i + key.len();
                if data.len() >= p + 8 {
                    data[p..p + 4].copy_from_slice(&csize.to_le_bytes());
                    data[p + 4..p + 8].copy_from_slice(&usize_.to_le_bytes());
                }
            }
        }
        Op::LongLine { pos, len, byte } => {
            let s = at(pos);
            let mut line = vec![byte; len];
            line.push(b'\n');
            data.splice(s..s, line);
        }
        Op::Nest { k, depth } => {
            let opens = spans(data, usize::MAX, |b| b == b'(' || b == b'[');
            if !opens.is_empty() {
                let (s, _) = opens[k % opens.len()];
                let close = if data[s] == b'(' { b')' } else { b']' };
                let mut pre = b"[".repeat(depth);
                pre.push(data[s]);
                data.splice(s..s + 1, pre);
                // close right after the matching bracket, if any; else leave it unbalanced
                let mut level = 0i64;
                let mut j = s + depth;
                while j < data.len() {
                    match data[j] {
                        b'(' | b'[' => level += 1,
                        b')' | b']' => {
                            level -= 1;
                            if level == 0 {
                                break;
                            }
                        }
                        _ => {}
                    }
                    j += 1;
                }
                let j = (j + 1).min(data.len());
                let _ = close;
                data.splice(j..j, b"]".repeat(depth));
            }
        }
        _ => {}
    }
}

/// A finding: what went wrong, for the report and the saved file's name.
#[derive(Debug, Clone)]
pub struct Finding {
    pub kind: &'static str,
    pub detail: String,
}

/// Run `target` on `data`; `Err` is a finding.
pub fn check(target: Target, data: &[u8]) -> Result<(), Finding> {
    let outcome = catch_unwind(AssertUnwindSafe(|| run(target, data)));
    match outcome {
        Err(p) => Err(Finding {
            kind: "panic",
            detail: p
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "(non-string panic)".into()),
        }),
        Ok(Err(f)) => Err(f),
        Ok(Ok(())) => Ok(()),
    }
}

fn bounded(msg: String) -> Result<(), Finding> {
    if msg.len() > MAX_MESSAGE {
        return Err(Finding {
            kind: "long-message",
            detail: format!(
                "{} bytes: {}…",
                msg.len(),
                &msg[..msg.floor_char_boundary(300)]
            ),
        });
    }
    Ok(())
}

fn run(target: Target, data: &[u8]) -> Result<(), Finding> {
    match target {
        Target::Ply | Target::Pcd | Target::Text(_) => {
            let kind = match target {
                Target::Ply => Kind::Ply,
                Target::Pcd => Kind::Pcd,
                Target::Text(c) => Kind::Text(c),
                _ => unreachable!(),
            };
            match io::read_bytes(data, kind, &ReadOptions::default()) {
                Ok(r) => cloud_invariants(&r.cloud),
                Err(io::ReadFault::Parse(f)) => {
                    bounded(format!("{:?}{}{}", f.at, f.expected, f.found))
                }
                Err(io::ReadFault::Cloud(e)) => bounded(e.to_string()),
            }
        }
        Target::Graph => graph(data),
        Target::PluginMeta => {
            let text = String::from_utf8_lossy(data);
            if let Err(e) = seamflow_core::plugin::loader::parse_param_specs(&text) {
                bounded(e)?;
            }
            if let Err(e) = seamflow_core::plugin::loader::semver_compatible(&text, "0.1.0") {
                bounded(e)?;
            }
            Ok(())
        }
    }
}

fn cloud_invariants(c: &PointCloud) -> Result<(), Finding> {
    let bad = |detail: String| {
        Err(Finding {
            kind: "invariant",
            detail,
        })
    };
    if let Some(p) = c.points().iter().find(|p| !p.iter().all(|v| v.is_finite())) {
        return bad(format!("a non-finite point survived the read: {p}"));
    }
    if c.normals().is_some_and(|n| n.len() != c.len()) {
        return bad("normals and points differ in length".into());
    }
    if c.colors().is_some_and(|n| n.len() != c.len()) {
        return bad("colours and points differ in length".into());
    }
    for (name, s) in c.scalars() {
        if s.len() != c.len() {
            return bad(format!("scalar `{name}` and points differ in length"));
        }
    }
    Ok(())
}

fn graph(data: &[u8]) -> Result<(), Finding> {
    let Ok(text) = std::str::from_utf8(data) else {
        return Ok(()); // the loader reads text; non-UTF-8 is refused before parsing
    };
    let bases: BTreeMap<&str, &str> = [("base.ron", GRAPH), ("variant.ron", VARIANT)].into();
    let read = |p: &Path| -> std::io::Result<String> {
        let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
        bases
            .get(name)
            .map(|s| s.to_string())
            .ok_or_else(|| std::io::Error::new(std::io::ErrorKind::NotFound, "no such file"))
    };
    let mut g = match LoadedGraph::from_text_with(text, Path::new("fuzz.ron"), &read) {
        Ok(g) => g,
        Err(e) => return bounded(e.to_string()),
    };
    let mut o = Overrides::default();
    o.vars.insert("input".into(), "scan.ply".into());
    if let Err(e) = g.apply(&o) {
        return bounded(e.to_string());
    }
    match Plan::build(&g, &Registry::builtin()) {
        Ok(_) => Ok(()),
        Err(e) => bounded(e.to_string()),
    }
}

/// The long-run binary's draws over [`SplitMix64`]. `below` keeps its modulo reduction (not
/// [`Random::below`]) so that a fuzz run's `--seed` replays the same cases as before.
pub struct Rng(pub SplitMix64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Self(SplitMix64(seed))
    }

    pub fn next(&mut self) -> u64 {
        self.0.next_u64()
    }

    pub fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }

    /// A random op; `max_line` bounds [`Op::LongLine`].
    pub fn op(&mut self, max_line: usize) -> Op {
        let pos = self.next() as usize;
        match self.below(13) {
            0 => Op::FlipBit {
                pos,
                bit: self.below(8) as u8,
            },
            1 => Op::SetByte {
                pos,
                byte: [0, 0xff, 0x80, b'\n', b' ', b'-', b'9', 0xc3][self.below(8)],
            },
            2 => Op::Truncate { len: pos },
            3 => Op::Delete {
                pos,
                len: self.below(64),
            },
            4 => Op::Insert {
                pos,
                bytes: (0..self.below(16)).map(|_| self.next() as u8).collect(),
            },
            5 => Op::Duplicate {
                pos,
                len: self.below(256),
            },
            6 => Op::Lie {
                k: self.below(64),
                lie: self.below(LIES.len()),
            },
            7 => Op::Word {
                k: self.below(64),
                word: self.below(WORDS.len()),
            },
            8 => Op::DupLine { k: self.below(32) },
            9 => Op::DropLine { k: self.below(32) },
            10 => {
                let v = [0, 1, 8, 1 << 31, u32::MAX, u32::MAX - 3, self.next() as u32];
                Op::CompressedSizes {
                    csize: v[self.below(v.len())],
                    usize_: v[self.below(v.len())],
                }
            }
            11 => Op::LongLine {
                pos,
                len: self.below(max_line + 1),
                byte: [b'1', b'x', b' ', 0xff, b','][self.below(5)],
            },
            _ => Op::Nest {
                k: self.below(16),
                depth: [2, 100, 1000, 10_000][self.below(4)],
            },
        }
    }
}
