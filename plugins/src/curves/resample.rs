//! `ResampleArcLength`: points along a curve at a fixed arc-length step (the robot wants a
//! path point every millimetre or so), with the key points' surface normals carried over.
//!
//! The step is adjusted to `L / round(L / step)` so the points are exactly evenly spaced and
//! an open curve ends on its end point (a closed one closes with a full step; its last point is
//! not a repeat of the first). Arc length is exact to ~1e-12 of the curve's size
//! ([`ArcLength`]).
//!
//! **Normals.** A curve carries no normals; the torch-pose stage needs the main- and
//! branch-pipe normals at every path point. When `keypoints` is connected and carries
//! `normals_main` / `normals_branch`, each key point is projected onto the curve (nearest
//! point, Newton-refined) to get its parameter, and the normal at a path point is the
//! normalised linear blend of the normals of the two key points bracketing it by parameter
//! (cyclically on a closed curve; the end key point's normal beyond the ends of an open one).
//! For the small angles between neighbouring key points this equals slerp to second order.
//!
//! **Scalars** (any scalar attribute of the key points, e.g. `observed`) are interpolated
//! linearly between the same bracketing key points, except `observed`, which is 1 at a path
//! point only where both bracketing key points are observed: a path point next to a bridged
//! key point lies on the bridge, and is never presented as measured. The stage reports the
//! observed fraction of the path and its longest unobserved stretch (mm).
//!
//! **Unobserved stretches.** `unobserved: "bridge"` (the default) outputs the whole path;
//! `"omit"` keeps only its observed stretches, as segments that the torch poses and robot
//! programs weld as separate passes ([`super::segments`]).

use seamflow_core::value::attributes::{Attribute, N1, N2, OBSERVED};
use std::sync::Arc;

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;
use seamflow_core::curve::BSpline;
use seamflow_core::stage::{Inputs, Outputs, PortSpec, Stage, StageContext, StageError};
use seamflow_core::value::Polyline;
use seamflow_core::{PortType, Value, stage_params};

use super::CurveError;
use super::arclength::ArcLength;
use super::basis::Evaluator;
use super::segments::{Unobserved, observed_only};

/// The resampled points and what they were sampled at.
#[derive(Debug, Clone)]
pub struct Resampled {
    pub polyline: Polyline,
    /// Curve parameter of each point.
    pub params: Vec<f64>,
    /// The step actually used (mm).
    pub step: f64,
    /// The curve's length (mm).
    pub length: f64,
}

/// Most points a resampling may produce (a guard against `step = 1e-9`).
pub const MAX_POINTS: usize = 10_000_000;

/// Sample `curve` every `step` (adjusted, see the module doc); carry normals from `keypoints`.
pub fn resample(
    curve: &BSpline,
    step: f64,
    keypoints: Option<&Polyline>,
) -> Result<Resampled, CurveError> {
    if !(step.is_finite() && step > 0.0) {
        return Err(CurveError::BadParams(format!(
            "a positive step (got {step})"
        )));
    }
    let e = Evaluator::new(curve)?;
    let arc = ArcLength::new(e.clone());
    let length = arc.length();
    if length.is_nan() || length <= 0.0 {
        return Err(CurveError::BadSpline("the curve has zero length".into()));
    }
    let segs = (length / step).round().max(1.0);
    if segs > MAX_POINTS as f64 {
        return Err(CurveError::BadParams(format!(
            "a step that gives at most {MAX_POINTS} points ({length:.1} mm / {step} mm is too many)"
        )));
    }
    let segs = segs as usize;
    let step = length / segs as f64;
    let count = if curve.closed { segs } else { segs + 1 };
    let params: Vec<f64> = (0..count)
        .into_par_iter()
        .map(|k| {
            if !curve.closed && k == segs {
                e.domain().1
            } else {
                arc.u_at(k as f64 * step)
            }
        })
        .collect();
    let points: Vec<Point3<f64>> = params.par_iter().map(|&u| e.point(u)).collect();
    let mut polyline = Polyline::new(points, curve.closed);
    if let Some(kp) = keypoints {
        let keys = project_all(&e, &kp.points);
        for name in [N1, N2] {
            let blended = kp
                .attrs
                .vectors(name)
                .map(|n| blend(&e, &keys, n, &params))
                .transpose()?;
            polyline.attrs.set_vectors_opt(name, blended);
        }
        for (name, a) in kp.attrs.iter() {
            if let Attribute::Scalar(v) = a {
                let values = carry_scalar(&e, &keys, v, &params, name == OBSERVED)?;
                polyline.attrs.set_scalars(name, values);
            }
        }
    }
    Ok(Resampled {
        polyline,
        params,
        step,
        length,
    })
}

