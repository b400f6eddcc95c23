//! Reading a run's output folder: `report.json` and whichever of the run's files exist.
//!
//! The cloud shown is the most informative one there is: `debug.ply` (`WriteDebugPly`: the
//! preprocessed cloud with its feature band as layer 1), else `failed_input.ply` (the cloud
//! that reached a failed node), else the input scan named by the run's `$input` variable (read
//! in the units of the graph's `ReadCloud` node). A file that is missing is noted on the page,
//! never guessed.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nalgebra::Point3;
use seamflow_core::io::{ReadOptions, read_cloud, unit_scale};
use seamflow_core::value::{Polyline, Trajectory};
use seamflow_plugins::eval::read_curve_csv;
use seamflow_plugins::torch::writers::read_trajectory_csv;
use serde::Deserialize;

use crate::ReportError;

/// One metric of `report.json`.
#[derive(Debug, Clone, Deserialize)]
pub struct MetricJson {
    pub value: f64,
    #[serde(default)]
    pub unit: String,
}

/// One output port's size.
#[derive(Debug, Clone, Deserialize)]
pub struct OutputJson {
    #[serde(rename = "type")]
    pub ty: String,
    pub size: usize,
    #[serde(default)]
    pub unit: String,
}

/// One node of `report.json`.
#[derive(Debug, Clone, Deserialize)]
pub struct NodeJson {
    pub id: String,
    pub stage: String,
    pub wall_s: f64,
    #[serde(default)]
    pub outputs: BTreeMap<String, OutputJson>,
    #[serde(default)]
    pub warnings: Vec<String>,
    #[serde(default)]
    pub metrics: MetricsJson,
    #[serde(default)]
    pub counts: BTreeMap<String, u64>,
    #[serde(default)]
    pub files: Vec<String>,
}

#[derive(Debug, Clone, Default, Deserialize)]
pub struct MetricsJson {
    #[serde(default)]
    pub values: BTreeMap<String, MetricJson>,
}

/// The parts of `report.json` ([`seamflow_core::run::RunReport`]) a report shows.
#[derive(Debug, Clone, Deserialize)]
pub struct RunJson {
    #[serde(default)]
    pub seamflow_version: String,
    pub graph: String,
    #[serde(default)]
    pub graph_file: Option<String>,
    pub status: String,
    #[serde(default)]
    pub error: Option<String>,
    #[serde(default)]
    pub failed_node: Option<String>,
    #[serde(default)]
    pub failed_input: Option<String>,
    pub wall_s: f64,
    #[serde(default)]
    pub vars: BTreeMap<String, String>,
    pub nodes: Vec<NodeJson>,
    #[serde(default)]
    pub effective_graph: String,
}

impl RunJson {
    pub fn failed(&self) -> bool {
        self.status != "ok"
    }

    /// The failed node: `failed_node`, else the one named in the error text
    /// (``node `id` (Stage) failed: …``, what older reports hold).
    pub fn failed_node(&self) -> Option<String> {
        self.failed_node.clone().or_else(|| {
            let e = self.error.as_deref()?;
            let rest = e.strip_prefix("node `")?;
            Some(rest[..rest.find('`')?].to_string())
        })
    }
}

/// One row of `reach.json`'s path (the fields the report shows).
#[derive(Debug, Clone, Deserialize)]
pub struct ReachRow {
    /// The trajectory pose this row visits.
    pub index: usize,
    /// Arc length from the path's start (mm).
    pub s_mm: f64,
    pub reachable: bool,
    #[serde(default)]
    pub joints_deg: Option<[f64; 6]>,
    /// Torch clearance from the scan (mm, negative: collision), when checked.
    #[serde(default)]
    pub clearance_mm: Option<f64>,
}

/// `reach.json` (`seamflow reach`, the `Reach` stage) as the report reads it.
#[derive(Debug, Clone, Deserialize)]
pub struct ReachJson {
    pub format: String,
    pub robot: String,
    pub poses: usize,
    pub path: Vec<ReachRow>,
}

impl ReachJson {
    /// Trajectory pose indices that no solution reaches, and those whose torch collides.
    pub fn problem_poses(&self) -> (Vec<usize>, Vec<usize>) {
        let mut blocked: Vec<usize> = self
            .path
            .iter()
            .filter(|r| !r.reachable)
            .map(|r| r.index)
            .collect();
        let mut hit: Vec<usize> = self
            .path
            .iter()
            .filter(|r| r.clearance_mm.is_some_and(|m| m < 0.0))
            .map(|r| r.index)
            .collect();
        for v in [&mut blocked, &mut hit] {
            v.sort_unstable();
            v.dedup();
        }
        (blocked, hit)
    }
}

