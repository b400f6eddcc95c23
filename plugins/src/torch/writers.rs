//! The pipeline's text outputs: `seam.csv`, `keypoints.csv`, `trajectory.csv` and
//! `trajectory.json`, each written through [`StageContext::output_path`] (a temporary file the
//! runner renames into place only when the whole run succeeds).
//!
//! Numbers are written with Rust's shortest round-trip formatting, so reading a file back
//! gives the same `f64`s. Curve CSVs use the format of `truth.csv` (see
//! [`crate::eval::read_curve_csv`], which reads all three).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use seamflow_core::stage::{Inputs, Outputs, PortSpec, Stage, StageContext, StageError};
use seamflow_core::value::attributes::{OBSERVED, SEGMENT, segment_ranges};
use seamflow_core::value::{Polyline, Trajectory};
use seamflow_core::{PortType, stage_params};

use super::TorchError;
use super::frame::{continuous_sign, rotation_angle};

/// Stage `bytes` as the output file `path`; on a failed write the temporary is removed (the
/// runner would remove it too).
pub(crate) fn write_output(
    ctx: &mut StageContext,
    path: &str,
    bytes: &[u8],
) -> Result<PathBuf, StageError> {
    let tmp = ctx.output_path(path)?;
    let target = ctx
        .log()
        .files
        .last()
        .cloned()
        .unwrap_or_else(|| tmp.clone());
    if let Err(e) = std::fs::write(&tmp, bytes) {
        let _ = std::fs::remove_file(&tmp);
        return Err(StageError::file(&target, e));
    }
    Ok(target)
}

fn check_path_param(name: &str, v: &str) -> Result<(), String> {
    if v.trim().is_empty() {
        Err(format!("{name} must name a file"))
    } else {
        Ok(())
    }
}

/// Refuse an empty or non-finite polyline, or normals of the wrong length.
fn check_polyline(port: &str, p: &Polyline) -> Result<(), StageError> {
    let bad = |msg: String| StageError::Input {
        port: port.to_string(),
        msg,
    };
    if p.points.is_empty() {
        return Err(bad("no points".into()));
    }
    if let Some(i) = p.points.iter().position(|q| !finite3(&q.coords)) {
        return Err(bad(format!("point {i} is not finite")));
    }
    p.attrs.check(p.points.len(), "point").map_err(bad)?;
    for (name, a) in p.attrs.iter() {
        if let Some(i) = a.first_non_finite() {
            return Err(bad(format!("{name}[{i}] is not finite")));
        }
    }
    if let Some(v) = p.attrs.scalars(SEGMENT) {
        segment_ranges(v).map_err(bad)?;
    }
    Ok(())
}

fn finite3(v: &Vector3<f64>) -> bool {
    v.iter().all(|c| c.is_finite())
}

/// A curve as CSV text: header `x,y,z` (plus `n1x,n1y,n1z` / `n2x,n2y,n2z` when
/// `with_normals` and present, `observed` (1/0) and `segment` (0, 1, ...) when the points
/// carry them); with `repeat_first` a closed curve repeats its first row.
pub fn curve_csv(p: &Polyline, with_normals: bool, repeat_first: bool) -> String {
    let observed = p.attrs.scalars(OBSERVED);
    let segment = p.attrs.scalars(SEGMENT);
    let n = p.points.len();
    let normals: Vec<&[Vector3<f64>]> = if with_normals {
        [p.n1(), p.n2()].into_iter().flatten().collect()
    } else {
        Vec::new()
    };
    let mut s = String::with_capacity(24 * (n + 1) * (1 + normals.len()));
    s.push_str("x,y,z");
    if with_normals && p.n1().is_some() {
        s.push_str(",n1x,n1y,n1z");
    }
    if with_normals && p.n2().is_some() {
        s.push_str(",n2x,n2y,n2z");
    }
    if observed.is_some() {
        s.push_str(",observed");
    }
    if segment.is_some() {
        s.push_str(",segment");
    }
    s.push('\n');
    let rows = if repeat_first && p.closed && n > 0 {
        n + 1
    } else {
        n
    };
    for r in 0..rows {
        let i = r % n;
        let q = p.points[i];
        let _ = write!(s, "{},{},{}", q.x, q.y, q.z);
        for v in &normals {
            let v = v[i];
            let _ = write!(s, ",{},{},{}", v.x, v.y, v.z);
        }
        if let Some(o) = observed {
            let _ = write!(s, ",{}", flag(o[i]));
        }
        if let Some(g) = segment {
            let _ = write!(s, ",{}", segment_id(g[i]));
        }
        s.push('\n');
    }
    s
}

