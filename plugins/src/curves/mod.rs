//! Curve fitters and the arc-length resampler (METHOD.md §6, paper §3.4 eqs. 5–8).
//!
//! - [`interpolate`]: `BSplineInterpolate`, cubic interpolation through the key points: open
//!   (clamped, chord-length parameters, not-a-knot ends, eqs. 5–8) or closed (periodic).
//! - [`approximate`]: `BSplineApproximate`, least-squares cubic B-spline with fewer control
//!   points and a second-difference penalty (P-spline, Eilers & Marx 1996).
//! - [`resample`]: `ResampleArcLength`, points at a fixed arc-length step, normals carried over
//!   from the key points.
//! - [`segments`]: the observed stretches of a path (`ResampleArcLength(unobserved: "omit")`).
//! - [`arclength`]: accurate arc length (adaptive Gauss–Legendre) and its inverse.
//! - [`basis`]: basis functions, derivatives, an allocation-free evaluator.
//! - [`linalg`]: banded, cyclic and envelope solvers.
//!
//! A closed curve is stored in [`BSpline`] as core documents it: the `m` periodic control
//! points followed by the first `degree` again, over a knot vector extended periodically, so
//! that `domain()` is one period and `BSpline::eval` needs no special case.

pub mod approximate;
pub mod arclength;
pub mod basis;
pub mod interpolate;
pub mod linalg;
pub mod resample;
pub mod segments;

use nalgebra::Point3;
use seamflow_core::curve::BSpline;
use seamflow_core::value::Polyline;

pub use approximate::{ApproxOptions, BSplineApproximate, approximate};
pub use arclength::ArcLength;
pub use interpolate::{
    BSplineInterpolate, interpolate_closed, interpolate_closed_params, interpolate_open,
    interpolate_open_params,
};
pub use resample::{ResampleArcLength, resample};

/// Why a curve could not be built or sampled.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CurveError {
    #[error("point {index} is not finite ({point:?})")]
    NonFinite { index: usize, point: [f64; 3] },
    #[error("{got} distinct points are too few for a {kind} cubic B-spline (need at least {need})")]
    TooFewPoints {
        got: usize,
        need: usize,
        kind: &'static str,
    },
    #[error("the curve parameters must be {0}")]
    BadParams(String),
    #[error("malformed B-spline: {0}")]
    BadSpline(String),
    #[error("the linear system is singular: {0}")]
    Singular(String),
    /// "Observed only" has nothing to keep, or no flags to go by ([`segments`]).
    #[error("{0}")]
    Unobserved(String),
}

/// Key points made ready for fitting: finite, consecutive duplicates removed (for a closed
/// curve also a last point equal to the first).
#[derive(Debug, Clone)]
pub(crate) struct Cleaned {
    pub points: Vec<Point3<f64>>,
    /// For each kept point, its index in the input (to carry normals).
    pub kept: Vec<usize>,
    pub removed: usize,
}

/// Points closer than this (relative to the points' extent) count as duplicates: a zero chord
/// would give two data points the same parameter.
const DUP_REL: f64 = 1e-9;

pub(crate) fn clean(points: &[Point3<f64>], closed: bool) -> Result<Cleaned, CurveError> {
    if let Some(i) = points.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
        let p = points[i];
        return Err(CurveError::NonFinite {
            index: i,
            point: [p.x, p.y, p.z],
        });
    }
    let extent = extent(points);
    let eps = DUP_REL * extent.max(1.0);
    let mut out: Vec<Point3<f64>> = Vec::with_capacity(points.len());
    let mut kept = Vec::with_capacity(points.len());
    for (i, p) in points.iter().enumerate() {
        if out.last().is_some_and(|q| (p - q).norm() <= eps) {
            continue;
        }
        out.push(*p);
        kept.push(i);
    }
    if closed {
        while out.len() > 1 && (out[0] - out[out.len() - 1]).norm() <= eps {
            out.pop();
            kept.pop();
        }
    }
    Ok(Cleaned {
        removed: points.len() - out.len(),
        points: out,
        kept,
    })
}

/// Diagonal of the bounding box.
pub(crate) fn extent(points: &[Point3<f64>]) -> f64 {
    let Some(first) = points.first() else {
        return 0.0;
    };
    let (mut lo, mut hi) = (first.coords, first.coords);
    for p in points {
        lo = lo.inf(&p.coords);
        hi = hi.sup(&p.coords);
    }
    (hi - lo).norm()
}

