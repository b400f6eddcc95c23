//! Torch poses from a path with surface normals: paper eqs. (9)–(10) as corrected in
//! METHOD.md §7 (Gram–Schmidt, right-handed frame), with welding angles, stand-off, a travel
//! direction around the branch and continuity checks.
//!
//! **Tangent.** `X_s` is the direction to the next path point in the paper. A forward
//! difference is the chord direction, which lags the true tangent by half the turning angle of
//! one step (≈ 1° at 1 mm steps on a 30 mm branch); the three-point central difference
//! `t ∝ h₋·u₊ + h₊·u₋` (u± the unit chords to the next / from the previous point, h± their
//! lengths; second-order accurate also for uneven spacing) is exact on a circle and O(h²)
//! elsewhere. The ends of an open path use the one-sided chord.
//!
//! **Tangent window.** A path through noisy key points (the paper's interpolating spline)
//! wobbles laterally with an amplitude `a` of a fraction of a millimetre over the key-point
//! spacing `λ`; a 1 mm difference turns that into a tangent error of ≈ `2πa/λ`, and since X is
//! the tangent orthogonalised against Z, the torch spins about its own axis by as much from
//! pose to pose. With `tangent_window_mm = w > 0` the tangent is the chord between the path
//! points `w/2` before and after (by arc length, linear along the polyline): a wobble of
//! wavelength `λ` is damped by `|sin(πw/λ)|/(πw/λ)` (gone at `w = λ`), while on a circle the
//! symmetric chord is still exactly parallel to the tangent, and elsewhere its error is
//! `O(w²)` in the change of curvature (the synthetic joints: see `TorchPoses`' doc). Near the
//! ends of an open path the window shrinks symmetrically to fit.
//!
//! **Bisector.** `Z_s = (n1 + n2)/|n1 + n2|` with unit normals. It is well conditioned
//! whenever the normals are not nearly opposite: at a near-tangent flank (r → R, n1 ≈ n2) it
//! is simply n1 ≈ n2. Where the normals are more than `max_normal_angle_deg` apart (a fin-like
//! corner, or a sign error upstream) `|n1 + n2| → 0` amplifies normal noise without bound; such
//! bisectors are replaced by the arc-length blend of the nearest well-conditioned ones (cyclic
//! on a closed path).
//!
//! **Continuity.** Frames follow the path's (single) travel direction and the continuous
//! bisector, so they cannot flip; consecutive normals whose directions disagree by more than
//! 90° are refused (inconsistent orientation upstream), and the stats report the largest
//! rotation between neighbouring poses, including the closing pair of a loop. Quaternion signs
//! are chosen continuous along the path (`q_i · q_{i−1} ≥ 0`, the first with `w ≥ 0`).
//!
//! **Segments.** A path cut to its observed stretches (attribute `segment`, from
//! `ResampleArcLength(unobserved: "omit")`) is several open paths in one: each segment gets
//! its poses as if it were alone (tangents, windows, bisector blends, normal-consistency and
//! jump checks stop at its ends: nothing is assumed across a gap nobody measured), all with
//! the one travel direction decided from the whole path (ccw / cw: the turn about the branch
//! summed over the segments). Reversing reverses the segments' order too, and the poses'
//! `segment` is renumbered 0, 1, 2 ... in the output order.

use std::ops::Range;

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use seamflow_core::value::attributes::{SEGMENT, segment_ranges};
use seamflow_core::value::{Attribute, Polyline, Trajectory};

use super::TorchError;
use crate::stats::median_mean;

/// Travel direction of the poses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// Counter-clockwise about the branch axis pointing away from the main pipe (right-hand
    /// rule: seen from the branch's free end looking down at the main pipe, anticlockwise).
    Ccw,
    /// Clockwise, the opposite.
    Cw,
    /// The path's own order.
    AsIs,
    /// The path's order reversed (a closed path keeps its first point).
    Reverse,
    /// `Ccw` for a closed path (a loop about a branch), `AsIs` for an open one (a plate
    /// joint's line has no branch axis to wind about): for graphs that fit either
    /// (`graphs/auto.ron`).
    Auto,
}

