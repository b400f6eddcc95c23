//! Pose checks against ground truth (the torch targets of issue 4): handedness, the torch
//! axis against the true bisector of the analytic surface normals, and smoothness.

use nalgebra::{Isometry3, Point3, Vector3};
use rayon::prelude::*;
use seamflow_core::value::{Metrics, Polyline, Trajectory};
use serde::Serialize;

use super::TorchError;
use super::frame::max_jump;

/// How a trajectory compares with the truth.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PoseReport {
    pub poses: usize,
    /// Largest `|det R − 1|` of the poses' rotation matrices (non-unit quaternions show here).
    pub max_det_error: f64,
    /// Largest angle between the torch axis Z and the true inward bisector `−(n1 + n2)/|…|`
    /// at the truth point the axis passes nearest (deg). With work/travel angles set, this is
    /// the combined tilt by design.
    pub max_bisector_error_deg: f64,
    pub mean_bisector_error_deg: f64,
    /// Largest rotation between neighbouring poses (deg), the closing pair of a loop included.
    pub max_jump_deg: f64,
    /// Largest distance between a torch axis and the truth curve (mm): how far the torch aims
    /// off the seam.
    pub max_axis_distance_mm: f64,
}

impl PoseReport {
    /// The figures as named metrics (for report.json).
    pub fn to_metrics(&self) -> Metrics {
        let mut m = Metrics::default();
        m.insert("poses", self.poses as f64, "");
        m.insert("max_det_error", self.max_det_error, "");
        m.insert("max_bisector_error_deg", self.max_bisector_error_deg, "deg");
        m.insert(
            "mean_bisector_error_deg",
            self.mean_bisector_error_deg,
            "deg",
        );
        m.insert("max_jump_deg", self.max_jump_deg, "deg");
        m.insert("max_axis_distance_mm", self.max_axis_distance_mm, "mm");
        m
    }
}

/// Check `traj` against `truth` (a dense curve with `normals_main` and `normals_branch`).
///
/// Each pose's torch axis (the ray from its origin along +Z) is matched to the nearest point
/// of the truth polyline (nearest vertex, refined on its two segments); the truth normals are
/// blended linearly there, so a truth sampled at 0.1 mm is exact to ~1e-4°.
pub fn check_trajectory(traj: &Trajectory, truth: &Polyline) -> Result<PoseReport, TorchError> {
    let m = truth.points.len();
    if traj.poses.is_empty() {
        return Err(TorchError::Path("the trajectory has no poses".into()));
    }
    if m < 2 {
        return Err(TorchError::Path(format!(
            "the truth curve needs at least 2 points, got {m}"
        )));
    }
    let (Some(n1), Some(n2)) = (&truth.normals_main, &truth.normals_branch) else {
        return Err(TorchError::Path(
            "the truth curve carries no normals_main / normals_branch (n1x..n2z columns)".into(),
        ));
    };
    if n1.len() != m || n2.len() != m {
        return Err(TorchError::Path(format!(
            "the truth's normals have {} / {} entries for {m} points",
            n1.len(),
            n2.len()
        )));
    }
    if let Some(i) = truth
        .points
        .iter()
        .position(|p| !p.coords.iter().all(|c| c.is_finite()))
    {
        return Err(TorchError::Path(format!("truth point {i} is not finite")));
    }
    if let Some(i) = traj.poses.iter().position(|p| !finite_pose(p)) {
        return Err(TorchError::Path(format!("pose {i} is not finite")));
    }
    let per_pose: Vec<(f64, f64, f64)> = traj
        .poses
        .par_iter()
        .map(|pose| {
            let r = pose.rotation.to_rotation_matrix();
            // `to_rotation_matrix` assumes a unit quaternion; a non-unit one scales R by |q|².
            let q = pose.rotation.as_ref().coords;
            let det = r.matrix().determinant() * q.norm_squared().powi(3);
            let o = Point3::from(pose.translation.vector);
            let d = (pose.rotation * Vector3::z()).normalize();
            let (seg, s, dist2) = nearest_on_curve(truth, &o, &d);
            let j = (seg + 1) % m;
            let a = (n1[seg].normalize() * (1.0 - s) + n1[j].normalize() * s).normalize();
            let b = (n2[seg].normalize() * (1.0 - s) + n2[j].normalize() * s).normalize();
            let inward = -(a + b).normalize();
            let err = d.cross(&inward).norm().atan2(d.dot(&inward)).to_degrees();
            ((det - 1.0).abs(), err, dist2.sqrt())
        })
        .collect();
    let n = per_pose.len();
    let nan_max = |a: f64, b: f64| {
        if a.is_nan() || b.is_nan() {
            f64::NAN
        } else {
            a.max(b)
        }
    };
    let (jump, _) = max_jump(&traj.poses, traj.closed);
    Ok(PoseReport {
        poses: n,
        max_det_error: per_pose.iter().map(|p| p.0).fold(0.0, nan_max),
        max_bisector_error_deg: per_pose.iter().map(|p| p.1).fold(0.0, nan_max),
        mean_bisector_error_deg: per_pose.iter().map(|p| p.1).sum::<f64>() / n as f64,
        max_jump_deg: jump.to_degrees(),
        max_axis_distance_mm: per_pose.iter().map(|p| p.2).fold(0.0, nan_max),
    })
}

