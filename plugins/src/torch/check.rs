//! Pose checks against ground truth (the torch targets of issue 4): handedness, the torch
//! axis against the true bisector of the analytic surface normals, and smoothness.
//!
//! **Smoothness against the geometry.** The raw rotation between neighbouring poses cannot be
//! held to a fixed limit: the exact torch frame itself turns by ≈ 57.3°/ρ per mm on a seam
//! of curvature radius ρ (5° per mm on an r = 11.5 mm branch, more at a lateral's tight
//! ends). So each pose is also compared with the *true frame* at its truth point, built from
//! the truth curve's tangent and analytic normals exactly as [`super::torch_poses`] builds a
//! pose (X = tangent orthogonalised against the bisector, Z = −bisector, Y = Z × X), and the
//! report gives, per neighbouring pair, the raw jump minus the true frames' jump at the same
//! two places (the *excess jump*, what the pipeline adds to what the geometry requires), and
//! the change of the pose error `T⁻¹R` between neighbours (≥ |excess|; it also sees a wobble
//! that turns about another axis by the right amount). A constant work / travel tilt `C`
//! (`R = T·C`) changes neither: `(TᵢC)⁻¹TⱼC` is a conjugate of `Tᵢ⁻¹Tⱼ`.

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, UnitQuaternion, Vector3};
use rayon::prelude::*;
use seamflow_core::value::{Metrics, Polyline, Trajectory};
use serde::Serialize;