impl Direction {
    pub const NAMES: [&'static str; 5] = ["ccw", "cw", "as_is", "reverse", "auto"];

    pub fn parse(s: &str) -> Result<Self, String> {
        match s {
            "ccw" => Ok(Direction::Ccw),
            "cw" => Ok(Direction::Cw),
            "as_is" => Ok(Direction::AsIs),
            "reverse" => Ok(Direction::Reverse),
            "auto" => Ok(Direction::Auto),
            other => Err(format!(
                "direction must be one of \"ccw\", \"cw\", \"as_is\", \"reverse\", \"auto\" \
                 (got {other:?})"
            )),
        }
    }
}

/// How to turn path points into torch poses.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseOptions {
    /// Work angle (deg): rotation about `X_g` in the plane across the seam, from the
    /// bisector. Positive aims the torch more at the **main** pipe: the torch axis turns from
    /// `−bisector` toward `−n1` and equals `−n1` at half the angle between the normals;
    /// negative aims it at the branch. Independent of the travel direction.
    pub work_angle_deg: f64,
    /// Travel angle (deg): rotation about the (work-tilted) `Y_g`. Positive = push / lead:
    /// the torch axis leans forward, `Z · X_g = sin(travel)`; negative = drag / lag.
    pub travel_angle_deg: f64,
    /// Stand-off (mm): the pose's origin (the TCP) sits at `p − standoff · Z`, on the torch
    /// axis (after the angles), so the axis still passes through the seam point `p`.
    pub standoff_mm: f64,
    pub direction: Direction,
    /// Normals further apart than this (deg) give no usable bisector: it is interpolated.
    pub max_normal_angle_deg: f64,
    /// Arc length (mm) of the chord that gives the travel direction (module doc); 0 = the
    /// three-point central difference.
    pub tangent_window_mm: f64,
}

impl Default for PoseOptions {
    fn default() -> Self {
        Self {
            work_angle_deg: 0.0,
            travel_angle_deg: 0.0,
            standoff_mm: 0.0,
            direction: Direction::Ccw,
            max_normal_angle_deg: 160.0,
            tangent_window_mm: DEFAULT_TANGENT_WINDOW_MM,
        }
    }
}

/// The default [`PoseOptions::tangent_window_mm`] (and `TorchPoses`' `tangent_window`).
pub const DEFAULT_TANGENT_WINDOW_MM: f64 = 5.0;

impl PoseOptions {
    /// Range checks; the message names the parameter as the stage spells it.
    pub fn check(&self) -> Result<(), TorchError> {
        let angle = |name: &str, v: f64| {
            if v.is_finite() && v.abs() < 90.0 {
                Ok(())
            } else {
                Err(TorchError::Param(format!(
                    "{name} must be strictly between -90 and 90 deg (got {v})"
                )))
            }
        };
        angle("work_angle", self.work_angle_deg)?;
        angle("travel_angle", self.travel_angle_deg)?;
        if !(self.standoff_mm.is_finite() && self.standoff_mm >= 0.0) {
            return Err(TorchError::Param(format!(
                "standoff must be >= 0 mm (got {}); a negative stand-off would put the TCP \
                 inside the material",
                self.standoff_mm
            )));
        }
        let w = self.tangent_window_mm;
        if !(w.is_finite() && w >= 0.0) {
            return Err(TorchError::Param(format!(
                "tangent_window must be >= 0 mm (got {w}; 0 = central difference)"
            )));
        }
        let m = self.max_normal_angle_deg;
        if !(m.is_finite() && m > 90.0 && m <= 180.0) {
            return Err(TorchError::Param(format!(
                "max_normal_angle must be in (90, 180] deg (got {m})"
            )));
        }
        Ok(())
    }
}

/// What the construction measured.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseStats {
    pub poses: usize,
    /// Largest rotation between neighbouring poses (deg), the closing pair included.
    pub max_jump_deg: f64,
    /// The pair `(i, i + 1 mod n)` of that jump.
    pub max_jump_at: usize,
    /// Largest jump in excess of the local turn rate (deg; [`max_excess_jump`]) and its pair.
    pub max_excess_jump_deg: f64,
    pub max_excess_jump_at: usize,
    /// det of every rotation matrix as built (before conversion to a quaternion).
    pub min_det: f64,
    pub max_det: f64,
    /// Largest entry of `R(q) − R_built` (the quaternion represents the built frame).
    pub max_conversion_error: f64,
    /// Bisectors replaced by interpolation (normals nearly opposite).
    pub interpolated_bisectors: usize,
    /// Largest angle between the path tangent and the plane ⊥ to the bisector (deg): what
    /// Gram–Schmidt removed. Large values mean the normals disagree with the path.
    pub max_tangent_tilt_deg: f64,
    /// Poses where the main pipe lies on the other side than along the rest of the path.
    pub side_mismatches: usize,
    /// Whether the path's order was reversed.
    pub reversed: bool,
    /// Signed angle swept about the branch axis in the output order (deg), for ccw / cw.
    pub winding_deg: Option<f64>,
}