fn finite_pose(p: &Isometry3<f64>) -> bool {
    p.translation.vector.iter().all(|c| c.is_finite())
        && p.rotation.as_ref().coords.iter().all(|c| c.is_finite())
}

/// Squared distance from `q` to the ray `o + t d`, t ≥ 0 (`d` unit).
fn ray_dist2(o: &Point3<f64>, d: &Vector3<f64>, q: &Point3<f64>) -> f64 {
    let w = q - o;
    let t = w.dot(d);
    if t <= 0.0 {
        w.norm_squared()
    } else {
        (w.norm_squared() - t * t).max(0.0)
    }
}

/// The truth point the torch aims at: the first place along the ray (from the torch) where it
/// passes the truth curve, as (segment start, fraction, squared distance).
///
/// The globally nearest vertex is not enough: near the flanks of an r ≈ R joint the torch axis
/// runs across the joint and passes close to the opposite flank too. So among the vertices
/// within 1 mm of the best distance, the one nearest the torch along the ray is taken, then
/// descended along the curve to its local minimum and refined on the adjacent segments.
fn nearest_on_curve(truth: &Polyline, o: &Point3<f64>, d: &Vector3<f64>) -> (usize, f64, f64) {
    let pts = &truth.points;
    let m = pts.len();
    let dist: Vec<f64> = pts.iter().map(|p| ray_dist2(o, d, p)).collect();
    let best = dist.iter().cloned().fold(f64::INFINITY, f64::min);
    let reach = (best.sqrt() + 1.0).powi(2);
    let mut k = (0..m)
        .filter(|&i| dist[i] <= reach)
        .min_by(|&a, &b| (pts[a] - o).dot(d).total_cmp(&(pts[b] - o).dot(d)))
        .unwrap_or(0);
    let step = |i: usize, forward: bool| -> Option<usize> {
        match (forward, truth.closed) {
            (true, _) if i + 1 < m => Some(i + 1),
            (true, true) => Some(0),
            (false, _) if i > 0 => Some(i - 1),
            (false, true) => Some(m - 1),
            _ => None,
        }
    };
    for _ in 0..m {
        let next = [step(k, true), step(k, false)]
            .into_iter()
            .flatten()
            .find(|&j| dist[j] < dist[k]);
        match next {
            Some(j) => k = j,
            None => break,
        }
    }
    let best = dist[k];
    let mut out = (k, 0.0, best);
    let segs = if truth.closed { m } else { m - 1 };
    let before = if k > 0 {
        Some(k - 1)
    } else {
        truth.closed.then_some(m - 1)
    };
    for seg in [before, (k < segs).then_some(k)].into_iter().flatten() {
        let (a, b) = (pts[seg], pts[(seg + 1) % m]);
        let e = b - a;
        // Minimise the distance from the ray's line over the segment (closed form), then
        // measure it against the ray itself.
        let pe = e - d * d.dot(&e);
        let w = a - o;
        let pw = w - d * d.dot(&w);
        let den = pe.norm_squared();
        let s = if den > 0.0 {
            (-pw.dot(&pe) / den).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let v = ray_dist2(o, d, &(a + e * s));
        if v < out.2 {
            out = (seg, s, v);
        }
    }
    if out.1 >= 1.0 {
        // the end of a segment is the next vertex
        out = ((out.0 + 1) % m, 0.0, out.2);
    }
    out
}
