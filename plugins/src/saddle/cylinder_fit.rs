//! `CylinderFit`: the main and the branch pipe from a cloud with (unoriented) normals, radii
//! unknown.
//!
//! 1. RANSAC on points + normals. Two oriented samples (p₁, n₁), (p₂, n₂) on one cylinder
//!    give its axis direction a = n₁ × n₂ (both normals are perpendicular to the axis); in the
//!    plane normal to a the two normal lines meet at the axis, and their lengths from the
//!    samples are the radius (the two-point-with-normals minimal sample of Schnabel, Wahl &
//!    Klein 2007, "Efficient RANSAC for point-cloud shape detection"). Hypotheses are scored
//!    with the MSAC truncated-quadratic loss (Torr & Zisserman 2000) over points whose normal
//!    agrees with the radial direction, on a random subset; the best few are refined locally
//!    (LO-RANSAC, Chum et al. 2003) and the one with most inliers wins. The hypothesis loop
//!    is the shared [`crate::ransac`] skeleton with the cylinder as its model.
//! 2. Least squares: Gauss–Newton on the radial residuals ρᵢ − r (axis point 2 dof, direction
//!    2 dof, radius), f64, iteratively reweighted with Tukey's biweight (c = 4.685 σ, σ from
//!    the MAD), the inlier gate shrinking to 4 σ.
//! 3. The largest cylinder first; its points are removed and the second is found the same way;
//!    then each is refitted once on the points closer to it than to the other (so the corner
//!    where the pipes meet does not bias either).
//!
//! Main = the larger radius. Tie-break when the radii differ by less than 2 %: the branch is the
//! pipe whose points lie on one side of the other pipe's axis (it ends on the main pipe; the
//! main pipe runs through under the branch). With radius hints, the assignment that matches
//! the hints better wins. The branch axis is oriented out of the joint (away from the main
//! pipe), the main axis so that it makes an acute angle with the branch axis (for a tee:
//! largest world component positive); each axis point is the foot of the common perpendicular
//! of the two axes. Deterministic for a given `seed` (own PRNG, ordered reductions).

use std::sync::Arc;

use crate::saddle::PipeModel;
use nalgebra::{Point3, SMatrix, SVector, Unit, Vector3};
use rayon::prelude::*;
use seamflow_core::params::Range;
use seamflow_core::stage::{Inputs, Outputs, PortSpec, Stage, StageContext, StageError};
use seamflow_core::value::{Cylinder, Metrics, PortType, Value};
use seamflow_core::{PointCloud, stage_params};

use super::geometry::{axis_angle_deg, axis_distance, closest_params, perp_basis};
use seamflow_core::rng::{Random, SplitMix64};

use crate::ransac::{self, Budget, Model};

/// Axes closer than this are "parallel": two parallel pipes do not make a saddle joint.
const MIN_AXIS_ANGLE_DEG: f64 = 5.0;
/// Radii closer than this (relative) are a tie, broken by the one-sidedness test.
const RADIUS_TIE: f64 = 0.02;
/// Hypotheses from two normals closer than this are too ill-conditioned to try.
const MIN_SAMPLE_ANGLE_DEG: f64 = 10.0;
/// Tukey biweight constant (95 % efficiency at the Gaussian).
const TUKEY_C: f64 = 4.685;
/// Hypotheses refined locally per RANSAC run.
const LOCAL_REFINE: usize = 3;

/// Options of [`fit_pipes`] (the stage's parameters, in library form).
#[derive(Debug, Clone, PartialEq)]
pub struct FitOptions {
    /// RANSAC inlier band (mm); the refinement gate starts here and may grow to 2×.
    pub eps: f64,
    /// Largest angle between a point's normal and the radial direction for an inlier (deg).
    pub normal_tolerance_deg: f64,
    /// Hypotheses per RANSAC run.
    pub iterations: usize,
    pub seed: u64,
    /// Random points that RANSAC draws from and refines on.
    pub sample_points: usize,
    /// Random points each hypothesis is scored on.
    pub score_points: usize,
    /// At most this many points (evenly strided) in the final least-squares fits.
    pub refine_points: usize,
    pub min_radius: f64,
    pub max_radius: f64,
    pub main_radius: Option<f64>,
    pub branch_radius: Option<f64>,
    /// Hinted radii are accepted within ± this (mm).
    pub radius_tolerance: f64,
    /// Fewest inliers (cloud points) for a pipe to count as found.
    pub min_inliers: usize,
}

impl FitOptions {
    /// Every option in range, or what is not (the stages' `validate`).
    pub fn check(&self) -> Result<(), String> {
        for (name, v) in [
            ("eps", self.eps),
            ("radius_tolerance", self.radius_tolerance),
            ("min_radius", self.min_radius),
            ("max_radius", self.max_radius),
        ] {
            Range::gt(0.0).check(name, v, "mm")?;
        }
        if self.max_radius <= self.min_radius {
            return Err(format!(
                "max_radius ({}) must exceed min_radius ({}) mm",
                self.max_radius, self.min_radius
            ));
        }
        if !(self.normal_tolerance_deg > 0.0 && self.normal_tolerance_deg <= 90.0) {
            return Err(format!(
                "normal_tolerance must be in (0, 90] deg, got {}",
                self.normal_tolerance_deg
            ));
        }
        for (name, v) in [
            ("iterations", self.iterations),
            ("sample_points", self.sample_points),
            ("score_points", self.score_points),
            ("refine_points", self.refine_points),
        ] {
            Range::ge(1.0).check(name, v as f64, "")?;
        }
        check_hint("main_radius", self.main_radius)?;
        check_hint("branch_radius", self.branch_radius)
    }
}

impl Default for FitOptions {
    fn default() -> Self {
        CylinderFit::default().options()
    }
}

/// The result of [`fit_pipes`]: the two pipes and the indices of their inliers in the cloud.
#[derive(Debug, Clone)]
pub struct PipeFit {
    pub model: PipeModel,
    pub main_inliers: Vec<u32>,
    pub branch_inliers: Vec<u32>,
    /// Things the caller should tell the user (hint mismatch, tie-break used, ...).
    pub notes: Vec<String>,
}