/// Parameter of the point of the curve nearest to `p`, starting from a dense scan and refined
/// by Newton's method on `(C(u) - p) · C'(u) = 0`.
pub fn project(e: &Evaluator<'_>, scan: &[(f64, Point3<f64>)], p: &Point3<f64>) -> f64 {
    let (mut best, mut best_d) = (0, f64::INFINITY);
    for (i, (_, q)) in scan.iter().enumerate() {
        let d = (q - p).norm_squared();
        if d < best_d {
            best = i;
            best_d = d;
        }
    }
    let (lo, hi) = e.domain();
    let n = scan.len();
    let closed = e.spline().closed;
    // Newton stays between the scan neighbours (across the seam point of a closed curve)
    let (a, b) = if closed {
        let period = hi - lo;
        let a = if best == 0 {
            scan[n - 2].0 - period
        } else {
            scan[best - 1].0
        };
        let b = if best + 1 == n {
            scan[1].0 + period
        } else {
            scan[best + 1].0
        };
        (a, b)
    } else {
        (
            scan[best.saturating_sub(1)].0,
            scan[(best + 1).min(n - 1)].0,
        )
    };
    let mut u = scan[best].0;
    for _ in 0..8 {
        let d = e.ders(u, 2);
        let r = d[0] - p.coords;
        let f = r.dot(&d[1]);
        let fp = d[1].norm_squared() + r.dot(&d[2]);
        if fp.is_nan() || fp <= 0.0 {
            break;
        }
        let next = (u - f / fp).clamp(a, b);
        let done = (next - u).abs() < 1e-15 * (1.0 + u.abs());
        u = next;
        if done {
            break;
        }
    }
    e.normalize(u)
}

/// A dense scan of the curve for [`project`]: 16 samples per polynomial piece.
pub fn scan(e: &Evaluator<'_>) -> Vec<(f64, Point3<f64>)> {
    let b = e.breaks();
    let mut out = Vec::with_capacity(16 * b.len());
    for w in b.windows(2) {
        for q in 0..16 {
            let u = w[0] + (w[1] - w[0]) * q as f64 / 16.0;
            out.push((u, e.point(u)));
        }
    }
    let end = b[b.len() - 1];
    out.push((end, e.point(end)));
    out
}

fn project_all(e: &Evaluator<'_>, points: &[Point3<f64>]) -> Vec<f64> {
    let sc = scan(e);
    points.par_iter().map(|p| project(e, &sc, p)).collect()
}

/// The key points bracketing parameter `u` among the sorted `keys` (cyclically on a closed
/// curve of `period`; the end key point beyond the ends of an open one): their indices and the
/// weight of the second.
fn bracket(keys: &[f64], u: f64, closed: bool, period: f64) -> (usize, usize, f64) {
    let n = keys.len();
    let j = keys.partition_point(|&x| x <= u);
    let (a, b, w) = if closed {
        let (a, b) = ((j + n - 1) % n, j % n);
        let span = (keys[b] - keys[a]).rem_euclid(period);
        let off = (u - keys[a]).rem_euclid(period);
        (a, b, if span > 0.0 { off / span } else { 0.0 })
    } else if j == 0 {
        (0, 0, 0.0)
    } else if j == n {
        (n - 1, n - 1, 0.0)
    } else {
        let span = keys[j] - keys[j - 1];
        (
            j - 1,
            j,
            if span > 0.0 {
                (u - keys[j - 1]) / span
            } else {
                0.0
            },
        )
    };
    (a, b, w.clamp(0.0, 1.0))
}