/// Poses, where they came from, and the stats.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseResult {
    pub trajectory: Trajectory,
    /// For each pose, the index of its path point in the input.
    pub order: Vec<usize>,
    pub stats: PoseStats,
}

/// Torch poses along `path` (see the module doc and [`super`] for the frames).
pub fn torch_poses(path: &Polyline, opts: &PoseOptions) -> Result<PoseResult, TorchError> {
    opts.check()?;
    // "auto": about the branch for a loop, the path's own order for a line (or segments)
    let resolved;
    let opts = if opts.direction == Direction::Auto {
        resolved = PoseOptions {
            direction: if path.closed {
                Direction::Ccw
            } else {
                Direction::AsIs
            },
            ..opts.clone()
        };
        &resolved
    } else {
        opts
    };
    if let Some(v) = path.attrs.scalars(SEGMENT) {
        let ranges = segment_ranges(v).map_err(TorchError::Path)?;
        if ranges.len() > 1 {
            return segmented_poses(path, &ranges, opts);
        }
    }
    single_path(path, opts, None)
}

/// [`torch_poses`] of one path; `reversed` given when a caller has decided the direction.
fn single_path(
    path: &Polyline,
    opts: &PoseOptions,
    reversed: Option<bool>,
) -> Result<PoseResult, TorchError> {
    let (n1, n2) = unit_normals(path)?;
    let n = path.points.len();
    let closed = path.closed;

    let mut winding = None;
    let reversed = match (reversed, opts.direction) {
        (Some(r), _) => r,
        (None, Direction::AsIs | Direction::Auto) => false,
        (None, Direction::Reverse) => true,
        (None, Direction::Ccw | Direction::Cw) => {
            let w = winding_about_branch(&n1, &n2, closed, std::slice::from_ref(&(0..n)))?;
            winding = Some(w);
            (w < 0.0) == (opts.direction == Direction::Ccw)
        }
    };
    let order: Vec<usize> = match (reversed, closed) {
        (false, _) => (0..n).collect(),
        (true, false) => (0..n).rev().collect(),
        (true, true) => std::iter::once(0).chain((1..n).rev()).collect(),
    };
    let pts: Vec<Point3<f64>> = order.iter().map(|&i| path.points[i]).collect();
    let n1: Vec<Vector3<f64>> = order.iter().map(|&i| n1[i]).collect();
    let n2: Vec<Vector3<f64>> = order.iter().map(|&i| n2[i]).collect();

    let mut tangents = tangents(&pts, closed, &order)?;
    if opts.tangent_window_mm > 0.0 {
        window_tangents(&pts, closed, &order, opts.tangent_window_mm, &mut tangents)?;
    }
    let (bisectors, interpolated) = bisectors(&pts, &n1, &n2, closed, &order, opts)?;

    // Seam frame → torch frame (eqs. 9–10 corrected).
    let mut axes = Vec::with_capacity(n);
    let mut max_tilt: f64 = 0.0;
    for i in 0..n {
        let z = bisectors[i];
        let t = tangents[i];
        max_tilt = max_tilt.max(t.dot(&z).abs().min(1.0).asin());
        let x = t - z * t.dot(&z);
        let norm = x.norm();
        if norm.is_nan() || norm < 1e-6 {
            return Err(TorchError::Geometry(format!(
                "at path point {} the path runs along the normals' bisector: no travel \
                 direction across it (are n1/n2 the surface normals at the seam?)",
                order[i]
            )));
        }
        let xg = x / norm;
        let zg = -z;
        let yg = zg.cross(&xg);
        axes.push((xg, yg, zg));
    }

    // Which side of the seam the main pipe is on, as Y_g sees it: constant along a loop
    // traversed one way, so it is taken from the whole path (robust where n1 ≈ n2).
    let side_sum: f64 = (0..n).map(|i| (n2[i] - n1[i]).dot(&axes[i].1)).sum();
    let sigma = if side_sum < 0.0 { -1.0 } else { 1.0 };
    if opts.work_angle_deg != 0.0 && side_sum.abs() < 1e-6 * n as f64 {
        return Err(TorchError::Geometry(
            "n1 and n2 coincide along the whole path, so the main pipe's side is undefined \
             and work_angle cannot be applied (set work_angle = 0)"
                .into(),
        ));
    }
    let side_mismatches = (0..n)
        .filter(|&i| sigma * (n2[i] - n1[i]).dot(&axes[i].1) < -0.05)
        .count();

    let tilt =
        Rotation3::from_axis_angle(
            &Vector3::x_axis(),
            -sigma * opts.work_angle_deg.to_radians(),
        ) * Rotation3::from_axis_angle(&Vector3::y_axis(), opts.travel_angle_deg.to_radians());
    let mut poses = Vec::with_capacity(n);
    let (mut min_det, mut max_det, mut conv): (f64, f64, f64) =
        (f64::INFINITY, f64::NEG_INFINITY, 0.0);
    let mut prev: Option<UnitQuaternion<f64>> = None;
    for i in 0..n {
        let (x, y, z) = axes[i];
        let m = Matrix3::from_columns(&[x, y, z]) * tilt.matrix();
        let det = m.determinant();
        min_det = min_det.min(det);
        max_det = max_det.max(det);
        let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m));
        conv = conv.max((q.to_rotation_matrix().matrix() - m).amax());
        let q = continuous_sign(q, prev.as_ref());
        prev = Some(q);
        let origin = pts[i] - m.column(2) * opts.standoff_mm;
        poses.push(Isometry3::from_parts(Translation3::from(origin.coords), q));
    }
    let jumps = pair_jumps(&poses, closed);
    let (max_excess, max_excess_at) = max_excess_jump(&jumps, closed);
    let (max_jump, max_jump_at) = largest(jumps);
    // per-point flags and scalars (`observed`, ...) follow their points to the poses
    path.attrs
        .check(path.points.len(), "path point")
        .map_err(TorchError::Path)?;
    let mut trajectory = Trajectory::new(poses, closed);
    for (name, a) in path.attrs.iter() {
        if let Attribute::Scalar(v) = a {
            trajectory
                .attrs
                .set_scalars(name, order.iter().map(|&i| v[i]).collect());
        }
    }
    Ok(PoseResult {
        trajectory,
        order,
        stats: PoseStats {
            poses: n,
            max_jump_deg: max_jump.to_degrees(),
            max_jump_at,
            max_excess_jump_deg: max_excess.to_degrees(),
            max_excess_jump_at: max_excess_at,
            min_det,
            max_det,
            max_conversion_error: conv,
            interpolated_bisectors: interpolated,
            max_tangent_tilt_deg: max_tilt.to_degrees(),
            side_mismatches,
            reversed,
            winding_deg: winding.map(|w| if reversed { -w } else { w }.to_degrees()),
        },
    })
}

