//! Case files: `truth.csv`, `meta.json`, and the scan through a caller-supplied writer (the CLI
//! plugs in the PLY writer). Each file is written to a temporary beside its target and renamed
//! into place, so an interrupted run never leaves a half-written file under the final name.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use seamflow_core::PointCloud;
use seamflow_core::fsutil;
use seamflow_core::value::Polyline;
use serde::{Deserialize, Serialize};

use super::{SynthCase, SynthConfig, SynthError, SynthMeta, generate};

/// Write with `body` into a temporary, then rename onto `path`.
fn atomic(
    path: &Path,
    body: impl FnOnce(&mut BufWriter<File>) -> std::io::Result<()>,
) -> Result<(), SynthError> {
    fsutil::write_atomic_with(path, body).map_err(|e| SynthError::io(path, e))
}

/// The truth curve as CSV (mm): header `x,y,z`, plus `n1x,n1y,n1z,n2x,n2y,n2z` (main and
/// branch outward normals) when the polyline has both. Values are written with round-trip
/// precision. A closed curve is written without repeating its first point, after a
/// `# closed: true` line so that readers (`seamflow eval`) take it as a loop.
pub fn write_truth_csv(path: &Path, line: &Polyline) -> Result<(), SynthError> {
    let normals = match (line.n1(), line.n2()) {
        (Some(a), Some(b)) if a.len() == line.points.len() && b.len() == line.points.len() => {
            Some((a, b))
        }
        _ => None,
    };
    atomic(path, |w| {
        if line.closed {
            writeln!(w, "# closed: true")?;
        }
        if normals.is_some() {
            writeln!(w, "x,y,z,n1x,n1y,n1z,n2x,n2y,n2z")?;
        } else {
            writeln!(w, "x,y,z")?;
        }
        for (i, p) in line.points.iter().enumerate() {
            write!(w, "{},{},{}", p.x, p.y, p.z)?;
            if let Some((n1, n2)) = normals {
                let (a, b) = (n1[i], n2[i]);
                write!(w, ",{},{},{},{},{},{}", a.x, a.y, a.z, b.x, b.y, b.z)?;
            }
            writeln!(w)?;
        }
        Ok(())
    })
}

/// `meta.json`, pretty-printed.
pub fn write_meta_json(path: &Path, meta: &SynthMeta) -> Result<(), SynthError> {
    let text = serde_json::to_string_pretty(meta).map_err(|e| SynthError::io(path, e))?;
    atomic(path, |w| {
        w.write_all(text.as_bytes())?;
        writeln!(w)
    })
}

/// The files of one case folder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CaseFiles {
    pub scan: PathBuf,
    pub truth: PathBuf,
    pub meta: PathBuf,
    /// A bevelled branch's groove edges: `truth_groove_branch.csv` (the bevel's top edge) and
    /// `truth_groove_main.csv` (the main pipe under it), like `truth.csv`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub groove: Option<[PathBuf; 2]>,
}

/// Write `dir/scan.ply` (through `write_scan`, given a temporary path ending in `.ply` that is
/// renamed on success), `dir/truth.csv` and `dir/meta.json`; creates `dir`.
pub fn write_case<F>(dir: &Path, case: &SynthCase, write_scan: F) -> Result<CaseFiles, SynthError>
where
    F: FnOnce(&Path, &PointCloud) -> Result<(), String>,
{
    std::fs::create_dir_all(dir).map_err(|e| SynthError::io(dir, e))?;
    let files = CaseFiles {
        scan: dir.join("scan.ply"),
        truth: dir.join("truth.csv"),
        meta: dir.join("meta.json"),
        groove: case.groove.as_ref().map(|_| {
            [
                dir.join("truth_groove_branch.csv"),
                dir.join("truth_groove_main.csv"),
            ]
        }),
    };
    let tmp = fsutil::temp_beside_keep_ext(&files.scan);
    if let Err(msg) = write_scan(&tmp, &case.scan) {
        let _ = std::fs::remove_file(&tmp);
        return Err(SynthError::Io {
            path: files.scan.clone(),
            msg,
        });
    }
    std::fs::rename(&tmp, &files.scan).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        SynthError::io(&files.scan, e)
    })?;
    write_truth_csv(&files.truth, &case.truth)?;
    if let (Some(paths), Some(lines)) = (&files.groove, &case.groove) {
        for (path, line) in paths.iter().zip(lines) {
            write_truth_csv(path, line)?;
        }
    }
    write_meta_json(&files.meta, &case.meta)?;
    Ok(files)
}

/// One line of `suite.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SuiteEntry {
    pub name: String,
    /// Folder, relative to the suite folder.
    pub dir: String,
    pub points: usize,
    pub truth_points: usize,
    pub config: SynthConfig,
}

/// Generate and write every case into `out/<name>/`, and an index `out/suite.json`.
pub fn write_suite<F>(
    out: &Path,
    cases: &[(String, SynthConfig)],
    write_scan: F,
) -> Result<Vec<SuiteEntry>, SynthError>
where
    F: Fn(&Path, &PointCloud) -> Result<(), String>,
{
    std::fs::create_dir_all(out).map_err(|e| SynthError::io(out, e))?;
    let mut entries = Vec::with_capacity(cases.len());
    for (name, cfg) in cases {
        let case = generate(cfg).map_err(|e| match e {
            SynthError::Config { field, msg } => SynthError::Config {
                field,
                msg: format!("{msg} (case `{name}`)"),
            },
            SynthError::Scene(m) => SynthError::Scene(format!("case `{name}`: {m}")),
            other => other,
        })?;
        write_case(&out.join(name), &case, &write_scan)?;
        entries.push(SuiteEntry {
            name: name.clone(),
            dir: name.clone(),
            points: case.scan.len(),
            truth_points: case.truth.points.len(),
            config: cfg.clone(),
        });
    }
    let index = out.join("suite.json");
    let text = serde_json::to_string_pretty(&entries).map_err(|e| SynthError::io(&index, e))?;
    atomic(&index, |w| {
        w.write_all(text.as_bytes())?;
        writeln!(w)
    })?;
    Ok(entries)
}
