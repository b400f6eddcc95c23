//! `BSplineApproximate`: a least-squares cubic B-spline with fewer control points than key
//! points, which smooths noisy key points instead of passing through them (METHOD.md §6).
//!
//! Minimises `Σ_i |C(t_i) - T_i|² + λ' Σ_r |c_r - 2 c_{r+1} + c_{r+2}|²` over the control
//! points `c` — a P-spline (Eilers & Marx 1996: uniform knots, a second-difference penalty on
//! the control points). The user's `smoothing` λ is made independent of the point count by
//! `λ' = λ · tr(NᵀN) / tr(DᵀD)`; the penalty pulls toward straight lines, so keep it small
//! for curved seams (λ = 0.1 shrinks a 24-control-point circle of R = 50 by 0.002 mm,
//! linearly in λ; the default 1e-4 only regularises gaps). Knots are uniform in the
//! chord-length parameter (clamped for an open curve, periodic for a closed one). Parameters are corrected `iterations` times by projecting each point onto the current
//! curve (Hoschek's parameter correction), so the residuals become orthogonal distances.
//! The normal equations are banded (cyclic for a closed curve) and solved by envelope Cholesky.

use std::sync::Arc;

use nalgebra::{Point3, Vector3};
use seamflow_core::curve::BSpline;
use seamflow_core::stage::{Inputs, Outputs, PortSpec, Stage, StageContext, StageError};
use seamflow_core::value::Polyline;
use seamflow_core::{PortType, Value, stage_params};

use super::basis::{Evaluator, basis_ders, find_span};
use super::linalg::Envelope;
use super::{CurveError, chord_params, clean, closed_choice, periodic_spline};

/// How to approximate.
#[derive(Debug, Clone, PartialEq)]
pub struct ApproxOptions {
    /// Number of distinct control points (>= 4).
    pub control_points: usize,
    /// Second-difference penalty weight λ (dimensionless, see the module doc).
    pub smoothing: f64,
    /// Rounds of parameter correction.
    pub iterations: usize,
    pub closed: bool,
}

/// The fitted spline and its residuals.
#[derive(Debug, Clone)]
pub struct Approximant {
    pub spline: BSpline,
    /// Parameter of the curve point nearest to each kept point.
    pub params: Vec<f64>,
    pub kept: Vec<usize>,
    pub removed: usize,
    /// RMS and maximum distance from the kept points to the curve (mm).
    pub rms: f64,
    pub max: f64,
}

/// Least-squares cubic B-spline approximation of `points`.
pub fn approximate(
    points: &[Point3<f64>],
    opts: &ApproxOptions,
) -> Result<Approximant, CurveError> {
    let closed = opts.closed;
    let n = opts.control_points;
    if n < 4 {
        return Err(CurveError::BadParams(format!(
            "at least 4 control points (got {n})"
        )));
    }
    if !(opts.smoothing.is_finite() && opts.smoothing >= 0.0) {
        return Err(CurveError::BadParams(format!(
            "a smoothing weight >= 0 (got {})",
            opts.smoothing
        )));
    }
    let c = clean(points, closed)?;
    let m = c.points.len();
    let need = if closed { 3 } else { 4 };
    if m < need {
        return Err(CurveError::TooFewPoints {
            got: m,
            need,
            kind: if closed { "closed" } else { "open" },
        });
    }
    if n > m && opts.smoothing == 0.0 {
        return Err(CurveError::BadParams(format!(
            "at most as many control points as points without smoothing ({n} > {m})"
        )));
    }
    let mut t = chord_params(&c.points, closed);
    if closed {
        t.pop();
    }
    let knots_proto = if closed {
        let breaks: Vec<f64> = (0..=n).map(|j| j as f64 / n as f64).collect();
        periodic_spline(&vec![Point3::origin(); n], &breaks, 3)
    } else {
        let mut knots = vec![0.0; 4];
        knots.extend((1..n - 3).map(|j| j as f64 / (n - 3) as f64));
        knots.extend_from_slice(&[1.0; 4]);
        BSpline {
            degree: 3,
            knots,
            control: vec![Point3::origin(); n],
            closed: false,
        }
    };
    let mut spline = solve(&knots_proto, n, &c.points, &t, opts.smoothing)?;
    for _ in 0..opts.iterations {
        reproject(&spline, &c.points, &mut t)?;
        spline = solve(&knots_proto, n, &c.points, &t, opts.smoothing)?;
    }
    reproject(&spline, &c.points, &mut t)?;
    let e = Evaluator::new(&spline)?;
    let d: Vec<f64> = c
        .points
        .iter()
        .zip(&t)
        .map(|(p, &u)| (e.point(u) - p).norm())
        .collect();
    let rms = (d.iter().map(|x| x * x).sum::<f64>() / m as f64).sqrt();
    let max = d.iter().copied().fold(0.0, f64::max);
    Ok(Approximant {
        spline,
        params: t,
        kept: c.kept,
        removed: c.removed,
        rms,
        max,
    })
}