/// [`torch_poses`] of a path of several segments (module doc): each segment's poses on their
/// own, in one travel direction, concatenated; stats over all (jump indices are pose indices).
fn segmented_poses(
    path: &Polyline,
    ranges: &[Range<usize>],
    opts: &PoseOptions,
) -> Result<PoseResult, TorchError> {
    let n = path.points.len();
    if path.closed {
        return Err(TorchError::Path(format!(
            "a closed path is one piece, but this one has {} segments (attribute `{SEGMENT}`)",
            ranges.len()
        )));
    }
    path.attrs
        .check(n, "path point")
        .map_err(TorchError::Path)?;
    let in_segment = |k: usize, r: &Range<usize>, e: TorchError| {
        let what = format!("segment {k} (path points {}-{})", r.start, r.end - 1);
        match e {
            TorchError::Path(m) => TorchError::Path(format!("{what}: {m}")),
            TorchError::Geometry(m) => TorchError::Geometry(format!("{what}: {m}")),
            other => other,
        }
    };
    let parts: Vec<Polyline> = ranges
        .iter()
        .map(|r| {
            let idx: Vec<usize> = r.clone().collect();
            let mut p = Polyline::new(path.points[r.clone()].to_vec(), false);
            p.attrs = path.attrs.select(&idx);
            p
        })
        .collect();
    let mut winding = None;
    let reversed = match opts.direction {
        Direction::AsIs | Direction::Auto => false,
        Direction::Reverse => true,
        Direction::Ccw | Direction::Cw => {
            let (mut n1, mut n2) = (Vec::with_capacity(n), Vec::with_capacity(n));
            for (k, (p, r)) in parts.iter().zip(ranges).enumerate() {
                let (a, b) = unit_normals(p).map_err(|e| in_segment(k, r, e))?;
                n1.extend(a);
                n2.extend(b);
            }
            let w = winding_about_branch(&n1, &n2, false, ranges)?;
            winding = Some(w);
            (w < 0.0) == (opts.direction == Direction::Ccw)
        }
    };
    let mut seq: Vec<usize> = (0..parts.len()).collect();
    if reversed {
        seq.reverse();
    }
    let mut poses = Vec::with_capacity(n);
    let mut order = Vec::with_capacity(n);
    let mut scalars: Vec<(String, Vec<f64>)> = Vec::new();
    let mut segment = Vec::with_capacity(n);
    let mut stats = PoseStats {
        poses: n,
        max_jump_deg: 0.0,
        max_jump_at: 0,
        max_excess_jump_deg: 0.0,
        max_excess_jump_at: 0,
        min_det: f64::INFINITY,
        max_det: f64::NEG_INFINITY,
        max_conversion_error: 0.0,
        interpolated_bisectors: 0,
        max_tangent_tilt_deg: 0.0,
        side_mismatches: 0,
        reversed,
        winding_deg: winding.map(|w| if reversed { -w } else { w }.to_degrees()),
    };
    for (out_k, &k) in seq.iter().enumerate() {
        let r = &ranges[k];
        let one = single_path(&parts[k], opts, Some(reversed)).map_err(|e| in_segment(k, r, e))?;
        let offset = poses.len();
        let s = &one.stats;
        if s.max_jump_deg > stats.max_jump_deg {
            (stats.max_jump_deg, stats.max_jump_at) = (s.max_jump_deg, offset + s.max_jump_at);
        }
        if s.max_excess_jump_deg > stats.max_excess_jump_deg {
            stats.max_excess_jump_deg = s.max_excess_jump_deg;
            stats.max_excess_jump_at = offset + s.max_excess_jump_at;
        }
        stats.min_det = stats.min_det.min(s.min_det);
        stats.max_det = stats.max_det.max(s.max_det);
        stats.max_conversion_error = stats.max_conversion_error.max(s.max_conversion_error);
        stats.interpolated_bisectors += s.interpolated_bisectors;
        stats.max_tangent_tilt_deg = stats.max_tangent_tilt_deg.max(s.max_tangent_tilt_deg);
        stats.side_mismatches += s.side_mismatches;
        poses.extend(one.trajectory.poses);
        order.extend(one.order.iter().map(|&i| r.start + i));
        segment.extend(std::iter::repeat_n(out_k as f64, r.len()));
        for (name, a) in one.trajectory.attrs.iter() {
            if let (Attribute::Scalar(v), false) = (a, name == SEGMENT) {
                match scalars.iter_mut().find(|(m, _)| m == name) {
                    Some((_, all)) => all.extend_from_slice(v),
                    None => scalars.push((name.to_string(), v.clone())),
                }
            }
        }
    }
    let mut trajectory = Trajectory::new(poses, false);
    for (name, v) in scalars {
        trajectory.attrs.set_scalars(&name, v);
    }
    trajectory.attrs.set_scalars(SEGMENT, segment);
    Ok(PoseResult {
        trajectory,
        order,
        stats,
    })
}

