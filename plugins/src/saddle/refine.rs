//! `SeamRefine`: the hybrid seam — the cylinder intersection as the prior, the scan as the
//! refinement (METHOD §11; issue 4, `graphs/saddle.ron`).
//!
//! Real pipes are not exact cylinders (ovality, distortion, weld preparation), so the model
//! seam inherits their deviation; local key-point fits, on the other hand, fail where the
//! surfaces meet at a small angle, at holes and at tack welds. Here the model decides *where*
//! to look and the data only decide *how far the real surfaces are from the model* there:
//!
//! 0. With `local_main`, a main pipe that its global fit does not describe at the joint (a
//!    bent main, fitted as one straight cylinder, is millimetres off there) is refitted on the
//!    points near the prior, and the local fit replaces it if it is clearly better there
//!    ([`local_main`]; `graphs/saddle_shapes.ron`).
//! 1. Stations every `spacing` mm along the prior, each projected onto the model seam (Newton
//!    in the plane normal to the prior's tangent), with the seam tangent T = n₁ × n₂.
//! 2. Points within `radius` of a station are split by their signed distances to the two
//!    (locally offset) surfaces: a point belongs to the main side when it is within `band` of
//!    the main surface, nearer to it than to the branch surface, and its foot on the main
//!    surface lies at least `corner` mm outside the branch surface (the foot, not the point,
//!    so that the split does not depend on the point's own noise); the branch side alike. The
//!    corner zone, where either surface could own a point, is thus left out (METHOD §11:
//!    corner contamination), and so are points far from both (outliers, weld material). With
//!    normals, a point's normal must also agree with its cylinder's within `normal_tolerance`.
//! 3. On each side a robust (Tukey-biweight IRLS) plane fit of the signed distance from the
//!    cylinder over the tangent plane, d = a + g·x, gives the local offset a of the real
//!    surface at the station and its tilt g. Steps 2–3 run twice, the second split relative to
//!    the surfaces offset by the first fit (a 0.6 mm ovality would otherwise bias the split).
//!    With `adaptive` the plane is then refined with the quadratic terms ([`fit_curved`]): a
//!    dent's curvature inside the disc would otherwise bias the offset by ~κ·r̄²/2.
//! 4. A station is *weak* (too few points on a side: holes, occlusion), a *flank* (the surfaces
//!    meet at under `min_angle`: the offsets there are measured on few, one-sided points and
//!    amplified ~1/sin of the angle) or *inconsistent* (its offsets lie outside the median of
//!    its `window` neighbours on each side by more than max(`consistency`, 4 robust σ) (or
//!    — with `adaptive` — inside it by as much without lying below the model too; otherwise
//!    on either side): a tack-weld bump cannot pull the curve; with `adaptive` a dent, below
//!    its neighbours and the model, is followed (and [`Lepski`] narrows the smoothing there). Only the remaining, *refined* stations are data.
//! 5. The data offsets are smoothed along the loop (local-quadratic Gaussian kernel, which
//!    keeps the peaks of an oval pipe's deviation), filling the other stations. The bandwidth —
//!    or no correction at all, the model itself — is chosen by h-block cross-validation
//!    (`choose_smoothing`): exact cylinders get the model (a global fit averages the noise
//!    of ~10⁵ points; local corrections would only add it back), deformed pipes a narrow
//!    kernel. With `adaptive`, on a closed loop the stations between two refined ones follow
//!    the offsets' low-order periodic trend ([`Trend`]: an oval pipe's cos 2θ) joined to the
//!    measured ends, not a straight line across the gap.
//! 6. Each output point is where the two offset surfaces cross, near the model point, in the
//!    plane normal to T (Newton, [`solve_two_surfaces`]).

use std::sync::Arc;

use crate::saddle::SurfacePair;
use nalgebra::{Matrix3, Point3, Vector3};
use rayon::prelude::*;
use seamflow_core::spacing::{Length, sampled_spacing};
use seamflow_core::spatial::KdIndex;
use seamflow_core::stage::{Inputs, Outputs, PortSpec, Stage, StageContext, StageError};
use seamflow_core::value::attributes::OBSERVED;
use seamflow_core::value::{Cylinder, Metrics, Polyline, PortType, Primitive, Value};
use seamflow_core::{PointCloud, stage_params};

use super::geometry::{
    LocalOffset, check_pair, radial, solve_two_surfaces, surface_angle_deg, surface_radial,
};
use super::support::SupportCounts;

const TUKEY_C: f64 = 4.685;
/// `radius: "auto"` = this many median point spacings ...
const AUTO_RADIUS_SPACINGS: f64 = 6.0;
/// ... but at least this (mm): the fixed default, right for dense scans.
const AUTO_RADIUS_FLOOR: f64 = 7.0;

/// Points sampled for the median spacing behind `radius: "auto"` and `min_points: 0`.
const SPACING_SAMPLES: usize = 4000;
/// `min_points: 0`: this share of a fully seen side's expected points ...
const AUTO_MIN_POINTS_SHARE: f64 = 0.15;
/// ... within these bounds: fewer cannot fit an offset and a tilt robustly; more is the fixed
/// default, right for dense scans.
const AUTO_MIN_POINTS: (usize, usize) = (10, 30);

/// The fewest points per side for `min_points: 0` at station radius `r` and spacing `s` (mm).
fn auto_min_points(r: f64, s: f64) -> usize {
    let half_disc = std::f64::consts::PI * r * r / (2.0 * s * s);
    ((AUTO_MIN_POINTS_SHARE * half_disc).ceil() as usize)
        .clamp(AUTO_MIN_POINTS.0, AUTO_MIN_POINTS.1)
}

/// Options of [`refine_seam`] (the stage's parameters, in library form).
#[derive(Debug, Clone, PartialEq)]
pub struct RefineOptions {
    pub spacing: f64,
    pub radius: f64,
    pub band: f64,
    pub corner: f64,
    pub normal_tolerance_deg: f64,
    pub min_points: usize,
    pub min_angle_deg: f64,
    pub window: usize,
    pub consistency: f64,
    pub max_correction: f64,
    pub tilt: bool,
    /// `None`: bandwidth by cross-validation; `Some(0)`: no smoothing.
    pub smooth: Option<f64>,
    /// Refit the main pipe near the seam when its global fit is off there ([`local_main`]).
    pub local_main: bool,
    /// Follow dents and out-of-round pipes: the one-sided consistency check, the locally
    /// adaptive smoothing ([`Lepski`]), the curvature of the local fits ([`fit_curved`]) and
    /// the periodic trend across gaps ([`Trend`]).
    pub adaptive: bool,
    /// A side's points must reach to within this distance (mm) of the station along the seam
    /// on both sides of it (None: no test); else the side's fit extrapolates to the station.
    pub max_extrapolation: Option<f64>,
}

impl Default for RefineOptions {
    fn default() -> Self {
        SeamRefine::default().options()
    }
}

/// What a station's own data gave.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StationStatus {
    /// Refined from its own data.
    Refined,
    /// Too few points on a side (hole, occlusion, edge of the scan).
    Weak,
    /// The surfaces meet at under `min_angle` here.
    Flank,
    /// Its offsets disagree with its neighbours' (tack weld, spatter, a misfit).
    Inconsistent,
    /// The prior point could not be projected onto the model seam.
    OffModel,
}

/// One station along the seam.
#[derive(Debug, Clone)]
pub struct Station {
    /// The model seam point (prior projected onto the model).
    pub model: Point3<f64>,
    pub tangent: Vector3<f64>,
    pub status: StationStatus,
    /// Offsets of the real main / branch surface from the cylinders at the station (mm);
    /// measured for `Refined` stations, interpolated otherwise.
    pub offsets: [f64; 2],
    /// Offsets applied to make `refined` (smoothed / interpolated along the loop).
    pub applied: [f64; 2],
    /// Points used on the main / branch side.
    pub points: [usize; 2],
    /// Cloud points within `radius` of the station, on a surface or not: whether the scan
    /// has data here at all ([`super::support`]).
    pub near: usize,
    /// Of those, the points within `band` of the main / branch surface, nearer to it than to
    /// the other and clear of the corner zone (the normal check, which `points` also applies,
    /// does not matter here): the data on the model, side by side.
    pub on_model: [usize; 2],
    /// Of those, the points within `band` of a surface but in the corner zone, where both
    /// surfaces are near: they cannot tell which surface they lie on, so they support
    /// neither (where two wrongly fitted surfaces cross at a shallow angle, most points
    /// of the one real surface there fall here).
    pub corner_zone: usize,
    /// The output point.
    pub refined: Point3<f64>,
}

/// The result of [`refine_seam`].
#[derive(Debug, Clone)]
pub struct RefineResult {
    pub keypoints: Polyline,
    /// How the measured offsets were applied.
    pub smoothing: Smoothing,
    pub stations: Vec<Station>,
    pub notes: Vec<String>,
}

impl RefineResult {
    pub fn count(&self, s: StationStatus) -> usize {
        self.stations.iter().filter(|t| t.status == s).count()
    }

    /// |refined − model| per station.
    pub fn corrections(&self) -> Vec<f64> {
        self.stations
            .iter()
            .map(|s| (s.refined - s.model).norm())
            .collect()
    }
}

/// Why no refined seam could be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RefineError {
    #[error("the prior seam has {0} usable points; need at least 3")]
    ShortPrior(usize),
    #[error("the prior seam is {0:.3} mm long: too short for stations every {1} mm")]
    TinyPrior(f64, f64),
    #[error("{0}")]
    BadModel(String),
}

/// A robust local fit of one side.
#[derive(Debug, Clone, Copy)]
struct SideFit {
    off: LocalOffset,
    n: usize,
}

/// The per-station data of one side: signed distance and tangent-plane coordinates.
#[derive(Default)]
struct SideData {
    d: Vec<f64>,
    x: Vec<f64>,
    y: Vec<f64>,
}

impl SideData {
    fn clear(&mut self) {
        self.d.clear();
        self.x.clear();
        self.y.clear();
    }

    fn push(&mut self, d: f64, x: f64, y: f64) {
        self.d.push(d);
        self.x.push(x);
        self.y.push(y);
    }
}

/// The upper median; the callers never pass an empty slice (NaN if one did).
fn median(v: &mut [f64]) -> f64 {
    crate::stats::median(v).unwrap_or(f64::NAN)
}

