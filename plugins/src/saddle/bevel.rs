//! `BevelGroove`: the groove root of a bevelled branch end, and the groove's outer edges
//! (issue 11, item 5; `graphs/saddle_bevel.ron`).
//!
//! A branch end bevelled at θ from its axis over a slant width w leaves a groove between the
//! bevel face and the main pipe. The seam a welder needs is the **root**, where the face meets
//! the main pipe; it lies w·sin θ inside the branch's outer surface, so the intersection of
//! the outer surfaces (the seam of an unbevelled branch) is up to ~2 mm off, in air. For
//! weaving and multi-pass welds the groove's **outer edges** are wanted too: the face's top
//! edge on the branch, and the main pipe's point under it along the main's normal at the root.
//!
//! The input seam is `SeamRefine`'s, made with a corner zone wider than the bevel's rise (so
//! both surface fits skip the face): it is where the *real outer* surfaces would cross. At
//! each of its stations P, every scan point q within `radius` gets two coordinates, its
//! heights above the two real surfaces there: `m = d_main(q) − d_main(P)` and
//! `b = d_branch(q) − d_branch(P)` (signed distances from the fitted surfaces, so their
//! curvature is exact, offset to pass through P). On the face both are linear in the distance
//! along it, so the face is the line `b = c₀ + c₁·m (+ c₂·y)` (y: along the seam), with c₀ < 0
//! the root's inset and `−c₀/c₁` the top edge's height above the main.
//!
//! The fit: a robust (Tukey IRLS) line through the points deeper than `clearance` inside the
//! branch and higher than it above the main; then, twice, a refit on the points within 3σ of
//! the line whose position *along* the face lies away from both of its ends by 2.5σ (the
//! ends are corners where main or branch points crowd in; choosing by the position along the
//! face rather than by a noisy coordinate keeps the noise distribution symmetric, so the
//! choice does not bias the line; σ: the larger of the line fit's robust scale and the
//! surface fits' RMSE). A station whose fit fails (too few points, a face shorter than 5σ, a slope or inset out of range) is *unobserved* and takes the median of its
//! neighbours' faces; the observed stations' faces are smoothed by a median over `window`
//! stations on each side. Root and top edge are then where the two offset surfaces cross in
//! the plane normal to the seam ([`solve_two_surfaces`]): the root on the main surface and
//! the branch surface offset by c₀, the top edge on the branch surface and the main surface
//! offset by −c₀/c₁.

use std::sync::Arc;

use nalgebra::{Matrix3, Point3, Vector3};
use seamflow_core::stage::{Inputs, Outputs, PortSpec, Stage, StageContext, StageError};
use seamflow_core::value::attributes::OBSERVED;
use seamflow_core::value::{Metrics, Polyline, PortType, Value};
use seamflow_core::{PointCloud, stage_params};

use super::SurfacePair;
use super::geometry::{LocalOffset, check_pair, solve_two_surfaces, surface_radial};

const TUKEY_C: f64 = 4.685;

/// Options of [`bevel_groove`] (the stage's parameters).
#[derive(Debug, Clone, PartialEq)]
pub struct BevelOptions {
    pub radius: f64,
    pub clearance: f64,
    pub max_inset: f64,
    pub min_points: usize,
    pub window: usize,
    pub uniform: bool,
}

impl Default for BevelOptions {
    fn default() -> Self {
        BevelGroove::default().options()
    }
}

/// The face at one station: `b = inset + slope·m` (heights above the branch / main).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Face {
    /// c₀: the root's height above the branch's outer surface (negative: inside it), mm.
    pub inset: f64,
    /// c₁ = db/dm along the face.
    pub slope: f64,
}

impl Face {
    /// The top edge's height above the main surface (mm).
    pub fn rise(&self) -> f64 {
        -self.inset / self.slope
    }
}

/// The result of [`bevel_groove`].
#[derive(Debug, Clone)]
pub struct BevelResult {
    /// The root, with the main (n1) and the branch's (n2) outward normals, `observed`.
    pub root: Polyline,
    /// The bevel's top edge on the branch.
    pub edge_branch: Polyline,
    /// The main pipe's point under the top edge.
    pub edge_main: Polyline,
    /// Per station: its own fit (`None`: unobserved) and the face applied.
    pub faces: Vec<(Option<Face>, Face)>,
}