/// Why no pair of pipes could be fitted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    #[error("the cloud has no normals: CylinderFit needs them (add a normals stage before it)")]
    NoNormals,
    #[error(
        "too few usable points ({found} with finite position and normal; need at least {need})"
    )]
    TooFewPoints { found: usize, need: usize },
    #[error(
        "no cylinder found among {points} points (best hypothesis: {best} inliers, need {need}); \
         a plane or noise has none — is this a pipe joint, and are min_radius/max_radius \
         ({min_r} / {max_r} mm) and the radius hints right?"
    )]
    NoCylinder {
        points: usize,
        best: usize,
        need: usize,
        min_r: f64,
        max_r: f64,
    },
    #[error(
        "found only one pipe (radius {radius:.2} mm, {inliers} inliers): no second cylinder with \
         at least {need} inliers among the {remaining} remaining points — is the branch visible?"
    )]
    OnlyOnePipe {
        radius: f64,
        inliers: usize,
        remaining: usize,
        need: usize,
    },
    #[error(
        "the two cylinders are parallel (axes {angle:.2}° apart; radii {r1:.2} and {r2:.2} mm): \
         not a branch on a main pipe"
    )]
    Parallel { angle: f64, r1: f64, r2: f64 },
    #[error(
        "the best cylinder ({inliers} points) refines to radius {radius:.1} mm, outside \
         min_radius..max_radius ({min_r} .. {max_r} mm): a flat or curved patch, not a tube"
    )]
    RadiusOutOfRange {
        radius: f64,
        inliers: usize,
        min_r: f64,
        max_r: f64,
    },
}

/// A cylinder while it is being fitted: axis through `c` along unit `a`, radius `r`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Cyl {
    c: Point3<f64>,
    a: Vector3<f64>,
    r: f64,
}

impl Cyl {
    /// (signed distance, outward radial unit vector, axial coordinate).
    #[inline]
    fn eval(&self, p: &Point3<f64>) -> (f64, Vector3<f64>, f64) {
        let d = p - self.c;
        let t = d.dot(&self.a);
        let w = d - self.a * t;
        let rho = w.norm();
        let e = if rho > 1e-12 {
            w / rho
        } else {
            Vector3::zeros()
        };
        (rho - self.r, e, t)
    }

    #[inline]
    fn dist(&self, p: &Point3<f64>) -> f64 {
        let d = p - self.c;
        (d - self.a * d.dot(&self.a)).norm() - self.r
    }

    fn to_cylinder(self, rmse: f64, inliers: usize) -> Cylinder {
        Cylinder {
            point: self.c,
            axis: Unit::new_normalize(self.a),
            radius: self.r,
            rmse,
            inliers,
        }
    }
}

/// The usable points of the cloud, with f64 access.
struct Data<'a> {
    pts: &'a [Point3<f32>],
    nrm: &'a [Vector3<f32>],
    cos_tol: f64,
}

impl Data<'_> {
    #[inline]
    fn p(&self, i: u32) -> Point3<f64> {
        self.pts[i as usize].cast::<f64>()
    }
    #[inline]
    fn n(&self, i: u32) -> Vector3<f64> {
        self.nrm[i as usize].cast::<f64>()
    }
    /// Whether the (unoriented) normal of point `i` is within tolerance of radial `e`.
    #[inline]
    fn normal_ok(&self, i: u32, e: &Vector3<f64>) -> bool {
        let n = self.n(i);
        n.dot(e).abs() >= self.cos_tol * n.norm()
    }
}

/// A cylinder from two points with normals (see the module doc), or `None` when the sample is
/// degenerate or inconsistent.
fn hypothesis(
    p1: &Point3<f64>,
    n1: &Vector3<f64>,
    p2: &Point3<f64>,
    n2: &Vector3<f64>,
    eps: f64,
) -> Option<Cyl> {
    let n1 = n1.try_normalize(1e-12)?;
    let n2 = n2.try_normalize(1e-12)?;
    let a = n1.cross(&n2);
    let s = a.norm();
    if s < MIN_SAMPLE_ANGLE_DEG.to_radians().sin() {
        return None;
    }
    let a = a / s;
    let (u, v) = perp_basis(&a);
    // 2-D lines s·n1' (through the origin = p1) and q' + t·n2' in the (u, v) plane
    let q = p2 - p1;
    let (qx, qy) = (q.dot(&u), q.dot(&v));
    let (ax, ay) = (n1.dot(&u), n1.dot(&v));
    let (bx, by) = (n2.dot(&u), n2.dot(&v));
    // s·(ax, ay) − t·(bx, by) = (qx, qy)
    let det = -ax * by + bx * ay;
    if det.abs() < 1e-9 {
        return None;
    }
    let sp = (-qx * by + bx * qy) / det;
    let tp = (ax * qy - ay * qx) / det;
    let (r1, r2) = (sp.abs(), tp.abs());
    let r = 0.5 * (r1 + r2);
    if (r1 - r2).abs() > 2.0 * eps + 0.1 * r {
        return None;
    }
    let c = p1 + n1 * sp;
    Some(Cyl { c, a, r })
}

/// Which radii a RANSAC run may accept, and which axes it must avoid.
struct Accept {
    windows: Vec<(f64, f64)>,
    avoid_axis: Option<Vector3<f64>>,
    /// A unit direction and the least |cos| of the angle between it and the axis.
    near_axis: Option<(Vector3<f64>, f64)>,
}

impl Accept {
    fn ok(&self, c: &Cyl) -> bool {
        self.windows.iter().any(|&(lo, hi)| c.r >= lo && c.r <= hi)
            && self
                .avoid_axis
                .is_none_or(|ax| axis_angle_deg(&ax, &c.a) >= MIN_AXIS_ANGLE_DEG)
            && self
                .near_axis
                .is_none_or(|(v, cos_min)| v.dot(&c.a).abs() >= cos_min * c.a.norm())
    }
}

/// MSAC score of `c` over `set`: Σ max(0, 1 − (d/eps)²) over normal-compatible points.
fn msac(data: &Data, set: &[u32], c: &Cyl, eps: f64) -> f64 {
    let inv = 1.0 / (eps * eps);
    set.iter()
        .map(|&i| {
            let (d, e, _) = c.eval(&data.p(i));
            if d.abs() < eps && data.normal_ok(i, &e) {
                1.0 - d * d * inv
            } else {
                0.0
            }
        })
        .sum()
}

fn count_inliers(data: &Data, set: &[u32], c: &Cyl, band: f64) -> usize {
    set.par_chunks(4096)
        .map(|ch| {
            ch.iter()
                .filter(|&&i| {
                    let (d, e, _) = c.eval(&data.p(i));
                    d.abs() < band && data.normal_ok(i, &e)
                })
                .count()
        })
        .sum()
}