/// Robust plane fit d ≈ a + gx·x + gy·y (Tukey IRLS from the median, scale from the MAD).
/// `b1`, `b2` span the tangent plane; the returned tilt is gx·b1 + gy·b2.
fn fit_side(
    s: &SideData,
    b1: &Vector3<f64>,
    b2: &Vector3<f64>,
    opts: &RefineOptions,
    scratch: &mut Vec<f64>,
) -> Option<SideFit> {
    let n = s.d.len();
    if n < opts.min_points {
        return None;
    }
    if let Some(g) = opts.max_extrapolation
        && !(s.x.iter().any(|&x| x >= -g) && s.x.iter().any(|&x| x <= g))
    {
        return None;
    }
    scratch.clear();
    scratch.extend_from_slice(&s.d);
    let mut a = median(scratch);
    let (mut gx, mut gy) = (0.0, 0.0);
    let mut use_tilt = opts.tilt;
    let mut used = 0;
    for _ in 0..10 {
        scratch.clear();
        scratch.extend((0..n).map(|k| (s.d[k] - a - gx * s.x[k] - gy * s.y[k]).abs()));
        let sigma = (1.4826 * median(scratch)).max(1e-3);
        let c = TUKEY_C * sigma;
        // weighted normal equations of [1, x, y]
        let mut h = Matrix3::<f64>::zeros();
        let mut g = Vector3::<f64>::zeros();
        used = 0;
        for k in 0..n {
            let r = s.d[k] - a - gx * s.x[k] - gy * s.y[k];
            let u = r / c;
            if u.abs() >= 1.0 {
                continue;
            }
            let w = (1.0 - u * u).powi(2);
            let j = Vector3::new(1.0, s.x[k], s.y[k]);
            h += j * j.transpose() * w;
            g += j * (w * s.d[k]);
            used += 1;
        }
        if used < opts.min_points || h[(0, 0)] <= 0.0 {
            return None;
        }
        let (na, ngx, ngy) = if use_tilt {
            // tilt only when the points span the plane (2-D weighted covariance)
            let sw = h[(0, 0)];
            let (mx, my) = (h[(0, 1)] / sw, h[(0, 2)] / sw);
            let cxx = h[(1, 1)] / sw - mx * mx;
            let cyy = h[(2, 2)] / sw - my * my;
            let cxy = h[(1, 2)] / sw - mx * my;
            let lo = 0.5 * (cxx + cyy) - (0.25 * (cxx - cyy).powi(2) + cxy * cxy).sqrt();
            match h.cholesky() {
                Some(ch) if lo > 0.25 => {
                    let p = ch.solve(&g);
                    (p[0], p[1], p[2])
                }
                _ => {
                    use_tilt = false;
                    (g[0] / sw, 0.0, 0.0)
                }
            }
        } else {
            (g[0] / h[(0, 0)], 0.0, 0.0)
        };
        // a tilt above ~6° is not a pipe's deviation but junk: refit flat
        if use_tilt && ngx.hypot(ngy) > max_tilt(opts) {
            use_tilt = false;
            gx = 0.0;
            gy = 0.0;
            continue;
        }
        let moved = (na - a).abs() + (ngx - gx).abs() + (ngy - gy).abs();
        a = na;
        gx = ngx;
        gy = ngy;
        if moved < 1e-9 {
            break;
        }
    }
    if opts.adaptive
        && use_tilt
        && let Some((q, n)) = fit_curved(s, [a, gx, gy], opts, scratch)
    {
        [a, gx, gy] = q;
        used = n;
    }
    if !a.is_finite() || a.abs() > opts.band {
        return None;
    }
    Some(SideFit {
        off: LocalOffset {
            offset: a,
            tilt: b1 * gx + b2 * gy,
        },
        n: used,
    })
}

/// The steepest slope a local fit may take, |g| = tan of the tilt: ~6°, beyond which a tilt
/// is junk, not a pipe's deviation — but a dent's flanks are steeper (up to π·depth/width,
/// 0.2 for 1.5 mm over 24 mm), so `adaptive` allows ~17°.
fn max_tilt(opts: &RefineOptions) -> f64 {
    if opts.adaptive { 0.3 } else { 0.1 }
}

/// The plane fit `init` = (a, gx, gy) of [`fit_side`] refined with the curvature terms,
/// d ≈ a + gx·x + gy·y + hxx·x² + hxy·xy + hyy·y² (Tukey IRLS from the plane): over a 7 mm disc
/// a dent's curvature κ biases a plane's intercept by about κ·r̄²/2 (0.3–0.4 mm for a 1.5 mm
/// deep, 24 mm wide dent), which the quadratic terms take up. Returns the intercept and slope
/// at the station and the points used; None when the fit is ill-posed or its slope is junk.
fn fit_curved(
    s: &SideData,
    init: [f64; 3],
    opts: &RefineOptions,
    scratch: &mut Vec<f64>,
) -> Option<([f64; 3], usize)> {
    type V6 = nalgebra::SVector<f64, 6>;
    let n = s.d.len();
    // coordinates in units of the radius keep the normal equations well conditioned
    let r = opts.radius.max(1e-6);
    let basis = |k: usize| {
        let (x, y) = (s.x[k] / r, s.y[k] / r);
        V6::from([1.0, x, y, x * x, x * y, y * y])
    };
    let mut c = V6::from([init[0], init[1] * r, init[2] * r, 0.0, 0.0, 0.0]);
    let mut used = 0;
    for _ in 0..10 {
        scratch.clear();
        scratch.extend((0..n).map(|k| (s.d[k] - c.dot(&basis(k))).abs()));
        let cut = TUKEY_C * (1.4826 * median(scratch)).max(1e-3);
        let mut h = nalgebra::SMatrix::<f64, 6, 6>::zeros();
        let mut g = V6::zeros();
        used = 0;
        for k in 0..n {
            let j = basis(k);
            let u = (s.d[k] - c.dot(&j)) / cut;
            if u.abs() >= 1.0 {
                continue;
            }
            let w = (1.0 - u * u).powi(2);
            h += j * j.transpose() * w;
            g += j * (w * s.d[k]);
            used += 1;
        }
        if used < opts.min_points.max(12) {
            return None;
        }
        let next = h.cholesky()?.solve(&g);
        let moved = (next - c).abs().sum();
        c = next;
        if moved < 1e-9 {
            break;
        }
    }
    let (gx, gy) = (c[1] / r, c[2] / r);
    if !c[0].is_finite() || gx.hypot(gy) > max_tilt(opts) {
        return None;
    }
    Some(([c[0], gx, gy], used))
}

/// Point at arc length `s` of `pts` (closed or open), with the local direction.
fn at_length(
    pts: &[Point3<f64>],
    cum: &[f64],
    closed: bool,
    s: f64,
) -> (Point3<f64>, Vector3<f64>) {
    let n = pts.len();
    let segs = if closed { n } else { n - 1 };
    let mut k = match cum.binary_search_by(|c| c.total_cmp(&s)) {
        Ok(k) => k,
        Err(k) => k.saturating_sub(1),
    };
    k = k.min(segs - 1);
    let (a, b) = (pts[k], pts[(k + 1) % n]);
    let len = cum[k + 1] - cum[k];
    let f = if len > 0.0 {
        ((s - cum[k]) / len).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let dir = (b - a).try_normalize(1e-12).unwrap_or_else(Vector3::x);
    (a + (b - a) * f, dir)
}

/// Signed arc-length difference b − a, wrapped into (−period/2, period/2] on a closed loop.
fn arc_delta(a: f64, b: f64, period: Option<f64>) -> f64 {
    let d = b - a;
    match period {
        Some(p) => d - p * (d / p).round(),
        None => d,
    }
}

/// Local-quadratic Gaussian-kernel estimate (bandwidth `h`, support 3h) of the offsets at arc
/// length `at` from `data` (position, offsets): the degree-2 local polynomial keeps the peaks
/// of the deviation (an oval pipe's extremes sit on the seam) where a local-linear or a plain
/// kernel average flattens them by ~h²f''/2. Local-linear, then local-constant when `at` is
/// not bracketed by data within 2h on both sides (no extrapolated trend into gaps) or the
/// system is singular; `None` without support.
///
/// Data closer than `exclude` to `at` are left out (for h-block cross-validation); the
/// support and the bracketing test widen by `exclude`.
fn smooth_at(
    data: &[(f64, [f64; 2])],
    at: f64,
    h: f64,
    period: Option<f64>,
    exclude: f64,
) -> Option<[f64; 2]> {
    let mut m = Matrix3::<f64>::zeros();
    let mut rhs = [Vector3::<f64>::zeros(); 2];
    let (mut left, mut right, mut n) = (false, false, 0);
    for (pos, off) in data {
        let d = arc_delta(at, *pos, period);
        if d.abs() > exclude + 3.0 * h || d.abs() < exclude {
            continue;
        }
        let u = d / h;
        let w = (-0.5 * u * u).exp();
        n += 1;
        left |= d <= 0.0 && d >= -exclude - 2.0 * h;
        right |= d >= 0.0 && d <= exclude + 2.0 * h;
        let b = Vector3::new(1.0, u, u * u);
        m += b * b.transpose() * w;
        for k in 0..2 {
            rhs[k] += b * (w * off[k]);
        }
    }
    if n == 0 || m[(0, 0)] <= 0.0 {
        return None;
    }
    let constant = [0, 1].map(|k| rhs[k][0] / m[(0, 0)]);
    if !(left && right) {
        return Some(constant);
    }
    if n >= 4
        && let Some(ch) = m.cholesky()
    {
        let a = [0, 1].map(|k| ch.solve(&rhs[k])[0]);
        if a.iter().all(|x| x.is_finite()) {
            return Some(a);
        }
    }
    // local linear from the leading 2×2 block
    let det = m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(0, 1)];
    if n >= 3 && det > 1e-9 * m[(0, 0)] * m[(1, 1)].max(1e-12) {
        return Some([0, 1].map(|k| (m[(1, 1)] * rhs[k][0] - m[(0, 1)] * rhs[k][1]) / det));
    }
    Some(constant)
}

/// Candidate smoothing bandwidths (mm) for [`choose_smoothing`].
const BANDWIDTHS: [f64; 7] = [3.0, 4.5, 6.0, 9.0, 13.0, 20.0, 30.0];
/// A wider bandwidth is preferred if its mean squared CV error is within this factor of the best.
const CV_TOLERANCE: f64 = 1.0404;
/// The model (no correction) is preferred if its mean squared CV error is within this factor
/// of the best kernel's (≈ 5 % RMS): a correction must clearly beat the noise it adds.
const MODEL_TOLERANCE: f64 = 1.1025;
/// Bandwidth used when there are too few stations to cross-validate.
const FALLBACK_BANDWIDTH: f64 = 6.0;

/// How the stations' measured offsets become the applied ones.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Smoothing {
    /// No correction: the data agree with the model within their noise.
    Model,
    /// Each good station keeps its own fit; the others are interpolated.
    Own,
    /// Local-linear Gaussian smoothing with this bandwidth (mm).
    Kernel(f64),
}

/// The smoothing by h-block cross-validation (Burman, Chow & Nolan 1994): each station's
/// offsets are predicted from the stations farther than `block` along the loop (closer ones'
/// neighbourhoods overlap its own, so they share its noise and ordinary leave-one-out would
/// under-smooth). The candidates are the kernel bandwidths up to a sixth of the loop and the
/// model itself (offsets ≡ 0, CV error = the offsets' mean square). Exact cylinders choose the
/// model or a wide kernel, an oval or distorted pipe a narrow one. The model wins within 5 %
/// (RMS) of the best CV error, and among kernels within 2 % of the best the widest.
fn choose_smoothing(
    data: &[(f64, [f64; 2])],
    period: Option<f64>,
    block: f64,
    total: f64,
) -> Smoothing {
    if data.len() < 8 {
        return Smoothing::Kernel(FALLBACK_BANDWIDTH);
    }
    let cv: Vec<(f64, f64)> = BANDWIDTHS
        .iter()
        .copied()
        .filter(|&h| h <= total / 6.0)
        .filter_map(|h| {
            let mut ss = 0.0;
            let mut n = 0usize;
            for (pos, off) in data {
                if let Some(p) = smooth_at(data, *pos, h, period, block) {
                    ss += (p[0] - off[0]).powi(2) + (p[1] - off[1]).powi(2);
                    n += 1;
                }
            }
            (n * 2 >= data.len()).then(|| (h, ss / n as f64))
        })
        .collect();
    let model = data
        .iter()
        .map(|(_, o)| o[0] * o[0] + o[1] * o[1])
        .sum::<f64>()
        / data.len() as f64;
    let best = cv.iter().map(|c| c.1).fold(model, f64::min);
    if model <= best * MODEL_TOLERANCE {
        return Smoothing::Model;
    }
    cv.iter()
        .rev()
        .find(|c| c.1 <= best * CV_TOLERANCE)
        .map_or(Smoothing::Kernel(FALLBACK_BANDWIDTH), |c| {
            Smoothing::Kernel(c.0)
        })
}

/// Lepski's rule per station: a difference beyond this many noise σ between two bandwidths'
/// estimates is a feature, not noise.
const LEPSKI_KAPPA: f64 = 4.0;