/// A scalar attribute at `params` from the key points' `values` at parameters `keys`: linear
/// between the bracketing key points, or (for a flag, `all_of`) 1 only where both are 1.
fn carry_scalar(
    e: &Evaluator<'_>,
    keys: &[f64],
    values: &[f64],
    params: &[f64],
    all_of: bool,
) -> Result<Vec<f64>, CurveError> {
    if values.len() != keys.len() || keys.is_empty() {
        return Err(CurveError::BadParams(format!(
            "one value per key point ({} key points, {} values)",
            keys.len(),
            values.len()
        )));
    }
    let mut k: Vec<(f64, f64)> = keys.iter().copied().zip(values.iter().copied()).collect();
    k.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (us, vs): (Vec<f64>, Vec<f64>) = k.into_iter().unzip();
    let (lo, hi) = e.domain();
    let closed = e.spline().closed;
    Ok(params
        .iter()
        .map(|&u| {
            let (a, b, w) = bracket(&us, u, closed, hi - lo);
            if all_of {
                f64::from(u8::from(vs[a] >= 1.0 && vs[b] >= 1.0))
            } else {
                vs[a] * (1.0 - w) + vs[b] * w
            }
        })
        .collect())
}

/// Share of `observed` path points and the longest run of unobserved ones (mm, counted in
/// steps; cyclic on a closed path).
pub fn observed_stats(observed: &[f64], step: f64, closed: bool) -> (f64, f64) {
    let n = observed.len();
    if n == 0 {
        return (0.0, 0.0);
    }
    let seen = observed.iter().filter(|&&o| o >= 1.0).count();
    if seen == n {
        return (1.0, 0.0);
    }
    if seen == 0 {
        return (0.0, step * n as f64);
    }
    // start the scan just after an observed point so a closed run is never split
    let start = if closed {
        observed.iter().position(|&o| o >= 1.0).unwrap_or(0) + 1
    } else {
        0
    };
    let (mut run, mut best) = (0usize, 0usize);
    for k in 0..n {
        if observed[(start + k) % n] >= 1.0 {
            run = 0;
        } else {
            run += 1;
            best = best.max(run);
        }
    }
    // m unobserved points in a row stand for m steps of the path
    (seen as f64 / n as f64, step * best as f64)
}

/// Normals at `params` blended from the key points' normals at parameters `keys`.
fn blend(
    e: &Evaluator<'_>,
    keys: &[f64],
    normals: &[Vector3<f64>],
    params: &[f64],
) -> Result<Vec<Vector3<f64>>, CurveError> {
    if normals.len() != keys.len() {
        return Err(CurveError::BadParams(format!(
            "one normal per key point ({} key points, {} normals)",
            keys.len(),
            normals.len()
        )));
    }
    let mut k: Vec<(f64, Vector3<f64>)> = keys
        .iter()
        .zip(normals)
        .filter_map(|(&u, n)| {
            let len = n.norm();
            (len.is_finite() && len > 0.0).then(|| (u, n / len))
        })
        .collect();
    if k.is_empty() {
        return Err(CurveError::BadParams(
            "at least one finite, non-zero key-point normal".into(),
        ));
    }
    k.sort_by(|a, b| a.0.total_cmp(&b.0));
    let us: Vec<f64> = k.iter().map(|x| x.0).collect();
    let closed = e.spline().closed;
    let (lo, hi) = e.domain();
    Ok(params
        .iter()
        .map(|&u| {
            let (a, b, w) = bracket(&us, u, closed, hi - lo);
            let (a, b) = (&k[a], &k[b]);
            let n = a.1 * (1.0 - w) + b.1 * w;
            let len = n.norm();
            if len > 1e-9 {
                n / len
            } else if w < 0.5 {
                a.1
            } else {
                b.1
            }
        })
        .collect())
}

stage_params! {
    /// Points along a curve at a fixed arc-length step (adjusted to divide the length evenly);
    /// carries the main/branch surface normals over from the key points when connected.
    pub struct ResampleArcLength {
        /// Distance between neighbouring path points along the curve.
        step: f64 = 1.0, unit "mm" range > 0.0,
        /// Path points the data do not support on both surfaces (`observed` = 0): "bridge"
        /// keeps them (on the model, marked), "omit" outputs only the observed stretches, each
        /// a `segment` (0, 1, 2 ...) welded as its own pass.
        unobserved: String = "bridge", unit "",
    }
}