stage_params! {
    /// Write the dense seam curve as `seam.csv` (header `x,y,z`, mm). A closed seam repeats its
    /// first point as the last row (as `truth.csv` does), so plotting tools draw the loop and
    /// `seamflow eval` reads it back as closed.
    pub struct WriteSeamCsv {
        /// Output file (relative paths go into the run's output folder).
        path: String = "seam.csv", unit "",
    }
}

impl Stage for WriteSeamCsv {
    fn inputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::new(
            "points",
            PortType::Polyline,
            "the seam points (e.g. ResampleArcLength.points)",
        )]
    }
    fn outputs(&self) -> Vec<PortSpec> {
        vec![]
    }
    fn validate(&self) -> Result<(), String> {
        check_path_param("path", &self.path)
    }
    fn run(&self, inputs: &Inputs, ctx: &mut StageContext) -> Result<Outputs, StageError> {
        let p = inputs.polyline("points")?;
        check_polyline("points", p)?;
        write_output(ctx, &self.path, curve_csv(p, false, true).as_bytes())?;
        ctx.count("rows", p.points.len() as u64 + u64::from(p.closed));
        Ok(Outputs::new())
    }
}

stage_params! {
    /// Write key points as `keypoints.csv`: header `x,y,z` (mm), plus `n1x,n1y,n1z` (main-pipe
    /// normal) and `n2x,n2y,n2z` (branch-pipe normal) when the points carry them. Each key
    /// point is written once (no repeated closing row).
    pub struct WriteKeypointsCsv {
        /// Output file (relative paths go into the run's output folder).
        path: String = "keypoints.csv", unit "",
    }
}

impl Stage for WriteKeypointsCsv {
    fn inputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::new(
            "points",
            PortType::Polyline,
            "key points, optionally with normals n1 / n2",
        )]
    }
    fn outputs(&self) -> Vec<PortSpec> {
        vec![]
    }
    fn validate(&self) -> Result<(), String> {
        check_path_param("path", &self.path)
    }
    fn run(&self, inputs: &Inputs, ctx: &mut StageContext) -> Result<Outputs, StageError> {
        let p = inputs.polyline("points")?;
        check_polyline("points", p)?;
        write_output(ctx, &self.path, curve_csv(p, true, false).as_bytes())?;
        ctx.count("rows", p.points.len() as u64);
        Ok(Outputs::new())
    }
}

/// The poses to write, with continuous quaternion signs; a closed trajectory's first pose is
/// appended when `repeat_first` (its quaternion sign continuous with the last pose, which
/// after a full turn about the branch may be `−q₀`: the same rotation).
/// An `observed` value as written: 1 only for a measured point.
fn flag(v: f64) -> u8 {
    u8::from(v >= 1.0)
}

/// The `observed` flag of each written row (the closing repeat takes the first pose's).
fn observed_rows(t: &Trajectory, rows: usize) -> Option<Vec<u8>> {
    let o = t.attrs.scalars(OBSERVED)?;
    Some((0..rows).map(|i| flag(o[i % o.len()])).collect())
}

/// A `segment` value as written (checked whole and ≥ 0 before writing).
fn segment_id(v: f64) -> u64 {
    v as u64
}

/// The `segment` of each written row (the closing repeat takes the first pose's).
fn segment_rows(t: &Trajectory, rows: usize) -> Option<Vec<u64>> {
    let g = t.attrs.scalars(SEGMENT)?;
    Some((0..rows).map(|i| segment_id(g[i % g.len()])).collect())
}

fn rows(t: &Trajectory, repeat_first: bool) -> Vec<Isometry3<f64>> {
    let mut out: Vec<Isometry3<f64>> = Vec::with_capacity(t.poses.len() + 1);
    let extra = (repeat_first && t.closed && !t.poses.is_empty()).then(|| t.poses[0]);
    for p in t.poses.iter().copied().chain(extra) {
        let q = continuous_sign(p.rotation, out.last().map(|l| &l.rotation));
        out.push(Isometry3::from_parts(p.translation, q));
    }
    out
}