/// One RANSAC run over `cand`; returns the locally refined best cylinder, its inlier count on
/// `cand` and the largest count seen (for error messages).
fn ransac_cylinder(
    data: &Data,
    cand: &[u32],
    opts: &FitOptions,
    rng: &mut SplitMix64,
    accept: &Accept,
) -> Option<(Cyl, usize)> {
    if cand.len() < 2 {
        return None;
    }
    let score_set: Vec<u32> = rng
        .sample_indices(cand.len(), opts.score_points)
        .into_iter()
        .map(|k| cand[k])
        .collect();
    let model = CylModel {
        data,
        cand,
        score_set: &score_set,
        eps: opts.eps,
        accept,
    };
    // every hypothesis scored in one batch (in parallel), the best few kept
    let budget = Budget {
        draws: opts.iterations * 20,
        hypotheses: opts.iterations,
        batch: usize::MAX,
        keep: LOCAL_REFINE,
    };
    let found = ransac::run(&model, rng, &budget);
    if found.hypotheses == 0 {
        return None;
    }
    // local optimisation of the best few on a larger subset, ranked by inliers there
    let lo_set: Vec<u32> = rng
        .sample_indices(cand.len(), 4 * opts.score_points)
        .into_iter()
        .map(|k| cand[k])
        .collect();
    let mut best: Option<(Cyl, usize)> = None;
    for &(_, hyp) in &found.ranked {
        let Some(fit) = refine(data, &lo_set, Refined::start(hyp, opts), opts, None, 5) else {
            continue;
        };
        if !accept.ok(&fit.cyl) {
            continue;
        }
        let n = count_inliers(data, &lo_set, &fit.cyl, opts.eps);
        if best.as_ref().is_none_or(|b| n > b.1) {
            best = Some((fit.cyl, n));
        }
    }
    // the count on all candidates, for the caller's thresholds
    best.map(|(c, _)| (c, count_inliers(data, cand, &c, opts.eps)))
}

/// The cylinder as a RANSAC [`Model`]: two distinct candidates with their normals give a
/// hypothesis, kept if the caller's radius windows and axis limits accept it, scored by MSAC
/// on a fixed subset; only a positive score counts.
struct CylModel<'a> {
    data: &'a Data<'a>,
    cand: &'a [u32],
    score_set: &'a [u32],
    eps: f64,
    accept: &'a Accept,
}

impl Model for CylModel<'_> {
    type Hypothesis = Cyl;

    fn draw(&self, rng: &mut SplitMix64) -> Option<Cyl> {
        let (data, cand) = (self.data, self.cand);
        let i = cand[rng.below(cand.len())];
        let j = cand[rng.below(cand.len())];
        if i == j {
            return None;
        }
        hypothesis(&data.p(i), &data.n(i), &data.p(j), &data.n(j), self.eps)
            .filter(|h| self.accept.ok(h))
    }

    fn score(&self, batch: &[Cyl]) -> Vec<f64> {
        batch
            .par_iter()
            .map(|h| msac(self.data, self.score_set, h, self.eps))
            .collect()
    }

    fn eligible(&self, score: f64) -> bool {
        score > 0.0
    }
}

/// A refined cylinder with its robust residual scale and final gate.
#[derive(Debug, Clone, Copy)]
struct Refined {
    cyl: Cyl,
    sigma: f64,
    gate: f64,
}

impl Refined {
    /// A hypothesis before any refinement: scale eps/2, gate eps.
    fn start(cyl: Cyl, opts: &FitOptions) -> Self {
        Self {
            cyl,
            sigma: opts.eps / 2.0,
            gate: opts.eps,
        }
    }
}

/// Per-chunk sums of the Gauss–Newton normal equations.
#[derive(Clone, Copy)]
struct Acc {
    h: SMatrix<f64, 5, 5>,
    g: SVector<f64, 5>,
    sw: f64,
    swp: Vector3<f64>,
    n: usize,
}

impl Default for Acc {
    fn default() -> Self {
        Self {
            h: SMatrix::zeros(),
            g: SVector::zeros(),
            sw: 0.0,
            swp: Vector3::zeros(),
            n: 0,
        }
    }
}

/// Robust Gauss–Newton fit of `init` to the points of `idx` (see the module doc). With
/// `other`, a point counts only if it is closer to this cylinder than to `other`.
/// `init` carries the starting scale and gate (from a previous fit, or (eps/2, eps) for a
/// RANSAC hypothesis).
fn refine(
    data: &Data,
    idx: &[u32],
    init: Refined,
    opts: &FitOptions,
    other: Option<&Cyl>,
    iterations: usize,
) -> Option<Refined> {
    let mut cyl = init.cyl;
    let mut gate = init.gate;
    let mut sigma = init.sigma;
    let min_sigma = 1e-4;
    for _ in 0..iterations {
        let (u, v) = perp_basis(&cyl.a);
        let c_tukey = TUKEY_C * sigma;
        let parts: Vec<(Acc, Vec<f64>)> = idx
            .par_chunks(4096)
            .map(|ch| {
                let mut acc = Acc::default();
                let mut abs = Vec::with_capacity(ch.len());
                for &i in ch {
                    let p = data.p(i);
                    let (f, e, t) = cyl.eval(&p);
                    if f.abs() >= gate || !data.normal_ok(i, &e) {
                        continue;
                    }
                    if let Some(o) = other
                        && o.dist(&p).abs() <= f.abs()
                    {
                        continue;
                    }
                    abs.push(f.abs());
                    let x = f / c_tukey;
                    if x.abs() >= 1.0 {
                        continue;
                    }
                    let w = (1.0 - x * x).powi(2);
                    let (eu, ev) = (e.dot(&u), e.dot(&v));
                    let j = SVector::<f64, 5>::new(-eu, -ev, -t * eu, -t * ev, -1.0);
                    acc.h += j * j.transpose() * w;
                    acc.g += j * (w * f);
                    acc.sw += w;
                    acc.swp += p.coords * w;
                    acc.n += 1;
                }
                (acc, abs)
            })
            .collect();
        let mut acc = Acc::default();
        let mut abs = Vec::new();
        for (a, v) in parts {
            acc.h += a.h;
            acc.g += a.g;
            acc.sw += a.sw;
            acc.swp += a.swp;
            acc.n += a.n;
            abs.extend(v);
        }
        if acc.n < 10 || abs.len() < 10 {
            return None;
        }
        // new robust scale and gate for the next iteration
        let med = crate::stats::median(&mut abs).unwrap_or(0.0);
        sigma = (1.4826 * med).max(min_sigma);
        let new_gate = (4.0 * sigma).clamp(0.05, 2.0 * opts.eps);
        // Levenberg damping, tiny: the problem is well-posed once a few hundred points agree
        let mut h = acc.h;
        for k in 0..5 {
            h[(k, k)] += 1e-9 * h[(k, k)].max(1e-12);
        }
        let step = h.cholesky()?.solve(&(-acc.g));
        if !step.iter().all(|s| s.is_finite()) {
            return None;
        }
        let c = cyl.c + u * step[0] + v * step[1];
        let a = (cyl.a + u * step[2] + v * step[3]).normalize();
        let r = cyl.r + step[4];
        // keep the axis point at the inliers' centroid (decouples direction from position)
        let m = Point3::from(acc.swp / acc.sw);
        let c = c + a * (m - c).dot(&a);
        let moved_mm = step[0].abs().max(step[1].abs()).max(step[4].abs());
        let moved_rad = step[2].abs().max(step[3].abs());
        cyl = Cyl { c, a, r };
        if !(r.is_finite() && r > 0.0) {
            return None;
        }
        let gate_settled = (new_gate - gate).abs() < 0.02 * gate;
        gate = new_gate;
        // converged: the step is far below any measurable change (IRLS converges linearly,
        // ~6× per iteration; 2e-5 mm, and 2e-7 rad ≙ 2e-5 mm at 100 mm from the centroid)
        if moved_mm < 2e-5 && moved_rad < 2e-7 && gate_settled {
            break;
        }
    }
    Some(Refined { cyl, sigma, gate })
}