/// Locally adaptive smoothing (Lepski 1991) on top of the loop-wide choice: cross-validation
/// picks one bandwidth (or the model) for the whole loop, and a feature much narrower than the
/// loop — a dent under a few stations — hardly moves its score, so it would be smoothed away
/// (or the model kept). Per station, the candidates from the narrowest bandwidth up to the
/// loop's choice (the model, offsets 0, as the widest) are tried in order, and the widest whose
/// estimate lies within κ·σ of every narrower one's is applied; σ is the robust scale of the
/// stations' own offsets about the narrowest smooth. Where the data agree with the loop's
/// choice, it is kept. (Counting inward features only was tried: dent RMSE 0.079 → 0.103 mm,
/// the tack case no better.)
struct Lepski {
    widths: Vec<f64>,
    model: bool,
    tol: f64,
}

impl Lepski {
    fn new(data: &[(f64, [f64; 2])], period: Option<f64>, smoothing: Smoothing) -> Option<Self> {
        let (widths, model): (Vec<f64>, bool) = match smoothing {
            Smoothing::Model => (BANDWIDTHS.to_vec(), true),
            Smoothing::Kernel(h) => (
                BANDWIDTHS.iter().copied().filter(|&b| b <= h).collect(),
                false,
            ),
            Smoothing::Own => return None,
        };
        if data.len() < 8 || widths.is_empty() {
            return None;
        }
        let mut r: Vec<f64> = data
            .iter()
            .filter_map(|(pos, off)| {
                let s = smooth_at(data, *pos, widths[0], period, 0.0)?;
                Some((off[0] - s[0]).abs().max((off[1] - s[1]).abs()))
            })
            .collect();
        if r.is_empty() {
            return None;
        }
        let sigma = (1.4826 * median(&mut r)).max(1e-3);
        Some(Lepski {
            widths,
            model,
            tol: LEPSKI_KAPPA * sigma,
        })
    }

    /// The offsets to apply at `at` and their bandwidth when narrower than the loop's choice
    /// (`None`: the loop's choice stands).
    fn at(
        &self,
        data: &[(f64, [f64; 2])],
        at: f64,
        period: Option<f64>,
    ) -> Option<([f64; 2], f64)> {
        let mut est: Vec<(f64, [f64; 2])> = self
            .widths
            .iter()
            .filter_map(|&h| smooth_at(data, at, h, period, 0.0).map(|e| (h, e)))
            .collect();
        if self.model {
            est.push((f64::INFINITY, [0.0; 2]));
        }
        let agree =
            |a: &[f64; 2], b: &[f64; 2]| (a[0] - b[0]).abs().max((a[1] - b[1]).abs()) <= self.tol;
        // the first candidate that disagrees with a narrower one ends the search
        for k in 1..est.len() {
            if !est[..k].iter().all(|(_, e)| agree(e, &est[k].1)) {
                let (h, e) = est[k - 1];
                return Some((e, h));
            }
        }
        None
    }
}

/// Linear interpolation of the offsets at `at` between the nearest data before and after
/// (cyclic on a closed loop; constant beyond the ends of an open one). `data` is sorted.
fn interpolate_at(data: &[(f64, [f64; 2])], at: f64, period: Option<f64>) -> [f64; 2] {
    let before = data.iter().rev().find(|d| d.0 <= at);
    let after = data.iter().find(|d| d.0 > at);
    let (lo, hi) = match (before, after, period) {
        (Some(b), Some(a), _) => (b, a),
        (None, Some(a), Some(_)) => (data.last().unwrap_or(a), a),
        (Some(b), None, Some(_)) => (b, data.first().unwrap_or(b)),
        (Some(b), None, None) => (b, b),
        (None, Some(a), None) => (a, a),
        (None, None, _) => return [0.0; 2],
    };
    let dl = arc_delta(lo.0, at, period).abs();
    let dh = arc_delta(at, hi.0, period).abs();
    let f = if dl + dh > 0.0 { dl / (dl + dh) } else { 0.0 };
    [0, 1].map(|k| lo.1[k] * (1.0 - f) + hi.1[k] * f)
}

/// Indices of the valid stations within `w` steps of `i` (cyclic when `closed`), excluding `i`.
fn neighbours(i: usize, n: usize, w: usize, closed: bool, ok: &[bool], out: &mut Vec<usize>) {
    out.clear();
    for k in 1..=w.min(n.saturating_sub(1)) {
        for j in [i as isize - k as isize, i as isize + k as isize] {
            let j = if closed {
                j.rem_euclid(n as isize) as usize
            } else if j < 0 || j >= n as isize {
                continue;
            } else {
                j as usize
            };
            if j != i && ok[j] && !out.contains(&j) {
                out.push(j);
            }
        }
    }
}

/// A local main pipe accepted only if its robust residual scale near the seam is below this
/// fraction of the global fit's on the same points.
const LOCAL_MAIN_GAIN: f64 = 0.5;
/// Points farther than this from the global main cylinder are not gathered for the local fit.
const LOCAL_MAIN_BAND: f64 = 10.0;

/// The main pipe refitted near the seam, when the global fit does not describe it there: a
/// bent main pipe (a torus) fitted as one straight cylinder is millimetres off at the joint,
/// beyond `band` and `max_correction`, and every station would keep the model. The points
/// within two station radii of the prior that lie outside the branch (by 1 mm, or `corner`)
/// and within 10 mm of the global main get a robust (Tukey IRLS) Gauss–Newton cylinder fit from
/// the global one; it replaces the global one only if its robust residual scale is below 0.5 ×
/// the global's on the same points (an exact cylinder keeps its global fit, which averages the
/// noise of the whole pipe). Returns the pair with the local main and a note.
fn local_main(
    cloud: &PointCloud,
    pipes: &SurfacePair,
    prior: &[Point3<f64>],
    opts: &RefineOptions,
) -> Option<(SurfacePair, String)> {
    let Primitive::Cylinder(global) = &pipes.main else {
        return None;
    };
    let tree = cloud.kdtree();
    let cpts = cloud.points();
    let reach = 2.0 * opts.radius;
    let mut take = vec![false; cpts.len()];
    let mut idx = Vec::new();
    let mut last: Option<Point3<f64>> = None;
    for p in prior {
        if last.is_some_and(|q| (p - q).norm() < 0.5 * reach) {
            continue;
        }
        last = Some(*p);
        tree.within(&p.cast::<f32>(), reach as f32, &mut idx);
        for &j in &idx {
            take[j as usize] = true;
        }
    }
    let clear = opts.corner.max(1.0);
    let pts: Vec<Point3<f64>> = take
        .iter()
        .zip(cpts)
        .filter(|(t, _)| **t)
        .map(|(_, q)| q.cast::<f64>())
        .filter(|q| {
            pipes.branch.signed_distance(q) > clear
                && radial(global, q).is_some_and(|(d, _)| d.abs() < LOCAL_MAIN_BAND)
        })
        .collect();
    if pts.len() < 50 {
        return None;
    }
    let scale = |c: &Cylinder, buf: &mut Vec<f64>| {
        buf.clear();
        buf.extend(
            pts.iter()
                .filter_map(|q| radial(c, q).map(|(d, _)| d.abs())),
        );
        1.4826 * median(buf)
    };
    let mut buf = Vec::with_capacity(pts.len());
    let s_global = scale(global, &mut buf);
    let local = fit_cylinder_irls(&pts, global)?;
    let s_local = scale(&local, &mut buf);
    if s_local.is_nan() || s_local >= LOCAL_MAIN_GAIN * s_global {
        return None;
    }
    let note = format!(
        "the main pipe does not follow its global fit near the seam (robust residual {s_global:.3} \
         mm on {} points there): refitted locally (R {:.2} mm, residual {s_local:.3} mm)",
        pts.len(),
        local.radius
    );
    let main = Primitive::Cylinder(Cylinder {
        rmse: s_local,
        inliers: pts.len(),
        ..local
    });
    Some((
        SurfacePair {
            main,
            branch: pipes.branch.clone(),
        },
        note,
    ))
}

/// Robust Gauss–Newton cylinder fit (axis point, axis direction, radius; Tukey IRLS, scale
/// from the MAD) of `pts`, from `init`. `None` if it diverges.
fn fit_cylinder_irls(pts: &[Point3<f64>], init: &Cylinder) -> Option<Cylinder> {
    use nalgebra::{SMatrix, SVector};
    let mut a = init.axis.into_inner();
    let mut r = init.radius;
    // the axis point at the points' mean axial position (better conditioned)
    let mean_t = pts.iter().map(|q| (q - init.point).dot(&a)).sum::<f64>() / pts.len() as f64;
    let mut c = init.point + a * mean_t;
    let mut res = Vec::with_capacity(pts.len());
    for _ in 0..20 {
        let (b1, b2) = super::geometry::perp_basis(&a);
        res.clear();
        res.extend(pts.iter().map(|q| {
            let w = q - c;
            let wp = w - a * w.dot(&a);
            wp.norm() - r
        }));
        let mut tmp: Vec<f64> = res.iter().map(|d| d.abs()).collect();
        let cut = TUKEY_C * (1.4826 * median(&mut tmp)).max(1e-4);
        let mut h = SMatrix::<f64, 5, 5>::zeros();
        let mut g = SVector::<f64, 5>::zeros();
        for (q, &d) in pts.iter().zip(&res) {
            let u = d / cut;
            if u.abs() >= 1.0 {
                continue;
            }
            let w8 = (1.0 - u * u).powi(2);
            let w = q - c;
            let wp = w - a * w.dot(&a);
            let Some(e) = wp.try_normalize(1e-12) else {
                continue;
            };
            let t = w.dot(&a);
            let j = SVector::<f64, 5>::from([
                -e.dot(&b1),
                -e.dot(&b2),
                -t * e.dot(&b1),
                -t * e.dot(&b2),
                -1.0,
            ]);
            h += j * j.transpose() * w8;
            g += j * (w8 * d);
        }
        let step = h.cholesky()?.solve(&g);
        c -= b1 * step[0] + b2 * step[1];
        a = (a - b1 * step[2] - b2 * step[3]).normalize();
        r -= step[4];
        if !(r.is_finite() && r > 0.0) {
            return None;
        }
        if step.norm() < 1e-10 {
            break;
        }
    }
    Some(Cylinder {
        point: c,
        axis: nalgebra::Unit::new_normalize(a),
        radius: r,
        rmse: init.rmse,
        inliers: init.inliers,
    })
}

/// Refine the `prior` seam on `cloud` around the joint `pipes` — two pipes, or a branch on a
/// plate (module doc for the method): stations along the prior, a measurement at each, the
/// consistency check along the loop, the offsets applied, the keypoints.
pub fn refine_seam(
    cloud: &PointCloud,
    pipes: impl Into<SurfacePair>,
    prior: &Polyline,
    opts: &RefineOptions,
) -> Result<RefineResult, RefineError> {
    let pipes = pipes.into();
    check_pair(&pipes).map_err(RefineError::BadModel)?;
    let mut notes = Vec::new();
    let grid = StationGrid::along(prior, opts.spacing)?;
    let local = if opts.local_main {
        local_main(cloud, &pipes, &grid.pts, opts)
    } else {
        None
    };
    let pipes = &match local {
        Some((local, note)) => {
            notes.push(note);
            local
        }
        None => pipes,
    };

    let noise = pipes.main_rmse().min(pipes.branch_rmse());
    let tree = cloud.kdtree();
    let measure = Measure {
        pipes,
        opts,
        grid: &grid,
        corner: opts.corner.max(3.0 * noise.min(0.5)),
        cos_tol: if opts.normal_tolerance_deg >= 90.0 {
            None
        } else {
            Some(opts.normal_tolerance_deg.to_radians().cos())
        },
        tree: &tree,
        cpts: cloud.points(),
        cnrm: cloud.normals(),
    };
    // --- per-station measurement, in parallel
    let mut stations: Vec<Station> = (0..grid.ns)
        .into_par_iter()
        .map_init(Scratch::default, |sc, i| measure.station(sc, i))
        .collect();
    mark_inconsistent(&mut stations, grid.closed, opts);
    let smoothing = apply_offsets(&mut stations, pipes, &grid, opts, &mut notes);
    Ok(RefineResult {
        keypoints: keypoints_of(&stations, pipes, grid.closed),
        smoothing,
        stations,
        notes,
    })
}