/// `trajectory.csv` text: header `x,y,z,qw,qx,qy,qz` (plus `observed`, 1/0, and `segment`,
/// 0, 1, ..., when the poses carry them), position in mm, unit quaternion.
pub fn trajectory_csv(t: &Trajectory, repeat_first: bool) -> String {
    let rows = rows(t, repeat_first);
    let observed = observed_rows(t, rows.len());
    let segment = segment_rows(t, rows.len());
    let mut s = String::with_capacity(100 * (rows.len() + 1));
    s.push_str("x,y,z,qw,qx,qy,qz");
    if observed.is_some() {
        s.push_str(",observed");
    }
    if segment.is_some() {
        s.push_str(",segment");
    }
    s.push('\n');
    for (i, p) in rows.iter().enumerate() {
        let v = p.translation.vector;
        let q = p.rotation.as_ref();
        let _ = write!(s, "{},{},{},{},{},{},{}", v.x, v.y, v.z, q.w, q.i, q.j, q.k);
        if let Some(o) = &observed {
            let _ = write!(s, ",{}", o[i]);
        }
        if let Some(g) = &segment {
            let _ = write!(s, ",{}", g[i]);
        }
        s.push('\n');
    }
    s
}

/// `trajectory.json`: the poses with position (mm), quaternion (w, x, y, z) and rotation
/// matrix (row-major; its columns are the torch axes in the base frame), and the conventions.
pub fn trajectory_json(t: &Trajectory, repeat_first: bool) -> serde_json::Value {
    let rows = rows(t, repeat_first);
    let observed = observed_rows(t, rows.len());
    let segment = segment_rows(t, rows.len());
    let poses: Vec<serde_json::Value> = rows
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let v = p.translation.vector;
            let q = p.rotation.as_ref();
            let r = p.rotation.to_rotation_matrix();
            let m = r.matrix();
            let mut pose = serde_json::json!({
                "index": i,
                "position": [v.x, v.y, v.z],
                "quaternion_wxyz": [q.w, q.i, q.j, q.k],
                "rotation": [
                    [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
                    [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
                    [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
                ],
            });
            if let Some(o) = &observed {
                pose["observed"] = serde_json::Value::Bool(o[i] == 1);
            }
            if let Some(g) = &segment {
                pose["segment"] = serde_json::Value::from(g[i]);
            }
            pose
        })
        .collect();
    let mut doc = serde_json::json!({
        "format": "seamflow-trajectory",
        "version": 1,
        "units": { "position": "mm", "quaternion": "unit, w x y z", "rotation": "3x3, row-major" },
        "frame": "each pose maps the torch frame into the base frame of the input cloud",
        "tool_axes": {
            "x": "travel direction",
            "y": "z × x",
            "z": "torch axis, pointing into the joint",
            "origin": "TCP: the seam point minus standoff along z",
        },
        "closed": t.closed,
        "repeats_first": repeat_first && t.closed && !t.poses.is_empty(),
        "count": poses.len(),
        "poses": poses,
    });
    if let Some(o) = t.attrs.scalars(OBSERVED) {
        let seen = o.iter().filter(|&&v| v >= 1.0).count();
        doc["observed"] = serde_json::json!({
            "meaning": "true: measured on both surfaces; false: bridged on the fitted model",
            "fraction": seen as f64 / o.len().max(1) as f64,
        });
    }
    if let Some(g) = &segment {
        doc["segments"] = serde_json::json!({
            "meaning": "each segment is welded as its own pass; the gaps between them were not measured and are not welded",
            "count": g.iter().collect::<std::collections::BTreeSet<_>>().len(),
        });
    }
    doc
}

stage_params! {
    /// Write torch poses as `trajectory.csv` (header `x,y,z,qw,qx,qy,qz`: mm, unit quaternion)
    /// and `trajectory.json` (position, quaternion w-x-y-z, rotation matrix, units and axis
    /// conventions). Quaternion signs are continuous along the path, so a controller that
    /// interpolates them does not spin.
    pub struct WriteTrajectory {
        /// CSV output file; "" skips it.
        csv_path: String = "trajectory.csv", unit "",
        /// JSON output file; "" skips it.
        json_path: String = "trajectory.json", unit "",
        /// A closed trajectory's first pose is written again at the end, so the robot
        /// completes the loop.
        repeat_first: bool = true, unit "",
    }
}

impl Stage for WriteTrajectory {
    fn inputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::new(
            "trajectory",
            PortType::Trajectory,
            "torch poses (TorchPoses.trajectory)",
        )]
    }
    fn outputs(&self) -> Vec<PortSpec> {
        vec![]
    }
    fn validate(&self) -> Result<(), String> {
        if self.csv_path.trim().is_empty() && self.json_path.trim().is_empty() {
            return Err("csv_path and json_path are both empty: nothing to write".into());
        }
        Ok(())
    }
    fn run(&self, inputs: &Inputs, ctx: &mut StageContext) -> Result<Outputs, StageError> {
        let t = inputs.trajectory("trajectory")?;
        let bad = |msg: String| StageError::Input {
            port: "trajectory".into(),
            msg,
        };
        if t.poses.is_empty() {
            return Err(bad("no poses".into()));
        }
        if let Some(i) = t.poses.iter().position(|p| {
            !(finite3(&p.translation.vector)
                && p.rotation.as_ref().coords.iter().all(|c| c.is_finite()))
        }) {
            return Err(bad(format!("pose {i} is not finite")));
        }
        t.attrs.check(t.poses.len(), "pose").map_err(bad)?;
        if let Some(v) = t.attrs.scalars(SEGMENT) {
            segment_ranges(v).map_err(bad)?;
        }
        // Format everything before staging any file: a failure leaves nothing behind.
        let csv = (!self.csv_path.trim().is_empty()).then(|| trajectory_csv(t, self.repeat_first));
        let json = if self.json_path.trim().is_empty() {
            None
        } else {
            let v = trajectory_json(t, self.repeat_first);
            Some(serde_json::to_string_pretty(&v).map_err(|e| StageError::failed(e.to_string()))?)
        };
        if let Some(csv) = csv {
            write_output(ctx, &self.csv_path, csv.as_bytes())?;
        }
        if let Some(json) = json {
            write_output(ctx, &self.json_path, json.as_bytes())?;
        }
        ctx.count("poses", t.poses.len() as u64);
        Ok(Outputs::new())
    }
}