/// Indices of `idx` that are inliers of `c` (gate, normal, closer to `c` than `other`), and
/// their RMS residual.
fn final_inliers(
    data: &Data,
    idx: &[u32],
    c: &Cyl,
    gate: f64,
    other: Option<&Cyl>,
) -> (Vec<u32>, f64) {
    let parts: Vec<(Vec<u32>, f64)> = idx
        .par_chunks(4096)
        .map(|ch| {
            let mut keep = Vec::new();
            let mut ss = 0.0;
            for &i in ch {
                let p = data.p(i);
                let (f, e, _) = c.eval(&p);
                if f.abs() < gate
                    && data.normal_ok(i, &e)
                    && other.is_none_or(|o| o.dist(&p).abs() > f.abs())
                {
                    keep.push(i);
                    ss += f * f;
                }
            }
            (keep, ss)
        })
        .collect();
    let mut keep = Vec::new();
    let mut ss = 0.0;
    for (k, s) in parts {
        keep.extend(k);
        ss += s;
    }
    let rmse = if keep.is_empty() {
        0.0
    } else {
        (ss / keep.len() as f64).sqrt()
    };
    (keep, rmse)
}

/// Every `len / max`-th element, so that at most `max` remain (deterministic, spatially
/// unbiased for scanner-ordered clouds).
fn stride(idx: &[u32], max: usize) -> Vec<u32> {
    if idx.len() <= max || max == 0 {
        return idx.to_vec();
    }
    let step = idx.len() as f64 / max as f64;
    (0..max).map(|k| idx[(k as f64 * step) as usize]).collect()
}

/// Fraction by which the points of `idx` lie on one side (along `c`'s axis) of the foot of
/// the common perpendicular with `other`'s axis: 1 = all on one side, 0 = balanced. Also
/// returns the sign of the majority.
fn one_sidedness(data: &Data, idx: &[u32], c: &Cyl, other: &Cyl) -> (f64, f64) {
    let Some((s, _)) = closest_params(&c.c, &c.a, &other.c, &other.a) else {
        return (0.0, 1.0);
    };
    let foot = c.c + c.a * s;
    let (pos, neg) = idx.iter().fold((0usize, 0usize), |(p, n), &i| {
        if (data.p(i) - foot).dot(&c.a) > 0.0 {
            (p + 1, n)
        } else {
            (p, n + 1)
        }
    });
    let n = (pos + neg).max(1) as f64;
    let sign = if pos >= neg { 1.0 } else { -1.0 };
    ((pos as f64 - neg as f64).abs() / n, sign)
}

/// What every fit starts from: the usable candidates (finite point, normal of length > 0.5),
/// at least `need` of them, and the random sample RANSAC draws from, with the fewest inliers a
/// cylinder needs in it (`min_inliers` scaled to the sample).
struct Start<'a> {
    data: Data<'a>,
    valid: Vec<u32>,
    rng: SplitMix64,
    sample: Vec<u32>,
    need_sample: usize,
}

fn start<'a>(
    cloud: &'a PointCloud,
    candidates: &[u32],
    opts: &FitOptions,
    need: usize,
) -> Result<Start<'a>, FitError> {
    let nrm = cloud.normals().ok_or(FitError::NoNormals)?;
    let data = Data {
        pts: cloud.points(),
        nrm,
        cos_tol: opts.normal_tolerance_deg.to_radians().cos(),
    };
    let valid: Vec<u32> = candidates
        .iter()
        .copied()
        .filter(|&i| {
            let p = data.pts[i as usize];
            let n = data.nrm[i as usize];
            p.iter().all(|c| c.is_finite())
                && n.iter().all(|c| c.is_finite())
                && n.norm_squared() > 0.25
        })
        .collect();
    if valid.len() < need {
        return Err(FitError::TooFewPoints {
            found: valid.len(),
            need,
        });
    }
    let mut rng = SplitMix64::new(opts.seed);
    let sample: Vec<u32> = rng
        .sample_indices(valid.len(), opts.sample_points)
        .into_iter()
        .map(|k| valid[k])
        .collect();
    let frac = sample.len() as f64 / valid.len() as f64;
    let need_sample = ((opts.min_inliers as f64 * frac).ceil() as usize).max(10);
    Ok(Start {
        data,
        valid,
        rng,
        sample,
        need_sample,
    })
}

/// Fit the main and the branch pipe to `cloud` (module doc for the method), in its steps:
/// the first cylinder, the second on what the first does not explain, the final fits on all
/// points, which one is the main pipe, and the orientation of the axes.
pub fn fit_pipes(cloud: &PointCloud, opts: &FitOptions) -> Result<PipeFit, FitError> {
    let all: Vec<u32> = (0..cloud.len() as u32).collect();
    let mut st = start(cloud, &all, opts, (2 * opts.min_inliers).max(20))?;
    let hints = Hints::of(opts);
    let f1 = first_pipe(&mut st, opts, &hints)?;
    // the refinement may carry a flat patch (a plate, the table) far past max_radius: that
    // is no pipe, and the second pipe cannot be searched for beside it
    in_radius_range(
        f1.cyl.r,
        || count_inliers(&st.data, &st.valid, &f1.cyl, f1.gate),
        opts,
    )?;
    let f2 = second_pipe(&mut st, opts, &hints, &f1)?;
    let (p1, p2) = final_fits(&st, opts, f1, f2)?;
    for p in [&p1, &p2] {
        in_radius_range(p.fit.cyl.r, || p.inliers.len(), opts)?;
    }
    let mut notes = Vec::new();
    let (main, branch) = if first_is_main(&st.data, &hints, &p1, &p2, &mut notes) {
        (p1, p2)
    } else {
        (p2, p1)
    };
    for (name, h, r) in [
        ("main", hints.main, main.fit.cyl.r),
        ("branch", hints.branch, branch.fit.cyl.r),
    ] {
        if let Some(h) = h
            && (r - h).abs() > hints.tol
        {
            notes.push(format!(
                "{name} radius {r:.3} mm is outside the hint {h:.3} ± {:.3} mm",
                hints.tol
            ));
        }
    }
    let model = oriented_model(&st.data, &main, &branch);
    Ok(PipeFit {
        model,
        main_inliers: main.inliers,
        branch_inliers: branch.inliers,
        notes,
    })
}