fn load_reach(
    dir: &Path,
    trajectory: Option<&Trajectory>,
    notes: &mut Vec<String>,
) -> Option<ReachJson> {
    let p = dir.join("reach.json");
    if !p.is_file() {
        return None;
    }
    let r: ReachJson = match std::fs::read_to_string(&p)
        .map_err(|e| e.to_string())
        .and_then(|t| serde_json::from_str(&t).map_err(|e| e.to_string()))
    {
        Ok(r) => r,
        Err(e) => {
            notes.push(format!("reach.json not shown: {e}"));
            return None;
        }
    };
    if r.format != "seamflow-reach" {
        notes.push(format!(
            "reach.json not shown: format `{}`, expected seamflow-reach",
            r.format
        ));
        return None;
    }
    match trajectory {
        Some(t) if t.poses.len() == r.poses => Some(r),
        Some(t) => {
            notes.push(format!(
                "reach.json not shown: it covers {} poses, trajectory.csv has {}",
                r.poses,
                t.poses.len()
            ));
            None
        }
        None => {
            notes.push("reach.json not shown: no trajectory.csv to place its poses".into());
            None
        }
    }
}

/// A point layer of the cloud shown.
#[derive(Debug, Clone, Default)]
pub struct CloudLayers {
    /// Where the points came from (a path, for the page).
    pub source: String,
    /// What the file is, in words.
    pub what: String,
    /// The cloud (grey) and the feature band (`debug.ply`'s layer 1), in mm.
    pub cloud: Vec<Point3<f32>>,
    pub band: Vec<Point3<f32>>,
}

/// Everything a run folder holds that the report shows.
#[derive(Debug, Clone)]
pub struct RunData {
    pub dir: PathBuf,
    pub report: RunJson,
    pub seam: Option<Polyline>,
    pub keypoints: Option<Polyline>,
    /// The model prior (`prior.csv`, e.g. `CylinderIntersection`'s seam), where written.
    pub prior: Option<Polyline>,
    pub trajectory: Option<Trajectory>,
    pub truth: Option<Polyline>,
    pub truth_path: Option<PathBuf>,
    pub cloud: Option<CloudLayers>,
    /// Reachability of the trajectory (`reach.json`), where written for it.
    pub reach: Option<ReachJson>,
    /// What could not be read or found, for the page.
    pub notes: Vec<String>,
}

impl RunData {
    /// Read `dir`; `truth` overrides where the true seam is looked for.
    pub fn load(dir: &Path, truth: Option<&Path>) -> Result<Self, ReportError> {
        let rj = dir.join("report.json");
        let text = std::fs::read_to_string(&rj).map_err(|e| ReportError::input(&rj, e))?;
        let report: RunJson =
            serde_json::from_str(&text).map_err(|e| ReportError::input(&rj, e))?;
        let mut notes = Vec::new();
        let curve = |name: &str, notes: &mut Vec<String>| -> Option<Polyline> {
            let p = dir.join(name);
            if !p.is_file() {
                return None;
            }
            match read_curve_csv(&p) {
                Ok(c) => Some(c),
                Err(e) => {
                    notes.push(format!("{name} not shown: {e}"));
                    None
                }
            }
        };
        let seam = curve("seam.csv", &mut notes);
        let keypoints = curve("keypoints.csv", &mut notes);
        let prior = curve("prior.csv", &mut notes);
        let trajectory = {
            let p = dir.join("trajectory.csv");
            if p.is_file() {
                read_trajectory_csv(&p)
                    .map_err(|e| notes.push(format!("trajectory.csv not shown: {e}")))
                    .ok()
            } else {
                None
            }
        };
        let truth_path = truth
            .map(Path::to_path_buf)
            .or_else(|| find_truth(dir, &report));
        let truth = truth_path.as_ref().and_then(|p| match read_curve_csv(p) {
            Ok(c) => Some(c),
            Err(e) => {
                notes.push(format!("the truth is not shown: {e}"));
                None
            }
        });
        if truth_path.is_none() {
            notes.push(
                "no truth.csv found ($truth unset, none beside the input scan): no errors \
                 against a true seam"
                    .into(),
            );
        }
        let cloud = load_cloud(dir, &report, &mut notes);
        let reach = load_reach(dir, trajectory.as_ref(), &mut notes);
        Ok(Self {
            dir: dir.to_path_buf(),
            report,
            seam,
            keypoints,
            prior,
            trajectory,
            truth,
            truth_path,
            cloud,
            reach,
            notes,
        })
    }
}

/// A path from `report.json`'s variables: as written, else relative to the run folder.
fn var_path(dir: &Path, report: &RunJson, name: &str) -> Option<PathBuf> {
    let v = report.vars.get(name)?;
    let p = PathBuf::from(v);
    [p.clone(), dir.join(&p)].into_iter().find(|c| c.is_file())
}