/// Move each parameter to the nearest curve point's.
fn reproject(spline: &BSpline, points: &[Point3<f64>], t: &mut [f64]) -> Result<(), CurveError> {
    let e = Evaluator::new(spline)?;
    let scan = super::resample::scan(&e);
    for (p, u) in points.iter().zip(t.iter_mut()) {
        *u = super::resample::project(&e, &scan, p);
    }
    Ok(())
}

/// Solve the penalised normal equations for the control points over `proto`'s knots.
fn solve(
    proto: &BSpline,
    n: usize,
    points: &[Point3<f64>],
    t: &[f64],
    smoothing: f64,
) -> Result<BSpline, CurveError> {
    let closed = proto.closed;
    let stored = proto.control.len();
    let first: Vec<usize> = (0..n)
        .map(|i| {
            if closed && i + 3 >= n {
                0
            } else {
                i.saturating_sub(3)
            }
        })
        .collect();
    let mut a = Envelope::new(first);
    let mut rhs = vec![Vector3::zeros(); n];
    for (p, &u) in points.iter().zip(t) {
        let k = find_span(&proto.knots, stored, 3, u);
        let b = basis_ders(&proto.knots, k, u, 3, 0)[0];
        let cols: [usize; 4] = std::array::from_fn(|j| (k - 3 + j) % n);
        for x in 0..4 {
            rhs[cols[x]] += p.coords * b[x];
            for y in 0..=x {
                a.add(cols[x], cols[y], b[x] * b[y]);
            }
        }
    }
    if smoothing > 0.0 {
        let rows = if closed { n } else { n - 2 };
        let lambda = smoothing * a.trace() / (6.0 * rows as f64);
        const D: [f64; 3] = [1.0, -2.0, 1.0];
        for r in 0..rows {
            let cols = [r % n, (r + 1) % n, (r + 2) % n];
            for x in 0..3 {
                for y in 0..=x {
                    a.add(cols[x], cols[y], lambda * D[x] * D[y]);
                }
            }
        }
    }
    let chol = a.factor().ok_or_else(|| {
        CurveError::Singular(
            "some control points are not determined by the data (a gap in the points?): \
             use fewer control points or a smoothing weight > 0"
                .into(),
        )
    })?;
    chol.solve(&mut rhs);
    let distinct: Vec<Point3<f64>> = rhs.into_iter().map(Point3::from).collect();
    Ok(if closed {
        let breaks: Vec<f64> = (0..=n).map(|j| j as f64 / n as f64).collect();
        periodic_spline(&distinct, &breaks, 3)
    } else {
        BSpline {
            degree: 3,
            knots: proto.knots.clone(),
            control: distinct,
            closed: false,
        }
    })
}

stage_params! {
    /// Least-squares cubic B-spline with fewer control points and a second-difference penalty
    /// (P-spline, Eilers & Marx 1996): smooths noisy key points instead of interpolating them.
    pub struct BSplineApproximate {
        /// "auto" follows the input polyline's closed flag; "open" or "closed" force it.
        closed: String = "auto", unit "",
        /// Number of control points; 0 derives it from `spacing`.
        control_points: usize = 0, unit "" range >= 4 or 0,
        /// Control-point spacing along the key-point polyline when `control_points` is 0.
        spacing: f64 = 10.0, unit "mm" range > 0.0,
        /// Penalty weight λ on the control points' second differences (0 = plain least squares).
        smoothing: f64 = 1e-4, unit "" range >= 0.0,
        /// Rounds of parameter correction (project the points onto the curve, refit).
        iterations: usize = 3, unit "",
    }
}

impl BSplineApproximate {
    /// The control-point count for `poly` (before the clamp to the point count).
    fn count_for(&self, poly: &Polyline, closed: bool) -> usize {
        if self.control_points > 0 {
            return self.control_points;
        }
        let mut p = poly.clone();
        p.closed = closed;
        let spans = (p.length() / self.spacing).ceil() as usize;
        if closed { spans } else { spans + 3 }
    }
}