/// A refined radius inside `min_radius..=max_radius`, or the error naming it.
fn in_radius_range(
    r: f64,
    inliers: impl FnOnce() -> usize,
    opts: &FitOptions,
) -> Result<(), FitError> {
    if (opts.min_radius..=opts.max_radius).contains(&r) {
        return Ok(());
    }
    Err(FitError::RadiusOutOfRange {
        radius: r,
        inliers: inliers(),
        min_r: opts.min_radius,
        max_r: opts.max_radius,
    })
}

/// The radius hints of [`FitOptions`] (a hint ≤ 0 is none) and the RANSAC radius windows
/// they give.
struct Hints {
    main: Option<f64>,
    branch: Option<f64>,
    tol: f64,
    min_r: f64,
    max_r: f64,
}

impl Hints {
    fn of(opts: &FitOptions) -> Self {
        let hint = |h: Option<f64>| h.filter(|&r| r > 0.0);
        Self {
            main: hint(opts.main_radius),
            branch: hint(opts.branch_radius),
            tol: opts.radius_tolerance,
            min_r: opts.min_radius,
            max_r: opts.max_radius,
        }
    }

    /// Radii within the tolerance of `r`, inside the allowed range.
    fn window(&self, r: f64) -> (f64, f64) {
        (
            (r - self.tol).max(self.min_r),
            (r + self.tol).min(self.max_r),
        )
    }

    /// The first cylinder: near either hint when both are given, else any allowed radius.
    fn first_windows(&self) -> Vec<(f64, f64)> {
        match (self.main, self.branch) {
            (Some(a), Some(b)) => vec![self.window(a), self.window(b)],
            _ => vec![(self.min_r, self.max_r)],
        }
    }

    /// The second cylinder, after a first of radius `r1`: near the hint the first did not
    /// take, else any allowed radius.
    fn second_windows(&self, r1: f64) -> Vec<(f64, f64)> {
        let near = |r: f64, h: f64| (r - h).abs() <= self.tol;
        match (self.main, self.branch) {
            (Some(a), Some(b)) => {
                if (r1 - a).abs() <= (r1 - b).abs() {
                    vec![self.window(b)]
                } else {
                    vec![self.window(a)]
                }
            }
            (Some(h), None) | (None, Some(h)) if !near(r1, h) => vec![self.window(h)],
            _ => vec![(self.min_r, self.max_r)],
        }
    }
}

/// Step 1: the cylinder with most support in the sample, refined on the sample.
fn first_pipe(st: &mut Start, opts: &FitOptions, hints: &Hints) -> Result<Refined, FitError> {
    let accept = Accept {
        windows: hints.first_windows(),
        avoid_axis: None,
        near_axis: None,
    };
    let no_cylinder = |best: usize| FitError::NoCylinder {
        points: st.valid.len(),
        best,
        need: st.need_sample,
        min_r: opts.min_radius,
        max_r: opts.max_radius,
    };
    let found = ransac_cylinder(&st.data, &st.sample, opts, &mut st.rng, &accept);
    let Some((c1, n1)) = found else {
        return Err(no_cylinder(0));
    };
    if n1 < st.need_sample {
        return Err(no_cylinder(n1));
    }
    Ok(refine(
        &st.data,
        &st.sample,
        Refined::start(c1, opts),
        opts,
        None,
        20,
    )
    .unwrap_or(Refined::start(c1, opts)))
}

/// Step 2: the second cylinder, on the sample points the first does not explain, with an
/// axis away from the first's; refined on the sample, each pipe on the points closer to it.
fn second_pipe(
    st: &mut Start,
    opts: &FitOptions,
    hints: &Hints,
    f1: &Refined,
) -> Result<Refined, FitError> {
    let band = (5.0 * f1.sigma).max(opts.eps);
    let remaining: Vec<u32> = st
        .sample
        .iter()
        .copied()
        .filter(|&i| f1.cyl.dist(&st.data.p(i)).abs() >= band)
        .collect();
    let accept = Accept {
        windows: hints.second_windows(f1.cyl.r),
        avoid_axis: Some(f1.cyl.a),
        near_axis: None,
    };
    let only_one = || FitError::OnlyOnePipe {
        radius: f1.cyl.r,
        inliers: count_inliers(&st.data, &st.valid, &f1.cyl, f1.gate),
        remaining: remaining.len(),
        need: opts.min_inliers,
    };
    let found = ransac_cylinder(&st.data, &remaining, opts, &mut st.rng, &accept);
    let Some((c2, n2)) = found else {
        return Err(only_one());
    };
    if n2 < st.need_sample {
        return Err(only_one());
    }
    Ok(refine(
        &st.data,
        &st.sample,
        Refined::start(c2, opts),
        opts,
        Some(&f1.cyl),
        20,
    )
    .unwrap_or(Refined::start(c2, opts)))
}

/// One pipe after the final fit: the fit, its inliers among all points, their RMS residual.
struct FinalPipe {
    fit: Refined,
    inliers: Vec<u32>,
    rmse: f64,
}

/// Step 3: the final fits on (up to `refine_points` of) all points, each pipe on the points
/// closer to it than to the other; axes at least [`MIN_AXIS_ANGLE_DEG`] apart and each pipe
/// with `min_inliers`.
fn final_fits(
    st: &Start,
    opts: &FitOptions,
    f1: Refined,
    f2: Refined,
) -> Result<(FinalPipe, FinalPipe), FitError> {
    let (data, valid) = (&st.data, &st.valid);
    let refine_set = stride(valid, opts.refine_points);
    let f1 = refine(data, &refine_set, f1, opts, Some(&f2.cyl), 20).unwrap_or(f1);
    let f2 = refine(data, &refine_set, f2, opts, Some(&f1.cyl), 20).unwrap_or(f2);
    let angle = axis_angle_deg(&f1.cyl.a, &f2.cyl.a);
    if angle < MIN_AXIS_ANGLE_DEG {
        return Err(FitError::Parallel {
            angle,
            r1: f1.cyl.r,
            r2: f2.cyl.r,
        });
    }
    let (in1, rmse1) = final_inliers(data, valid, &f1.cyl, f1.gate, Some(&f2.cyl));
    let (in2, rmse2) = final_inliers(data, valid, &f2.cyl, f2.gate, Some(&f1.cyl));
    if in1.len().min(in2.len()) < opts.min_inliers {
        let (big, small) = if in1.len() >= in2.len() {
            (&f1, in2.len())
        } else {
            (&f2, in1.len())
        };
        return Err(FitError::OnlyOnePipe {
            radius: big.cyl.r,
            inliers: in1.len().max(in2.len()),
            remaining: small,
            need: opts.min_inliers,
        });
    }
    Ok((
        FinalPipe {
            fit: f1,
            inliers: in1,
            rmse: rmse1,
        },
        FinalPipe {
            fit: f2,
            inliers: in2,
            rmse: rmse2,
        },
    ))
}