/// Read `trajectory.csv` back (columns by name, any order; `#` comments). A last row that
/// repeats the first pose (same position, same rotation) marks a closed trajectory and is
/// dropped. Quaternions must be unit to 1e-6 and are renormalised. An `observed` column (1
/// measured, 0 bridged on the model) becomes the `observed` attribute.
pub fn read_trajectory_csv(path: &Path) -> Result<Trajectory, TorchError> {
    let text = seamflow_core::fsutil::read_to_string(path).map_err(|e| TorchError::File {
        path: path.to_path_buf(),
        msg: e.to_string(),
    })?;
    parse_trajectory_csv(&text, path)
}

/// Parse trajectory CSV text; `path` only names the source in errors.
pub fn parse_trajectory_csv(text: &str, path: &Path) -> Result<Trajectory, TorchError> {
    const COLS: [&str; 7] = ["x", "y", "z", "qw", "qx", "qy", "qz"];
    let err = |line: usize, msg: String| TorchError::Parse {
        path: path.to_path_buf(),
        line,
        msg,
    };
    let mut cols: Option<([usize; 7], usize)> = None;
    let mut observed_col: Option<usize> = None;
    let mut observed = Vec::new();
    let mut segment_col: Option<usize> = None;
    let mut segment: Vec<f64> = Vec::new();
    let mut poses = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line_no = i + 1;
        let line = raw.trim().trim_start_matches('\u{feff}');
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        let Some((idx, width)) = cols else {
            let names: Vec<String> = fields.iter().map(|f| f.to_ascii_lowercase()).collect();
            let mut idx = [0usize; 7];
            for (k, c) in COLS.iter().enumerate() {
                idx[k] = names.iter().position(|n| n == c).ok_or_else(|| {
                    err(
                        line_no,
                        format!("the header must name x,y,z,qw,qx,qy,qz (no `{c}` in `{line}`)"),
                    )
                })?;
            }
            cols = Some((idx, fields.len()));
            observed_col = names.iter().position(|n| n == OBSERVED);
            segment_col = names.iter().position(|n| n == SEGMENT);
            continue;
        };
        if fields.len() != width {
            return Err(err(
                line_no,
                format!("{} field(s), but the header has {width}", fields.len()),
            ));
        }
        let mut v = [0.0; 7];
        for (k, &c) in idx.iter().enumerate() {
            v[k] = fields[c]
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| {
                    err(
                        line_no,
                        format!(
                            "column `{}`: `{}` is not a finite number",
                            COLS[k], fields[c]
                        ),
                    )
                })?;
        }
        let q = nalgebra::Quaternion::new(v[3], v[4], v[5], v[6]);
        if (q.norm() - 1.0).abs() > 1e-6 {
            return Err(err(
                line_no,
                format!(
                    "the quaternion has norm {} (expected a unit quaternion)",
                    q.norm()
                ),
            ));
        }
        if let Some(c) = observed_col {
            observed.push(match fields[c] {
                "1" => 1.0,
                "0" => 0.0,
                other => {
                    return Err(err(
                        line_no,
                        format!("column `observed`: `{other}` is not 1 (measured) or 0 (bridged)"),
                    ));
                }
            });
        }
        if let Some(c) = segment_col {
            let g = fields[c]
                .parse::<u32>()
                .map_err(|_| {
                    err(
                        line_no,
                        format!(
                            "column `segment`: `{}` is not a whole number >= 0",
                            fields[c]
                        ),
                    )
                })?
                .into();
            if let Some(&last) = segment.last()
                && g < last
            {
                return Err(err(
                    line_no,
                    format!(
                        "column `segment`: {g} after {last}: segments must not decrease along \
                         the trajectory"
                    ),
                ));
            }
            segment.push(g);
        }
        poses.push(Isometry3::from_parts(
            Translation3::new(v[0], v[1], v[2]),
            UnitQuaternion::from_quaternion(q),
        ));
    }
    if cols.is_none() {
        return Err(TorchError::File {
            path: path.to_path_buf(),
            msg: "no header (expected `x,y,z,qw,qx,qy,qz`)".into(),
        });
    }
    let n = poses.len();
    let closed = n > 2 && {
        let (a, b) = (&poses[0], &poses[n - 1]);
        let size = poses
            .iter()
            .map(|p| {
                (Point3::from(p.translation.vector) - Point3::from(a.translation.vector)).norm()
            })
            .fold(1.0, f64::max);
        (a.translation.vector - b.translation.vector).norm() <= 1e-9 * size
            && rotation_angle(&a.rotation, &b.rotation) <= 1e-9
    };
    if closed {
        poses.pop();
        observed.truncate(poses.len());
        segment.truncate(poses.len());
    }
    let mut t = Trajectory::new(poses, closed);
    if observed_col.is_some() {
        t.attrs.set_scalars(OBSERVED, observed);
    }
    if segment_col.is_some() {
        t.attrs.set_scalars(SEGMENT, segment);
    }
    Ok(t)
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use seamflow_core::Value;
    use seamflow_core::registry::Registry;

    use super::*;
    use crate::eval::read_curve_csv;
    use crate::torch::testutil::tee;
    use crate::torch::{PoseOptions, torch_poses};
    use seamflow_core::value::attributes::N1;

    fn run(
        stage: &str,
        params: serde_json::Value,
        inputs: Inputs,
        dir: &Path,
    ) -> (Result<Outputs, StageError>, StageContext) {
        let reg = Registry::builtin();
        let st = reg.instantiate(stage, params.as_object().unwrap()).unwrap();
        let mut ctx = StageContext::new("w", Some(dir.to_path_buf()));
        let r = st.run(&inputs, &mut ctx);
        (r, ctx)
    }

    fn files(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn observed_flags_are_written_with_every_row() {
        let mut p = Polyline::new(
            vec![
                Point3::origin(),
                Point3::new(1.0, 0.0, 0.0),
                Point3::new(1.0, 1.0, 0.0),
            ],
            true,
        );
        p.attrs.set_scalars(OBSERVED, vec![1.0, 0.0, 1.0]);
        let csv = curve_csv(&p, false, true);
        let rows: Vec<&str> = csv.lines().collect();
        assert_eq!(rows[0], "x,y,z,observed");
        assert_eq!(&rows[1..], ["0,0,0,1", "1,0,0,0", "1,1,0,1", "0,0,0,1"]);
        let mut t = Trajectory::new(vec![Isometry3::identity(); 3], true);
        t.attrs.set_scalars(OBSERVED, vec![0.0, 1.0, 1.0]);
        let csv = trajectory_csv(&t, true);
        let flags: Vec<&str> = csv.lines().map(|l| l.rsplit(',').next().unwrap()).collect();
        assert_eq!(flags, ["observed", "0", "1", "1", "0"]);
        let j = trajectory_json(&t, false);
        assert_eq!(j["poses"][0]["observed"], false);
        assert_eq!(j["poses"][2]["observed"], true);
        assert!((j["observed"]["fraction"].as_f64().unwrap() - 2.0 / 3.0).abs() < 1e-12);
        // without the attribute the formats are as before
        let plain = Trajectory::new(vec![Isometry3::identity()], false);
        assert!(trajectory_csv(&plain, false).starts_with("x,y,z,qw,qx,qy,qz\n"));
        assert!(trajectory_json(&plain, false).get("observed").is_none());
    }

    #[test]
    fn segments_are_written_with_every_row_and_read_back() {
        let mut p = Polyline::new(
            vec![
                Point3::origin(),
                Point3::new(1.0, 0.0, 0.0),
                Point3::new(5.0, 0.0, 0.0),
            ],
            false,
        );
        p.attrs.set_scalars(OBSERVED, vec![1.0; 3]);
        p.attrs.set_scalars(SEGMENT, vec![0.0, 0.0, 1.0]);
        let csv = curve_csv(&p, false, true);
        let rows: Vec<&str> = csv.lines().collect();
        assert_eq!(
            rows,
            [
                "x,y,z,observed,segment",
                "0,0,0,1,0",
                "1,0,0,1,0",
                "5,0,0,1,1"
            ]
        );
        let mut t = Trajectory::new(vec![Isometry3::identity(); 3], false);
        t.attrs.set_scalars(OBSERVED, vec![1.0; 3]);
        t.attrs.set_scalars(SEGMENT, vec![0.0, 1.0, 1.0]);
        for (i, x) in [0.0, 1.0, 5.0].into_iter().enumerate() {
            t.poses[i].translation.vector.x = x;
        }
        let csv = trajectory_csv(&t, true);
        assert!(
            csv.starts_with("x,y,z,qw,qx,qy,qz,observed,segment\n"),
            "{csv}"
        );
        let back = parse_trajectory_csv(&csv, Path::new("t.csv")).unwrap();
        assert_eq!(back.attrs.scalars(SEGMENT), Some(&[0.0, 1.0, 1.0][..]));
        assert_eq!(back.poses, t.poses);
        let j = trajectory_json(&t, true);
        assert_eq!(j["poses"][0]["segment"], 0);
        assert_eq!(j["poses"][2]["segment"], 1);
        assert_eq!(j["segments"]["count"], 2);
        // without the attribute, no column and no key
        t.attrs.remove(SEGMENT);
        assert!(trajectory_csv(&t, false).starts_with("x,y,z,qw,qx,qy,qz,observed\n"));
        assert!(trajectory_json(&t, false).get("segments").is_none());
        assert!(
            trajectory_json(&t, false)["poses"][0]
                .get("segment")
                .is_none()
        );
        // the reader: whole numbers >= 0, never decreasing
        let p = Path::new("t.csv");
        let head = "x,y,z,qw,qx,qy,qz,segment\n";
        for (rows, want) in [
            (
                "0,0,0,1,0,0,0,1\n1,0,0,1,0,0,0,0\n",
                ":3: column `segment`: 0 after 1",
            ),
            (
                "0,0,0,1,0,0,0,-1\n",
                ":2: column `segment`: `-1` is not a whole number",
            ),
            (
                "0,0,0,1,0,0,0,0.5\n",
                ":2: column `segment`: `0.5` is not a whole number",
            ),
        ] {
            let e = parse_trajectory_csv(&format!("{head}{rows}"), p)
                .unwrap_err()
                .to_string();
            assert!(e.contains(want), "{e}");
        }
        // the writers refuse what the readers would
        let dir = tempfile::tempdir().unwrap();
        let mut bad = Polyline::new(vec![Point3::origin(), Point3::new(1.0, 0.0, 0.0)], false);
        bad.attrs.set_scalars(SEGMENT, vec![1.0, 0.0]);
        let (r, _) = run(
            "WriteSeamCsv",
            serde_json::json!({}),
            Inputs::new().with("points", Value::Polyline(Arc::new(bad))),
            dir.path(),
        );
        assert!(
            r.unwrap_err()
                .to_string()
                .contains("segment[1] = 0 after 1")
        );
    }

    #[test]
    fn seam_and_keypoint_csv_parse_back() {
        let dir = tempfile::tempdir().unwrap();
        let t = tee();
        let path = t.path(&t.phis(1.0));
        let n = path.points.len();
        let input = || Inputs::new().with("points", Value::Polyline(Arc::new(path.clone())));
        let (r, mut ctx) = run("WriteSeamCsv", serde_json::json!({}), input(), dir.path());
        r.unwrap();
        // staged only: the final name appears when the runner commits
        assert!(!dir.path().join("seam.csv").exists());
        assert_eq!(files(dir.path()).len(), 1);
        ctx.commit_files().unwrap();
        assert_eq!(files(dir.path()), ["seam.csv"]);
        let text = std::fs::read_to_string(dir.path().join("seam.csv")).unwrap();
        assert_eq!(text.lines().next(), Some("x,y,z"));
        assert_eq!(text.lines().count(), n + 2);
        let back = read_curve_csv(&dir.path().join("seam.csv")).unwrap();
        assert!(back.closed && back.n1().is_none());
        assert_eq!(back.points, path.points);

        let (r, mut ctx) = run(
            "WriteKeypointsCsv",
            serde_json::json!({"path": "out/kp.csv"}),
            input(),
            dir.path(),
        );
        r.unwrap();
        ctx.commit_files().unwrap();
        let kp = dir.path().join("out/kp.csv");
        let text = std::fs::read_to_string(&kp).unwrap();
        assert_eq!(text.lines().next(), Some("x,y,z,n1x,n1y,n1z,n2x,n2y,n2z"));
        assert_eq!(text.lines().count(), n + 1);
        let back = read_curve_csv(&kp).unwrap();
        assert_eq!(back.points, path.points);
        assert_eq!(back.n1(), path.n1());
        assert_eq!(back.n2(), path.n2());
        // key points without normals: plain x,y,z
        let bare = Polyline::new(path.points[..4].to_vec(), false);
        assert_eq!(curve_csv(&bare, true, false).lines().next(), Some("x,y,z"));
    }

    #[test]
    fn trajectory_csv_and_json_parse_back() {
        let dir = tempfile::tempdir().unwrap();
        let t = tee();
        let traj = torch_poses(
            &t.path(&t.phis(1.0)),
            &PoseOptions {
                standoff_mm: 10.0,
                work_angle_deg: 5.0,
                ..PoseOptions::default()
            },
        )
        .unwrap()
        .trajectory;
        let n = traj.poses.len();
        let (r, mut ctx) = run(
            "WriteTrajectory",
            serde_json::json!({}),
            Inputs::new().with("trajectory", Value::Trajectory(Arc::new(traj.clone()))),
            dir.path(),
        );
        r.unwrap();
        ctx.commit_files().unwrap();
        assert_eq!(files(dir.path()), ["trajectory.csv", "trajectory.json"]);

        let csv = dir.path().join("trajectory.csv");
        let text = std::fs::read_to_string(&csv).unwrap();
        assert_eq!(text.lines().next(), Some("x,y,z,qw,qx,qy,qz"));
        assert_eq!(
            text.lines().count(),
            n + 2,
            "header, poses, the repeated first"
        );
        for line in text.lines().skip(1) {
            let v: Vec<f64> = line.split(',').map(|f| f.parse().unwrap()).collect();
            assert_eq!(v.len(), 7);
            let qn = (v[3] * v[3] + v[4] * v[4] + v[5] * v[5] + v[6] * v[6]).sqrt();
            assert!((qn - 1.0).abs() < 1e-12);
        }
        let back = read_trajectory_csv(&csv).unwrap();
        assert!(back.closed);
        assert_eq!(back.poses.len(), n);
        for (a, b) in back.poses.iter().zip(&traj.poses) {
            assert_eq!(a.translation, b.translation);
            assert!(rotation_angle(&a.rotation, &b.rotation) < 1e-12);
        }

        let json: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.path().join("trajectory.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(json["units"]["position"], "mm");
        assert_eq!(json["closed"], true);
        assert_eq!(json["repeats_first"], true);
        assert_eq!(json["count"], n + 1);
        let poses = json["poses"].as_array().unwrap();
        assert_eq!(poses.len(), n + 1);
        for (i, p) in poses.iter().enumerate().take(n) {
            let f = |v: &serde_json::Value| v.as_f64().unwrap();
            // (serde_json's default float parser is not exactly round-trip; the text is)
            let pos: Vec<f64> = p["position"].as_array().unwrap().iter().map(f).collect();
            let pos = Vector3::new(pos[0], pos[1], pos[2]);
            assert!((pos - traj.poses[i].translation.vector).norm() < 1e-12);
            let q: Vec<f64> = p["quaternion_wxyz"]
                .as_array()
                .unwrap()
                .iter()
                .map(f)
                .collect();
            let q =
                UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]));
            assert!(rotation_angle(&q, &traj.poses[i].rotation) < 1e-12);
            let rows: Vec<Vec<f64>> = p["rotation"]
                .as_array()
                .unwrap()
                .iter()
                .map(|r| r.as_array().unwrap().iter().map(f).collect())
                .collect();
            let m = nalgebra::Matrix3::from_fn(|r, c| rows[r][c]);
            assert!((m.determinant() - 1.0).abs() < 1e-12);
            // the matrix's third column is the torch axis
            let z = traj.poses[i].rotation * Vector3::z();
            assert!((m.column(2) - z).norm() < 1e-12);
        }
        // the repeated last pose is the first
        assert_eq!(poses[n]["position"], poses[0]["position"]);
    }

    #[test]
    fn nothing_is_left_behind_on_failure() {
        let dir = tempfile::tempdir().unwrap();
        // bad input: refused before anything is staged
        let empty = Inputs::new().with(
            "trajectory",
            Value::Trajectory(Arc::new(Trajectory::default())),
        );
        let (r, ctx) = run("WriteTrajectory", serde_json::json!({}), empty, dir.path());
        assert!(r.unwrap_err().to_string().contains("no poses"));
        assert!(ctx.log().files.is_empty());
        let mut nan = Polyline::new(
            vec![Point3::new(0.0, 0.0, 0.0), Point3::new(1.0, f64::NAN, 0.0)],
            false,
        );
        let (r, _) = run(
            "WriteSeamCsv",
            serde_json::json!({}),
            Inputs::new().with("points", Value::Polyline(Arc::new(nan.clone()))),
            dir.path(),
        );
        assert!(r.unwrap_err().to_string().contains("point 1 is not finite"));
        nan.points[1].y = 0.0;
        nan.attrs.set_vectors(N1, vec![Vector3::z()]);
        let (r, _) = run(
            "WriteKeypointsCsv",
            serde_json::json!({}),
            Inputs::new().with("points", Value::Polyline(Arc::new(nan.clone()))),
            dir.path(),
        );
        assert!(
            r.unwrap_err()
                .to_string()
                .contains("`n1` has 1 values for 2 points")
        );
        assert!(files(dir.path()).is_empty());
        // a stage that succeeded in a run that failed later: the runner discards its files
        nan.attrs.remove(N1);
        let (r, mut ctx) = run(
            "WriteSeamCsv",
            serde_json::json!({}),
            Inputs::new().with("points", Value::Polyline(Arc::new(nan))),
            dir.path(),
        );
        r.unwrap();
        assert_eq!(files(dir.path()).len(), 1);
        assert!(files(dir.path())[0].ends_with(".tmp"));
        ctx.discard_files();
        assert!(files(dir.path()).is_empty());
        // no output folder: a clear error, nothing written anywhere
        let reg = Registry::builtin();
        let st = reg
            .instantiate("WriteSeamCsv", &Default::default())
            .unwrap();
        let mut ctx = StageContext::new("w", None);
        let pts = Polyline::new(vec![Point3::origin()], false);
        let e = st
            .run(
                &Inputs::new().with("points", Value::Polyline(Arc::new(pts))),
                &mut ctx,
            )
            .unwrap_err()
            .to_string();
        assert!(e.contains("--out"), "{e}");
        // parameters
        let mut p = serde_json::Map::new();
        p.insert("csv_path".into(), "".into());
        p.insert("json_path".into(), "".into());
        let e = reg
            .instantiate("WriteTrajectory", &p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("csv_path"), "{e}");
        p.remove("csv_path");
        reg.instantiate("WriteTrajectory", &p).unwrap();
    }

    #[test]
    fn trajectory_csv_reader_names_bad_lines() {
        let p = Path::new("t.csv");
        let e = parse_trajectory_csv("x,y,z,qw,qx,qy\n", p)
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("t.csv:1:") && e.contains("qz"), "{e}");
        let e = parse_trajectory_csv("x,y,z,qw,qx,qy,qz\n1,2,3,1,0,0\n", p)
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("t.csv:2:"), "{e}");
        let e = parse_trajectory_csv("x,y,z,qw,qx,qy,qz\n1,2,3,2,0,0,0\n", p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("norm 2"), "{e}");
        let e = parse_trajectory_csv("x,y,z,qw,qx,qy,qz\n1,nan,3,1,0,0,0\n", p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("column `y`"), "{e}");
        let e = parse_trajectory_csv("# only a comment\n", p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("no header"), "{e}");
        // column order is free; an open trajectory stays open
        let t =
            parse_trajectory_csv("qw,qx,qy,qz,x,y,z\n1,0,0,0,1,2,3\n1,0,0,0,4,5,6\n", p).unwrap();
        assert!(!t.closed);
        assert_eq!(t.poses[1].translation.vector, Vector3::new(4.0, 5.0, 6.0));
        assert!(t.attrs.scalars(OBSERVED).is_none());
        // the observed column is read (the closing repeat dropped with its pose)
        let t = parse_trajectory_csv(
            "x,y,z,qw,qx,qy,qz,observed\n0,0,0,1,0,0,0,1\n1,0,0,1,0,0,0,0\n1,1,0,1,0,0,0,1\n0,0,0,1,0,0,0,1\n",
            p,
        )
        .unwrap();
        assert!(t.closed);
        assert_eq!(t.attrs.scalars(OBSERVED), Some(&[1.0, 0.0, 1.0][..]));
        let e = parse_trajectory_csv("x,y,z,qw,qx,qy,qz,observed\n0,0,0,1,0,0,0,yes\n", p)
            .unwrap_err()
            .to_string();
        assert!(e.contains(":2:") && e.contains("`yes` is not 1"), "{e}");
    }
}