impl Stage for ResampleArcLength {
    fn inputs(&self) -> Vec<PortSpec> {
        vec![
            PortSpec::new("curve", PortType::Curve, "the curve to sample"),
            PortSpec::new(
                "keypoints",
                PortType::Polyline,
                "key points with n1/n2 normals, blended onto the path points",
            )
            .optional(),
        ]
    }
    fn outputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::new(
            "points",
            PortType::Polyline,
            "evenly spaced path points (closed flag kept; no repeated end point)",
        )]
    }
    fn validate(&self) -> Result<(), String> {
        Unobserved::parse(&self.unobserved).map(|_| ())
    }
    fn run(&self, inputs: &Inputs, ctx: &mut StageContext) -> Result<Outputs, StageError> {
        let curve = inputs.curve("curve")?;
        let kp = inputs.polyline_opt("keypoints")?;
        if let Some(kp) = kp
            && kp.n1().is_none()
            && kp.n2().is_none()
        {
            ctx.warn("`keypoints` carry no normals: the path points get none");
        }
        let r = resample(curve, self.step, kp.map(|k| k.as_ref()))
            .map_err(|e| super::interpolate::stage_error("curve", e))?;
        let mode = Unobserved::parse(&self.unobserved).map_err(StageError::Failed)?;
        ctx.metric("length", r.length, "mm");
        ctx.metric("step", r.step, "mm");
        let mut fraction = 1.0;
        let mut gap = 0.0;
        if let Some(obs) = r.polyline.attrs.scalars(OBSERVED) {
            (fraction, gap) = observed_stats(obs, r.step, r.polyline.closed);
            ctx.metric("observed_fraction", fraction, "");
            ctx.metric("largest_unobserved_gap", gap, "mm");
            if fraction < 1.0 && mode == Unobserved::Bridge {
                ctx.warn(format!(
                    "{:.0} % of the path is observed on both surfaces; the rest (longest stretch \
                     {gap:.1} mm) is bridged on the model and marked observed = 0",
                    100.0 * fraction
                ));
            }
        }
        let points = match mode {
            Unobserved::Bridge => r.polyline,
            Unobserved::Omit => {
                let flagged = r.polyline.attrs.contains(OBSERVED);
                let cut = observed_only(&r.polyline).map_err(|e| match (flagged, kp) {
                    (true, _) => StageError::failed(e.to_string()),
                    (false, Some(_)) => StageError::Input {
                        port: "keypoints".into(),
                        msg: e.to_string(),
                    },
                    (false, None) => StageError::Input {
                        port: "keypoints".into(),
                        msg: format!("not connected: {e}"),
                    },
                })?;
                let omitted = cut.omitted_points as f64 * r.step;
                ctx.metric("segments", cut.segments as f64, "");
                ctx.metric("omitted_length", omitted, "mm");
                if fraction < 1.0 {
                    ctx.warn(format!(
                        "{:.0} % of the path is observed on both surfaces: {} segment(s) kept, \
                         {omitted:.1} mm left out (longest stretch {gap:.1} mm){}",
                        100.0 * fraction,
                        cut.segments,
                        if cut.dropped_runs > 0 {
                            format!(
                                ", {} observed stretch(es) of a single point dropped",
                                cut.dropped_runs
                            )
                        } else {
                            String::new()
                        }
                    ));
                }
                cut.polyline
            }
        };
        ctx.count("points", points.points.len() as u64);
        Ok(Outputs::new().with("points", Value::Polyline(Arc::new(points))))
    }
}

#[cfg(test)]
mod tests {
    use std::f64::consts::TAU;

    use seamflow_core::registry::Registry;

    use super::*;
    use crate::curves::interpolate::{interpolate_closed, interpolate_open};

