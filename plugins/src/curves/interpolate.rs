//! `BSplineInterpolate`: the cubic B-spline through the key points (paper §3.4, eqs. 5–8).
//!
//! **Open** (the paper's curve): chord-length parameters `t_i`, a clamped knot vector
//! (`u_0..u_3 = 0`, `u_m..u_{m+3} = 1`) and the not-a-knot end conditions of eq. (8). The paper's
//! index bookkeeping is inconsistent (`m + 6` control points for `m + 4` knots); the curve it
//! describes is the unique not-a-knot cubic interpolant, built here in its square form: `m`
//! control points, interior knots `t_2..t_{m-3}` (the knots at `t_1` and `t_{m-2}` are "not
//! knots", i.e. the third derivative is continuous there), and the `m × m` collocation system
//! `Σ_j N_j(t_i) P_j = T_i` (eq. 7), banded and totally positive, solved without pivoting.
//!
//! **Closed** (the default for a closed seam): a periodic cubic spline with knots at the
//! chord-length parameters of the loop (closing chord included, period 1), `C²` everywhere
//! including the seam point; the collocation system is cyclic tridiagonal.

use std::sync::Arc;

use nalgebra::{Point3, Vector3};
use seamflow_core::curve::BSpline;
use seamflow_core::stage::{Inputs, Outputs, PortSpec, Stage, StageContext, StageError};
use seamflow_core::{PortType, Value, stage_params};

use super::basis::{basis_ders, find_span};
use super::linalg::{Band, solve_cyclic_tridiagonal};
use super::{CurveError, chord_params, clean, closed_choice, periodic_spline};

/// An interpolating spline and how the input mapped onto it.
#[derive(Debug, Clone)]
pub struct Interpolant {
    pub spline: BSpline,
    /// Curve parameter of each kept key point (the spline passes through it there).
    pub params: Vec<f64>,
    /// Index in the input of each kept key point.
    pub kept: Vec<usize>,
    /// Consecutive duplicates dropped (and, closed, a last point repeating the first).
    pub removed: usize,
}

impl Interpolant {
    /// Largest distance between a kept key point and the curve at its parameter.
    pub fn max_residual(&self, input: &[Point3<f64>]) -> f64 {
        self.kept
            .iter()
            .zip(&self.params)
            .map(|(&i, &t)| (self.spline.eval(t) - input[i]).norm())
            .fold(0.0, f64::max)
    }
}

/// Open not-a-knot cubic interpolation with chord-length parameters (eqs. 5–8).
pub fn interpolate_open(points: &[Point3<f64>]) -> Result<Interpolant, CurveError> {
    let c = clean(points, false)?;
    if c.points.len() < 4 {
        return Err(CurveError::TooFewPoints {
            got: c.points.len(),
            need: 4,
            kind: "open",
        });
    }
    let params = chord_params(&c.points, false);
    let spline = interpolate_open_params(&c.points, &params)?;
    Ok(Interpolant {
        spline,
        params,
        kept: c.kept,
        removed: c.removed,
    })
}

/// Periodic cubic interpolation of a closed loop with chord-length parameters.
pub fn interpolate_closed(points: &[Point3<f64>]) -> Result<Interpolant, CurveError> {
    let c = clean(points, true)?;
    if c.points.len() < 3 {
        return Err(CurveError::TooFewPoints {
            got: c.points.len(),
            need: 3,
            kind: "closed",
        });
    }
    let mut params = chord_params(&c.points, true);
    let spline = interpolate_closed_params(&c.points, &params)?;
    params.pop();
    Ok(Interpolant {
        spline,
        params,
        kept: c.kept,
        removed: c.removed,
    })
}

fn check_params(params: &[f64], want: usize) -> Result<(), CurveError> {
    if params.len() != want {
        return Err(CurveError::BadParams(format!(
            "one per point ({want} expected, {} given)",
            params.len()
        )));
    }
    if params.iter().any(|t| !t.is_finite()) || params.windows(2).any(|w| w[1] <= w[0]) {
        return Err(CurveError::BadParams(
            "finite and strictly increasing".into(),
        ));
    }
    Ok(())
}