/// Step 4: whether `p1` is the main pipe. With hints, the assignment closer to them; without,
/// the larger radius, or for radii within [`RADIUS_TIE`] the pipe the other ends on (noted).
fn first_is_main(
    data: &Data,
    hints: &Hints,
    p1: &FinalPipe,
    p2: &FinalPipe,
    notes: &mut Vec<String>,
) -> bool {
    let (c1, c2) = (&p1.fit.cyl, &p2.fit.cyl);
    match (hints.main, hints.branch) {
        (None, None) => {
            let rel = (c1.r - c2.r).abs() / c1.r.max(c2.r);
            if rel >= RADIUS_TIE {
                c1.r > c2.r
            } else {
                let (s1, _) = one_sidedness(data, &stride(&p1.inliers, 20_000), c1, c2);
                let (s2, _) = one_sidedness(data, &stride(&p2.inliers, 20_000), c2, c1);
                notes.push(format!(
                    "radii {:.2} and {:.2} mm within {:.0} %: main pipe chosen as the one the \
                     other ends on (one-sidedness {:.2} vs {:.2})",
                    c1.r,
                    c2.r,
                    RADIUS_TIE * 100.0,
                    s1,
                    s2
                ));
                s1 <= s2
            }
        }
        (hm, hb) => {
            let cost = |m: f64, b: f64| {
                hm.map_or(0.0, |h| (m - h).abs()) + hb.map_or(0.0, |h| (b - h).abs())
            };
            cost(c1.r, c2.r) <= cost(c2.r, c1.r)
        }
    }
}

/// Step 5: the branch axis pointing away from the main pipe, the main axis along it (or, for
/// a right angle, with its largest component positive), and the axis points at the axes'
/// closest approach.
fn oriented_model(data: &Data, main: &FinalPipe, branch: &FinalPipe) -> PipeModel {
    let (mut cm, mut cb) = (main.fit.cyl, branch.fit.cyl);
    let (_, sign) = one_sidedness(data, &stride(&branch.inliers, 20_000), &cb, &cm);
    cb.a *= sign;
    let dot = cm.a.dot(&cb.a);
    if dot.abs() > 1f64.to_radians().sin() {
        cm.a *= dot.signum();
    } else {
        let k = cm.a.iamax();
        if cm.a[k] < 0.0 {
            cm.a = -cm.a;
        }
    }
    if let Some((s, t)) = closest_params(&cm.c, &cm.a, &cb.c, &cb.a) {
        cm.c += cm.a * s;
        cb.c += cb.a * t;
    }
    PipeModel {
        main: cm.to_cylinder(main.rmse, main.inliers.len()),
        branch: cb.to_cylinder(branch.rmse, branch.inliers.len()),
    }
}

/// One cylinder fitted by [`fit_tube`]: the cylinder (axis orientation arbitrary, axis point
/// at its inliers' centroid), its inliers among the candidates, and the robust residual scale.
#[derive(Debug, Clone)]
pub struct TubeFit {
    pub cylinder: Cylinder,
    pub inliers: Vec<u32>,
    /// Robust residual scale of the last refinement (1.4826 · MAD, mm).
    pub sigma: f64,
}

/// The one cylinder among the cloud points `candidates` with most support: the same RANSAC
/// and robust Gauss–Newton as [`fit_pipes`]'s first pipe (the `branch_radius` hint, if any,
/// restricts the radius), for a tube standing on something that is not a pipe. With
/// `near_axis = (v, c)`, only axes with |cos(axis, v)| ≥ c are considered (a tube standing
/// on a plate: v its normal).
pub fn fit_tube(
    cloud: &PointCloud,
    candidates: &[u32],
    opts: &FitOptions,
    near_axis: Option<(Vector3<f64>, f64)>,
) -> Result<TubeFit, FitError> {
    let Start {
        data,
        valid,
        mut rng,
        sample,
        need_sample,
    } = start(cloud, candidates, opts, opts.min_inliers.max(20))?;
    let window = match opts.branch_radius.filter(|&r| r > 0.0) {
        Some(r) => (
            (r - opts.radius_tolerance).max(opts.min_radius),
            (r + opts.radius_tolerance).min(opts.max_radius),
        ),
        None => (opts.min_radius, opts.max_radius),
    };
    let accept = Accept {
        windows: vec![window],
        avoid_axis: None,
        near_axis,
    };
    let none = |best| FitError::NoCylinder {
        points: valid.len(),
        best,
        need: need_sample,
        min_r: window.0,
        max_r: window.1,
    };
    let (c, n) = ransac_cylinder(&data, &sample, opts, &mut rng, &accept).ok_or(none(0))?;
    if n < need_sample {
        return Err(none(n));
    }
    let f = refine(&data, &sample, Refined::start(c, opts), opts, None, 20)
        .unwrap_or(Refined::start(c, opts));
    let f = refine(
        &data,
        &stride(&valid, opts.refine_points),
        f,
        opts,
        None,
        20,
    )
    .unwrap_or(f);
    let (inliers, rmse) = final_inliers(&data, &valid, &f.cyl, f.gate, None);
    if !accept.ok(&f.cyl)
        && accept.ok(&Cyl {
            r: window.0,
            ..f.cyl
        })
    {
        return Err(none(0)); // the refinement turned the axis out of the allowed cone
    }
    // the refinement may leave the radius window (a flat patch drifts towards a plane)
    if !(window.0..=window.1).contains(&f.cyl.r) {
        return Err(FitError::RadiusOutOfRange {
            radius: f.cyl.r,
            inliers: inliers.len(),
            min_r: window.0,
            max_r: window.1,
        });
    }
    if inliers.len() < opts.min_inliers {
        return Err(none(inliers.len()));
    }
    Ok(TubeFit {
        cylinder: f.cyl.to_cylinder(rmse, inliers.len()),
        inliers,
        sigma: f.sigma,
    })
}