    fn circle(m: usize, r: f64) -> Vec<Point3<f64>> {
        (0..m)
            .map(|i| {
                let a = TAU * i as f64 / m as f64;
                Point3::new(r * a.cos(), r * a.sin(), 5.0 * (2.0 * a).cos())
            })
            .collect()
    }

    #[test]
    fn closed_resampling_has_equal_steps_and_no_repeated_end() {
        let f = interpolate_closed(&circle(24, 50.0)).unwrap();
        let r = resample(&f.spline, 1.0, None).unwrap();
        let pts = &r.polyline.points;
        assert!(r.polyline.closed);
        assert!((r.step - 1.0).abs() < 0.5 / pts.len() as f64 + 1e-12);
        assert_eq!(pts.len() as f64, (r.length / r.step).round());
        // chord = arc - O(step³ κ²): with R ≈ 50 that is ~2e-5 mm
        for i in 0..pts.len() {
            let c = (pts[(i + 1) % pts.len()] - pts[i]).norm();
            assert!((c - r.step).abs() < 1e-3, "step {i}: {c}");
        }
        assert!((pts[0] - pts[pts.len() - 1]).norm() > 0.5);
        // the points are on the curve, in order of parameter
        assert!(r.params.windows(2).all(|w| w[1] > w[0]));
    }

    #[test]
    fn open_resampling_ends_on_the_end_point_and_matches_the_polyline_length() {
        let pts: Vec<_> = (0..8)
            .map(|i| Point3::new(10.0 * i as f64, 3.0 * (i as f64).sin(), 0.5 * i as f64))
            .collect();
        let f = interpolate_open(&pts).unwrap();
        let r = resample(&f.spline, 0.5, None).unwrap();
        let out = &r.polyline.points;
        assert!((out[0] - pts[0]).norm() < 1e-9);
        assert!((out[out.len() - 1] - pts[7]).norm() < 1e-9);
        let poly_len = Polyline::new(out.clone(), false).length();
        assert!(
            (poly_len - r.length).abs() < 1e-3,
            "{poly_len} vs {}",
            r.length
        );
        for w in out.windows(2) {
            assert!(((w[1] - w[0]).norm() - r.step).abs() < 1e-3);
        }
    }

    #[test]
    fn normals_are_blended_from_the_key_points() {
        // key points on a circle, normals_main radial, normals_branch constant +z
        let m = 12;
        let pts = circle(m, 40.0);
        let radial: Vec<_> = pts
            .iter()
            .map(|p| Vector3::new(p.x, p.y, 0.0).normalize())
            .collect();
        let mut kp = Polyline::new(pts, true);
        kp.attrs.set_vectors(N1, radial);
        kp.attrs.set_vectors(N2, vec![Vector3::z(); m]);
        let f = interpolate_closed(&kp.points).unwrap();
        let r = resample(&f.spline, 2.0, Some(&kp)).unwrap();
        let n1 = r.polyline.n1().unwrap();
        let n2 = r.polyline.n2().unwrap();
        assert_eq!(n1.len(), r.polyline.points.len());
        for (p, n) in r.polyline.points.iter().zip(n1) {
            let want = Vector3::new(p.x, p.y, 0.0).normalize();
            // linear blend of radial directions 30° apart: within ~1° of the true radial
            assert!(n.dot(&want) > (1.0f64).to_radians().cos(), "{n} vs {want}");
            assert!((n.norm() - 1.0).abs() < 1e-12);
        }
        assert!(n2.iter().all(|n| (n - Vector3::z()).norm() < 1e-12));
        // at a key point the normal is that key point's own
        let (u0, n0) = (r.params[0], n1[0]);
        assert!(u0.abs() < 1e-12 && (n0 - Vector3::x()).norm() < 1e-9);
    }