/// The rotation angle between two orientations (rad), accurate near zero.
pub fn rotation_angle(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
    let rel = a.inverse() * b;
    2.0 * rel.imag().norm().atan2(rel.w.abs())
}

/// The neighbouring pairs `(i, i + 1 mod n)` of `n` poses: the closing pair counts on a loop
/// of more than two.
pub fn pair_count(n: usize, closed: bool) -> usize {
    if closed && n > 2 {
        n
    } else {
        n.saturating_sub(1)
    }
}

/// The rotation of each neighbouring pair (rad), in pair order.
pub fn pair_jumps(poses: &[Isometry3<f64>], closed: bool) -> Vec<f64> {
    let n = poses.len();
    (0..pair_count(n, closed))
        .map(|i| rotation_angle(&poses[i].rotation, &poses[(i + 1) % n].rotation))
        .collect()
}

/// The largest of `jumps` and its index (the first pose of the pair); (0, 0) when empty.
fn largest(jumps: impl IntoIterator<Item = f64>) -> (f64, usize) {
    jumps.into_iter().enumerate().fold(
        (0.0, 0),
        |best, (i, j)| if j > best.0 { (j, i) } else { best },
    )
}

/// The largest rotation between neighbouring poses (rad) and the index of its first pose.
pub fn max_jump(poses: &[Isometry3<f64>], closed: bool) -> (f64, usize) {
    largest(pair_jumps(poses, closed))
}

/// Neighbouring pairs on each side that set the local turn rate in [`max_excess_jump`].
pub const EXCESS_WINDOW: usize = 4;

/// The largest of the pair rotations `jumps` ([`pair_jumps`]; a loop's when `closed`) in
/// excess of the local turn rate: each minus the median of the [`EXCESS_WINDOW`] pairs on
/// either side (rad), and the index of its first pose. A frame that turns steadily is geometry
/// (on a branch of radius r it turns by about 57.3°/r per mm: 5° per 1 mm pose at r = 11 mm);
/// a pose that turns more than its neighbours is a glitch of the path or the bisector. With
/// fewer than three pairs the excess is the rotation itself.
pub fn max_excess_jump(jumps: &[f64], closed: bool) -> (f64, usize) {
    largest(excess_jumps(jumps, closed))
}