/// Why no groove could be found.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BevelError {
    #[error("the seam has {0} points; need at least 3")]
    ShortSeam(usize),
    #[error("{0}")]
    BadModel(String),
    #[error(
        "no bevel face found at any of the {0} stations: no points lie in a groove between the \
         branch's outer surface and the main pipe (is the branch end bevelled, and was the \
         seam refined with a corner zone wider than the bevel?)"
    )]
    NoFace(usize),
}

/// The points of one station: (m, b, y) and the IRLS scratch.
#[derive(Default)]
struct StationData {
    m: Vec<f64>,
    b: Vec<f64>,
    y: Vec<f64>,
    tmp: Vec<f64>,
}

fn median(v: &mut [f64]) -> f64 {
    let k = v.len() / 2;
    *v.select_nth_unstable_by(k, f64::total_cmp).1
}

/// Weighted least squares of b = c0 + c1·m + c2·y over the points `keep` selects, with Tukey
/// weights on the residuals from `start` (scale from their MAD); `None` when singular or
/// short of `min_points`.
fn fit_line(
    s: &mut StationData,
    start: [f64; 3],
    keep: impl Fn(f64, f64) -> bool,
    min_points: usize,
) -> Option<([f64; 3], f64)> {
    let mut c = start;
    let mut sigma = 0.0;
    for _ in 0..10 {
        let resid = |k: usize, c: &[f64; 3]| s.b[k] - c[0] - c[1] * s.m[k] - c[2] * s.y[k];
        let idx: Vec<usize> = (0..s.m.len()).filter(|&k| keep(s.m[k], s.b[k])).collect();
        if idx.len() < min_points {
            return None;
        }
        s.tmp.clear();
        s.tmp.extend(idx.iter().map(|&k| resid(k, &c).abs()));
        sigma = (1.4826 * median(&mut s.tmp)).max(1e-3);
        let cut = TUKEY_C * sigma;
        let mut h = Matrix3::<f64>::zeros();
        let mut g = Vector3::<f64>::zeros();
        let mut used = 0;
        for &k in &idx {
            let u = resid(k, &c) / cut;
            if u.abs() >= 1.0 {
                continue;
            }
            let w = (1.0 - u * u).powi(2);
            let j = Vector3::new(1.0, s.m[k], s.y[k]);
            h += j * j.transpose() * w;
            g += j * (w * s.b[k]);
            used += 1;
        }
        if used < min_points {
            return None;
        }
        let p = h.cholesky()?.solve(&g);
        let moved = (p[0] - c[0]).abs() + (p[1] - c[1]).abs() + (p[2] - c[2]).abs();
        c = [p[0], p[1], p[2]];
        if moved < 1e-9 {
            break;
        }
    }
    Some((c, sigma))
}

/// The face at one station from its points, or `None` (module doc).
fn fit_face(s: &mut StationData, opts: &BevelOptions, noise: f64) -> Option<Face> {
    let clear = opts.clearance.max(2.0 * noise);
    let max_inset = opts.max_inset;
    // first guess: the points clearly in the groove, the median slope 1 (θ = 45°)
    let in_groove =
        |m: f64, b: f64| m > clear && b < -clear && b > -max_inset && m < 3.0 * max_inset;
    s.tmp.clear();
    s.tmp.extend(
        (0..s.m.len())
            .filter(|&k| in_groove(s.m[k], s.b[k]))
            .map(|k| s.b[k] - s.m[k]),
    );
    if s.tmp.len() < opts.min_points {
        return None;
    }
    let c0 = median(&mut s.tmp);
    let (mut c, mut sigma) = fit_line(s, [c0, 1.0, 0.0], in_groove, opts.min_points)?;
    for _ in 0..2 {
        let face = Face {
            inset: c[0],
            slope: c[1],
        };
        if !(face.inset < 0.0 && face.inset > -max_inset && face.slope > 0.1 && face.slope < 10.0) {
            return None;
        }
        // position along the face: 0 at the root, 1 at the top edge, by the foot on the line
        let (rise, depth) = (face.rise(), -face.inset);
        let len = rise.hypot(depth);
        let (dir_m, dir_b) = (rise / len, depth / len);
        let margin = 2.5 * sigma.max(noise);
        if len < 2.0 * margin {
            return None;
        }
        let band = 3.0 * sigma.max(noise) * (1.0 + face.slope * face.slope).sqrt();
        let keep = |m: f64, b: f64| {
            let along = m * dir_m + (b - face.inset) * dir_b;
            (b - face.inset - face.slope * m).abs() < band && along > margin && along < len - margin
        };
        (c, sigma) = fit_line(s, c, keep, opts.min_points)?;
    }
    let face = Face {
        inset: c[0],
        slope: c[1],
    };
    (face.inset < 0.0 && face.inset > -max_inset && face.slope > 0.1 && face.slope < 10.0)
        .then_some(face)
}