stage_params! {
    /// Fit the main and the branch pipe without being told their radii: RANSAC on points +
    /// normals (two-sample cylinder hypotheses, Schnabel et al. 2007), then robust
    /// Gauss–Newton on the radial residuals; largest pipe first, then the second on the rest.
    /// Main = larger radius; the branch axis points out of the joint.
    pub struct CylinderFit {
        /// Nominal main-pipe outer radius, if known (absent or 0: unknown).
        main_radius: Option<f64> = None, unit "mm" range >= 0.0,
        /// Nominal branch-pipe outer radius, if known (absent or 0: unknown).
        branch_radius: Option<f64> = None, unit "mm" range >= 0.0,
        /// Hinted radii are accepted within ± this.
        radius_tolerance: f64 = 2.0, unit "mm" range > 0.0,
        /// Smallest radius considered.
        min_radius: f64 = 2.0, unit "mm" range > 0.0,
        /// Largest radius considered (keeps planes and table remnants out).
        max_radius: f64 = 400.0, unit "mm" range > 0.0,
        /// RANSAC inlier band around a hypothesis surface.
        eps: f64 = 1.0, unit "mm" range > 0.0,
        /// Largest angle between a point's normal and the cylinder's radial direction.
        normal_tolerance: f64 = 20.0, unit "deg" range > 0.0 and <= 90.0,
        /// Hypotheses per RANSAC run.
        iterations: usize = 200, unit "" range >= 1,
        /// Random points RANSAC samples from and refines locally on.
        sample_points: usize = 30000, unit "" range >= 1,
        /// Random points each hypothesis is scored on.
        score_points: usize = 2000, unit "" range >= 1,
        /// At most this many points (strided) in the final least-squares fits.
        refine_points: usize = 150000, unit "" range >= 1,
        /// Fewest inlier points for a pipe to count as found.
        min_inliers: usize = 200, unit "",
        /// PRNG seed (the same seed gives the same fit).
        seed: u64 = 1, unit "",
    }
}

impl CylinderFit {
    /// The parameters as [`FitOptions`].
    pub fn options(&self) -> FitOptions {
        FitOptions {
            eps: self.eps,
            normal_tolerance_deg: self.normal_tolerance,
            iterations: self.iterations,
            seed: self.seed,
            sample_points: self.sample_points,
            score_points: self.score_points,
            refine_points: self.refine_points,
            min_radius: self.min_radius,
            max_radius: self.max_radius,
            main_radius: self.main_radius,
            branch_radius: self.branch_radius,
            radius_tolerance: self.radius_tolerance,
            min_inliers: self.min_inliers,
        }
    }
}

/// A radius hint: absent, 0 (unknown) or a finite radius.
pub(super) fn check_hint(name: &str, h: Option<f64>) -> Result<(), String> {
    match h {
        Some(r) if !r.is_finite() || r < 0.0 => Err(format!(
            "{name} must be a radius ≥ 0 mm (0: unknown), got {r}"
        )),
        _ => Ok(()),
    }
}

impl Stage for CylinderFit {
    fn inputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::cloud(
            "cloud",
            "both pipes, with normals (unoriented PCA normals are fine), table removed",
        )]
    }
    fn outputs(&self) -> Vec<PortSpec> {
        vec![
            PortSpec::new("pipes", PortType::Surfaces, "main and branch cylinder"),
            PortSpec::cloud("main", "inliers of the main pipe"),
            PortSpec::cloud("branch", "inliers of the branch pipe"),
            PortSpec::new(
                "metrics",
                PortType::Metrics,
                "radii, axis angle and offset, RMSE",
            ),
        ]
    }
    fn validate(&self) -> Result<(), String> {
        self.options().check()
    }
    fn run(&self, inputs: &Inputs, ctx: &mut StageContext) -> Result<Outputs, StageError> {
        let cloud = inputs.nonempty_cloud("cloud")?;
        let fit = fit_pipes(cloud, &self.options()).map_err(|e| match e {
            FitError::NoNormals => StageError::Input {
                port: "cloud".into(),
                msg: e.to_string(),
            },
            other => StageError::failed(other.to_string()),
        })?;
        for n in &fit.notes {
            ctx.warn(n.clone());
        }
        let m = &fit.model;
        let mut metrics = Metrics::default();
        let angle = axis_angle_deg(&m.main.axis, &m.branch.axis);
        let offset = axis_distance(m);
        for (k, v, u) in [
            ("main_radius", m.main.radius, "mm"),
            ("branch_radius", m.branch.radius, "mm"),
            ("axis_angle", angle, "deg"),
            ("axis_offset", offset, "mm"),
            ("main_rmse", m.main.rmse, "mm"),
            ("branch_rmse", m.branch.rmse, "mm"),
            ("main_inliers", m.main.inliers as f64, ""),
            ("branch_inliers", m.branch.inliers as f64, ""),
        ] {
            metrics.insert(k, v, u);
            ctx.metric(k, v, u);
        }
        Ok(Outputs::new()
            .with("pipes", fit.model.clone().to_value())
            .with(
                "main",
                Value::Cloud(Arc::new(cloud.select(&fit.main_inliers))),
            )
            .with(
                "branch",
                Value::Cloud(Arc::new(cloud.select(&fit.branch_inliers))),
            )
            .with("metrics", Value::Metrics(Arc::new(metrics))))
    }
}

#[cfg(test)]
mod tests {
    use seamflow_core::registry::Registry;

    use super::super::testutil::{Joint, axis_err_deg, scan};
    use super::*;
    use seamflow_core::rng::{Random, SplitMix64};

    fn check(j: &Joint, sigma: f64, seed: u64) -> PipeFit {
        let s = scan(j, 1.5, sigma, 0.01, seed);
        let fit = fit_pipes(&s.cloud, &FitOptions::default()).unwrap();
        let m = &fit.model;
        let (dr, dbr) = (
            (m.main.radius - s.exact.main.radius).abs(),
            (m.branch.radius - s.exact.branch.radius).abs(),
        );
        let (am, ab) = (
            axis_err_deg(&m.main.axis, &s.exact.main.axis),
            axis_err_deg(&m.branch.axis, &s.exact.branch.axis),
        );
        eprintln!(
            "{j:?} σ {sigma}: ΔR {dr:.4} Δr {dbr:.4} mm, axes {am:.4}° {ab:.4}°, rmse {:.3}/{:.3}, inliers {}/{}",
            m.main.rmse, m.branch.rmse, m.main.inliers, m.branch.inliers
        );
        assert!(dr < 0.05 && dbr < 0.05, "radius errors {dr} {dbr}");
        assert!(am < 0.1 && ab < 0.1, "axis errors {am}° {ab}°");
        // branch axis points out of the joint, away from the main axis
        assert!(m.branch.axis.dot(&s.exact.branch.axis) > 0.0);
        // canonical axis points: feet of the common perpendicular
        let off = axis_distance(m);
        assert!((off - j.offset.abs()).abs() < 0.1, "offset {off}");
        fit
    }

    #[test]
    fn tee() {
        check(&Joint::tee(40.0, 20.0), 0.1, 1);
    }