/// Each of the pair rotations `jumps` in excess of the local turn rate (rad, ≥ 0), as in
/// [`max_excess_jump`]: what a report plots along the path.
pub fn excess_jumps(jumps: &[f64], closed: bool) -> Vec<f64> {
    let pairs = jumps.len();
    let wrap = closed && pairs > 2;
    let mut around = Vec::with_capacity(2 * EXCESS_WINDOW);
    jumps
        .iter()
        .enumerate()
        .map(|(i, &j)| {
            around.clear();
            for d in 1..=EXCESS_WINDOW.min(pairs / 2) {
                for k in [i as isize - d as isize, (i + d) as isize] {
                    if wrap {
                        around.push(jumps[k.rem_euclid(pairs as isize) as usize]);
                    } else if (0..pairs as isize).contains(&k) {
                        around.push(jumps[k as usize]);
                    }
                }
            }
            (j - median_mean(&mut around).unwrap_or(0.0)).max(0.0)
        })
        .collect()
}

/// `q` or `−q` (the same rotation), whichever is nearer `prev` (or has `w ≥ 0`).
pub fn continuous_sign(
    q: UnitQuaternion<f64>,
    prev: Option<&UnitQuaternion<f64>>,
) -> UnitQuaternion<f64> {
    let flip = match prev {
        Some(p) => q.coords.dot(&p.coords) < 0.0,
        None => q.w < 0.0,
    };
    if flip {
        UnitQuaternion::new_unchecked(-q.into_inner())
    } else {
        q
    }
}

/// One unit normal per path point.
type Normals = Vec<Vector3<f64>>;

/// Unit normals of the path, after checking presence, lengths, finiteness and consistency.
fn unit_normals(path: &Polyline) -> Result<(Normals, Normals), TorchError> {
    let n = path.points.len();
    let need = if path.closed { 3 } else { 2 };
    if n < need {
        return Err(TorchError::Path(format!(
            "{} path needs at least {need} points, got {n}",
            if path.closed { "a closed" } else { "an open" }
        )));
    }
    let (Some(m), Some(b)) = (path.n1(), path.n2()) else {
        let missing = match (path.n1(), path.n2()) {
            (None, None) => "attributes n1 and n2",
            (None, Some(_)) => "attribute n1",
            _ => "attribute n2",
        };
        return Err(TorchError::Path(format!(
            "the path carries no {missing}, the outward normals of the joint's two surfaces \
             (main and branch pipe) that orient the torch; hint: connect the key points (with normals, e.g. from \
             SliceKeypoints) to ResampleArcLength's `keypoints` input, so the path points get \
             them"
        )));
    };
    for (name, v) in [("n1", m), ("n2", b)] {
        if v.len() != n {
            return Err(TorchError::Path(format!(
                "{name} has {} entries for {n} path points",
                v.len()
            )));
        }
    }
    if let Some(i) = path
        .points
        .iter()
        .position(|p| !p.coords.iter().all(|c| c.is_finite()))
    {
        return Err(TorchError::Path(format!(
            "path point {i} is not finite ({:?})",
            path.points[i].coords.as_slice()
        )));
    }
    let unit = |name: &str, v: &[Vector3<f64>]| -> Result<Vec<Vector3<f64>>, TorchError> {
        let out: Vec<Vector3<f64>> = v
            .iter()
            .enumerate()
            .map(|(i, x)| {
                let len = x.norm();
                if len.is_finite() && len > 1e-12 {
                    Ok(x / len)
                } else {
                    Err(TorchError::Path(format!(
                        "{name}[{i}] is not a usable normal ({:?})",
                        x.as_slice()
                    )))
                }
            })
            .collect::<Result<_, _>>()?;
        let pairs = if path.closed { n } else { n - 1 };
        for i in 0..pairs {
            let j = (i + 1) % n;
            if out[i].dot(&out[j]) < 0.0 {
                return Err(TorchError::Path(format!(
                    "{name} turns by more than 90° between path points {i} and {j}: the normals \
                     must be oriented consistently (outward from the material)"
                )));
            }
        }
        Ok(out)
    };
    Ok((unit("n1", m)?, unit("n2", b)?))
}