/// Root and groove edges along `seam` (module doc).
pub fn bevel_groove(
    cloud: &PointCloud,
    pair: impl Into<SurfacePair>,
    seam: &Polyline,
    opts: &BevelOptions,
) -> Result<BevelResult, BevelError> {
    let pair = &pair.into();
    check_pair(pair).map_err(BevelError::BadModel)?;
    let pts: Vec<Point3<f64>> = seam
        .points
        .iter()
        .copied()
        .filter(|p| p.coords.iter().all(|c| c.is_finite()))
        .collect();
    let n = pts.len();
    if n < 3 {
        return Err(BevelError::ShortSeam(n));
    }
    let closed = seam.closed;
    let noise = pair.main_rmse().min(pair.branch_rmse());
    let tree = cloud.kdtree();
    let cpts = cloud.points();
    let heights = |q: &Point3<f64>| -> Option<(f64, f64)> {
        Some((
            surface_radial(&pair.main, q)?.0,
            surface_radial(&pair.branch, q)?.0,
        ))
    };
    let mut tangents = Vec::with_capacity(n);
    let mut own = Vec::with_capacity(n);
    let mut idx = Vec::new();
    let mut sd = StationData::default();
    for i in 0..n {
        let (prev, next) = match (closed, i) {
            (_, i) if i > 0 && i + 1 < n => (pts[i - 1], pts[i + 1]),
            (true, 0) => (pts[n - 1], pts[1]),
            (true, _) => (pts[n - 2], pts[0]),
            (false, 0) => (pts[0], pts[1]),
            (false, _) => (pts[n - 2], pts[n - 1]),
        };
        let t = (next - prev)
            .try_normalize(1e-12)
            .unwrap_or_else(Vector3::x);
        tangents.push(t);
        let p = pts[i];
        let Some((h1, h2)) = heights(&p) else {
            own.push(None);
            continue;
        };
        sd.m.clear();
        sd.b.clear();
        sd.y.clear();
        tree.within(&p.cast::<f32>(), opts.radius as f32, &mut idx);
        for &j in &idx {
            let q = cpts[j as usize].cast::<f64>();
            if let Some((d1, d2)) = heights(&q) {
                sd.m.push(d1 - h1);
                sd.b.push(d2 - h2);
                sd.y.push((q - p).dot(&t));
            }
        }
        own.push(fit_face(&mut sd, opts, noise));
    }
    let observed = own.iter().flatten().count();
    if observed == 0 {
        return Err(BevelError::NoFace(n));
    }
    // applied: the median of the observed faces within `window` stations (widened until one
    // is found), each of inset and rise
    let mut all: Vec<f64> = own.iter().flatten().map(|f| f.inset).collect();
    let uniform_inset = median(&mut all);
    let mut faces = Vec::with_capacity(n);
    for i in 0..n {
        let mut w = opts.window;
        let face = loop {
            let mut ins = Vec::new();
            let mut rises = Vec::new();
            for k in -(w as isize)..=(w as isize) {
                let j = i as isize + k;
                let j = if closed {
                    j.rem_euclid(n as isize) as usize
                } else if j < 0 || j >= n as isize {
                    continue;
                } else {
                    j as usize
                };
                if let Some(f) = own[j] {
                    ins.push(f.inset);
                    rises.push(f.rise());
                }
            }
            if !ins.is_empty() {
                let (local, rise) = (median(&mut ins), median(&mut rises));
                let inset = if opts.uniform { uniform_inset } else { local };
                break Face {
                    inset,
                    slope: -inset / rise,
                };
            }
            w *= 2;
        };
        faces.push((own[i], face));
    }
    let offset = |o: f64| LocalOffset {
        offset: o,
        tilt: Vector3::zeros(),
    };
    let max_step = 4.0 * opts.max_inset;
    let mut root = Vec::with_capacity(n);
    let mut top = Vec::with_capacity(n);
    let mut under = Vec::with_capacity(n);
    let (mut n1, mut n2) = (Vec::with_capacity(n), Vec::with_capacity(n));
    for i in 0..n {
        let (p, t, face) = (pts[i], tangents[i], faces[i].1);
        let (h1, h2) = heights(&p).unwrap_or((0.0, 0.0));
        let r = solve_two_surfaces(
            pair,
            &p,
            &t,
            &offset(h1),
            &offset(h2 + face.inset),
            max_step,
        )
        .unwrap_or(p);
        let e = solve_two_surfaces(
            pair,
            &p,
            &t,
            &offset(h1 + face.rise()),
            &offset(h2),
            max_step,
        )
        .unwrap_or(p);
        let (e1, e2) = match (
            surface_radial(&pair.main, &r),
            surface_radial(&pair.branch, &r),
        ) {
            (Some((_, a)), Some((_, b))) => (a, b),
            _ => (Vector3::zeros(), Vector3::zeros()),
        };
        // the main point under the top edge: along the main normal at the root, onto the main
        // surface offset like the root's (a step of Newton on the height is exact to O(κ·h²))
        let mut m = e;
        for _ in 0..3 {
            let d = surface_radial(&pair.main, &m).map_or(0.0, |(d, _)| d - h1);
            m -= e1 * d;
        }
        n1.push(e1);
        // n2: the branch's outer normal, not the face's (`TorchPoses` finds the branch axis as
        // the direction normal to every n2, which a face tilted by ≥ 35° would hide)
        n2.push(e2);
        root.push(r);
        top.push(e);
        under.push(m);
    }
    let mut root = Polyline::new(root, closed).with_normals(n1, n2);
    root.attrs.set_scalars(
        OBSERVED,
        own.iter()
            .map(|f| f64::from(u8::from(f.is_some())))
            .collect(),
    );
    Ok(BevelResult {
        root,
        edge_branch: Polyline::new(top, closed),
        edge_main: Polyline::new(under, closed),
        faces,
    })
}