fn find_truth(dir: &Path, report: &RunJson) -> Option<PathBuf> {
    var_path(dir, report, "truth")
        .or_else(|| {
            let input = var_path(dir, report, "input")?;
            Some(input.parent()?.join("truth.csv")).filter(|p| p.is_file())
        })
        .or_else(|| Some(dir.join("truth.csv")).filter(|p| p.is_file()))
}

/// The `units` of the effective graph's first `ReadCloud(...)` node (`"mm"` when absent).
pub fn read_units(effective_graph: &str) -> String {
    let Some(at) = effective_graph.find("ReadCloud(") else {
        return "mm".into();
    };
    let args = &effective_graph[at..];
    let args = &args[..args.find(')').unwrap_or(args.len())];
    args.find("units:")
        .and_then(|u| {
            let rest = &args[u + 6..];
            let q = rest.find('"')?;
            let rest = &rest[q + 1..];
            Some(rest[..rest.find('"')?].to_string())
        })
        .unwrap_or_else(|| "mm".into())
}

fn load_cloud(dir: &Path, report: &RunJson, notes: &mut Vec<String>) -> Option<CloudLayers> {
    let read = |p: &Path, scale: f64| {
        read_cloud(
            p,
            &ReadOptions {
                scale,
                ..ReadOptions::default()
            },
        )
    };
    let debug = dir.join("debug.ply");
    if debug.is_file() {
        match read(&debug, 1.0) {
            Ok(r) => {
                let layer = r.cloud.scalar("layer");
                let (mut cloud, mut band) = (Vec::new(), Vec::new());
                for (i, p) in r.cloud.points().iter().enumerate() {
                    match layer.map(|l| l[i] as u8) {
                        Some(0) | None => cloud.push(*p),
                        Some(1) => band.push(*p),
                        // key points and curve are drawn from their own files
                        _ => {}
                    }
                }
                return Some(CloudLayers {
                    source: debug.display().to_string(),
                    what: "the preprocessed cloud and its feature band (debug.ply)".into(),
                    cloud,
                    band,
                });
            }
            Err(e) => notes.push(format!("debug.ply not shown: {e}")),
        }
    }
    if report.failed() {
        let f = dir.join(
            report
                .failed_input
                .as_deref()
                .unwrap_or(seamflow_core::run::FAILED_INPUT),
        );
        if f.is_file() {
            match read(&f, 1.0) {
                Ok(r) => {
                    return Some(CloudLayers {
                        source: f.display().to_string(),
                        what: format!(
                            "the cloud that reached the failed node `{}`",
                            report.failed_node().unwrap_or_default()
                        ),
                        cloud: r.cloud.points().to_vec(),
                        band: Vec::new(),
                    });
                }
                Err(e) => notes.push(format!("{} not shown: {e}", f.display())),
            }
        }
    }
    let Some(input) = var_path(dir, report, "input") else {
        notes.push(match report.vars.get("input") {
            Some(v) => format!("the input scan {v} is not there: no cloud in the 3-D view"),
            None => "no debug.ply and no $input: no cloud in the 3-D view".into(),
        });
        return None;
    };
    let units = read_units(&report.effective_graph);
    // `units: "auto"`: the scale the read decided, from its metric
    let decided = || {
        report
            .nodes
            .iter()
            .filter(|n| n.stage == "ReadCloud")
            .find_map(|n| n.metrics.values.get("units_scale"))
            .map(|m| m.value)
    };
    let scale = match unit_scale(&units) {
        Ok(s) => s,
        Err(e) => match decided().filter(|_| units.trim().eq_ignore_ascii_case("auto")) {
            Some(s) => s,
            None => {
                notes.push(format!("input scan not shown: {e}"));
                return None;
            }
        },
    };
    match read(&input, scale) {
        Ok(r) => Some(CloudLayers {
            source: input.display().to_string(),
            what: "the input scan".into(),
            cloud: r.cloud.points().to_vec(),
            band: Vec::new(),
        }),
        Err(e) => {
            notes.push(format!("input scan not shown: {e}"));
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn units_come_from_the_read_node() {
        assert_eq!(
            read_units("Node(id: \"read\", stage: ReadCloud(path: \"$input\", units: \"m\"))"),
            "m"
        );
        assert_eq!(
            read_units("Node(id: \"read\", stage: ReadCloud(path: \"x\"))"),
            "mm"
        );
        assert_eq!(read_units("no reader"), "mm");
    }

    #[test]
    fn the_failed_node_is_read_from_older_reports_too() {
        let mut r: RunJson = serde_json::from_str(
            r#"{"graph":"g","status":"failed","error":"node `pipes` (CylinderFit) failed: no cylinder","wall_s":1.0,"nodes":[]}"#,
        )
        .unwrap();
        assert_eq!(r.failed_node().as_deref(), Some("pipes"));
        r.failed_node = Some("other".into());
        assert_eq!(r.failed_node().as_deref(), Some("other"));
    }
}