/// Chord-length parameters in `[0, 1]`: `t_0 = 0`, `t_i - t_{i-1} ∝ |P_i - P_{i-1}|`; for a
/// closed curve the closing chord is included, so the list has `m + 1` entries ending at 1.
pub(crate) fn chord_params(points: &[Point3<f64>], closed: bool) -> Vec<f64> {
    let m = points.len();
    let mut t = Vec::with_capacity(m + 1);
    t.push(0.0);
    let mut acc = 0.0;
    for w in points.windows(2) {
        acc += (w[1] - w[0]).norm();
        t.push(acc);
    }
    if closed {
        acc += (points[0] - points[m - 1]).norm();
        t.push(acc);
    }
    for v in &mut t {
        *v /= acc;
    }
    if let Some(last) = t.last_mut() {
        *last = 1.0;
    }
    t
}

/// The `auto | open | closed` choice of the fitting stages.
pub(crate) fn closed_choice(mode: &str, polyline: &Polyline) -> bool {
    match mode {
        "open" => false,
        "closed" => true,
        _ => polyline.closed,
    }
}

pub(crate) fn check_closed_mode(mode: &str) -> Result<(), String> {
    match mode {
        "auto" | "open" | "closed" => Ok(()),
        other => Err(format!(
            "closed: expected \"auto\", \"open\" or \"closed\", got {other:?}"
        )),
    }
}

/// Build the stored form of a periodic spline of `degree` from its `m` distinct control
/// points and its `m + 1` break parameters `t_0 = lo < ... < t_m = lo + period`.
pub(crate) fn periodic_spline(control: &[Point3<f64>], t: &[f64], degree: usize) -> BSpline {
    let m = control.len();
    debug_assert_eq!(t.len(), m + 1);
    let period = t[m] - t[0];
    let p = degree;
    // knots[p + i] = t_i for i in 0..=m, extended periodically: t_i = t_{i mod m} + ⌊i/m⌋·period.
    let virt = |i: isize| -> f64 {
        let mi = m as isize;
        t[i.rem_euclid(mi) as usize] + period * i.div_euclid(mi) as f64
    };
    let mut knots = Vec::with_capacity(m + 2 * p + 1);
    for r in (1..=p as isize).rev() {
        knots.push(virt(-r));
    }
    knots.extend_from_slice(t);
    for r in 1..=p as isize {
        knots.push(virt(m as isize + r));
    }
    let mut ctrl = control.to_vec();
    for j in 0..p {
        ctrl.push(control[j % m]);
    }
    BSpline {
        degree: p,
        knots,
        control: ctrl,
        closed: true,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clean_drops_duplicates_and_the_closing_repeat() {
        let pts = vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(1.0, 1.0, 0.0),
            Point3::new(0.0, 0.0, 0.0),
        ];
        let c = clean(&pts, true).unwrap();
        assert_eq!(c.points.len(), 3);
        assert_eq!(c.kept, vec![0, 2, 3]);
        assert_eq!(c.removed, 2);
        let o = clean(&pts, false).unwrap();
        assert_eq!(o.points.len(), 4);
        let mut bad = pts.clone();
        bad[3].y = f64::INFINITY;
        assert!(matches!(
            clean(&bad, false),
            Err(CurveError::NonFinite { index: 3, .. })
        ));
    }

    #[test]
    fn chord_params_are_normalised_cumulative_lengths() {
        let pts = vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(3.0, 0.0, 0.0),
            Point3::new(3.0, 4.0, 0.0),
        ];
        assert_eq!(chord_params(&pts, false), vec![0.0, 3.0 / 7.0, 1.0]);
        assert_eq!(chord_params(&pts, true), vec![0.0, 0.25, 7.0 / 12.0, 1.0]);
    }

    #[test]
    fn periodic_knots_extend_by_one_period() {
        let ctrl = vec![Point3::origin(); 4];
        let t = [0.0, 0.1, 0.5, 0.7, 1.0];
        let s = periodic_spline(&ctrl, &t, 3);
        let want = [-0.9, -0.5, -0.3, 0.0, 0.1, 0.5, 0.7, 1.0, 1.1, 1.5, 1.7];
        assert_eq!(s.knots.len(), want.len());
        for (a, b) in s.knots.iter().zip(want) {
            assert!((a - b).abs() < 1e-15, "{:?}", s.knots);
        }
        assert_eq!(s.domain(), (0.0, 1.0));
        assert_eq!(s.control.len(), 7);
    }
}