impl Stage for BSplineApproximate {
    fn inputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::new(
            "points",
            PortType::Polyline,
            "key points in seam order",
        )]
    }
    fn outputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::new(
            "curve",
            PortType::Curve,
            "the approximating cubic B-spline",
        )]
    }
    fn validate(&self) -> Result<(), String> {
        // Beyond the declared ranges: the choice of `closed`.
        super::check_closed_mode(&self.closed)
    }
    fn run(&self, inputs: &Inputs, ctx: &mut StageContext) -> Result<Outputs, StageError> {
        let poly = inputs.polyline("points")?;
        let closed = closed_choice(&self.closed, poly);
        let m = poly.points.len();
        let mut n = self.count_for(poly, closed).max(4);
        if self.smoothing == 0.0 && n > m {
            ctx.warn(format!(
                "{n} control points for {m} key points: using {m} (set smoothing > 0 to allow more)"
            ));
            n = m;
        }
        let fit = approximate(
            &poly.points,
            &ApproxOptions {
                control_points: n,
                smoothing: self.smoothing,
                iterations: self.iterations,
                closed,
            },
        )
        .map_err(|e| super::interpolate::stage_error("points", e))?;
        if fit.removed > 0 {
            ctx.warn(format!("dropped {} duplicate key point(s)", fit.removed));
        }
        ctx.count("duplicate_points_removed", fit.removed as u64);
        ctx.count("control_points", n as u64);
        ctx.metric("rms_residual", fit.rms, "mm");
        ctx.metric("max_residual", fit.max, "mm");
        Ok(Outputs::new().with("curve", Value::Curve(Arc::new(fit.spline))))
    }
}

#[cfg(test)]
mod tests {
    use std::f64::consts::TAU;

    use seamflow_core::registry::Registry;
    use seamflow_core::rng::{Random, SplitMix64};

    use super::*;
    use crate::curves::interpolate::interpolate_closed;

    fn radial_rms(s: &BSpline, r: f64) -> f64 {
        let e = Evaluator::new(s).unwrap();
        let k = 2000;
        let sum: f64 = (0..k)
            .map(|i| {
                let p = e.point(i as f64 / k as f64);
                let d = (p.x * p.x + p.y * p.y).sqrt() - r;
                d * d + p.z * p.z
            })
            .sum();
        (sum / k as f64).sqrt()
    }

    #[test]
    fn approximation_reduces_noise_on_a_noisy_circle() {
        let (r, sigma) = (50.0, 0.2);
        let mut g = SplitMix64(7);
        let pts: Vec<Point3<f64>> = (0..180)
            .map(|i| {
                let a = TAU * i as f64 / 180.0;
                let rr = r + sigma * g.gaussian();
                Point3::new(rr * a.cos(), rr * a.sin(), sigma * g.gaussian())
            })
            .collect();
        let interp = interpolate_closed(&pts).unwrap();
        let approx = approximate(
            &pts,
            &ApproxOptions {
                control_points: 16,
                smoothing: 1e-4,
                iterations: 3,
                closed: true,
            },
        )
        .unwrap();
        let (ei, ea) = (radial_rms(&interp.spline, r), radial_rms(&approx.spline, r));
        // measured: interpolation 0.26 mm, approximation 0.077 mm off the true circle
        // (least squares with 16 control points for 180 points: noise × √(16/180) ≈ 0.3)
        assert!(ei > 0.8 * sigma, "interpolation error {ei}");
        assert!(
            ea < 0.4 * ei && ea < 0.5 * sigma,
            "approximation {ea} vs interpolation {ei}"
        );
        // the residuals are the noise: RMS close to σ·√2 (radial and z)
        assert!(
            (approx.rms - sigma * 2f64.sqrt()).abs() < 0.3 * sigma,
            "residual rms {}",
            approx.rms
        );
    }