    #[test]
    fn observed_flags_and_scalars_follow_the_key_points() {
        // 12 key points on a circle; the 4th and 5th bridged (observed 0)
        let m = 12;
        let mut kp = Polyline::new(circle(m, 40.0), true);
        let mut obs = vec![1.0; m];
        obs[3] = 0.0;
        obs[4] = 0.0;
        kp.attrs.set_scalars(OBSERVED, obs);
        kp.attrs
            .set_scalars("weight", (0..m).map(|i| i as f64).collect());
        let f = interpolate_closed(&kp.points).unwrap();
        let r = resample(&f.spline, 1.0, Some(&kp)).unwrap();
        let o = r.polyline.attrs.scalars(OBSERVED).unwrap();
        let keys = project_all(&Evaluator::new(&f.spline).unwrap(), &kp.points);
        for (&u, &v) in r.params.iter().zip(o) {
            // unobserved exactly between key 2 and key 5 (both neighbours of a bridged key)
            let inside = u > keys[2] + 1e-9 && u < keys[5] - 1e-9;
            assert_eq!(v, if inside { 0.0 } else { 1.0 }, "u = {u}");
        }
        // a plain scalar is interpolated linearly: halfway between keys 1 and 2, 1.5
        let w = r.polyline.attrs.scalars("weight").unwrap();
        let mid = 0.5 * (keys[1] + keys[2]);
        let i = r.params.iter().position(|&u| u >= mid).unwrap();
        assert!((w[i] - 1.5).abs() < 0.05, "{}", w[i]);
        // the share and the longest gap: 3 of 12 key spans are bridged
        let (frac, gap) = observed_stats(o, r.step, true);
        assert!((frac - 0.75).abs() < 0.02, "{frac}");
        assert!(
            (gap - 0.25 * r.length).abs() < 2.0 * r.step,
            "{gap} of {}",
            r.length
        );
    }

    #[test]
    fn observed_stats_edge_cases() {
        assert_eq!(observed_stats(&[1.0, 1.0], 1.0, true), (1.0, 0.0));
        assert_eq!(observed_stats(&[0.0, 0.0, 0.0], 2.0, false), (0.0, 6.0));
        // a closed run across the start is one run
        let (f, g) = observed_stats(&[0.0, 1.0, 1.0, 0.0, 0.0], 1.0, true);
        assert_eq!((f, g), (0.4, 3.0));
        let (f, g) = observed_stats(&[0.0, 1.0, 1.0, 0.0, 0.0], 1.0, false);
        assert_eq!((f, g), (0.4, 2.0));
    }