/// Open not-a-knot cubic interpolation at given, strictly increasing parameters.
pub fn interpolate_open_params(
    points: &[Point3<f64>],
    params: &[f64],
) -> Result<BSpline, CurveError> {
    let m = points.len();
    if m < 4 {
        return Err(CurveError::TooFewPoints {
            got: m,
            need: 4,
            kind: "open",
        });
    }
    check_params(params, m)?;
    let (t0, t1) = (params[0], params[m - 1]);
    let mut knots = Vec::with_capacity(m + 4);
    knots.extend_from_slice(&[t0; 4]);
    knots.extend_from_slice(&params[2..m - 2]);
    knots.extend_from_slice(&[t1; 4]);
    let mut a = Band::new(m, 3, 3);
    for (i, &t) in params.iter().enumerate() {
        let k = find_span(&knots, m, 3, t);
        let b = basis_ders(&knots, k, t, 3, 0);
        for (j, &v) in b[0][..4].iter().enumerate() {
            if v != 0.0 {
                a.set(i, k - 3 + j, v);
            }
        }
    }
    let mut rhs: Vec<Vector3<f64>> = points.iter().map(|p| p.coords).collect();
    a.solve(&mut rhs).ok_or_else(|| {
        CurveError::Singular("open collocation matrix (parameters too close together?)".into())
    })?;
    Ok(BSpline {
        degree: 3,
        knots,
        control: rhs.into_iter().map(Point3::from).collect(),
        closed: false,
    })
}

/// Periodic cubic interpolation of `m` points at parameters `params` (`m + 1` entries, strictly
/// increasing; the last is the first plus the period and belongs to the first point again).
pub fn interpolate_closed_params(
    points: &[Point3<f64>],
    params: &[f64],
) -> Result<BSpline, CurveError> {
    let m = points.len();
    if m < 3 {
        return Err(CurveError::TooFewPoints {
            got: m,
            need: 3,
            kind: "closed",
        });
    }
    check_params(params, m + 1)?;
    let proto = periodic_spline(&vec![Point3::origin(); m], params, 3);
    let n = proto.control.len();
    let (mut sub, mut diag, mut sup) = (vec![0.0; m], vec![0.0; m], vec![0.0; m]);
    for (i, &t) in params[..m].iter().enumerate() {
        let k = find_span(&proto.knots, n, 3, t);
        let b = basis_ders(&proto.knots, k, t, 3, 0);
        // unknown y_r = c_{(r + 1) mod m}: row i couples y_{i-1}, y_i, y_{i+1}
        let centre = (i + 1) % m;
        for (j, &v) in b[0][..4].iter().enumerate() {
            let col = (k - 3 + j) % m;
            match (col + m - centre) % m {
                0 => diag[i] += v,
                1 => sup[i] += v,
                d if d == m - 1 => sub[i] += v,
                _ => debug_assert!(v.abs() < 1e-12),
            }
        }
    }
    let rhs: Vec<Vector3<f64>> = points.iter().map(|p| p.coords).collect();
    let y = solve_cyclic_tridiagonal(&sub, &diag, &sup, &rhs)
        .ok_or_else(|| CurveError::Singular("periodic collocation matrix".into()))?;
    let control: Vec<Point3<f64>> = (0..m).map(|j| Point3::from(y[(j + m - 1) % m])).collect();
    Ok(periodic_spline(&control, params, 3))
}

stage_params! {
    /// Cubic B-spline through the key points (paper §3.4, eqs. 5–8): open with not-a-knot ends
    /// and chord-length parameters, or periodic (C² across the seam point) for a closed loop.
    pub struct BSplineInterpolate {
        /// "auto" follows the input polyline's closed flag; "open" or "closed" force it.
        closed: String = "auto", unit "",
    }
}

impl Stage for BSplineInterpolate {
    fn inputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::new(
            "points",
            PortType::Polyline,
            "key points in seam order (at least 4 open, 3 closed)",
        )]
    }
    fn outputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::new(
            "curve",
            PortType::Curve,
            "the interpolating cubic B-spline",
        )]
    }
    fn validate(&self) -> Result<(), String> {
        super::check_closed_mode(&self.closed)
    }
    fn run(&self, inputs: &Inputs, ctx: &mut StageContext) -> Result<Outputs, StageError> {
        let poly = inputs.polyline("points")?;
        let closed = closed_choice(&self.closed, poly);
        let fit = if closed {
            interpolate_closed(&poly.points)
        } else {
            interpolate_open(&poly.points)
        }
        .map_err(|e| stage_error("points", e))?;
        if fit.removed > 0 {
            ctx.warn(format!(
                "dropped {} duplicate key point(s) (zero-length chords)",
                fit.removed
            ));
        }
        ctx.count("duplicate_points_removed", fit.removed as u64);
        ctx.count("key_points", fit.params.len() as u64);
        ctx.metric("max_residual", fit.max_residual(&poly.points), "mm");
        Ok(Outputs::new().with("curve", Value::Curve(Arc::new(fit.spline))))
    }
}

/// A fitting error as a stage error: bad values are the input's fault, the rest is "cannot".
pub(crate) fn stage_error(port: &str, e: CurveError) -> StageError {
    match e {
        CurveError::NonFinite { .. } => StageError::Input {
            port: port.to_string(),
            msg: e.to_string(),
        },
        other => StageError::failed(format!("{port}: {other}")),
    }
}