/// The prior's arc-length parametrisation and the stations on it, `step` apart.
struct StationGrid {
    pts: Vec<Point3<f64>>,
    cum: Vec<f64>,
    closed: bool,
    total: f64,
    ns: usize,
    step: f64,
}

impl StationGrid {
    /// Stations about `spacing` apart along the finite points of `prior`.
    fn along(prior: &Polyline, spacing: f64) -> Result<Self, RefineError> {
        let pts: Vec<Point3<f64>> = prior
            .points
            .iter()
            .copied()
            .filter(|p| p.coords.iter().all(|c| c.is_finite()))
            .collect();
        if pts.len() < 3 {
            return Err(RefineError::ShortPrior(pts.len()));
        }
        let closed = prior.closed;
        let n = pts.len();
        let segs = if closed { n } else { n - 1 };
        let mut cum = vec![0.0; segs + 1];
        for k in 0..segs {
            cum[k + 1] = cum[k] + (pts[(k + 1) % n] - pts[k]).norm();
        }
        let total = cum[segs];
        if total.is_nan() || total <= 2.0 * spacing {
            return Err(RefineError::TinyPrior(total, spacing));
        }
        let ns = if closed {
            ((total / spacing).round() as usize).max(8)
        } else {
            ((total / spacing).round() as usize).max(7) + 1
        };
        let step = if closed {
            total / ns as f64
        } else {
            total / (ns - 1) as f64
        };
        Ok(Self {
            pts,
            cum,
            closed,
            total,
            ns,
            step,
        })
    }

    /// Station `i`'s point on the prior and the prior's direction there.
    fn at(&self, i: usize) -> (Point3<f64>, Vector3<f64>) {
        at_length(&self.pts, &self.cum, self.closed, self.step * i as f64)
    }
}

/// A station's working buffers (one per rayon worker).
#[derive(Default)]
struct Scratch {
    idx: Vec<u32>,
    main: SideData,
    branch: SideData,
    tmp: Vec<f64>,
    /// Points of the disc within `band` of the main / branch (offset) surface, nearer to it
    /// than to the other and clear of the corner zone, normals not considered
    /// ([`Station::on_model`]).
    on: [usize; 2],
    /// Points within `band` of a surface but in the corner zone ([`Station::corner_zone`]).
    zone: usize,
}

/// What measuring a station needs: the surfaces, the options and the cloud.
#[derive(Clone, Copy)]
struct Measure<'a> {
    pipes: &'a SurfacePair,
    opts: &'a RefineOptions,
    grid: &'a StationGrid,
    /// Points this close to the other surface are left out (the corner zone).
    corner: f64,
    /// Cosine of the normal tolerance; None when normals are not checked.
    cos_tol: Option<f64>,
    tree: &'a KdIndex,
    cpts: &'a [Point3<f32>],
    cnrm: Option<&'a [Vector3<f32>]>,
}

/// The model seam at a station: its point, the seam tangent and each surface's tangent-plane
/// basis there.
struct Frame {
    p: Point3<f64>,
    t: Vector3<f64>,
    /// The main surface's tangent plane: (t, n₁ × t).
    main: [Vector3<f64>; 2],
    /// The branch surface's tangent plane: (t, n₂ × t).
    branch: [Vector3<f64>; 2],
}

impl Measure<'_> {
    /// Station `i` (steps 1–4 of the module doc): its model point and tangent, robust local
    /// fits of both surfaces' offsets, and the point where the offset surfaces cross.
    fn station(&self, sc: &mut Scratch, i: usize) -> Station {
        let (p0, dir) = self.grid.at(i);
        let mut st = Station {
            model: p0,
            tangent: dir,
            status: StationStatus::OffModel,
            offsets: [0.0; 2],
            applied: [0.0; 2],
            points: [0; 2],
            near: 0,
            on_model: [0; 2],
            corner_zone: 0,
            refined: p0,
        };
        let Some(f) = self.frame(&p0, &dir) else {
            return st;
        };
        st.model = f.p;
        st.refined = f.p;
        st.tangent = f.t;
        st.status = StationStatus::Weak;
        let (fits, points) = self.fit_sides(sc, &f);
        st.points = points;
        // fit_sides gathered the station's disc: all points within `radius`, on a surface or
        // not, and counted those near a surface
        st.near = sc.idx.len();
        st.on_model = sc.on;
        st.corner_zone = sc.zone;
        let Some((fm, fb)) = fits else {
            return st;
        };
        st.points = [fm.n, fb.n];
        st.offsets = [fm.off.offset, fb.off.offset];
        if surface_angle_deg(self.pipes, &f.p).unwrap_or(0.0) < self.opts.min_angle_deg {
            st.status = StationStatus::Flank;
            return st;
        }
        match solve_two_surfaces(
            self.pipes,
            &f.p,
            &f.t,
            &fm.off,
            &fb.off,
            self.opts.max_correction,
        ) {
            Some(x) => {
                st.refined = x;
                st.status = StationStatus::Refined;
            }
            None => st.status = StationStatus::Weak,
        }
        st
    }

    /// Step 1: the prior point `p0` projected onto the model seam, with T = n₁ × n₂ oriented
    /// along the prior's direction `dir`; None off the model.
    fn frame(&self, p0: &Point3<f64>, dir: &Vector3<f64>) -> Option<Frame> {
        let pipes = self.pipes;
        let zero = LocalOffset::ZERO;
        let p = solve_two_surfaces(pipes, p0, dir, &zero, &zero, 10.0)?;
        let (_, n1) = surface_radial(&pipes.main, &p)?;
        let (_, n2) = surface_radial(&pipes.branch, &p)?;
        let mut t = n1.cross(&n2).try_normalize(1e-9)?;
        if t.dot(dir) < 0.0 {
            t = -t;
        }
        Some(Frame {
            p,
            t,
            main: [t, n1.cross(&t)],
            branch: [t, n2.cross(&t)],
        })
    }

    /// Steps 2–3, twice: the split is made relative to the locally offset surfaces found by
    /// the previous pass (none in the first), so that a large real offset (ovality) does not
    /// skew which points count as near the corner. Returns both sides' fits (None when a side
    /// has too few points) and the last pass's point counts.
    fn fit_sides(&self, sc: &mut Scratch, f: &Frame) -> (Option<(SideFit, SideFit)>, [usize; 2]) {
        self.tree
            .within(&f.p.cast::<f32>(), self.opts.radius as f32, &mut sc.idx);
        let mut fits: Option<(SideFit, SideFit)> = None;
        let mut points = [0; 2];
        for _pass in 0..2 {
            let zero = LocalOffset::ZERO;
            let (o1, o2) = fits.map_or((zero, zero), |(a, b)| (a.off, b.off));
            self.split(sc, f, &o1, &o2);
            points = [sc.main.d.len(), sc.branch.d.len()];
            let [m1, m2] = &f.main;
            let [k1, k2] = &f.branch;
            let fm = fit_side(&sc.main, m1, m2, self.opts, &mut sc.tmp);
            let fb = fit_side(&sc.branch, k1, k2, self.opts, &mut sc.tmp);
            match (fm, fb) {
                (Some(a), Some(b)) => fits = Some((a, b)),
                _ => return (None, points),
            }
        }
        (fits, points)
    }

    /// Step 2: the points of the station's disc (`sc.idx`) split into `sc.main` and
    /// `sc.branch` by their distances to the surfaces offset by `o1`, `o2`, the corner zone
    /// and points far from both left out.
    fn split(&self, sc: &mut Scratch, f: &Frame, o1: &LocalOffset, o2: &LocalOffset) {
        let (pipes, opts, p) = (self.pipes, self.opts, f.p);
        let s1 = |x: &Point3<f64>| o1.offset + o1.tilt.dot(&(x - p));
        let s2 = |x: &Point3<f64>| o2.offset + o2.tilt.dot(&(x - p));
        let [m1, m2] = &f.main;
        let [k1, k2] = &f.branch;
        sc.main.clear();
        sc.branch.clear();
        sc.on = [0; 2];
        sc.zone = 0;
        for &j in &sc.idx {
            let q = self.cpts[j as usize].cast::<f64>();
            let (Some((d1, e1)), Some((d2, e2))) = (
                surface_radial(&pipes.main, &q),
                surface_radial(&pipes.branch, &q),
            ) else {
                continue;
            };
            // distances from the (offset) surfaces
            let (r1, r2) = (d1 - s1(&q), d2 - s2(&q));
            let rel = q - p;
            if r1.abs() <= opts.band && r1.abs() < r2.abs() {
                let foot = q - e1 * r1;
                let clear = pipes.branch.signed_distance(&foot) - s2(&foot);
                if clear < self.corner {
                    sc.zone += 1;
                } else {
                    sc.on[0] += 1;
                    if self.normal_ok(j, &e1) {
                        sc.main.push(d1, rel.dot(m1), rel.dot(m2));
                    }
                }
            } else if r2.abs() <= opts.band && r2.abs() < r1.abs() {
                let foot = q - e2 * r2;
                let clear = pipes.main.signed_distance(&foot) - s1(&foot);
                if clear < self.corner {
                    sc.zone += 1;
                } else {
                    sc.on[1] += 1;
                    if self.normal_ok(j, &e2) {
                        sc.branch.push(d2, rel.dot(k1), rel.dot(k2));
                    }
                }
            }
        }
    }

    /// Whether cloud point `j`'s normal agrees with the surface normal `e` within the
    /// tolerance (always, when normals are not checked or the cloud has none).
    fn normal_ok(&self, j: u32, e: &Vector3<f64>) -> bool {
        match (self.cos_tol, self.cnrm) {
            (Some(c), Some(nn)) => {
                let nv = nn[j as usize].cast::<f64>();
                let len = nv.norm();
                len > 0.5 && nv.dot(e).abs() >= c * len
            }
            _ => true,
        }
    }
}