    #[test]
    fn omit_keeps_the_observed_points_of_the_bridged_path_as_segments() {
        use seamflow_core::value::attributes::SEGMENT;
        // 12 key points on a circle; keys 3-4 and 8 bridged: two observed stretches, the
        // second across the start of the loop
        let m = 12;
        let mut kp = Polyline::new(circle(m, 40.0), true);
        let mut obs = vec![1.0; m];
        for k in [3, 4, 8] {
            obs[k] = 0.0;
        }
        kp.attrs.set_scalars(OBSERVED, obs);
        let f = interpolate_closed(&kp.points).unwrap();
        let curve = Value::Curve(Arc::new(f.spline));
        let reg = Registry::builtin();
        let stage = |mode: &str| {
            let mut p = serde_json::Map::new();
            p.insert("unobserved".into(), mode.into());
            reg.instantiate("ResampleArcLength", &p)
        };
        let run = |mode: &str, kp: Option<&Polyline>| {
            let mut inputs = Inputs::new().with("curve", curve.clone());
            if let Some(kp) = kp {
                inputs = inputs.with("keypoints", Value::Polyline(Arc::new(kp.clone())));
            }
            let mut ctx = StageContext::new("rs", None);
            let out = stage(mode).unwrap().run(&inputs, &mut ctx)?;
            let Some(Value::Polyline(p)) = out.get("points") else {
                panic!("no polyline")
            };
            Ok::<_, StageError>((p.as_ref().clone(), ctx))
        };
        let (bridge, _) = run("bridge", Some(&kp)).unwrap();
        let (omit, ctx) = run("omit", Some(&kp)).unwrap();
        let bo = bridge.attrs.scalars(OBSERVED).unwrap();
        // the omitted path is exactly the bridged path's observed points, from the stretch
        // that holds point 0, segment 0 first
        let kept: Vec<_> = (0..bridge.points.len()).filter(|&i| bo[i] >= 1.0).collect();
        let start = kept.iter().position(|&i| i > 0 && bo[i - 1] < 1.0).unwrap();
        let order: Vec<_> = kept[start..].iter().chain(&kept[..start]).collect();
        let order: Vec<_> = order.iter().map(|&&i| bridge.points[i]).collect();
        assert!(!omit.closed);
        assert_eq!(omit.points.len(), kept.len());
        let seg = omit.attrs.scalars(SEGMENT).unwrap();
        assert_eq!(seg.first(), Some(&0.0));
        assert_eq!(seg.last(), Some(&1.0));
        assert!(seg.windows(2).all(|w| w[1] >= w[0]));
        let s0 = seg.iter().filter(|&&s| s == 0.0).count();
        // segment 0 is keys 9..3 across the start (6 spans), segment 1 keys 5..8 (2 spans)
        assert!(
            s0 > 2 * (omit.points.len() - s0),
            "{s0} of {}",
            omit.points.len()
        );
        let mut sorted = omit.points.clone();
        let key = |p: &Point3<f64>| (p.x.to_bits(), p.y.to_bits(), p.z.to_bits());
        sorted.sort_by_key(key);
        let mut want = order.clone();
        want.sort_by_key(key);
        assert_eq!(sorted, want);
        assert!(
            omit.attrs
                .scalars(OBSERVED)
                .unwrap()
                .iter()
                .all(|&o| o == 1.0)
        );
        let log = ctx.log();
        assert_eq!(log.metrics.get("segments"), Some(2.0));
        let omitted = log.metrics.get("omitted_length").unwrap();
        let step = log.metrics.get("step").unwrap();
        assert!(
            (omitted - step * (bridge.points.len() - kept.len()) as f64).abs() < 1e-9,
            "{omitted}"
        );
        // the bridge is the default and unchanged
        let mut p = serde_json::Map::new();
        p.insert("step".into(), 1.0.into());
        let plain = reg.instantiate("ResampleArcLength", &p).unwrap();
        let mut ctx = StageContext::new("rs", None);
        let out = plain
            .run(
                &Inputs::new()
                    .with("curve", curve.clone())
                    .with("keypoints", Value::Polyline(Arc::new(kp.clone()))),
                &mut ctx,
            )
            .unwrap();
        let Some(Value::Polyline(plain)) = out.get("points") else {
            panic!("no polyline")
        };
        assert_eq!(plain.as_ref(), &bridge);
        // nothing observed, no flags, no key points, a bad mode: clear errors
        let mut none = kp.clone();
        none.attrs.set_scalars(OBSERVED, vec![0.0; m]);
        let e = run("omit", Some(&none)).unwrap_err().to_string();
        assert!(
            e.contains("no stretch of the seam was measured on both surfaces"),
            "{e}"
        );
        let mut bare = kp.clone();
        bare.attrs.remove(OBSERVED);
        let e = run("omit", Some(&bare)).unwrap_err().to_string();
        assert!(
            e.contains("keypoints") && e.contains("no `observed` attribute"),
            "{e}"
        );
        let e = run("omit", None).unwrap_err().to_string();
        assert!(e.contains("not connected"), "{e}");
        let e = stage("skip").err().unwrap().to_string();
        assert!(e.contains("\"bridge\"") && e.contains("\"omit\""), "{e}");
    }

    #[test]
    fn stage_checks_step_and_reports_length() {
        let reg = Registry::builtin();
        let mut p = serde_json::Map::new();
        p.insert("step".into(), 0.0.into());
        assert!(reg.instantiate("ResampleArcLength", &p).is_err());
        p.insert("step".into(), 1.0.into());
        let st = reg.instantiate("ResampleArcLength", &p).unwrap();
        let f = interpolate_closed(&circle(16, 30.0)).unwrap();
        let mut ctx = StageContext::new("rs", None);
        let out = st
            .run(
                &Inputs::new().with("curve", Value::Curve(Arc::new(f.spline))),
                &mut ctx,
            )
            .unwrap();
        let n = out.get("points").unwrap().size();
        let len = ctx.log().metrics.get("length").unwrap();
        assert_eq!(n as f64, len.round());
        assert!(len > TAU * 30.0);
    }
}