#[cfg(test)]
mod tests {
    use std::f64::consts::TAU;

    use seamflow_core::registry::Registry;
    use seamflow_core::value::Polyline;

    use super::*;
    use crate::curves::basis::Evaluator;

    fn wiggly(m: usize) -> Vec<Point3<f64>> {
        (0..m)
            .map(|i| {
                let s = i as f64;
                Point3::new(
                    10.0 * s + 3.0 * (1.3 * s).sin(),
                    5.0 * (0.7 * s).cos(),
                    2.0 * (s * s).sqrt() + (2.1 * s).sin(),
                )
            })
            .collect()
    }

    fn circle(m: usize, r: f64) -> Vec<Point3<f64>> {
        (0..m)
            .map(|i| {
                let a = TAU * i as f64 / m as f64;
                Point3::new(r * a.cos(), r * a.sin(), 0.0)
            })
            .collect()
    }

    #[test]
    fn open_and_closed_pass_through_every_key_point() {
        for m in [4, 5, 6, 7, 12, 40] {
            let pts = wiggly(m);
            let f = interpolate_open(&pts).unwrap();
            assert!(f.max_residual(&pts) < 1e-9, "open m = {m}");
            assert_eq!(f.spline.control.len(), m);
            assert_eq!(f.spline.domain(), (0.0, 1.0));
        }
        for m in [3, 4, 5, 9, 40] {
            let pts = wiggly(m);
            let f = interpolate_closed(&pts).unwrap();
            assert!(f.max_residual(&pts) < 1e-9, "closed m = {m}");
            assert!(f.spline.closed);
            assert_eq!(f.spline.control.len(), m + 3);
            assert_eq!(f.spline.domain(), (0.0, 1.0));
            // the loop closes on itself
            assert!((f.spline.eval(1.0) - f.spline.eval(0.0)).norm() < 1e-9);
        }
    }

    #[test]
    fn not_a_knot_reproduces_a_cubic_polynomial_exactly() {
        let c = |t: f64| {
            Point3::new(
                1.0 + 2.0 * t - 3.0 * t * t + 4.0 * t * t * t,
                -2.0 + 0.5 * t + 6.0 * t * t - 1.0 * t * t * t,
                3.0 - t * t * t,
            )
        };
        let params = [0.0, 0.07, 0.2, 0.26, 0.5, 0.61, 0.9, 1.0];
        let pts: Vec<_> = params.iter().map(|&t| c(t)).collect();
        let s = interpolate_open_params(&pts, &params).unwrap();
        for i in 0..=200 {
            let u = i as f64 / 200.0;
            assert!((s.eval(u) - c(u)).norm() < 1e-10, "u = {u}");
        }
        // 4 points: a single cubic segment, also exact
        let p4 = [0.0, 0.3, 0.45, 1.0];
        let s4 = interpolate_open_params(&p4.map(c), &p4).unwrap();
        assert!((s4.eval(0.8) - c(0.8)).norm() < 1e-10);
    }

    #[test]
    fn collinear_points_give_the_line_at_uniform_speed() {
        // chord-length parameters make x(t) linear, which the interpolant reproduces exactly
        let d = nalgebra::Vector3::new(1.0, 2.0, -2.0);
        let pts: Vec<_> = [0.0, 1.0, 1.5, 4.0, 9.0, 9.5]
            .iter()
            .map(|&s| Point3::new(1.0, 1.0, 1.0) + d * s)
            .collect();
        let f = interpolate_open(&pts).unwrap();
        for i in 0..=50 {
            let u = i as f64 / 50.0;
            let want = pts[0] + (pts[5] - pts[0]) * u;
            assert!((f.spline.eval(u) - want).norm() < 1e-10);
        }
    }