/// Signed angle (rad) the branch normals sweep about the branch axis, the axis pointing away
/// from the main pipe. The branch normals are radial, so the axis is the direction they do not
/// span (smallest eigenvector of `Σ n2 n2ᵀ`); the main-pipe normals along the seam lean toward
/// the branch's free end, which fixes the axis' sign. The sweep is summed within each of the
/// `segments` (index ranges; the closing pair only on a closed path of one), never across a gap.
fn winding_about_branch(
    n1: &[Vector3<f64>],
    n2: &[Vector3<f64>],
    closed: bool,
    segments: &[Range<usize>],
) -> Result<f64, TorchError> {
    let scatter: Matrix3<f64> = n2.iter().map(|v| v * v.transpose()).sum();
    let e = scatter.symmetric_eigen();
    let k = e.eigenvalues.imin();
    let mut axis: Vector3<f64> = e.eigenvectors.column(k).into_owned();
    let lean = axis.dot(&n1.iter().sum::<Vector3<f64>>()) / n1.len() as f64;
    let unclear = "use direction \"as_is\" or \"reverse\" to keep or flip the path's order";
    if lean.abs() < 0.05 {
        return Err(TorchError::Geometry(format!(
            "cannot tell which way the branch axis points (the main-pipe normals do not lean \
             along it); {unclear}"
        )));
    }
    if lean < 0.0 {
        axis = -axis;
    }
    let n = n2.len();
    let flat = |v: &Vector3<f64>| v - axis * v.dot(&axis);
    let turn = |i: usize, j: usize| {
        let (a, b) = (flat(&n2[i]), flat(&n2[j]));
        axis.dot(&a.cross(&b)).atan2(a.dot(&b))
    };
    let swept: f64 = if let [one] = segments {
        let pairs = if closed { n } else { n - 1 };
        debug_assert_eq!(*one, 0..n);
        (0..pairs).map(|i| turn(i, (i + 1) % n)).sum()
    } else {
        segments
            .iter()
            .map(|r| (r.start..r.end - 1).map(|i| turn(i, i + 1)).sum::<f64>())
            .sum()
    };
    if swept.abs() < 5f64.to_radians() {
        return Err(TorchError::Geometry(format!(
            "the path turns only {:.1}° around the branch axis, too little to tell ccw from cw; \
             {unclear}",
            swept.abs().to_degrees()
        )));
    }
    Ok(swept)
}

/// Unit tangents by the three-point central difference (one-sided at open ends).
fn tangents(
    pts: &[Point3<f64>],
    closed: bool,
    order: &[usize],
) -> Result<Vec<Vector3<f64>>, TorchError> {
    let n = pts.len();
    let extent = extent(pts);
    let eps = 1e-9 * extent.max(1e-300);
    let chord = |i: usize, j: usize| -> Result<(Vector3<f64>, f64), TorchError> {
        let d = pts[j] - pts[i];
        let h = d.norm();
        if h > eps {
            Ok((d / h, h))
        } else {
            Err(TorchError::Path(format!(
                "path points {} and {} coincide: no travel direction (resample the path, \
                 e.g. with ResampleArcLength)",
                order[i], order[j]
            )))
        }
    };
    (0..n)
        .map(|i| {
            let prev = if i > 0 {
                Some(i - 1)
            } else {
                closed.then_some(n - 1)
            };
            let next = if i + 1 < n {
                Some(i + 1)
            } else {
                closed.then_some(0)
            };
            let t = match (prev, next) {
                (Some(p), Some(q)) => {
                    let (um, hm) = chord(p, i)?;
                    let (up, hp) = chord(i, q)?;
                    up * hm + um * hp
                }
                (None, Some(q)) => chord(i, q)?.0,
                (Some(p), None) => chord(p, i)?.0,
                (None, None) => unreachable!("a path has at least two points"),
            };
            let len = t.norm();
            if len < 1e-6 * extent.max(1e-300) || len.is_nan() {
                return Err(TorchError::Geometry(format!(
                    "the path turns back on itself at point {}: no travel direction",
                    order[i]
                )));
            }
            Ok(t / len)
        })
        .collect()
}