    #[test]
    fn a_pipe_refined_past_max_radius_is_refused() {
        use super::super::testutil::with_pca_normals;
        // a gently curved sheet (R 1 m, a plate's bow) with a real scanner's 0.8 mm noise:
        // noisy normals give hypotheses under max_radius, the refinement carries one to the
        // sheet's 1 m. Before, that was the main pipe ("found only one pipe (radius 1002 mm)")
        let mut rng = SplitMix64::new(9);
        let sheet: Vec<Point3<f32>> = (0..40_000)
            .map(|_| {
                let (x, y) = (rng.uniform() * 300.0, rng.uniform() * 300.0 - 150.0);
                let z = 1000.0 - (1000.0f64 * 1000.0 - y * y).sqrt() + 0.8 * rng.gaussian();
                Point3::new(x as f32, y as f32, z as f32)
            })
            .collect();
        let cloud = with_pca_normals(PointCloud::from_points(sheet), 2.5);
        match fit_pipes(&cloud, &FitOptions::default()) {
            Err(FitError::RadiusOutOfRange { radius, max_r, .. }) => {
                assert!((radius - 1000.0).abs() < 20.0 && max_r == 400.0, "{radius}");
            }
            other => panic!("expected a refusal of the sheet, got {other:?}"),
        }
    }

    #[test]
    fn lateral_45() {
        let mut j = Joint::tee(40.0, 20.0);
        j.angle_deg = 45.0;
        j.main_half_len = 90.0;
        check(&j, 0.1, 2);
    }

    #[test]
    fn eccentric_nozzle() {
        let mut j = Joint::tee(40.0, 15.0);
        j.offset = 18.0;
        check(&j, 0.1, 3);
    }

    #[test]
    fn lone_pipe_plane_and_bare_points_are_clear_errors() {
        use super::super::testutil::with_pca_normals;
        // a lone pipe: the branch "vanishes" when it is shorter than the main pipe's wall
        let mut j = Joint::tee(30.0, 15.0);
        j.branch_len = 0.0;
        let s = scan(&j, 1.5, 0.05, 0.0, 6);
        let lone = s.cloud.filter(|i| {
            let p = s.pose.inverse() * s.cloud.points()[i].cast::<f64>();
            p.y.hypot(p.z) < 30.5
        });
        let e = fit_pipes(&lone, &FitOptions::default()).unwrap_err();
        assert!(
            matches!(e, FitError::OnlyOnePipe { inliers, .. } if inliers > 1000),
            "{e}"
        );
        assert!(e.to_string().contains("is the branch visible?"), "{e}");
        // a noisy plane
        let mut rng = SplitMix64::new(5);
        let plane: Vec<Point3<f32>> = (0..20_000)
            .map(|_| {
                Point3::new(
                    rng.uniform() as f32 * 100.0,
                    rng.uniform() as f32 * 100.0,
                    0.05 * rng.gaussian() as f32,
                )
            })
            .collect();
        let plane = with_pca_normals(PointCloud::from_points(plane), 2.0);
        let e = fit_pipes(&plane, &FitOptions::default()).unwrap_err();
        assert!(matches!(e, FitError::NoCylinder { .. }), "{e}");
        // no normals, too few points: through the stage, as errors naming the problem
        let reg = Registry::builtin();
        let stage = reg.instantiate("CylinderFit", &Default::default()).unwrap();
        let bare = PointCloud::from_points(plane.points().to_vec());
        let mut ctx = StageContext::new("fit", None);
        let e = stage
            .run(
                &Inputs::new().with("cloud", Value::Cloud(Arc::new(bare))),
                &mut ctx,
            )
            .unwrap_err()
            .to_string();
        assert!(e.contains("no normals"), "{e}");
        let few = plane.select(&[0, 1, 2, 3, 4]);
        let e = fit_pipes(&few, &FitOptions::default()).unwrap_err();
        assert!(matches!(e, FitError::TooFewPoints { found: 5, .. }), "{e}");
        // NaN normals and points are skipped, not a panic
        let mut pts = s.cloud.points().to_vec();
        pts[0] = Point3::new(f32::NAN, 0.0, 0.0);
        let mut nrm = s.cloud.normals().unwrap().to_vec();
        nrm[1] = Vector3::new(f32::NAN, 0.0, 0.0);
        let odd = PointCloud::from_points(pts).with_normals(nrm).unwrap();
        assert!(fit_pipes(&odd, &FitOptions::default()).is_ok());
    }

    #[test]
    fn hints_and_parameters() {
        let j = Joint::tee(40.0, 20.0);
        let s = scan(&j, 1.0, 0.05, 0.0, 7);
        let opts = FitOptions {
            main_radius: Some(40.5),
            branch_radius: Some(19.5),
            ..FitOptions::default()
        };
        let fit = fit_pipes(&s.cloud, &opts).unwrap();
        assert!((fit.model.main.radius - 40.0).abs() < 0.05);
        assert!((fit.model.branch.radius - 20.0).abs() < 0.05);
        // a wrong hint: no cylinder matches it
        let opts = FitOptions {
            main_radius: Some(60.0),
            branch_radius: Some(10.0),
            ..FitOptions::default()
        };
        assert!(fit_pipes(&s.cloud, &opts).is_err());
        // the same seed gives the same fit
        let a = fit_pipes(&s.cloud, &FitOptions::default()).unwrap();
        let b = fit_pipes(&s.cloud, &FitOptions::default()).unwrap();
        assert_eq!(a.model, b.model);
        let reg = Registry::builtin();
        let mut bad = serde_json::Map::new();
        bad.insert("max_radius".into(), serde_json::json!(1.0));
        let e = reg
            .instantiate("CylinderFit", &bad)
            .unwrap_err()
            .to_string();
        assert!(e.contains("max_radius"), "{e}");
    }

    #[test]
    fn equal_tee_is_broken_by_one_sidedness() {
        let j = Joint::tee(30.0, 30.0);
        let s = scan(&j, 1.0, 0.05, 0.0, 8);
        let fit = fit_pipes(&s.cloud, &FitOptions::default()).unwrap();
        let m = &fit.model;
        assert!(axis_err_deg(&m.main.axis, &s.exact.main.axis) < 0.1);
        assert!(axis_err_deg(&m.branch.axis, &s.exact.branch.axis) < 0.1);
        assert!(m.branch.axis.dot(&s.exact.branch.axis) > 0.0);
        assert!(
            fit.notes.iter().any(|n| n.contains("one-sidedness")),
            "{:?}",
            fit.notes
        );
    }

    #[test]
    fn small_and_near_equal_branches() {
        check(&Joint::tee(40.0, 12.0), 0.1, 4);
        check(&Joint::tee(40.0, 38.0), 0.1, 5);
    }
}