stage_params! {
    /// The groove root of a bevelled branch end as the seam, and the groove's outer edges
    /// (the bevel's top edge on the branch, the main pipe under it), measured at each station
    /// of a refined outer-surface seam by a robust line fit of the bevel face in the heights
    /// above both surfaces.
    pub struct BevelGroove {
        /// Radius of the neighbourhood gathered around a station.
        radius: f64 = 5.0, unit "mm" range > 0.0,
        /// Face points lie at least this far inside the branch's outer surface and above the
        /// main pipe in the first fit (raised to 2 × the fits' RMSE for noisy scans).
        clearance: f64 = 0.3, unit "mm" range >= 0.0,
        /// Deepest root inset accepted: a bevel deeper than this is not looked for.
        max_inset: f64 = 4.0, unit "mm" range > 0.0,
        /// Fewest face points for a station's own fit.
        min_points: usize = 12, unit "" range >= 3,
        /// Stations on each side whose faces' median is applied (0: each its own).
        window: usize = 3, unit "",
        /// A bevel machined with one slant width and angle all around: its root inset is the
        /// median of every observed station's (a face 1–3 mm wide, seen at a grazing angle,
        /// gives each station's inset to a few tenths of a mm only); the rise, which varies
        /// with the angle between the surfaces around the loop, stays the `window` median.
        uniform: bool = true, unit "",
    }
}

impl BevelGroove {
    /// The parameters as [`BevelOptions`].
    pub fn options(&self) -> BevelOptions {
        BevelOptions {
            radius: self.radius,
            clearance: self.clearance,
            max_inset: self.max_inset,
            min_points: self.min_points,
            window: self.window,
            uniform: self.uniform,
        }
    }
}