    #[test]
    fn smoothing_bias_on_a_circle() {
        let circ: Vec<_> = (0..90)
            .map(|i| {
                let a = TAU * i as f64 / 90.0;
                Point3::new(50.0 * a.cos(), 50.0 * a.sin(), 0.0)
            })
            .collect();
        // the penalty pulls toward straight lines: a circle shrinks, linearly in λ
        // (measured: λ = 0.1 → 0.0019 mm, λ = 0.01 → 0.00019 mm, λ = 0 → 4e-9 mm)
        let shrink = |lam: f64| {
            let f = approximate(
                &circ,
                &ApproxOptions {
                    control_points: 24,
                    smoothing: lam,
                    iterations: 3,
                    closed: true,
                },
            )
            .unwrap();
            let e = Evaluator::new(&f.spline).unwrap();
            let mean_r = (0..1000)
                .map(|i| {
                    let p = e.point(i as f64 / 1000.0);
                    (p.x * p.x + p.y * p.y).sqrt()
                })
                .sum::<f64>()
                / 1000.0;
            50.0 - mean_r
        };
        let (s0, s1, s2) = (shrink(0.0), shrink(0.01), shrink(0.1));
        assert!(s0.abs() < 1e-6, "{s0}");
        assert!(s2 > 0.001 && s2 < 0.003, "{s2}");
        assert!((s2 / s1 - 10.0).abs() < 0.5, "{s1} {s2}");
    }

    #[test]
    fn exact_data_in_the_spline_space_is_reproduced() {
        // collinear points: a line is in every spline space; chord-length parameters are
        // linear in arc length, so plain least squares returns it exactly
        let d = Vector3::new(2.0, -1.0, 0.5);
        let pts: Vec<_> = (0..40)
            .map(|i| Point3::new(1.0, 2.0, 3.0) + d * (i as f64).powf(1.3))
            .collect();
        let f = approximate(
            &pts,
            &ApproxOptions {
                control_points: 7,
                smoothing: 0.0,
                iterations: 0,
                closed: false,
            },
        )
        .unwrap();
        assert!(f.max < 1e-9, "max residual {}", f.max);
        // noise-free circle, closed: tight fit with few control points
        let circ: Vec<_> = (0..90)
            .map(|i| {
                let a = TAU * i as f64 / 90.0;
                Point3::new(50.0 * a.cos(), 50.0 * a.sin(), 0.0)
            })
            .collect();
        let f = approximate(
            &circ,
            &ApproxOptions {
                control_points: 24,
                smoothing: 0.0,
                iterations: 3,
                closed: true,
            },
        )
        .unwrap();
        assert!(f.max < 0.01, "circle max residual {}", f.max);
        assert!(radial_rms(&f.spline, 50.0) < 0.01);
    }

    #[test]
    fn bad_counts_and_gaps_are_reported() {
        let pts: Vec<_> = (0..10).map(|i| Point3::new(i as f64, 0.0, 0.0)).collect();
        let o = |n, s| ApproxOptions {
            control_points: n,
            smoothing: s,
            iterations: 0,
            closed: false,
        };
        assert!(approximate(&pts, &o(3, 0.0)).is_err());
        assert!(approximate(&pts, &o(12, 0.0)).is_err());
        assert!(approximate(&pts, &o(12, 1e-3)).is_ok());
        // a gap: points only at both ends leave middle control points undetermined
        let gap: Vec<_> = (0..10)
            .map(|i| Point3::new(if i < 5 { i as f64 } else { 95.0 + i as f64 }, 0.0, 0.0))
            .collect();
        let err = approximate(&gap, &o(10, 0.0)).unwrap_err();
        assert!(matches!(err, CurveError::Singular(_)), "{err}");
        assert!(approximate(&gap, &o(10, 1e-3)).is_ok());
    }

    #[test]
    fn stage_derives_the_count_from_spacing() {
        let reg = Registry::builtin();
        let mut p = serde_json::Map::new();
        p.insert("spacing".into(), 20.0.into());
        let st = reg.instantiate("BSplineApproximate", &p).unwrap();
        let pts: Vec<_> = (0..60)
            .map(|i| {
                let a = TAU * i as f64 / 60.0;
                Point3::new(40.0 * a.cos(), 40.0 * a.sin(), 0.0)
            })
            .collect();
        let mut ctx = StageContext::new("ap", None);
        let out = st
            .run(
                &Inputs::new().with(
                    "points",
                    Value::Polyline(Arc::new(Polyline::new(pts, true))),
                ),
                &mut ctx,
            )
            .unwrap();
        let Some(Value::Curve(c)) = out.get("curve") else {
            panic!()
        };
        // loop length ≈ 251 mm / 20 mm → 13 control points (+3 wrapped)
        assert_eq!(ctx.log().counts["control_points"], 13);
        assert_eq!(c.control.len(), 16);
        p.insert("control_points".into(), 2.into());
        assert!(reg.instantiate("BSplineApproximate", &p).is_err());
    }
}