/// Replace each tangent by the chord between the path points `window/2` before and after it
/// by arc length (module doc). Where the window does not fit (the very ends of an open path)
/// the central / one-sided difference stays. On a closed path the half-window is at most a
/// quarter of the loop.
fn window_tangents(
    pts: &[Point3<f64>],
    closed: bool,
    order: &[usize],
    window: f64,
    tangents: &mut [Vector3<f64>],
) -> Result<(), TorchError> {
    let n = pts.len();
    let mut cum = Vec::with_capacity(n + 1);
    cum.push(0.0);
    for i in 1..n {
        let last = cum[i - 1];
        cum.push(last + (pts[i] - pts[i - 1]).norm());
    }
    if closed {
        cum.push(cum[n - 1] + (pts[0] - pts[n - 1]).norm());
    }
    let total = cum[cum.len() - 1];
    if !(total > 0.0 && total.is_finite()) {
        return Ok(());
    }
    // The point at arc length u (wrapped on a loop, clamped on an open path).
    let at = |u: f64| -> Point3<f64> {
        let u = if closed {
            u.rem_euclid(total)
        } else {
            u.clamp(0.0, total)
        };
        let k = cum.partition_point(|&c| c <= u).clamp(1, cum.len() - 1) - 1;
        let (a, b) = (pts[k], pts[(k + 1) % n]);
        let len = cum[k + 1] - cum[k];
        let f = if len > 0.0 { (u - cum[k]) / len } else { 0.0 };
        a + (b - a) * f
    };
    let extent = extent(pts);
    for i in 0..n {
        let mut h = window / 2.0;
        if closed {
            h = h.min(total / 4.0);
        } else {
            h = h.min(cum[i]).min(total - cum[i]);
        }
        if h <= 0.0 {
            continue;
        }
        let d = at(cum[i] + h) - at(cum[i] - h);
        let len = d.norm();
        if len.is_nan() || len <= 1e-9 * extent.max(1e-300) {
            return Err(TorchError::Geometry(format!(
                "the path turns back on itself around point {} (within tangent_window): no \
                 travel direction",
                order[i]
            )));
        }
        tangents[i] = d / len;
    }
    Ok(())
}

fn extent(pts: &[Point3<f64>]) -> f64 {
    let mut lo = Vector3::repeat(f64::INFINITY);
    let mut hi = Vector3::repeat(f64::NEG_INFINITY);
    for p in pts {
        lo = lo.inf(&p.coords);
        hi = hi.sup(&p.coords);
    }
    (hi - lo).norm()
}

/// Unit bisectors; those of nearly opposite normals blended by arc length from the nearest
/// well-conditioned ones. Returns them with the number replaced.
fn bisectors(
    pts: &[Point3<f64>],
    n1: &[Vector3<f64>],
    n2: &[Vector3<f64>],
    closed: bool,
    order: &[usize],
    opts: &PoseOptions,
) -> Result<(Vec<Vector3<f64>>, usize), TorchError> {
    let n = pts.len();
    let cos_max = opts.max_normal_angle_deg.to_radians().cos();
    let mut out: Vec<Vector3<f64>> = Vec::with_capacity(n);
    let mut valid = Vec::with_capacity(n);
    for i in 0..n {
        let ok = n1[i].dot(&n2[i]) > cos_max;
        let b = n1[i] + n2[i];
        let len = b.norm();
        if ok && len > 1e-9 {
            out.push(b / len);
            valid.push(i);
        } else {
            out.push(Vector3::zeros());
        }
    }
    if valid.is_empty() {
        return Err(TorchError::Geometry(format!(
            "n1 and n2 are more than {} deg apart at every path point: the bisector is \
             undefined (are the normals oriented outward?)",
            opts.max_normal_angle_deg
        )));
    }
    let replaced = n - valid.len();
    if replaced == 0 {
        return Ok((out, 0));
    }
    // Cumulative arc length, for the blend weights.
    let mut s = Vec::with_capacity(n);
    s.push(0.0);
    for w in pts.windows(2) {
        let last = s[s.len() - 1];
        s.push(last + (w[1] - w[0]).norm());
    }
    let total = s[n - 1]
        + if closed {
            (pts[0] - pts[n - 1]).norm()
        } else {
            0.0
        };
    for i in 0..n {
        if out[i] != Vector3::zeros() {
            continue;
        }
        let k = valid.partition_point(|&v| v < i);
        let (before, after) = match (k.checked_sub(1).map(|j| valid[j]), valid.get(k).copied()) {
            (Some(a), Some(b)) => (Some(a), Some(b)),
            (a, b) if closed => (a.or(valid.last().copied()), b.or(valid.first().copied())),
            (a, b) => (a, b),
        };
        let b = match (before, after) {
            (Some(a), Some(c)) => {
                let da = (s[i] - s[a]).rem_euclid(total.max(f64::MIN_POSITIVE));
                let dc = (s[c] - s[i]).rem_euclid(total.max(f64::MIN_POSITIVE));
                let w = if da + dc > 0.0 { da / (da + dc) } else { 0.5 };
                out[a] * (1.0 - w) + out[c] * w
            }
            (Some(a), None) => out[a],
            (None, Some(c)) => out[c],
            (None, None) => unreachable!("valid is not empty"),
        };
        let len = b.norm();
        if len < 1e-3 {
            return Err(TorchError::Geometry(format!(
                "the bisector cannot be bridged at path point {}: the well-conditioned \
                 bisectors on either side point in opposite directions",
                order[i]
            )));
        }
        out[i] = b / len;
    }
    Ok((out, replaced))
}