impl Stage for BevelGroove {
    fn inputs(&self) -> Vec<PortSpec> {
        vec![
            PortSpec::cloud("cloud", "the scan near the seam (raw or denoised points)"),
            PortSpec::new(
                "pipes",
                PortType::Surfaces,
                "the fitted main member and branch",
            ),
            PortSpec::new(
                "seam",
                PortType::Polyline,
                "the outer surfaces' seam, e.g. SeamRefine's keypoints (corner > the bevel's rise)",
            ),
        ]
    }
    fn outputs(&self) -> Vec<PortSpec> {
        vec![
            PortSpec::new(
                "root",
                PortType::Polyline,
                "the groove root per station, with main / branch normals and `observed`",
            ),
            PortSpec::new(
                "edge_branch",
                PortType::Polyline,
                "the bevel's top edge on the branch",
            ),
            PortSpec::new(
                "edge_main",
                PortType::Polyline,
                "the main pipe's point under the top edge",
            ),
            PortSpec::new(
                "metrics",
                PortType::Metrics,
                "stations observed, the median root inset and top-edge rise",
            ),
        ]
    }
    fn run(&self, inputs: &Inputs, ctx: &mut StageContext) -> Result<Outputs, StageError> {
        let cloud = inputs.nonempty_cloud("cloud")?;
        let pair = SurfacePair::from_input(inputs, "pipes")?;
        let seam = inputs.polyline("seam")?;
        let (clean, bad) = cloud.drop_non_finite();
        if bad > 0 {
            ctx.warn(format!("ignored {bad} points with non-finite coordinates"));
        }
        let res = bevel_groove(&clean, pair, seam, &self.options()).map_err(|e| match e {
            BevelError::BadModel(msg) => StageError::Input {
                port: "pipes".into(),
                msg,
            },
            BevelError::ShortSeam(_) => StageError::Input {
                port: "seam".into(),
                msg: e.to_string(),
            },
            BevelError::NoFace(_) => StageError::failed(e.to_string()),
        })?;
        let total = res.faces.len();
        let observed = res.faces.iter().filter(|f| f.0.is_some()).count();
        let mut inset: Vec<f64> = res.faces.iter().map(|f| -f.1.inset).collect();
        let mut rise: Vec<f64> = res.faces.iter().map(|f| f.1.rise()).collect();
        let (inset, rise) = (median(&mut inset), median(&mut rise));
        let mut metrics = Metrics::default();
        for (k, v, u) in [
            ("stations_total", total as f64, ""),
            ("stations_observed", observed as f64, ""),
            ("root_inset_median", inset, "mm"),
            ("edge_rise_median", rise, "mm"),
        ] {
            metrics.insert(k, v, u);
            ctx.metric(k, v, u);
        }
        if observed * 2 < total {
            ctx.warn(format!(
                "the bevel face was measured at only {observed} of {total} stations; the rest \
                 take their neighbours' face (marked unobserved)"
            ));
        }
        Ok(Outputs::new()
            .with("root", Value::Polyline(Arc::new(res.root)))
            .with("edge_branch", Value::Polyline(Arc::new(res.edge_branch)))
            .with("edge_main", Value::Polyline(Arc::new(res.edge_main)))
            .with("metrics", Value::Metrics(Arc::new(metrics))))
    }
}

#[cfg(test)]
mod tests {
    use seamflow_core::stage::StageParams;
    use seamflow_core::value::Polyline;

    use super::super::cylinder_fit::{FitOptions, fit_pipes};
    use super::super::intersection::intersect_pipes;
    use super::super::testutil::{Joint, scan};
    use super::*;

    #[test]
    fn a_square_end_has_no_groove_and_bad_inputs_are_errors() {
        let j = Joint::tee(40.0, 20.0);
        let s = scan(&j, 3.0, 0.05, 0.0, 21);
        let fit = fit_pipes(&s.cloud, &FitOptions::default()).unwrap();
        let prior = intersect_pipes(&fit.model, 0.5).unwrap();
        match bevel_groove(&s.cloud, &fit.model, &prior, &BevelOptions::default()) {
            Err(BevelError::NoFace(n)) => assert_eq!(n, prior.points.len()),
            other => panic!("expected NoFace, got {other:?}"),
        }
        let short = Polyline::new(prior.points[..2].to_vec(), false);
        assert_eq!(
            bevel_groove(&s.cloud, &fit.model, &short, &BevelOptions::default()).unwrap_err(),
            BevelError::ShortSeam(2)
        );
        for bad in [
            BevelGroove {
                radius: 0.0,
                ..Default::default()
            },
            BevelGroove {
                clearance: f64::NAN,
                ..Default::default()
            },
            BevelGroove {
                min_points: 2,
                ..Default::default()
            },
        ] {
            assert!(bad.check_ranges().is_err());
        }
    }
}