/// Consistency along the loop: a refined station whose offsets stray from the leave-one-out
/// median of its neighbours becomes `Inconsistent` (two passes).
fn mark_inconsistent(stations: &mut [Station], closed: bool, opts: &RefineOptions) {
    let ns = stations.len();
    let mut nb = Vec::new();
    for _pass in 0..2 {
        let ok: Vec<bool> = stations
            .iter()
            .map(|s| s.status == StationStatus::Refined)
            .collect();
        let mut resid: Vec<Option<[f64; 2]>> = vec![None; ns];
        for i in 0..ns {
            if !ok[i] {
                continue;
            }
            neighbours(i, ns, opts.window, closed, &ok, &mut nb);
            if nb.len() < 2 {
                continue; // unverifiable: judged below
            }
            let mut e = [0.0; 2];
            for (side, ek) in e.iter_mut().enumerate() {
                let mut v: Vec<f64> = nb.iter().map(|&j| stations[j].offsets[side]).collect();
                *ek = stations[i].offsets[side] - median(&mut v);
            }
            resid[i] = Some(e);
        }
        let mut thr = [opts.consistency; 2];
        for (side, t) in thr.iter_mut().enumerate() {
            let mut v: Vec<f64> = resid.iter().flatten().map(|e| e[side].abs()).collect();
            if !v.is_empty() {
                *t = t.max(4.0 * 1.4826 * median(&mut v));
            }
        }
        let mut changed = false;
        for i in 0..ns {
            if !ok[i] {
                continue;
            }
            let bad = match resid[i] {
                // outward: weld material (tacks, spatter) adds to a surface. Inward only when
                // the station is not also below the model: a bump's neighbours read low
                // against it (and carry some of its points); a dent is below both
                Some(e) if opts.adaptive => (0..2).any(|k| {
                    let off = stations[i].offsets[k];
                    e[k] > thr[k] || (e[k] < -thr[k] && off > -thr[k])
                }),
                Some(e) => e[0].abs() > thr[0] || e[1].abs() > thr[1],
                None => true,
            };
            if bad {
                stations[i].status = StationStatus::Inconsistent;
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
}

/// The offsets applied at every station: the good stations' measurements, smoothed along the
/// loop (local-linear Gaussian kernel), interpolated across gaps; each station's point where
/// the offset surfaces cross.
fn apply_offsets(
    stations: &mut [Station],
    pipes: &SurfacePair,
    grid: &StationGrid,
    opts: &RefineOptions,
    notes: &mut Vec<String>,
) -> Smoothing {
    let (ns, step, closed, total) = (grid.ns, grid.step, grid.closed, grid.total);
    let good: Vec<usize> = (0..ns)
        .filter(|&i| stations[i].status == StationStatus::Refined)
        .collect();
    if good.is_empty() {
        notes.push(format!(
            "no station could be refined from the data ({ns} stations): the output is the model seam"
        ));
    }
    let data: Vec<(f64, [f64; 2])> = good
        .iter()
        .map(|&g| (step * g as f64, stations[g].offsets))
        .collect();
    let period = closed.then_some(total);
    let smoothing = smoothing_of(&data, period, total, opts, notes);
    let lepski = if opts.adaptive {
        Lepski::new(&data, period, smoothing)
    } else {
        None
    };
    let mut adapted = 0;
    for (i, st) in stations.iter_mut().enumerate() {
        if st.status == StationStatus::OffModel || good.is_empty() {
            continue;
        }
        let own = st.status == StationStatus::Refined;
        let at = step * i as f64;
        let local = lepski.as_ref().map(|l| l.at(&data, at, period));
        if matches!(local, Some(Some(_))) {
            adapted += 1;
        }
        let off = match (smoothing, local) {
            (Smoothing::Model | Smoothing::Kernel(_), Some(Some((off, _)))) => off,
            (Smoothing::Model, _) => {
                st.applied = [0.0; 2];
                st.refined = st.model;
                continue;
            }
            (Smoothing::Own, _) if own => {
                st.applied = st.offsets;
                continue; // keeps its own fit, tilt included
            }
            (Smoothing::Own, _) => interpolate_at(&data, at, period),
            (Smoothing::Kernel(h), _) => smooth_at(&data, at, h, period, 0.0)
                .unwrap_or_else(|| interpolate_at(&data, at, period)),
        };
        set_offsets(st, pipes, off, opts.max_correction);
    }

    if opts.adaptive
        && smoothing != Smoothing::Model
        && let Some(p) = period
        && let Some(trend) = Trend::fit(&data, p)
    {
        trend.bridge(stations, &good, step, pipes, opts);
    }
    if adapted > 0 {
        notes.push(format!(
            "{adapted} of {ns} stations follow a local feature (a dent, a bend) with a \
             narrower smoothing than the loop's {smoothing:?}"
        ));
    }
    smoothing
}

/// The low-order periodic trend of the measured offsets around a closed loop, per side:
/// c₀ + Σₘ₌₁,₂ (aₘ cos mω s + bₘ sin mω s), ω = 2π / loop length (least squares). An oval pipe
/// deviates from its fitted cylinder as cos 2θ around it, so an unmeasured stretch (the acute
/// side of a lateral, out of view) follows the trend, not a straight line between its ends.
struct Trend {
    coef: [nalgebra::SVector<f64, 5>; 2],
    omega: f64,
}

impl Trend {
    /// None when the data cannot pin it down: fewer than 12 stations, or a gap over a third
    /// of the loop.
    fn fit(data: &[(f64, [f64; 2])], period: f64) -> Option<Self> {
        if data.len() < 12 {
            return None;
        }
        let widest = (0..data.len())
            .map(|k| arc_delta(data[k].0, data[(k + 1) % data.len()].0, Some(period)))
            .map(|d| if d <= 0.0 { d + period } else { d })
            .fold(0.0, f64::max);
        if widest > period / 3.0 {
            return None;
        }
        let omega = std::f64::consts::TAU / period;
        let mut h = nalgebra::SMatrix::<f64, 5, 5>::zeros();
        let mut g = [nalgebra::SVector::<f64, 5>::zeros(); 2];
        for (pos, off) in data {
            let b = Self::basis(omega, *pos);
            h += b * b.transpose();
            for k in 0..2 {
                g[k] += b * off[k];
            }
        }
        let ch = h.cholesky()?;
        Some(Trend {
            coef: g.map(|gk| ch.solve(&gk)),
            omega,
        })
    }

    fn basis(omega: f64, s: f64) -> nalgebra::SVector<f64, 5> {
        let (s1, c1) = (omega * s).sin_cos();
        let (s2, c2) = (2.0 * omega * s).sin_cos();
        nalgebra::SVector::<f64, 5>::from([1.0, c1, s1, c2, s2])
    }

    fn at(&self, s: f64) -> [f64; 2] {
        let b = Self::basis(self.omega, s);
        self.coef.map(|c| c.dot(&b))
    }

    /// Each run of stations between two refined ones (`good`, sorted) gets the trend plus
    /// the linear interpolation of the applied offsets' departures from it at the run's ends,
    /// so the bridge meets the measured stretches where they end.
    fn bridge(
        &self,
        stations: &mut [Station],
        good: &[usize],
        step: f64,
        pipes: &SurfacePair,
        opts: &RefineOptions,
    ) {
        let ns = stations.len();
        for k in 0..good.len() {
            let (lo, hi) = (good[k], good[(k + 1) % good.len()]);
            let len = (hi + ns - lo) % ns;
            if len < 2 {
                continue;
            }
            let dep = |i: usize| {
                let t = self.at(step * i as f64);
                [0, 1].map(|c| stations[i].applied[c] - t[c])
            };
            let (d_lo, d_hi) = (dep(lo), dep(hi));
            for m in 1..len {
                let i = (lo + m) % ns;
                if stations[i].status == StationStatus::OffModel {
                    continue;
                }
                let f = m as f64 / len as f64;
                let t = self.at(step * i as f64);
                let off = [0, 1].map(|c| t[c] + d_lo[c] * (1.0 - f) + d_hi[c] * f);
                set_offsets(&mut stations[i], pipes, off, opts.max_correction);
            }
        }
    }
}

/// Apply the offsets `off` (main, branch; mm, no tilt) to a station: where the offset surfaces
/// cross near its model point (step 6), or the model point where they do not.
fn set_offsets(st: &mut Station, pipes: &SurfacePair, off: [f64; 2], max_correction: f64) {
    st.applied = off;
    st.refined = solve_two_surfaces(
        pipes,
        &st.model,
        &st.tangent,
        &LocalOffset::flat(off[0]),
        &LocalOffset::flat(off[1]),
        max_correction,
    )
    .unwrap_or(st.model);
}

/// The smoothing of the measured offsets `data`: the user's, or chosen by cross-validation
/// (noted when it is the model itself).
fn smoothing_of(
    data: &[(f64, [f64; 2])],
    period: Option<f64>,
    total: f64,
    opts: &RefineOptions,
    notes: &mut Vec<String>,
) -> Smoothing {
    let smoothing = match opts.smooth {
        Some(h) if h > 0.0 => Smoothing::Kernel(h),
        Some(_) => Smoothing::Own,
        None => choose_smoothing(data, period, 2.0 * opts.radius, total),
    };
    if smoothing == Smoothing::Model && !data.is_empty() {
        notes.push(
            "the scan agrees with the fitted surfaces within its noise (cross-validation): \
             the output is the model seam"
                .to_string(),
        );
    }
    smoothing
}

/// The refined points with both surfaces' normals, each marked observed when it was refined
/// from data on both surfaces.
fn keypoints_of(stations: &[Station], pipes: &SurfacePair, closed: bool) -> Polyline {
    let points: Vec<Point3<f64>> = stations.iter().map(|s| s.refined).collect();
    let n1 = points
        .iter()
        .map(|p| surface_radial(&pipes.main, p).map_or_else(Vector3::zeros, |(_, e)| e))
        .collect();
    let n2 = points
        .iter()
        .map(|p| surface_radial(&pipes.branch, p).map_or_else(Vector3::zeros, |(_, e)| e))
        .collect();
    let mut keypoints = Polyline::new(points, closed).with_normals(n1, n2);
    // a station is observed when it was refined from data on both surfaces; the others
    // follow the model (interpolated offsets) and are marked so in every output
    keypoints.attrs.set_scalars(
        OBSERVED,
        stations
            .iter()
            .map(|s| f64::from(u8::from(s.status == StationStatus::Refined)))
            .collect(),
    );
    keypoints
}

stage_params! {
    /// The hybrid seam: the cylinder intersection as the prior, refined by the scan. At
    /// stations along the prior, robust local fits of both surfaces' offsets from their
    /// cylinders (corner zone excluded), checked for consistency along the loop, smoothed
    /// (bandwidth, or no correction, by h-block cross-validation); each point where the offset
    /// surfaces cross. Weak, flank and inconsistent stations take their neighbours' offsets.
    pub struct SeamRefine {
        /// Distance between stations along the seam.
        spacing: f64 = 3.0, unit "mm" range > 0.0,
        /// Radius of the neighbourhood gathered around a station; `"auto"`: 6 median point
        /// spacings of the cloud, at least 7 mm (a sparse real scan needs the wider disc to hold
        /// `min_points` on each side); `"<k>x"`: k spacings.
        radius: Length = 7.0, unit "mm" range > 0.0,
        /// Largest |distance| of a point from its cylinder to be used (the real surface's
        /// deviation must fit inside).
        band: f64 = 2.0, unit "mm" range > 0.0,
        /// Corner zone: a point's foot on its cylinder must lie this far outside the other
        /// cylinder (raised to 3 × the fits' RMSE for noisy scans).
        corner: f64 = 0.5, unit "mm" range >= 0.0,
        /// Largest angle between a point's normal and its cylinder's normal (90: no test).
        normal_tolerance: f64 = 30.0, unit "deg" range > 0.0 and <= 90.0,
        /// Fewest points on each side for a station to be refined; 0 = from the density: 15 %
        /// of the points a fully seen side of the station's disc holds, π r² / (2 s²) at the
        /// cloud's median spacing s, between 10 and 30 (30 on a dense scan; 10 on a
        /// 2–3 mm single view, whose 6-spacing disc holds about 56 a side).
        min_points: usize = 30, unit "" range >= 3 or 0,
        /// Stations where the surfaces meet at a smaller angle keep the model.
        min_angle: f64 = 20.0, unit "deg" range in 0.0..90.0,
        /// Neighbours on each side in the consistency check along the loop.
        window: usize = 4, unit "" range >= 1,
        /// Floor of the consistency tolerance on a station's offsets.
        consistency: f64 = 0.05, unit "mm" range >= 0.0,
        /// Largest move of a station from the model seam.
        max_correction: f64 = 3.0, unit "mm" range > 0.0,
        /// Fit a tilt of each local surface (else only an offset).
        tilt: bool = true, unit "",
        /// Fewest stations, as a fraction of all, that must be refined from the data; below
        /// it the stage fails (a seam no data supports is not a result). 0 (the default for
        /// now) accepts the model seam, marked unobserved: a sparse scan (40k points of a
        /// DN100 tee) leaves every station too thin to refine although the fit is right, so
        /// the guard needs to tell "no data" from "data off the model" before it is on.
        min_observed: f64 = 0.0, unit "" range in 0.0..=1.0,
        /// Largest share of the stations *with data* (points enough around them for both
        /// sides) that may reject their data — points off the fitted surfaces, implausible
        /// offsets, disagreeing neighbours; above it the stage fails: the scan contradicts
        /// the fit. Stations without data do not count ([`super::support`]). 1: no check.
        max_off_model: f64 = 1.0, unit "" range in 0.0..=1.0,
        /// Fewest stations, as a fraction of all, whose data lie on both fitted surfaces —
        /// refined, or too thin to refine with at least half the points around them on the
        /// surfaces and some on each ([`super::support`]); below it the stage fails: the seam
        /// runs where the scan has nothing, or along one surface only. 0: no check.
        min_supported: f64 = 0.0, unit "" range in 0.0..=1.0,
        /// Bandwidth (Gaussian σ along the seam) of the local-quadratic smoothing of the
        /// stations' offsets; absent: chosen by h-block cross-validation, which may also
        /// choose no correction (the model); 0: each station keeps its own fit.
        smooth: Option<f64> = None, unit "mm" range >= 0.0,
        /// Refit the main pipe on the points near the seam, and use that fit where it is
        /// clearly better than the global one (a bent main pipe). Off by default: on exact
        /// and oval pipes the global fit is the better prior (unit tests).
        local_main: bool = false, unit "",
        /// Follow dents: a station is inconsistent only outside its neighbours (or inside
        /// them but not below the model), and the smoothing narrows per station where a
        /// narrower bandwidth disagrees (Lepski's rule); the local fits take a dent's
        /// curvature (quadratic terms), and unmeasured stretches of a closed loop follow the
        /// offsets' periodic trend (an oval pipe). Off by default, as `local_main`.
        adaptive: bool = false, unit "",
        /// A side's points must surround the station along the seam: some at or ahead of it
        /// and some at or behind it, each within this distance (absent: no test; 0: strictly
        /// on both sides). A station past the end of what the sensor saw still gathers points
        /// within a wide disc, all on one side of it along the seam: its fit would be an
        /// extrapolation, not a measurement.
        max_extrapolation: Option<f64> = None, unit "mm" range >= 0.0,
    }
}

impl SeamRefine {
    /// The parameters as [`RefineOptions`].
    pub fn options(&self) -> RefineOptions {
        RefineOptions {
            spacing: self.spacing,
            radius: match self.radius {
                Length::Mm(v) => v,
                _ => AUTO_RADIUS_FLOOR,
            },
            band: self.band,
            corner: self.corner,
            normal_tolerance_deg: self.normal_tolerance,
            // 0 (from the density) is resolved by `run`, which measures the spacing
            min_points: match self.min_points {
                0 => AUTO_MIN_POINTS.1,
                n => n,
            },
            min_angle_deg: self.min_angle,
            window: self.window,
            consistency: self.consistency,
            max_correction: self.max_correction,
            tilt: self.tilt,
            smooth: self.smooth,
            local_main: self.local_main,
            adaptive: self.adaptive,
            max_extrapolation: self.max_extrapolation,
        }
    }
}

impl SeamRefine {
    /// [`SeamRefine::options`] with `radius: "auto"` / `"<k>x"` and `min_points: 0` resolved
    /// on the cloud's median spacing (sampled over the kd-tree `refine_seam` builds anyway: a
    /// full median over every point of a dense scan cost more than the refinement itself).
    fn density_options(
        &self,
        clean: &PointCloud,
        ctx: &mut StageContext,
    ) -> Result<RefineOptions, StageError> {
        let mut opts = self.options();
        if !(self.radius.needs_spacing() || self.min_points == 0) {
            return Ok(opts);
        }
        let Some(s) = sampled_spacing(clean, SPACING_SAMPLES) else {
            return Err(StageError::Input {
                port: "cloud".into(),
                msg: format!(
                    "`radius` = {}, `min_points` = {}: the point spacing they need cannot be \
                     measured (fewer than two distinct points)",
                    self.radius, self.min_points
                ),
            });
        };
        if self.radius.needs_spacing() {
            opts.radius = self
                .radius
                .resolve_at_least(AUTO_RADIUS_SPACINGS, AUTO_RADIUS_FLOOR, || Some(s))
                .unwrap_or(s);
            ctx.metric("radius", opts.radius, "mm");
        }
        if self.min_points == 0 {
            opts.min_points = auto_min_points(opts.radius, s);
            ctx.metric("min_points", opts.min_points as f64, "points");
        }
        Ok(opts)
    }
}

impl Stage for SeamRefine {
    fn inputs(&self) -> Vec<PortSpec> {
        vec![
            PortSpec::cloud(
                "cloud",
                "the scan near the seam (raw or denoised points are best; normals optional)",
            ),
            PortSpec::new(
                "pipes",
                PortType::Surfaces,
                "the fitted main and branch pipe",
            ),
            PortSpec::new(
                "prior",
                PortType::Polyline,
                "model seam, e.g. from CylinderIntersection",
            ),
        ]
    }
    fn outputs(&self) -> Vec<PortSpec> {
        vec![
            PortSpec::new(
                "keypoints",
                PortType::Polyline,
                "refined stations with main/branch normals",
            ),
            PortSpec::new(
                "metrics",
                PortType::Metrics,
                "stations refined / from the model, corrections",
            ),
        ]
    }
    fn run(&self, inputs: &Inputs, ctx: &mut StageContext) -> Result<Outputs, StageError> {
        let cloud = inputs.nonempty_cloud("cloud")?;
        let pipes = &SurfacePair::from_input(inputs, "pipes")?;
        let prior = inputs.polyline("prior")?;
        let (clean, bad) = cloud.drop_non_finite();
        if bad > 0 {
            ctx.warn(format!("ignored {bad} points with non-finite coordinates"));
        }
        let opts = self.density_options(&clean, ctx)?;
        let res = refine_seam(&clean, pipes, prior, &opts).map_err(|e| {
            let port = match e {
                RefineError::BadModel(_) => "pipes",
                _ => "prior",
            };
            StageError::Input {
                port: port.into(),
                msg: e.to_string(),
            }
        })?;
        for n in &res.notes {
            ctx.warn(n.clone());
        }
        let total = res.stations.len();
        let refined = res.count(StationStatus::Refined);
        let mut corr = res.corrections();
        let max = corr.iter().copied().fold(0.0, f64::max);
        let med = if corr.is_empty() {
            0.0
        } else {
            median(&mut corr)
        };
        let mut metrics = Metrics::default();
        for (k, v, u) in [
            ("stations_total", total as f64, ""),
            ("stations_refined", refined as f64, ""),
            ("stations_from_model", (total - refined) as f64, ""),
            ("stations_weak", res.count(StationStatus::Weak) as f64, ""),
            ("stations_flank", res.count(StationStatus::Flank) as f64, ""),
            (
                "stations_inconsistent",
                res.count(StationStatus::Inconsistent) as f64,
                "",
            ),
            ("correction_median", med, "mm"),
            (
                "smooth_bandwidth",
                match res.smoothing {
                    Smoothing::Kernel(h) => h,
                    _ => 0.0,
                },
                "mm",
            ),
            (
                "model_only",
                f64::from(u8::from(res.smoothing == Smoothing::Model)),
                "",
            ),
            ("correction_max", max, "mm"),
        ] {
            metrics.insert(k, v, u);
            ctx.metric(k, v, u);
        }
        let support = SupportCounts::of(&res.stations, opts.min_points);
        for (k, v) in [
            ("stations_thin", support.thin),
            ("stations_no_data", support.no_data),
            ("stations_one_side", support.one_side),
            ("stations_off_model", support.off_model),
        ] {
            metrics.insert(k, v as f64, "");
            ctx.metric(k, v as f64, "");
        }
        support
            .check(self.max_off_model, self.min_supported, &pipes.describe())
            .map_err(StageError::failed)?;
        let fraction = refined as f64 / total.max(1) as f64;
        if fraction < self.min_observed {
            return Err(StageError::failed(format!(
                "the fitted model is not supported by the scan: only {refined} of {total} \
                 stations ({:.0} %, below min_observed = {:.0} %) could be refined from data on \
                 both surfaces ({}); check the fit (is the part in view, are the units \
                 right?) or set min_observed: 0 to accept the pure model seam, marked unobserved",
                100.0 * fraction,
                100.0 * self.min_observed,
                pipes.describe()
            )));
        }
        if refined * 2 < total {
            ctx.warn(format!(
                "only {refined} of {total} stations were refined from the data; the rest follow \
                 the model (holes, occlusion or near-tangent flanks)"
            ));
        }
        Ok(Outputs::new()
            .with("keypoints", Value::Polyline(Arc::new(res.keypoints)))
            .with("metrics", Value::Metrics(Arc::new(metrics))))
    }
}

#[cfg(test)]
mod tests {
    use crate::saddle::PipeModel;
    use seamflow_core::registry::Registry;
    use seamflow_core::{Inputs, StageContext, Value};

    use super::super::cylinder_fit::{FitOptions, fit_pipes};
    use super::super::intersection::intersect_pipes;
    use super::super::testutil::{Joint, Scan, dist_to_loop, scan};
    use super::*;

    /// (max, rms) distance of `pts` from the true seam.
    fn errors(pts: &[Point3<f64>], truth: &[Point3<f64>]) -> (f64, f64) {
        let d: Vec<f64> = pts.iter().map(|p| dist_to_loop(p, truth)).collect();
        let max = d.iter().copied().fold(0.0, f64::max);
        let rms = (d.iter().map(|x| x * x).sum::<f64>() / d.len() as f64).sqrt();
        (max, rms)
    }

    struct Run {
        model: (f64, f64),
        refined: (f64, f64),
        res: RefineResult,
    }

    fn run(s: &Scan, opts: &RefineOptions) -> Run {
        let fit = fit_pipes(&s.cloud, &FitOptions::default()).unwrap();
        let prior = intersect_pipes(&fit.model, 0.5).unwrap();
        let res = refine_seam(&s.cloud, &fit.model, &prior, opts).unwrap();
        let model: Vec<Point3<f64>> = res.stations.iter().map(|t| t.model).collect();
        Run {
            model: errors(&model, &s.truth),
            refined: errors(&res.keypoints.points, &s.truth),
            res,
        }
    }

    fn report(name: &str, r: &Run) {
        eprintln!(
            "{name}: model max {:.4} rms {:.4} | refined max {:.4} rms {:.4} mm | stations {} refined {} weak {} flank {} inconsistent {}",
            r.model.0,
            r.model.1,
            r.refined.0,
            r.refined.1,
            r.res.stations.len(),
            r.res.count(StationStatus::Refined),
            r.res.count(StationStatus::Weak),
            r.res.count(StationStatus::Flank),
            r.res.count(StationStatus::Inconsistent),
        );
    }

    #[test]
    fn exact_cylinders_stay_on_the_exact_seam() {
        for (name, j, sigma) in [
            ("tee 40/20 σ0.05", Joint::tee(40.0, 20.0), 0.05),
            ("tee 40/38 σ0.1", Joint::tee(40.0, 38.0), 0.1),
            (
                "lateral 45° σ0.1",
                Joint {
                    angle_deg: 45.0,
                    main_half_len: 90.0,
                    ..Joint::tee(40.0, 20.0)
                },
                0.1,
            ),
        ] {
            let s = scan(&j, 3.0, sigma, 0.01, 11);
            let r = run(&s, &RefineOptions::default());
            report(name, &r);
            assert!(r.refined.0 < 0.05, "{name}: max error {}", r.refined.0);
            assert!(r.res.count(StationStatus::Refined) * 10 > r.res.stations.len() * 8);
            // the correction machinery itself is unbiased: forced smoothing adds only noise
            let forced = run(
                &s,
                &RefineOptions {
                    smooth: Some(6.0),
                    ..Default::default()
                },
            );
            report(&format!("{name}, forced h = 6 mm"), &forced);
            assert!(forced.refined.0 < 0.2 && forced.refined.1 < 0.05);
        }
    }

    #[test]
    fn a_tack_weld_bump_does_not_pull_the_curve() {
        let j = Joint::tee(40.0, 20.0);
        let s = scan(&j, 3.0, 0.05, 0.0, 13);
        let fit = fit_pipes(&s.cloud, &FitOptions::default()).unwrap();
        let prior = intersect_pipes(&fit.model, 0.5).unwrap();
        let bs: f64 = std::env::var("BUMP")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(2.5);
        let bumped_cloud = s.with_bump(&j, 30.0, bs, 1500);
        // the default, and the most exposed variant: no normal test, no smoothing (each
        // station keeps its own fit, so only the consistency check stands against the bump)
        for (tol, smooth) in [(30.0, None), (90.0, Some(0.0))] {
            let opts = RefineOptions {
                normal_tolerance_deg: tol,
                smooth,
                ..Default::default()
            };
            let clean = refine_seam(&s.cloud, &fit.model, &prior, &opts).unwrap();
            let bumped = refine_seam(&bumped_cloud, &fit.model, &prior, &opts).unwrap();
            let moved = clean
                .keypoints
                .points
                .iter()
                .zip(&bumped.keypoints.points)
                .map(|(a, b)| (a - b).norm())
                .fold(0.0, f64::max);
            let (max, _) = errors(&bumped.keypoints.points, &s.truth);
            eprintln!(
                "bump (normal test {tol}°, smoothing {smooth:?}): curve moved ≤ {moved:.4} mm, error max {max:.4} mm, \
                 inconsistent stations {}",
                bumped.count(StationStatus::Inconsistent)
            );
            assert!(moved < 0.05, "the bump pulled the curve by {moved} mm");
            assert!(max < 0.05);
        }
    }

    #[test]
    fn an_occlusion_hole_keeps_the_model_there() {
        let j = Joint {
            ovality: 0.005,
            ..Joint::tee(40.0, 20.0)
        };
        let s = scan(&j, 3.0, 0.05, 0.0, 14);
        // a 12 mm hole around the seam at φ = 100°
        let c = (s.pose * j.seam_point(100f64.to_radians()).unwrap()).cast::<f32>();
        let holed = s.cloud.filter(|i| (s.cloud.points()[i] - c).norm() > 12.0);
        let fit = fit_pipes(&holed, &FitOptions::default()).unwrap();
        let prior = intersect_pipes(&fit.model, 0.5).unwrap();
        let res = refine_seam(&holed, &fit.model, &prior, &RefineOptions::default()).unwrap();
        let model: Vec<Point3<f64>> = res.stations.iter().map(|t| t.model).collect();
        let (m, _) = errors(&model, &s.truth);
        let (e, rms) = errors(&res.keypoints.points, &s.truth);
        eprintln!(
            "hole: weak stations {}, model max {m:.4}, refined max {e:.4} rms {rms:.4} mm",
            res.count(StationStatus::Weak)
        );
        assert!(res.count(StationStatus::Weak) >= 3);
        assert!(e < 0.5 * m && e < 0.1, "max error {e}");
    }

    #[test]
    fn the_stages_chain_through_the_registry() {
        let j = Joint::tee(30.0, 15.0);
        let s = scan(&j, 2.0, 0.05, 0.01, 15);
        let reg = Registry::builtin();
        let mk = |name: &str| reg.instantiate(name, &Default::default()).unwrap();
        let mut ctx = StageContext::new("t", None);
        let cloud = Value::Cloud(Arc::new(s.cloud.clone()));
        let fit = mk("CylinderFit")
            .run(&Inputs::new().with("cloud", cloud.clone()), &mut ctx)
            .unwrap();
        let pipes = fit.get("pipes").unwrap().clone();
        let seam = mk("CylinderIntersection")
            .run(&Inputs::new().with("pipes", pipes.clone()), &mut ctx)
            .unwrap();
        let out = mk("SeamRefine")
            .run(
                &Inputs::new()
                    .with("cloud", cloud)
                    .with("pipes", pipes)
                    .with("prior", seam.get("seam").unwrap().clone()),
                &mut ctx,
            )
            .unwrap();
        let Some(Value::Polyline(k)) = out.get("keypoints") else {
            panic!("no keypoints")
        };
        assert!(k.closed);
        assert_eq!(k.n1().unwrap().len(), k.points.len());
        let (max, _) = errors(&k.points, &s.truth);
        assert!(max < 0.05, "{max}");
        let m = &ctx.log().metrics;
        assert_eq!(m.get("stations_total"), Some(k.points.len() as f64));
        assert!(m.get("stations_refined").unwrap() > 0.8 * k.points.len() as f64);
        assert!(m.get("main_radius").is_some() && m.get("length").is_some());
        // each station says whether it was measured; the refined ones are
        let obs = k.attrs.scalars(OBSERVED).unwrap();
        let seen = obs.iter().filter(|&&o| o == 1.0).count();
        assert_eq!(seen as f64, m.get("stations_refined").unwrap());
        assert!(obs.iter().all(|&o| o == 0.0 || o == 1.0));
        // pipes the scan does not support (a branch 6 mm too big): no result, the reason
        let mut wrong = PipeModel::from_input(
            &Inputs::new().with("p", fit.get("pipes").unwrap().clone()),
            "p",
        )
        .unwrap();
        wrong.branch.radius += 6.0;
        let wrong_seam = intersect_pipes(&wrong, 0.5).unwrap();
        let refine = |params: serde_json::Map<String, serde_json::Value>,
                      ctx: &mut StageContext| {
            reg.instantiate("SeamRefine", &params).unwrap().run(
                &Inputs::new()
                    .with("cloud", Value::Cloud(Arc::new(s.cloud.clone())))
                    .with("pipes", wrong.to_value())
                    .with("prior", Value::Polyline(Arc::new(wrong_seam.clone()))),
                ctx,
            )
        };
        let mut strict = serde_json::Map::new();
        strict.insert("min_observed".into(), serde_json::json!(0.25));
        let e = refine(strict, &mut StageContext::new("t", None))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("not supported by the scan") && e.contains("min_observed: 0"),
            "{e}"
        );
        // by default the model seam comes out, marked unobserved
        let mut ctx = StageContext::new("t", None);
        let out = refine(Default::default(), &mut ctx).unwrap();
        let Some(Value::Polyline(k)) = out.get("keypoints") else {
            panic!("no keypoints")
        };
        let obs = k.attrs.scalars(OBSERVED).unwrap();
        assert!(obs.iter().filter(|&&o| o == 1.0).count() * 4 < obs.len());
        // a bad parameter is refused by name
        let mut bad = serde_json::Map::new();
        bad.insert("spacing".into(), serde_json::json!(-1.0));
        let e = reg.instantiate("SeamRefine", &bad).unwrap_err().to_string();
        assert!(e.contains("spacing"), "{e}");
    }

    #[test]
    fn open_priors_and_bad_inputs() {
        let j = Joint {
            ovality: 0.01,
            ..Joint::tee(30.0, 15.0)
        };
        let s = scan(&j, 2.0, 0.05, 0.0, 16);
        let fit = fit_pipes(&s.cloud, &FitOptions::default()).unwrap();
        let seam = intersect_pipes(&fit.model, 0.5).unwrap();
        // half the loop, open: stations span it end to end and are refined
        let half = Polyline::new(seam.points[..seam.points.len() / 2].to_vec(), false);
        let res = refine_seam(&s.cloud, &fit.model, &half, &RefineOptions::default()).unwrap();
        assert!(!res.keypoints.closed);
        let (first, last) = (res.stations[0].model, res.stations.last().unwrap().model);
        assert!((first - half.points[0]).norm() < 0.1);
        assert!((last - half.points.last().unwrap()).norm() < 0.1);
        let (max, _) = errors(&res.keypoints.points, &s.truth);
        let model: Vec<Point3<f64>> = res.stations.iter().map(|t| t.model).collect();
        let (mmax, _) = errors(&model, &s.truth);
        eprintln!("open half loop: model max {mmax:.4}, refined max {max:.4} mm");
        assert!(max < 0.1 && max < mmax);
        // a prior with too few points, NaN in the prior, a broken model
        let two = Polyline::new(seam.points[..2].to_vec(), true);
        assert!(matches!(
            refine_seam(&s.cloud, &fit.model, &two, &RefineOptions::default()),
            Err(RefineError::ShortPrior(2))
        ));
        let mut nan = seam.clone();
        nan.points[3] = Point3::new(f64::NAN, 0.0, 0.0);
        assert!(refine_seam(&s.cloud, &fit.model, &nan, &RefineOptions::default()).is_ok());
        let mut broken = fit.model.clone();
        broken.main.radius = f64::NAN;
        assert!(matches!(
            refine_seam(&s.cloud, &broken, &seam, &RefineOptions::default()),
            Err(RefineError::BadModel(_))
        ));
        assert!(intersect_pipes(&broken, 0.5).is_err());
    }

    #[test]
    fn oval_main_pipe_error_is_reduced() {
        for (name, j) in [
            (
                "oval tee 40/20",
                Joint {
                    ovality: 0.01,
                    ..Joint::tee(40.0, 20.0)
                },
            ),
            (
                "oval tee 40/34",
                Joint {
                    ovality: 0.01,
                    main_arc_deg: 240.0,
                    ..Joint::tee(40.0, 34.0)
                },
            ),
        ] {
            let s = scan(&j, 3.0, 0.05, 0.01, 12);
            let r = run(&s, &RefineOptions::default());
            report(name, &r);
            assert!(r.refined.0 < 0.5 * r.model.0, "{name}: no gain");
            assert!(r.refined.1 < 0.05, "{name}: rms {}", r.refined.1);
        }
    }

    /// A station's disc on a dent's floor: d = a + g·x + κ(x² + y²)/2 sampled on a 7 mm disc.
    /// The plane's intercept is biased by about κ·r̄²/2; the quadratic terms of `adaptive`
    /// take the curvature up and give a back.
    #[test]
    fn curved_fit_takes_up_a_dents_curvature() {
        let (a, gx, kappa) = (-1.2, 0.05, 0.02);
        let mut side = SideData::default();
        let mut k = 0u32;
        for i in -14..=14 {
            for j in -14..=14 {
                let (x, y) = (0.5 * i as f64, 0.5 * j as f64);
                if x.hypot(y) > 7.0 {
                    continue;
                }
                // a deterministic ±0.02 mm jitter so that the robust scale is not zero
                k = k.wrapping_mul(1_103_515_245).wrapping_add(12_345);
                let jitter = 0.02 * ((k >> 16) as f64 / 32_768.0 - 1.0);
                side.push(a + gx * x + 0.5 * kappa * (x * x + y * y) + jitter, x, y);
            }
        }
        let (b1, b2) = (Vector3::x(), Vector3::y());
        let mut scratch = Vec::new();
        let plain = RefineOptions::default();
        let adaptive = RefineOptions {
            adaptive: true,
            ..RefineOptions::default()
        };
        let flat = fit_side(&side, &b1, &b2, &plain, &mut scratch).unwrap();
        let curved = fit_side(&side, &b1, &b2, &adaptive, &mut scratch).unwrap();
        // the plane's bias: κ/2 · mean(x² + y²) = κ/2 · r²/2 for a uniform disc ≈ 0.25 mm
        assert!(
            flat.off.offset - a > 0.15,
            "plane intercept {} (true {a})",
            flat.off.offset
        );
        assert!(
            (curved.off.offset - a).abs() < 0.01,
            "curved intercept {} (true {a})",
            curved.off.offset
        );
        assert!(
            (curved.off.tilt.x - gx).abs() < 0.005,
            "{:?}",
            curved.off.tilt
        );
    }

    /// An oval pipe's offsets around the loop, c₀ + A·cos 2ωs, measured everywhere but a
    /// quarter of the loop: the trend across the gap is the pipe's, not a straight line.
    #[test]
    fn trend_follows_an_oval_pipe_across_a_gap() {
        let period = 200.0;
        let w = std::f64::consts::TAU / period;
        let truth = |s: f64| [0.1 + 0.6 * (2.0 * w * s).cos(), -0.2 + 0.3 * (w * s).sin()];
        let data: Vec<(f64, [f64; 2])> = (0..64)
            .map(|i| i as f64 * period / 64.0)
            .filter(|s| !(75.0..125.0).contains(s))
            .map(|s| (s, truth(s)))
            .collect();
        let trend = Trend::fit(&data, period).unwrap();
        for s in [80.0, 100.0, 120.0] {
            let (t, e) = (trend.at(s), truth(s));
            assert!(
                (t[0] - e[0]).abs() < 1e-9 && (t[1] - e[1]).abs() < 1e-9,
                "{s}: {t:?} {e:?}"
            );
        }
        // a straight line across the gap misses the peak at its middle by ~0.65 mm
        let line = interpolate_at(&data, 100.0, Some(period));
        assert!((line[0] - truth(100.0)[0]).abs() > 0.5, "{line:?}");
        // a gap over a third of the loop does not pin the trend down
        let sparse: Vec<_> = data.iter().filter(|d| d.0 < 90.0).copied().collect();
        assert!(Trend::fit(&sparse, period).is_none());
    }
}

/// The accuracy/timing table of the report: `cargo test -p seamflow-plugins --lib --release
/// saddle::refine::suite -- --ignored --nocapture`. Prints figures, asserts nothing.
#[cfg(test)]
mod suite {
    use std::time::Instant;

    use super::super::cylinder_fit::{FitOptions, fit_pipes};
    use super::super::intersection::intersect_pipes;
    use super::super::testutil::{Joint, axis_err_deg, nearest_on_loop, scan};
    use super::*;

    fn stats(pts: &[Point3<f64>], truth: &[Point3<f64>]) -> (f64, f64, [f64; 3], [f64; 3]) {
        let e: Vec<Vector3<f64>> = pts.iter().map(|p| p - nearest_on_loop(p, truth)).collect();
        let max = e.iter().map(|v| v.norm()).fold(0.0, f64::max);
        let rms = (e.iter().map(|v| v.norm_squared()).sum::<f64>() / e.len() as f64).sqrt();
        let me = [0, 1, 2].map(|k| e.iter().map(|v| v[k].abs()).fold(0.0, f64::max));
        let rm =
            [0, 1, 2].map(|k| (e.iter().map(|v| v[k] * v[k]).sum::<f64>() / e.len() as f64).sqrt());
        (max, rms, me, rm)
    }

    /// CPU time of this process (all threads), seconds: wall time is meaningless on a
    /// machine shared with other jobs.
    fn cpu() -> f64 {
        seamflow_core::cpu::cpu_seconds()
    }

    #[test]
    #[ignore]
    fn accuracy_and_timing_table() {
        let dens: f64 = std::env::var("DENS")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(4.0);
        let t = |big_r: f64, r: f64| Joint::tee(big_r, r);
        let only = std::env::var("ONLY").ok();
        let cases: Vec<(&str, Joint, f64, f64)> = vec![
            ("tee 50/25 s.05", t(50.0, 25.0), 0.05, 0.01),
            ("tee 50/25 s.02", t(50.0, 25.0), 0.02, 0.01),
            ("tee 50/25 s.2", t(50.0, 25.0), 0.2, 0.01),
            ("tee 50/15 (0.3) s.1", t(50.0, 15.0), 0.1, 0.01),
            ("tee 50/47.5 (0.95) s.1", t(50.0, 47.5), 0.1, 0.01),
            ("tee 50/47.5 s.2", t(50.0, 47.5), 0.2, 0.01),
            (
                "lat45 50/25 s.1",
                Joint {
                    angle_deg: 45.0,
                    main_half_len: 110.0,
                    ..t(50.0, 25.0)
                },
                0.1,
                0.01,
            ),
            (
                "lat60 50/30 s.1",
                Joint {
                    angle_deg: 60.0,
                    main_half_len: 100.0,
                    ..t(50.0, 30.0)
                },
                0.1,
                0.01,
            ),
            (
                "ecc 50/20 e20 s.1",
                Joint {
                    offset: 20.0,
                    ..t(50.0, 20.0)
                },
                0.1,
                0.01,
            ),
            (
                "oval1% tee 50/25 s.1",
                Joint {
                    ovality: 0.01,
                    ..t(50.0, 25.0)
                },
                0.1,
                0.01,
            ),
            (
                "oval1% 50/47.5 arc200 s.1",
                Joint {
                    ovality: 0.01,
                    main_arc_deg: 200.0,
                    ..t(50.0, 47.5)
                },
                0.1,
                0.01,
            ),
            (
                "oval1% lat45 50/25 s.1",
                Joint {
                    ovality: 0.01,
                    angle_deg: 45.0,
                    main_half_len: 110.0,
                    ..t(50.0, 25.0)
                },
                0.1,
                0.01,
            ),
            (
                "oval.5% ecc 50/30 e15 s.15",
                Joint {
                    ovality: 0.005,
                    offset: 15.0,
                    ..t(50.0, 30.0)
                },
                0.15,
                0.01,
            ),
            (
                "tee 50/40 arc180 s.2 out3%",
                Joint {
                    main_arc_deg: 180.0,
                    ..t(50.0, 40.0)
                },
                0.2,
                0.03,
            ),
            (
                "tee 50/25 gap1 table s.1",
                Joint {
                    gap: 1.0,
                    table: true,
                    ..t(50.0, 25.0)
                },
                0.1,
                0.01,
            ),
            (
                "tee 50/25 misreg.05 s.1",
                Joint {
                    misreg: 0.05,
                    ..t(50.0, 25.0)
                },
                0.1,
                0.01,
            ),
            (
                "lat45 50/45 misreg.05 s.15",
                Joint {
                    misreg: 0.05,
                    angle_deg: 45.0,
                    main_half_len: 130.0,
                    ..t(50.0, 45.0)
                },
                0.15,
                0.01,
            ),
            ("TACK tee 50/25 s.1", t(50.0, 25.0), 0.1, 0.01),
            (
                "ecc 50/30 e19 (near overhang) s.1",
                Joint {
                    offset: 19.0,
                    ..t(50.0, 30.0)
                },
                0.1,
                0.01,
            ),
            (
                "oval1% tee 50/35 arc120 s.1",
                Joint {
                    ovality: 0.01,
                    main_arc_deg: 120.0,
                    ..t(50.0, 35.0)
                },
                0.1,
                0.01,
            ),
            (
                "oval1% lat60 50/45 e3 s.2",
                Joint {
                    ovality: 0.01,
                    angle_deg: 60.0,
                    offset: 3.0,
                    main_half_len: 120.0,
                    ..t(50.0, 45.0)
                },
                0.2,
                0.01,
            ),
            (
                "TACK oval1% 50/47.5 gap.5 misreg.03 table s.15",
                Joint {
                    ovality: 0.01,
                    gap: 0.5,
                    misreg: 0.03,
                    table: true,
                    main_arc_deg: 240.0,
                    ..t(50.0, 47.5)
                },
                0.15,
                0.02,
            ),
        ];
        eprintln!("density {dens}/mm²");
        for (k, (name, j, sigma, out)) in cases.into_iter().enumerate() {
            if only.as_ref().is_some_and(|o| !name.contains(o.as_str())) {
                continue;
            }
            let mut s = scan(&j, dens, sigma, out, 100 + k as u64);
            if name.starts_with("TACK") {
                // three tack welds around the loop
                for phi in [20.0, 150.0, 265.0] {
                    s.cloud = s.with_bump(&j, phi, 2.5, 1500);
                }
            }
            let _ = s.cloud.kdtree();
            let reps = 3;
            let (c0, t0) = (cpu(), Instant::now());
            let mut fit = None;
            for _ in 0..reps {
                fit = Some(fit_pipes(&s.cloud, &FitOptions::default()).unwrap());
            }
            let fit = fit.unwrap();
            let (c1, t1) = (cpu(), Instant::now());
            let prior = intersect_pipes(&fit.model, 0.5).unwrap();
            let t2 = Instant::now();
            let c2 = cpu();
            let mut res = None;
            for _ in 0..reps {
                res = Some(
                    refine_seam(&s.cloud, &fit.model, &prior, &RefineOptions::default()).unwrap(),
                );
            }
            let res = res.unwrap();
            let (c3, t3) = (cpu(), Instant::now());
            let m = &fit.model;
            if std::env::var("DUMP").is_ok() {
                for (i, st) in res.stations.iter().enumerate() {
                    eprintln!(
                        "{i:3} ang {:5.1} {:?} pts {:?} off [{:+.4} {:+.4}] applied [{:+.4} {:+.4}] err model {:.4} refined {:.4}",
                        surface_angle_deg(&m.into(), &st.model).unwrap_or(0.0),
                        st.status,
                        st.points,
                        st.offsets[0],
                        st.offsets[1],
                        st.applied[0],
                        st.applied[1],
                        (st.model - nearest_on_loop(&st.model, &s.truth)).norm(),
                        (st.refined - nearest_on_loop(&st.refined, &s.truth)).norm(),
                    );
                    let tq = nearest_on_loop(&st.refined, &s.truth);
                    eprintln!(
                        "      truth d1 {:+.4} d2 {:+.4} | refined d1 {:+.4} d2 {:+.4}",
                        m.main.signed_distance(&tq),
                        m.branch.signed_distance(&tq),
                        m.main.signed_distance(&st.refined),
                        m.branch.signed_distance(&st.refined)
                    );
                }
            }
            let model: Vec<Point3<f64>> = res.stations.iter().map(|t| t.model).collect();
            let (mm, mr, _, _) = stats(&model, &s.truth);
            let (rm, rr, me, rmse) = stats(&res.keypoints.points, &s.truth);
            eprintln!(
                "{name:28} n {:6} | dR {:.3} dr {:.3} ax {:.3}/{:.3}° | model max {mm:.3} rms {mr:.3} | refined max {rm:.3} rms {rr:.3} ME {:.3} {:.3} {:.3} RMSE {:.3} {:.3} {:.3} | st {} ok {} weak {} flank {} inc {} {:?} | ms wall fit {:.0} int {:.1} ref {:.0}; cpu fit {:.0} ref {:.0}",
                s.cloud.len(),
                (m.main.radius - s.exact.main.radius).abs(),
                (m.branch.radius - s.exact.branch.radius).abs(),
                axis_err_deg(&m.main.axis, &s.exact.main.axis),
                axis_err_deg(&m.branch.axis, &s.exact.branch.axis),
                me[0],
                me[1],
                me[2],
                rmse[0],
                rmse[1],
                rmse[2],
                res.stations.len(),
                res.count(StationStatus::Refined),
                res.count(StationStatus::Weak),
                res.count(StationStatus::Flank),
                res.count(StationStatus::Inconsistent),
                res.smoothing,
                (t1 - t0).as_secs_f64() * 1e3 / reps as f64,
                (t2 - t1).as_secs_f64() * 1e3,
                (t3 - t2).as_secs_f64() * 1e3 / reps as f64,
                (c1 - c0) * 1e3 / reps as f64,
                (c3 - c2) * 1e3 / reps as f64,
            );
        }
    }
}