    #[test]
    fn closed_circle_stays_near_the_circle_and_is_c2_at_the_seam() {
        // measured max radial error on R = 50: 8 points 0.058 mm, 12: 0.010, 16: 0.0032,
        // 32: 0.00020 — fourth-order convergence, as for cubic interpolation
        let r = 50.0;
        let f = interpolate_closed(&circle(16, r)).unwrap();
        let e = Evaluator::new(&f.spline).unwrap();
        let mut max_err: f64 = 0.0;
        for i in 0..4000 {
            let p = e.point(i as f64 / 4000.0);
            max_err = max_err.max(((p.x * p.x + p.y * p.y).sqrt() - r).abs().max(p.z.abs()));
        }
        assert!(max_err < 0.004, "max radial error {max_err}");
        let f32 = interpolate_closed(&circle(32, r)).unwrap();
        let e32 = (0..4000)
            .map(|i| {
                let p = f32.spline.eval(i as f64 / 4000.0);
                ((p.x * p.x + p.y * p.y).sqrt() - r).abs()
            })
            .fold(0.0, f64::max);
        let order = (max_err / e32).log2();
        assert!((3.5..4.5).contains(&order), "convergence order {order}");

        // one-sided second-order differences on either side of u = 0 = 1 (no wrapping)
        let s = &f.spline;
        let h = 1e-3;
        let right = |k: f64| s.eval(k * h).coords;
        let left = |k: f64| s.eval(1.0 - k * h).coords;
        let d1r = (-3.0 * right(0.0) + 4.0 * right(1.0) - right(2.0)) / (2.0 * h);
        let d1l = -(-3.0 * left(0.0) + 4.0 * left(1.0) - left(2.0)) / (2.0 * h);
        let d2r = (2.0 * right(0.0) - 5.0 * right(1.0) + 4.0 * right(2.0) - right(3.0)) / (h * h);
        let d2l = (2.0 * left(0.0) - 5.0 * left(1.0) + 4.0 * left(2.0) - left(3.0)) / (h * h);
        assert!((d1r - d1l).norm() < 1e-3 * d1r.norm(), "{d1r} vs {d1l}");
        assert!((d2r - d2l).norm() < 1e-2 * d2r.norm(), "{d2r} vs {d2l}");
        // and analytically, just inside both ends of the domain
        let a0 = e.ders(1e-12, 2);
        let a1 = e.ders(1.0 - 1e-12, 2);
        assert!((a0[1] - a1[1]).norm() < 1e-6 * a0[1].norm());
        assert!((a0[2] - a1[2]).norm() < 1e-6 * a0[2].norm());
        // a circle's speed is constant: |C'| = 2πR per unit parameter, roughly
        assert!((d1r.norm() - TAU * r).abs() < 0.01 * TAU * r);
    }

    #[test]
    fn too_few_points_and_duplicates() {
        let pts = wiggly(3);
        assert!(matches!(
            interpolate_open(&pts),
            Err(CurveError::TooFewPoints {
                got: 3,
                need: 4,
                ..
            })
        ));
        assert!(matches!(
            interpolate_closed(&pts[..2]),
            Err(CurveError::TooFewPoints {
                got: 2,
                need: 3,
                ..
            })
        ));
        let mut dup = wiggly(6);
        dup.insert(3, dup[2]);
        dup.insert(0, dup[0]);
        let f = interpolate_open(&dup).unwrap();
        assert_eq!(f.removed, 2);
        assert!(f.max_residual(&dup) < 1e-9);
        // four points, one repeated: three distinct, too few
        let mut few = wiggly(3);
        few.push(few[2]);
        assert!(interpolate_open(&few).is_err());
        let mut nan = wiggly(5);
        nan[1].z = f64::NAN;
        assert!(matches!(
            interpolate_open(&nan),
            Err(CurveError::NonFinite { index: 1, .. })
        ));
        assert!(interpolate_open_params(&wiggly(5), &[0.0, 0.2, 0.2, 0.5, 1.0]).is_err());
    }

    #[test]
    fn stage_follows_the_closed_flag_and_validates() {
        let reg = Registry::builtin();
        let stage = reg
            .instantiate("BSplineInterpolate", &Default::default())
            .unwrap();
        let poly = Polyline::new(circle(10, 20.0), true);
        let mut ctx = StageContext::new("fit", None);
        let out = stage
            .run(
                &Inputs::new().with("points", Value::Polyline(Arc::new(poly.clone()))),
                &mut ctx,
            )
            .unwrap();
        let Some(Value::Curve(c)) = out.get("curve") else {
            panic!("no curve")
        };
        assert!(c.closed);
        assert!(ctx.log().metrics.get("max_residual").unwrap() < 1e-9);

        let mut p = serde_json::Map::new();
        p.insert("closed".into(), "open".into());
        let open = reg.instantiate("BSplineInterpolate", &p).unwrap();
        let out = open
            .run(
                &Inputs::new().with("points", Value::Polyline(Arc::new(poly))),
                &mut StageContext::new("fit", None),
            )
            .unwrap();
        let Some(Value::Curve(c)) = out.get("curve") else {
            panic!("no curve")
        };
        assert!(!c.closed);

        p.insert("closed".into(), "periodic".into());
        let err = reg.instantiate("BSplineInterpolate", &p).unwrap_err();
        assert!(err.to_string().contains("closed"), "{err}");

        let short = Polyline::new(circle(3, 1.0), false);
        let err = stage
            .run(
                &Inputs::new().with("points", Value::Polyline(Arc::new(short))),
                &mut StageContext::new("fit", None),
            )
            .unwrap_err();
        assert!(err.to_string().contains("too few"), "{err}");
    }
}