use super::TorchError;
use super::frame::{max_jump, pair_count, pair_jumps, rotation_angle};
use seamflow_core::value::attributes::{SEGMENT, segment_ranges};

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
    /// Largest angle between a pose's X axis and the true frame's (the truth tangent
    /// orthogonalised against the true bisector), deg. Includes a travel angle by design.
    pub max_tangent_error_deg: f64,
    pub mean_tangent_error_deg: f64,
    /// Largest rotation between a pose and its true frame (deg): Z and X errors together.
    pub max_frame_error_deg: f64,
    /// Largest rotation between the true frames of neighbouring poses (deg): what the
    /// geometry itself requires.
    pub max_true_jump_deg: f64,
    /// Largest (raw jump − true frames' jump) over neighbouring pairs (deg): the turning the
    /// pipeline adds to the geometry's. ~0 for an exact trajectory; a flip or wobble shows.
    pub max_excess_jump_deg: f64,
    /// The pair `(i, i + 1 mod n)` of that excess.
    pub max_excess_jump_at: usize,
    /// Largest change of the pose error `T⁻¹R` between neighbouring poses (deg); bounds the
    /// excess jump from above.
    pub max_error_change_deg: f64,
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
        m.insert("max_tangent_error_deg", self.max_tangent_error_deg, "deg");
        m.insert("mean_tangent_error_deg", self.mean_tangent_error_deg, "deg");
        m.insert("max_frame_error_deg", self.max_frame_error_deg, "deg");
        m.insert("max_true_jump_deg", self.max_true_jump_deg, "deg");
        m.insert("max_excess_jump_deg", self.max_excess_jump_deg, "deg");
        m.insert("max_excess_jump_at", self.max_excess_jump_at as f64, "");
        m.insert("max_error_change_deg", self.max_error_change_deg, "deg");
        m.insert("max_axis_distance_mm", self.max_axis_distance_mm, "mm");
        m
    }

    /// The figures as text, with units (what `seamflow eval --trajectory` prints).
    pub fn summary(&self) -> String {
        format!(
            "Torch poses vs. ground truth: {} poses\n\
             Z vs. true bisector: max {:.3} deg, mean {:.3} deg\n\
             X vs. true tangent: max {:.3} deg, mean {:.3} deg; whole frame: max {:.3} deg\n\
             Neighbour jump: max {:.3} deg raw, true frames max {:.3} deg; excess over the \
             true frames max {:.3} deg (poses {}-{}); error change max {:.3} deg\n\
             |det R - 1| max {:.1e}; torch axis to seam max {:.3} mm\n",
            self.poses,
            self.max_bisector_error_deg,
            self.mean_bisector_error_deg,
            self.max_tangent_error_deg,
            self.mean_tangent_error_deg,
            self.max_frame_error_deg,
            self.max_jump_deg,
            self.max_true_jump_deg,
            self.max_excess_jump_deg,
            self.max_excess_jump_at,
            (self.max_excess_jump_at + 1) % self.poses.max(1),
            self.max_error_change_deg,
            self.max_det_error,
            self.max_axis_distance_mm,
        )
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
    let (Some(n1), Some(n2)) = (truth.n1(), truth.n2()) else {
        return Err(TorchError::Path(
            "the truth curve carries no normals n1 / n2 (n1x..n2z columns)".into(),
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
    let tangents = truth_tangents(truth)?;
    let per_pose: Vec<Matched> = traj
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
            let bisector = (a + b).normalize();
            let inward = -bisector;
            let err = d.cross(&inward).norm().atan2(d.dot(&inward)).to_degrees();
            let tangent = (tangents[seg] * (1.0 - s) + tangents[j] * s).normalize();
            Matched {
                det_error: (det - 1.0).abs(),
                z_error_deg: err,
                axis_distance: dist2.sqrt(),
                at: seg,
                bisector,
                tangent,
                x: (pose.rotation * Vector3::x()).normalize(),
            }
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
    // The travel direction along the truth, from all poses (a single flipped pose must not
    // turn its own true frame round with it).
    let travel: f64 = per_pose.iter().map(|p| p.x.dot(&p.tangent)).sum();
    let sign = if travel < 0.0 { -1.0 } else { 1.0 };
    let truth_frames: Vec<UnitQuaternion<f64>> = per_pose
        .iter()
        .map(|p| true_frame(&p.bisector, &(p.tangent * sign), p.at))
        .collect::<Result<_, _>>()?;
    let x_err: Vec<f64> = per_pose
        .iter()
        .zip(&truth_frames)
        .map(|(p, t)| {
            let tx = t * Vector3::x();
            p.x.cross(&tx).norm().atan2(p.x.dot(&tx)).to_degrees()
        })
        .collect();
    let errors: Vec<UnitQuaternion<f64>> = traj
        .poses
        .iter()
        .zip(&truth_frames)
        .map(|(p, t)| t.inverse() * unit(&p.rotation))
        .collect();
    let pairs = pair_count(n, traj.closed);
    // neighbours in different segments (an omitted gap between them) are no pair
    let gap = match traj.attrs.scalars(SEGMENT) {
        Some(v) if v.len() == n => {
            segment_ranges(v).map_err(TorchError::Path)?;
            Some(
                (0..pairs)
                    .map(|i| v[i] != v[(i + 1) % n])
                    .collect::<Vec<bool>>(),
            )
        }
        Some(v) => {
            return Err(TorchError::Path(format!(
                "{} segment values for {n} poses",
                v.len()
            )));
        }
        None => None,
    };
    let (mut true_jump, mut excess, mut excess_at, mut change) =
        (0.0f64, f64::NEG_INFINITY, 0usize, 0.0f64);
    for i in 0..pairs {
        if gap.as_ref().is_some_and(|g| g[i]) {
            continue;
        }
        let k = (i + 1) % n;
        let raw = rotation_angle(
            &unit(&traj.poses[i].rotation),
            &unit(&traj.poses[k].rotation),
        );
        let tj = rotation_angle(&truth_frames[i], &truth_frames[k]);
        true_jump = nan_max(true_jump, tj);
        let e = raw - tj;
        if e > excess || e.is_nan() {
            (excess, excess_at) = (e, i);
        }
        change = nan_max(change, rotation_angle(&errors[i], &errors[k]));
    }
    if excess == f64::NEG_INFINITY {
        excess = 0.0;
    }
    let jump = match &gap {
        None => max_jump(&traj.poses, traj.closed).0,
        Some(g) => pair_jumps(&traj.poses, traj.closed)
            .into_iter()
            .zip(g)
            .filter(|(_, cut)| !**cut)
            .fold(0.0f64, |a, (j, _)| a.max(j)),
    };
    Ok(PoseReport {
        poses: n,
        max_det_error: per_pose.iter().map(|p| p.det_error).fold(0.0, nan_max),
        max_bisector_error_deg: per_pose.iter().map(|p| p.z_error_deg).fold(0.0, nan_max),
        mean_bisector_error_deg: per_pose.iter().map(|p| p.z_error_deg).sum::<f64>() / n as f64,
        max_jump_deg: jump.to_degrees(),
        max_tangent_error_deg: x_err.iter().copied().fold(0.0, nan_max),
        mean_tangent_error_deg: x_err.iter().sum::<f64>() / n as f64,
        max_frame_error_deg: errors
            .iter()
            .map(|e| rotation_angle(&UnitQuaternion::identity(), e))
            .fold(0.0, nan_max)
            .to_degrees(),
        max_true_jump_deg: true_jump.to_degrees(),
        max_excess_jump_deg: excess.to_degrees(),
        max_excess_jump_at: excess_at,
        max_error_change_deg: change.to_degrees(),
        max_axis_distance_mm: per_pose.iter().map(|p| p.axis_distance).fold(0.0, nan_max),
    })
}

/// What one pose met on the truth curve.
struct Matched {
    det_error: f64,
    z_error_deg: f64,
    axis_distance: f64,
    /// The truth segment (for messages).
    at: usize,
    /// True outward bisector and unit tangent (the truth's own order) there.
    bisector: Vector3<f64>,
    tangent: Vector3<f64>,
    /// The pose's X axis.
    x: Vector3<f64>,
}

/// The quaternion renormalised: the angles compare orientations, whatever |q| a file had
/// (|q| ≠ 1 is reported as the det error).
fn unit(q: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::from_quaternion(q.into_inner())
}

/// The torch frame [`super::torch_poses`] builds from this bisector and travel tangent.
fn true_frame(
    bisector: &Vector3<f64>,
    tangent: &Vector3<f64>,
    at: usize,
) -> Result<UnitQuaternion<f64>, TorchError> {
    let x = tangent - bisector * tangent.dot(bisector);
    let len = x.norm();
    if len.is_nan() || len <= 1e-9 {
        return Err(TorchError::Geometry(format!(
            "at truth segment {at} the truth curve runs along its normals' bisector: no true \
             frame"
        )));
    }
    let x = x / len;
    let z = -bisector;
    let y = z.cross(&x);
    Ok(UnitQuaternion::from_rotation_matrix(
        &Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z])),
    ))
}

/// Unit tangents at the truth's vertices, in its own order: central differences (exact on a
/// circle; the truth is dense), one-sided at the ends of an open curve.
fn truth_tangents(truth: &Polyline) -> Result<Vec<Vector3<f64>>, TorchError> {
    let pts = &truth.points;
    let m = pts.len();
    (0..m)
        .map(|i| {
            let prev = if i > 0 {
                i - 1
            } else if truth.closed {
                m - 1
            } else {
                i
            };
            let next = if i + 1 < m {
                i + 1
            } else if truth.closed {
                0
            } else {
                i
            };
            let (a, b) = (pts[prev], pts[next]);
            let (um, up) = (pts[i] - a, b - pts[i]);
            let (hm, hp) = (um.norm(), up.norm());
            let t = match (hm > 0.0, hp > 0.0) {
                (true, true) => up * (hm / hp) + um * (hp / hm),
                (true, false) => um,
                (false, true) => up,
                (false, false) => Vector3::zeros(),
            };
            let len = t.norm();
            if len > 0.0 && len.is_finite() {
                Ok(t / len)
            } else {
                Err(TorchError::Path(format!(
                    "truth point {i} coincides with its neighbours: no tangent"
                )))
            }
        })
        .collect()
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
