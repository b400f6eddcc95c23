//! `SliceKeypoints`: key points of the seam from the feature band (paper §3.3; METHOD.md §5).
//!
//! 0. **Samples.** The band itself, or — better, when connected — the points of a denser cloud
//!    (`points`: the scan before voxelisation, or the voxelised cloud) within `band_radius` of a
//!    band point. 1-mm voxels leave a 5° sector of a DN50 branch with ~7 band points on the
//!    branch wall, too few for a line; raw points also avoid the voxel centroids' corner bias
//!    (METHOD.md §11).
//! 1. **Region of interest.** Only band points within `gate` of both cylinders' surfaces and on
//!    the branch's side of the main axis are used: the band also lights up where the main pipe
//!    lies on the table, at scan borders and on stray blobs, none of which is this seam. The
//!    cylinders select *where* to look, and bridge where there is nothing to see (step 8);
//!    the key points come from the data.
//! 2. **Sectors.** Around the branch axis the points are split into `sectors` regions of equal
//!    angle (default 72, i.e. 5°), or of equal point count (`by_density`), each rotated about the
//!    axis into its mid half-plane (see [`super::lines`]).
//! 3. **Two lines.** RANSAC fits the line with most support, its inliers are removed, RANSAC
//!    fits the second; both are refitted by least squares with an in-sector angle term, then
//!    refined jointly (each point to the nearer line, `refine_rounds` times). A pair meeting at
//!    under `min_line_angle` (25°) is rejected: a nearly parallel pair meets anywhere, and at
//!    the r → R flanks the 1/sin amplification makes the key point worse than the model.
//! 4. **Key point** Q = the lines' intersection: the midpoint of the shortest segment between
//!    them (both lie in the sector's mid-plane, so the segment has zero length up to rounding).
//! 5. **D_T loop** (§3.3): D = distance from Q to the nearest band point. While D > D_T the
//!    sector is refitted without the worst fifth of each line's inliers, up to `max_refits`
//!    times; a key point still beyond D_T is removed.
//! 6. **Second try** (`gather_radius`): a sector whose band samples gave no key point is fitted
//!    again (steps 3–5) with the dense points near the cylinder model's seam point added — the
//!    band is often thin where the surfaces are not. On the synthetic suite this rescues few
//!    sectors: where the band is missing, one of the two surfaces mostly is too (occlusion).
//! 7. **Leave-one-out** along the loop ([`super::consistency`]): drops key points that
//!    disagree with their neighbours (tack welds, METHOD.md §11). By default it judges each key
//!    point's offset (Δρ, Δt) from the model seam, which varies slowly, so the key points at a
//!    gap's edge — the least reliable — are judged from their one side, and a lone key point
//!    inside a gap is dropped. The tolerance rises with the scatter (`loo_median_factor`).
//! 8. **Bridge** ([`super::bridge`]): the gaps between the surviving key points are filled with
//!    points on the cylinder intersection, carrying the neighbouring key points' offsets from
//!    it, instead of leaving the interpolating spline to swing freely (by up to 20 mm on a 45°
//!    lateral's occluded crotch). The metrics count them (`bridged`, `largest_gap`); a gap
//!    over `max_gap` is an error.
//!
//! Each point carries the outward normals of the two cylinders at it (`normals_main`,
//! `normals_branch`) for the torch frame (paper eqs. 9–10). Fewer than four key points from
//! the data is an error that says what removed them: the model alone is not a measurement.

use std::f64::consts::TAU;
use std::sync::Arc;

use crate::saddle::PipeModel;
use nalgebra::{Point3, Vector2};
use rayon::prelude::*;
use seamflow_core::PointCloud;
use seamflow_core::spatial::KdIndex;
use seamflow_core::stage::{Inputs, Outputs, PortSpec, Stage, StageContext, StageError};
use seamflow_core::stage_params;
use seamflow_core::value::attributes::OBSERVED;
use seamflow_core::value::{Metrics, Polyline, PortType, Value};

use super::bridge::{bridge_gaps, largest_gap};
use super::consistency::{LooSettings, leave_one_out};
use super::frame::AxisFrame;
use super::lines::{Line2, RansacLine, SectorPoint, closest_midpoint, ransac_line};
use crate::ransac::{self, Round};
use crate::stats::median;
use seamflow_core::rng::{Random, SplitMix64};

/// Everything [`slice_keypoints`] needs; lengths in mm, angles in radians.
#[derive(Debug, Clone, PartialEq)]
pub struct KeypointSettings {
    pub sectors: usize,
    pub by_density: bool,
    pub gate: f64,
    pub ransac: RansacLine,
    pub seed: u64,
    pub min_line_angle: f64,
    /// Rounds of joint refinement of the two lines (0 = the greedy RANSAC pair as is).
    pub refine_rounds: usize,
    /// D_T; `None` = 2 × the band's median nearest-neighbour spacing.
    pub d_t: Option<f64>,
    pub max_refits: usize,
    /// Key points with a larger standard error are dropped (mm); `None` keeps all.
    pub max_sigma: Option<f64>,
    /// With a dense cloud: its points within this distance of a band point are fitted (mm).
    pub band_radius: f64,
    /// `None` disables the leave-one-out check.
    pub loo: Option<LooSettings>,
    /// Judge the leave-one-out check on the key points' offsets from the cylinder model
    /// (slowly varying, so the edges of a gap can be judged one-sided) instead of on the
    /// points themselves.
    pub loo_on_model: bool,
    /// A sector whose band samples give no key point is refitted with the dense points within
    /// this distance of the model seam (in its mid-plane) added (mm); `None` = never.
    pub gather_radius: Option<f64>,
    /// Fill the gaps between key points with the cylinder intersection ([`super::bridge`]).
    pub bridge: bool,
    /// Largest gap (radians) that may be bridged; a larger one is an error.
    pub max_gap: f64,
}

impl Default for KeypointSettings {
    fn default() -> Self {
        SliceKeypoints::default().settings()
    }
}

/// Why sectors gave no key point, and what survived.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct KeypointStats {
    pub sectors: usize,
    /// Band points inside the region of interest.
    pub band_used: usize,
    /// Points the lines were fitted to (band points, or dense points near them).
    pub points_used: usize,
    /// Sectors with too few points for two lines.
    pub sparse: usize,
    /// Sectors where the second line could not be found.
    pub one_line: usize,
    /// Sectors whose lines met at under `min_line_angle`.
    pub parallel: usize,
    /// Key points removed by the D_T test.
    pub beyond_d_t: usize,
    /// Key points removed for a standard error above `max_sigma`.
    pub uncertain: usize,
    /// Key points removed by the leave-one-out check.
    pub inconsistent: usize,
    /// Refits made by the D_T loop.
    pub refits: usize,
    /// Key points from the data (the ones that survived every test).
    pub kept: usize,
    /// D_T used (mm).
    pub d_t: f64,
    /// Sectors whose key point came from the refit with samples gathered around the model.
    pub gathered: usize,
    /// Dense points near the model seam but not near the band (the gathering candidates).
    pub gathered_points: usize,
    /// Key points placed on the cylinder model across gaps ([`super::bridge`]).
    pub bridged: usize,
    /// Bridge positions where the model has no seam either.
    pub unbridgeable: usize,
    /// The largest gap between data key points (degrees) and the φ where it starts (degrees).
    pub largest_gap_deg: (f64, f64),
    /// Median and largest distance of a data key point from the model seam (mm).
    pub model_offset: (f64, f64),
    /// The leave-one-out tolerance applied (mm).
    pub loo_tolerance: f64,
}

impl KeypointStats {
    pub fn to_metrics(&self) -> Metrics {
        let mut m = Metrics::default();
        m.insert("sectors", self.sectors as f64, "");
        m.insert("band_points_used", self.band_used as f64, "points");
        m.insert("points_fitted", self.points_used as f64, "points");
        m.insert("rejected_sparse", self.sparse as f64, "sectors");
        m.insert("rejected_one_line", self.one_line as f64, "sectors");
        m.insert("rejected_parallel", self.parallel as f64, "sectors");
        m.insert("rejected_d_t", self.beyond_d_t as f64, "key points");
        m.insert("rejected_uncertain", self.uncertain as f64, "key points");
        m.insert(
            "rejected_inconsistent",
            self.inconsistent as f64,
            "key points",
        );
        m.insert("refits", self.refits as f64, "");
        m.insert("keypoints", self.kept as f64, "key points");
        m.insert("d_t", self.d_t, "mm");
        m.insert("gathered_sectors", self.gathered as f64, "sectors");
        m.insert("gathered_points", self.gathered_points as f64, "points");
        m.insert("bridged", self.bridged as f64, "key points");
        m.insert("unbridgeable", self.unbridgeable as f64, "key points");
        m.insert("largest_gap", self.largest_gap_deg.0, "deg");
        m.insert("largest_gap_at", self.largest_gap_deg.1, "deg");
        m.insert("model_offset_median", self.model_offset.0, "mm");
        m.insert("model_offset_max", self.model_offset.1, "mm");
        m.insert("loo_tolerance", self.loo_tolerance, "mm");
        m
    }
}

/// The key points and how they came about.
#[derive(Debug, Clone)]
pub struct Keypoints {
    /// Closed polyline in order of angle around the branch axis, with cylinder normals: the
    /// data key points and, across gaps, the bridge points on the model.
    pub polyline: Polyline,
    /// Angle of each point around the branch axis (radians, in [0, 2π)).
    pub phis: Vec<f64>,
    /// Whether each point is a bridge point on the model (no data there).
    pub bridged: Vec<bool>,
    /// Distance from each key point to the nearest band point, or for a sector refitted with
    /// samples gathered around the model, to the nearest sample (mm); NaN for bridge points.
    pub band_distance: Vec<f64>,
    /// Each key point's standard error from its two line fits (mm): residual scatter,
    /// extrapolation to the corner, and 1/sin of the lines' angle; NaN for bridge points.
    pub sigma: Vec<f64>,
    pub stats: KeypointStats,
}

/// Why no usable key points came out.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum KeypointError {
    #[error("{0}")]
    NoData(String),
    #[error(
        "the key points leave {gap_deg:.0}° of the loop (from φ = {at_deg:.0}°) without data, \
         more than `max_gap` = {max_deg:.0}° may be bridged with the cylinder model: the feature \
         band covers too little of the seam (a partial view of the branch?)"
    )]
    GapTooLarge {
        gap_deg: f64,
        at_deg: f64,
        max_deg: f64,
    },
    #[error(
        "only {kept} key point(s) survived of {sectors} sectors, but a cubic spline needs at \
         least 4 from the data ({sparse} sectors had too few band points, {one_line} gave only one line, \
         {parallel} gave nearly parallel lines, {beyond_d_t} key points lay beyond D_T = \
         {d_t:.2} mm of the band, {uncertain} were too uncertain, {inconsistent} disagreed with \
         their neighbours): the feature \
         band is missing most of the seam, or the branch axis is wrong"
    )]
    TooFew {
        kept: usize,
        sectors: usize,
        sparse: usize,
        one_line: usize,
        parallel: usize,
        beyond_d_t: usize,
        uncertain: usize,
        inconsistent: usize,
        d_t: f64,
    },
}

/// One sector's data and result.
#[derive(Debug, Clone, Default)]
struct Sector {
    phi_mid: f64,
    /// Samples near the band.
    pts: Vec<SectorPoint>,
    /// Samples near the model seam only, for the second try.
    extra: Vec<SectorPoint>,
}

enum SectorOutcome {
    Sparse,
    OneLine,
    Parallel,
    Point {
        q: Point3<f64>,
        lines: [Vec<usize>; 2],
        fit: [Line2; 2],
        /// Standard error of q from the two fits (mm).
        sigma: f64,
    },
}

/// A sample of the region of interest in the branch-axis frame.
#[derive(Debug, Clone, Copy)]
struct Sample {
    rho: f64,
    t: f64,
    phi: f64,
    /// Gathered around the model seam rather than near the band.
    gathered: bool,
}

/// Key points of the seam from the feature band `band` around the branch of `pipes`. With
/// `dense`, the lines are fitted to the points of `dense` within `band_radius` of a band point
/// (the band says where the seam is, the denser cloud supplies the samples) — and, in a
/// sector where those give no key point, also to those near the model seam (`gather_radius`);
/// otherwise to the band points themselves. Gaps without key points are bridged with the
/// model (`bridge`).
///
/// The steps: the branch-axis frame oriented towards the branch, the samples of the region
/// of interest, the two-line fit of each sector with its D_T loop, the tally of the sectors'
/// outcomes, the leave-one-out check, the bridges over gaps, and the loop in φ order.
pub fn slice_keypoints(
    band: &PointCloud,
    dense: Option<&PointCloud>,
    pipes: &PipeModel,
    s: &KeypointSettings,
) -> Result<Keypoints, KeypointError> {
    let (frame, band_used) = branch_frame(band, pipes, s)?;
    let tree = band.kdtree();
    let roi = region_samples(band, dense, pipes, &frame, &tree, s)?;
    let sectors = split_sectors(&roi, s.sectors, s.by_density);
    let d_t = s.d_t.unwrap_or_else(|| 2.0 * median_spacing(band));
    let mut stats = KeypointStats {
        sectors: sectors.len(),
        band_used,
        points_used: roi.len(),
        d_t,
        gathered_points: roi.iter().filter(|r| r.gathered).count(),
        ..Default::default()
    };
    let fits = SectorFits {
        s,
        frame: &frame,
        tree: &tree,
        d_t,
    };
    let results: Vec<SectorResult> = sectors
        .par_iter()
        .enumerate()
        .map(|(k, sec)| fits.sector(k, sec))
        .collect();
    let mut found = tally(results, s, d_t, &mut stats);
    found.offsets = found
        .points
        .iter()
        .zip(&found.phis)
        .map(|(q, &phi)| {
            let (rho, t, _) = frame.coords(q);
            frame
                .model_seam(pipes, phi)
                .map(|m| Vector2::new(rho, t) - m)
        })
        .collect();
    if let Some(loo) = &s.loo {
        found.drop_inconsistent(loo, s.loo_on_model, &mut stats);
    }
    stats.kept = found.points.len();
    if found.points.len() < 4 {
        return Err(KeypointError::TooFew {
            kept: stats.kept,
            sectors: stats.sectors,
            sparse: stats.sparse,
            one_line: stats.one_line,
            parallel: stats.parallel,
            beyond_d_t: stats.beyond_d_t,
            uncertain: stats.uncertain,
            inconsistent: stats.inconsistent,
            d_t,
        });
    }
    let bridges = bridges(&frame, pipes, &found, s, &mut stats)?;
    Ok(assemble(found, bridges, pipes, stats))
}

/// Whether `p` is within `gate` of both cylinders.
fn in_gate(pipes: &PipeModel, gate: f64, p: &Point3<f64>) -> bool {
    p.iter().all(|v| v.is_finite())
        && pipes.main.signed_distance(p).abs() <= gate
        && pipes.branch.signed_distance(p).abs() <= gate
}

/// Step 1: the branch-axis frame, its axis oriented towards the branch (the seam ring is on
/// the side where most gated band points lie), and the number of band points on that side.
fn branch_frame(
    band: &PointCloud,
    pipes: &PipeModel,
    s: &KeypointSettings,
) -> Result<(AxisFrame, usize), KeypointError> {
    let frame0 = AxisFrame::new(pipes).map_err(KeypointError::NoData)?;
    let band_roi: Vec<(f64, f64, f64)> = band
        .points()
        .par_iter()
        .filter_map(|p| {
            let p = p.cast::<f64>();
            in_gate(pipes, s.gate, &p).then(|| frame0.coords(&p))
        })
        .collect();
    let mut ts: Vec<f64> = band_roi.iter().map(|r| r.1).collect();
    let flip = median(&mut ts).is_some_and(|m| m < 0.0);
    let frame = if flip { frame0.flipped() } else { frame0 };
    let band_used = band_roi
        .iter()
        .filter(|r| (if flip { -r.1 } else { r.1 }) > 0.0)
        .count();
    if band_used < 4 {
        return Err(KeypointError::NoData(format!(
            "only {band_used} of {} band points lie within {} mm of both cylinders on the branch \
             side (is the band from this part, and the pipe model right?)",
            band.len(),
            s.gate
        )));
    }
    Ok((frame, band_used))
}

/// Step 2: the samples the lines are fitted to: the source's points near both surfaces on the
/// branch side that are near the band, and (with `gather_radius` and a dense cloud) those
/// near the model seam.
fn region_samples(
    band: &PointCloud,
    dense: Option<&PointCloud>,
    pipes: &PipeModel,
    frame: &AxisFrame,
    tree: &KdIndex,
    s: &KeypointSettings,
) -> Result<Vec<Sample>, KeypointError> {
    let source = dense.unwrap_or(band);
    // (ρ, t, φ, near the band) of the source's points near both surfaces on the branch side
    let cand: Vec<(f64, f64, f64, bool)> = source
        .points()
        .par_iter()
        .filter_map(|p| {
            let p = p.cast::<f64>();
            if !in_gate(pipes, s.gate, &p) {
                return None;
            }
            let (rho, t, phi) = frame.coords(&p);
            (t > 0.0).then(|| {
                let near = dense.is_none() || band_distance(tree, &p) <= s.band_radius;
                (rho, t, phi, near)
            })
        })
        .collect();
    let gather = s.gather_radius.filter(|_| dense.is_some());
    let roi: Vec<Sample> = cand
        .par_iter()
        .filter_map(|&(rho, t, phi, near)| {
            let sample = |gathered| Sample {
                rho,
                t,
                phi,
                gathered,
            };
            if near {
                return Some(sample(false));
            }
            let r = gather?;
            let m = frame.model_seam(pipes, phi)?;
            ((Vector2::new(rho, t) - m).norm() <= r).then(|| sample(true))
        })
        .collect();
    if roi.len() < 4 {
        return Err(KeypointError::NoData(format!(
            "only {} points lie within {} mm of the band near the joint",
            roi.len(),
            s.band_radius
        )));
    }
    Ok(roi)
}

/// One sector's outcome after its D_T loop (and second try).
struct SectorResult {
    phi: f64,
    out: SectorOutcome,
    refits: usize,
    /// D of the last key point.
    dist: Option<f64>,
    /// The key point came from the try with samples gathered around the model.
    gathered: bool,
}

/// Step 3: the paper's two-line fit of a sector and its D_T loop (§3.3).
struct SectorFits<'a> {
    s: &'a KeypointSettings,
    frame: &'a AxisFrame,
    tree: &'a KdIndex,
    d_t: f64,
}

impl SectorFits<'_> {
    /// D of §3.3: distance to the band, or for a fit with gathered samples to the nearest of
    /// those too.
    fn distance(&self, q: &Point3<f64>, pts: &[SectorPoint], gathered: bool) -> f64 {
        let db = band_distance(self.tree, q);
        if !gathered {
            return db;
        }
        let (rho, t, _) = self.frame.coords(q);
        let x = Vector2::new(rho, t);
        pts.iter().map(|p| (p.x - x).norm()).fold(db, f64::min)
    }

    /// The fit and D_T loop on `pts`: (outcome, refits, D of the last key point).
    fn fit(
        &self,
        pts: &[SectorPoint],
        gathered: bool,
        rng: &mut SplitMix64,
        phi_mid: f64,
    ) -> (SectorOutcome, usize, Option<f64>) {
        let s = self.s;
        let mut out = fit_sector(pts, s, rng, self.frame, phi_mid);
        let mut refits = 0;
        let mut dist = None;
        while let SectorOutcome::Point { q, lines, fit, .. } = &out {
            let dq = self.distance(q, pts, gathered);
            dist = Some(dq);
            if dq <= self.d_t || refits >= s.max_refits {
                break;
            }
            refits += 1;
            out = refit_trimmed(pts, lines, fit, s, self.frame, phi_mid);
        }
        (out, refits, dist)
    }

    fn good(&self, out: &SectorOutcome, dist: Option<f64>) -> bool {
        matches!(out, SectorOutcome::Point { .. }) && dist.is_some_and(|d| d <= self.d_t)
    }

    /// Sector `k`: the fit on the samples near the band, and where that gives no good key
    /// point a second try with the samples around the model seam (the band was too thin).
    fn sector(&self, k: usize, sec: &Sector) -> SectorResult {
        let mut rng = SplitMix64(sector_seed(self.s.seed, k));
        let (out, refits, dist) = self.fit(&sec.pts, false, &mut rng, sec.phi_mid);
        let result = |out, refits, dist, gathered| SectorResult {
            phi: sec.phi_mid,
            out,
            refits,
            dist,
            gathered,
        };
        if self.good(&out, dist) || sec.extra.is_empty() {
            return result(out, refits, dist, false);
        }
        let all: Vec<SectorPoint> = sec.pts.iter().chain(&sec.extra).copied().collect();
        let (out2, refits2, dist2) = self.fit(&all, true, &mut rng, sec.phi_mid);
        if self.good(&out2, dist2) {
            result(out2, refits + refits2, dist2, true)
        } else {
            result(out, refits + refits2, dist, false)
        }
    }
}

/// The data key points that passed the tests, in sector order: φ, point, D, standard error,
/// and (once known) the offset (Δρ, Δt) from the model seam in the sector's mid-plane.
#[derive(Default)]
struct Found {
    phis: Vec<f64>,
    points: Vec<Point3<f64>>,
    dists: Vec<f64>,
    sigmas: Vec<f64>,
    offsets: Option<Vec<Vector2<f64>>>,
}

/// Step 4: count why sectors gave no key point; keep the key points within D_T and
/// `max_sigma`.
fn tally(
    results: Vec<SectorResult>,
    s: &KeypointSettings,
    d_t: f64,
    stats: &mut KeypointStats,
) -> Found {
    let mut f = Found::default();
    for r in results {
        stats.refits += r.refits;
        stats.gathered += usize::from(r.gathered && matches!(r.out, SectorOutcome::Point { .. }));
        match r.out {
            SectorOutcome::Sparse => stats.sparse += 1,
            SectorOutcome::OneLine => stats.one_line += 1,
            SectorOutcome::Parallel => stats.parallel += 1,
            SectorOutcome::Point { q, sigma, .. } => match r.dist {
                Some(d) if d > d_t => stats.beyond_d_t += 1,
                Some(_) if s.max_sigma.is_some_and(|m| sigma > m) => stats.uncertain += 1,
                Some(d) => {
                    f.phis.push(r.phi);
                    f.points.push(q);
                    f.dists.push(d);
                    f.sigmas.push(sigma);
                }
                None => stats.beyond_d_t += 1,
            },
        }
    }
    f
}

impl Found {
    /// Step 5: drop the key points the leave-one-out check finds inconsistent with their
    /// neighbours (on the model offsets with `on_model`, else on the points).
    fn drop_inconsistent(&mut self, loo: &LooSettings, on_model: bool, stats: &mut KeypointStats) {
        let r = match (&self.offsets, on_model) {
            (Some(o), true) => {
                let as_points: Vec<Point3<f64>> =
                    o.iter().map(|e| Point3::new(e.x, e.y, 0.0)).collect();
                let one_sided = LooSettings {
                    one_sided: true,
                    ..*loo
                };
                leave_one_out(&self.phis, &as_points, &one_sided)
            }
            _ => {
                let curve = LooSettings {
                    one_sided: false,
                    ..*loo
                };
                leave_one_out(&self.phis, &self.points, &curve)
            }
        };
        fn keep<T>(v: Vec<T>, kept: &[bool]) -> Vec<T> {
            v.into_iter()
                .zip(kept)
                .filter_map(|(x, &k)| k.then_some(x))
                .collect()
        }
        stats.inconsistent = r.kept.iter().filter(|&&k| !k).count();
        stats.loo_tolerance = r.tolerance;
        let f = std::mem::take(self);
        *self = Found {
            phis: keep(f.phis, &r.kept),
            points: keep(f.points, &r.kept),
            dists: keep(f.dists, &r.kept),
            sigmas: keep(f.sigmas, &r.kept),
            offsets: f.offsets.map(|o| keep(o, &r.kept)),
        };
    }
}

/// Step 6: the model's points (φ, point) across the gaps between key points (`bridge`), and
/// the statistics of the offsets and gaps; a gap wider than `max_gap` is refused.
fn bridges(
    frame: &AxisFrame,
    pipes: &PipeModel,
    found: &Found,
    s: &KeypointSettings,
    stats: &mut KeypointStats,
) -> Result<Vec<(f64, Point3<f64>)>, KeypointError> {
    let mut gap = largest_gap(&found.phis);
    let mut bridges = Vec::new();
    if let Some(off) = found.offsets.as_ref() {
        let mut norms: Vec<f64> = off.iter().map(|e| e.norm()).collect();
        let max = norms.iter().copied().fold(0.0, f64::max);
        stats.model_offset = (median(&mut norms).unwrap_or(0.0), max);
        if s.bridge {
            if gap.0 > s.max_gap {
                return Err(KeypointError::GapTooLarge {
                    gap_deg: gap.0.to_degrees(),
                    at_deg: gap.1.to_degrees(),
                    max_deg: s.max_gap.to_degrees(),
                });
            }
            let b = bridge_gaps(
                frame,
                pipes,
                &found.phis,
                off,
                TAU / stats.sectors as f64,
                3,
            );
            stats.unbridgeable = b.unbridgeable;
            gap = b.largest_gap;
            bridges = b.points;
        }
    }
    stats.bridged = bridges.len();
    stats.largest_gap_deg = (gap.0.to_degrees(), gap.1.to_degrees());
    Ok(bridges)
}

/// Step 7: the data key points and the bridge points in loop order, with both surfaces'
/// normals and the `observed` flag (key points from the band are observed; the model's
/// bridge points are not).
fn assemble(
    found: Found,
    bridges: Vec<(f64, Point3<f64>)>,
    pipes: &PipeModel,
    stats: KeypointStats,
) -> Keypoints {
    let mut all: Vec<(f64, Point3<f64>, bool, f64, f64)> = (0..found.points.len())
        .map(|i| {
            (
                found.phis[i],
                found.points[i],
                false,
                found.dists[i],
                found.sigmas[i],
            )
        })
        .chain(
            bridges
                .into_iter()
                .map(|(phi, q)| (phi, q, true, f64::NAN, f64::NAN)),
        )
        .collect();
    all.sort_by(|a, b| a.0.total_cmp(&b.0));
    let points: Vec<Point3<f64>> = all.iter().map(|e| e.1).collect();
    let n1 = points.iter().map(|q| pipes.main.normal_at(q)).collect();
    let n2 = points.iter().map(|q| pipes.branch.normal_at(q)).collect();
    let mut polyline = Polyline::new(points, true).with_normals(n1, n2);
    polyline.attrs.set_scalars(
        OBSERVED,
        all.iter().map(|e| f64::from(u8::from(!e.2))).collect(),
    );
    Keypoints {
        polyline,
        phis: all.iter().map(|e| e.0).collect(),
        bridged: all.iter().map(|e| e.2).collect(),
        band_distance: all.iter().map(|e| e.3).collect(),
        sigma: all.iter().map(|e| e.4).collect(),
        stats,
    }
}

/// Split samples into sectors (sorted by angle), each with its mid angle and its points in
/// mid-plane coordinates.
fn split_sectors(roi: &[Sample], n: usize, by_density: bool) -> Vec<Sector> {
    let n = n.max(1);
    let point = |r: &Sample, mid: f64| SectorPoint {
        x: Vector2::new(r.rho, r.t),
        psi: r.phi - mid,
    };
    let mut out: Vec<Sector> = Vec::with_capacity(n);
    if !by_density {
        let width = TAU / n as f64;
        out = (0..n)
            .map(|k| Sector {
                phi_mid: (k as f64 + 0.5) * width,
                ..Default::default()
            })
            .collect();
        for r in roi {
            let k = ((r.phi / width) as usize).min(n - 1);
            let mid = out[k].phi_mid;
            let p = point(r, mid);
            if r.gathered {
                out[k].extra.push(p);
            } else {
                out[k].pts.push(p);
            }
        }
        return out;
    }
    // equal counts: sort by angle, start after the widest angular gap so no sector wraps
    let mut sorted: Vec<Sample> = roi.to_vec();
    sorted.sort_by(|a, b| a.phi.total_cmp(&b.phi));
    let m = sorted.len();
    let start = (0..m)
        .max_by(|&i, &j| {
            let gap = |k: usize| (sorted[(k + 1) % m].phi - sorted[k].phi).rem_euclid(TAU);
            gap(i).total_cmp(&gap(j))
        })
        .map_or(0, |i| (i + 1) % m);
    let base = sorted[start].phi;
    let unwrapped: Vec<Sample> = (0..m)
        .map(|k| {
            let r = sorted[(start + k) % m];
            Sample {
                phi: base + (r.phi - base).rem_euclid(TAU),
                ..r
            }
        })
        .collect();
    let n = n.min(m);
    for k in 0..n {
        let chunk = &unwrapped[k * m / n..(k + 1) * m / n];
        let (Some(first), Some(last)) = (chunk.first(), chunk.last()) else {
            continue;
        };
        let mid = 0.5 * (first.phi + last.phi);
        let pick = |g: bool| chunk.iter().filter(move |r| r.gathered == g);
        out.push(Sector {
            phi_mid: mid.rem_euclid(TAU),
            pts: pick(false).map(|r| point(r, mid)).collect(),
            extra: pick(true).map(|r| point(r, mid)).collect(),
        });
    }
    out.sort_by(|a, b| a.phi_mid.total_cmp(&b.phi_mid));
    out
}

/// Two RANSAC lines in one sector, jointly refined, and their intersection.
fn fit_sector(
    pts: &[SectorPoint],
    s: &KeypointSettings,
    rng: &mut SplitMix64,
    frame: &AxisFrame,
    phi_mid: f64,
) -> SectorOutcome {
    if pts.len() < 2 * s.ransac.min_inliers.max(2) {
        return SectorOutcome::Sparse;
    }
    // fit one line, remove its inliers, fit the second on the rest
    let need = s.ransac.min_inliers.max(2);
    let (found, _) = ransac::sequential((0..pts.len()).collect(), 2, need, 0, |left, _| {
        let sub: Vec<SectorPoint> = left.iter().map(|&i| pts[i]).collect();
        match ransac_line(&sub, &s.ransac, rng) {
            Some(fit) => {
                let inliers: Vec<usize> = fit.inliers.iter().map(|&i| left[i]).collect();
                Round::Found {
                    model: (fit.line, inliers.clone()),
                    taken: inliers,
                }
            }
            None => Round::Stop,
        }
    });
    let Ok([(a, a_inliers), (b, b_inliers)]) = <[_; 2]>::try_from(found) else {
        return SectorOutcome::OneLine;
    };
    let (la, lb, lines) = match refine_pair(pts, a, b, s) {
        Some(r) => r,
        None => (a, b, [a_inliers, b_inliers]),
    };
    finish(pts, la, lb, lines, s, frame, phi_mid)
}

/// Joint refinement of the two lines: every point goes to the line it is nearer to (if
/// within the inlier distance), both lines are refitted, `refine_rounds` times. The greedy
/// "fit one, remove its inliers, fit the second" lets the first line keep the other
/// surface's points near the corner, which tilts it; at a shallow dihedral (r → R flanks)
/// that moved key points by up to 1 mm before this step. `None` if a line loses its support.
fn refine_pair(
    pts: &[SectorPoint],
    mut la: Line2,
    mut lb: Line2,
    s: &KeypointSettings,
) -> Option<(Line2, Line2, [Vec<usize>; 2])> {
    let thr = s.ransac.threshold;
    let need = s.ransac.min_inliers.max(2);
    let mut sets: [Vec<usize>; 2] = [Vec::new(), Vec::new()];
    for _ in 0..s.refine_rounds {
        sets = [Vec::new(), Vec::new()];
        for (i, p) in pts.iter().enumerate() {
            let (ra, rb) = (la.residual(p).abs(), lb.residual(p).abs());
            if ra <= thr && ra <= rb {
                sets[0].push(i);
            } else if rb <= thr && rb < ra {
                sets[1].push(i);
            }
        }
        if sets[0].len() < need || sets[1].len() < need {
            return None;
        }
        let fit = |set: &[usize], l: &Line2| {
            let sel: Vec<SectorPoint> = set.iter().map(|&i| pts[i]).collect();
            Line2::fit(&sel, true, &l.d)
        };
        la = fit(&sets[0], &la)?;
        lb = fit(&sets[1], &lb)?;
    }
    if s.refine_rounds == 0 {
        return None;
    }
    Some((la, lb, sets))
}

/// The key point of two fitted lines (angle check, intersection in 3-D).
fn finish(
    pts: &[SectorPoint],
    la: Line2,
    lb: Line2,
    lines: [Vec<usize>; 2],
    s: &KeypointSettings,
    frame: &AxisFrame,
    phi_mid: f64,
) -> SectorOutcome {
    if la.angle_to(&lb) < s.min_line_angle {
        return SectorOutcome::Parallel;
    }
    let Some(q2) = la.intersect(&lb) else {
        return SectorOutcome::Parallel;
    };
    let sel = |set: &[usize]| -> Vec<SectorPoint> { set.iter().map(|&i| pts[i]).collect() };
    let sin = la.angle_to(&lb).sin();
    let sigma = la
        .offset_sigma(&sel(&lines[0]), &q2)
        .hypot(lb.offset_sigma(&sel(&lines[1]), &q2))
        / sin;
    let to3 = |c: &Vector2<f64>| frame.point(c.x, c.y, phi_mid);
    let radial = frame.u * phi_mid.cos() + frame.v * phi_mid.sin();
    let dir3 = |d: &Vector2<f64>| radial * d.x + frame.d * d.y;
    match closest_midpoint(&to3(&la.c), &dir3(&la.d), &to3(&lb.c), &dir3(&lb.d)) {
        Some((q, _gap)) if q.iter().all(|v| v.is_finite()) => SectorOutcome::Point {
            q,
            lines,
            fit: [la, lb],
            sigma,
        },
        _ => SectorOutcome::Parallel,
    }
}

/// The D_T loop's refit: drop the worst fifth of each line's inliers and refit by least squares.
fn refit_trimmed(
    pts: &[SectorPoint],
    lines: &[Vec<usize>; 2],
    fit: &[Line2; 2],
    s: &KeypointSettings,
    frame: &AxisFrame,
    phi_mid: f64,
) -> SectorOutcome {
    let mut kept: [Vec<usize>; 2] = [Vec::new(), Vec::new()];
    let mut refit = [fit[0], fit[1]];
    for side in 0..2 {
        let mut idx = lines[side].clone();
        idx.sort_by(|&i, &j| {
            fit[side]
                .residual(&pts[i])
                .abs()
                .total_cmp(&fit[side].residual(&pts[j]).abs())
        });
        let keep = idx.len() - idx.len() / 5;
        idx.truncate(keep);
        if idx.len() < s.ransac.min_inliers.max(2) {
            return SectorOutcome::OneLine;
        }
        let sel: Vec<SectorPoint> = idx.iter().map(|&i| pts[i]).collect();
        let Some(l) = Line2::fit(&sel, true, &fit[side].d) else {
            return SectorOutcome::OneLine;
        };
        refit[side] = l;
        kept[side] = idx;
    }
    finish(pts, refit[0], refit[1], kept, s, frame, phi_mid)
}

fn band_distance(tree: &KdIndex, q: &Point3<f64>) -> f64 {
    tree.nearest(&q.cast::<f32>())
        .map_or(f64::INFINITY, |(_, d)| f64::from(d))
}

/// Median distance from a point of `cloud` to its nearest other point (sampled, ≤ 2000).
pub fn median_spacing(cloud: &PointCloud) -> f64 {
    seamflow_core::spacing::sampled_spacing(cloud, 2000).unwrap_or(0.0)
}

fn sector_seed(seed: u64, k: usize) -> u64 {
    let mut g = SplitMix64(seed ^ (k as u64).wrapping_mul(0xA076_1D64_78BD_642F));
    g.next_u64()
}

stage_params! {
    /// Seam key points from the feature band (Fang et al. 2024 §3.3): sectors around the
    /// branch axis, two RANSAC lines per sector, their intersection, the D_T outlier loop, and
    /// a leave-one-out check along the loop against tack welds. Outputs a closed polyline with
    /// the cylinders' outward normals (main n1, branch n2) at each key point.
    pub struct SliceKeypoints {
        /// Number of sectors around the branch axis (72 = 5° each).
        sectors: usize = 72, unit "" range in 4..=3600,
        /// Sectors of equal point count instead of equal angle.
        by_density: bool = false, unit "",
        /// Only band points within this distance of both cylinder surfaces are used.
        gate: f64 = 6.0, unit "mm" range > 0.0,
        /// RANSAC inlier distance of a line (in the sector's mid-plane).
        line_threshold: f64 = 0.35, unit "mm" range > 0.0,
        /// RANSAC hypotheses per line.
        ransac_iterations: usize = 200, unit "" range >= 1,
        /// Fewest inliers a line needs.
        min_inliers: usize = 6, unit "" range >= 2,
        /// Seed of the RANSAC samples (each sector draws from its own stream).
        seed: u64 = 0, unit "",
        /// Line pairs meeting at a smaller angle are rejected (ill-defined intersection). The
        /// key point's error grows as 1/sin of the angle: a 0.05 mm bias of one surface's
        /// points (a view's misregistration) moves it by 0.12 mm at 25°, 0.19 mm at 15°, where
        /// the model is better (r → R flanks; METHOD.md §11) — those sectors are bridged.
        min_line_angle: f64 = 25.0, unit "deg" range in 0.0..90.0,
        /// Rounds of joint refinement after the greedy pair: each point goes to the nearer
        /// line, both are refitted (0 = off).
        refine_rounds: usize = 3, unit "",
        /// D_T of §3.3: a key point farther than this from every band point is refitted, then
        /// dropped; 0 = auto, twice the band's median point spacing.
        d_t: f64 = 0.0, unit "mm" range >= 0.0,
        /// Refits (each without the worst fifth of the inliers) before a key point beyond D_T
        /// is dropped.
        max_refits: usize = 2, unit "",
        /// Key points whose standard error (from the two line fits) exceeds this are dropped;
        /// 0 keeps all. Shallow dihedrals (r → R flanks) amplify the fits' noise by 1/sin.
        max_sigma: f64 = 0.0, unit "mm" range >= 0.0,
        /// With `points` connected: its points within this distance of a band point are the
        /// ones fitted.
        band_radius: f64 = 3.0, unit "mm" range > 0.0,
        /// Leave-one-out check: largest deviation of a key point from its neighbours (see
        /// `loo_reference`); 0 disables the check.
        loo_tolerance: f64 = 0.2, unit "mm" range >= 0.0,
        /// Leave-one-out check: neighbours used on each side.
        loo_neighbors: usize = 3, unit "",
        /// Leave-one-out check: neighbours farther than this around the axis are not used.
        loo_span: f64 = 30.0, unit "deg",
        /// Leave-one-out check: the tolerance rises to this multiple of the median deviation
        /// when that is larger (noisy scans scatter their key points more); 0 = fixed. 2.5
        /// (≈ 3σ of the key points' scatter) measured better than 4 on the σ 0.14–0.18 mm
        /// scans of a random held-out set, and the same on the 18-case suite.
        loo_median_factor: f64 = 2.5, unit "" range >= 0.0,
        /// What the leave-one-out check judges: "model" — each key point's offset from the
        /// cylinder intersection, which varies slowly along the loop, so the key points at the
        /// edge of a gap can be judged from one side; "curve" — the key points themselves
        /// (a quadratic through the neighbours; gap edges are not judged).
        loo_reference: String = "model", unit "",
        /// A sector whose band samples give no key point (too few, one line, beyond D_T) is
        /// refitted with the dense points within this distance of the cylinder model's seam
        /// point (in its mid-plane) added; 0 = off. Needs `points`.
        gather_radius: f64 = 4.0, unit "mm" range >= 0.0,
        /// Gaps between key points: "model" — bridged with the cylinder intersection, carrying
        /// the neighbouring key points' offsets from it across; "none" — left to the spline
        /// (the paper; it swings freely across a gap).
        bridge: String = "model", unit "",
        /// Largest arc of the loop without data key points that may be bridged; a larger gap
        /// is an error (the band covers too little of the seam).
        max_gap: f64 = 180.0, unit "deg" range > 0.0 and <= 360.0,
    }
}

impl SliceKeypoints {
    /// The library settings these parameters describe (call after `validate`).
    pub fn settings(&self) -> KeypointSettings {
        KeypointSettings {
            sectors: self.sectors,
            by_density: self.by_density,
            gate: self.gate,
            ransac: RansacLine {
                threshold: self.line_threshold,
                iterations: self.ransac_iterations,
                min_inliers: self.min_inliers,
            },
            seed: self.seed,
            min_line_angle: self.min_line_angle.to_radians(),
            refine_rounds: self.refine_rounds,
            d_t: (self.d_t > 0.0).then_some(self.d_t),
            max_refits: self.max_refits,
            max_sigma: (self.max_sigma > 0.0).then_some(self.max_sigma),
            band_radius: self.band_radius,
            loo: (self.loo_tolerance > 0.0).then_some(LooSettings {
                neighbors: self.loo_neighbors,
                tolerance: self.loo_tolerance,
                span: self.loo_span.to_radians(),
                one_sided: self.loo_reference == "model",
                median_factor: self.loo_median_factor,
            }),
            loo_on_model: self.loo_reference == "model",
            gather_radius: (self.gather_radius > 0.0).then_some(self.gather_radius),
            bridge: self.bridge == "model",
            max_gap: self.max_gap.to_radians(),
        }
    }
}

impl Stage for SliceKeypoints {
    fn inputs(&self) -> Vec<PortSpec> {
        vec![
            PortSpec::cloud("band", "the seam feature band PW (e.g. BetaDetector.band)"),
            PortSpec::new(
                "pipes",
                PortType::Surfaces,
                "main and branch cylinders: the branch axis and the normals n1, n2",
            ),
            PortSpec::cloud(
                "points",
                "optional denser cloud (e.g. before voxelisation) whose points near the band \
                 are fitted instead of the band's own (METHOD.md §11: raw points, no corner bias)",
            )
            .optional(),
        ]
    }
    fn outputs(&self) -> Vec<PortSpec> {
        vec![
            PortSpec::new(
                "keypoints",
                PortType::Polyline,
                "closed loop of key points with n1 (main) / n2 (branch) normals",
            ),
            PortSpec::new(
                "metrics",
                PortType::Metrics,
                "sectors, key points kept, rejections by rule, D_T",
            ),
        ]
    }
    /// The single-parameter ranges are declared in `stage_params!`; these are choices among
    /// words, or depend on `loo_tolerance` (the leave-one-out test's own parameters only
    /// matter when it is on).
    fn validate(&self) -> Result<(), String> {
        if !matches!(self.loo_reference.as_str(), "model" | "curve") {
            return Err(format!(
                "`loo_reference` must be \"model\" or \"curve\", got {:?}",
                self.loo_reference
            ));
        }
        if !matches!(self.bridge.as_str(), "model" | "none") {
            return Err(format!(
                "`bridge` must be \"model\" or \"none\", got {:?}",
                self.bridge
            ));
        }
        if self.loo_tolerance > 0.0 {
            if self.loo_neighbors == 0 {
                return Err("`loo_neighbors` must be at least 1".into());
            }
            if !(self.loo_span > 0.0 && self.loo_span <= 180.0) {
                return Err(format!(
                    "`loo_span` must be in (0, 180] deg, got {}",
                    self.loo_span
                ));
            }
        }
        Ok(())
    }
    fn run(&self, inputs: &Inputs, ctx: &mut StageContext) -> Result<Outputs, StageError> {
        let band = inputs.nonempty_cloud("band")?;
        let pipes = &PipeModel::from_input(inputs, "pipes")?;
        let (band, dropped) = band.drop_non_finite();
        if dropped > 0 {
            ctx.count("non_finite_dropped", dropped as u64);
            ctx.warn(format!("band: dropped {dropped} non-finite points"));
        }
        let dense = inputs.cloud_opt("points")?.map(|c| c.drop_non_finite().0);
        let kp = slice_keypoints(&band, dense.as_ref(), pipes, &self.settings())
            .map_err(|e| StageError::failed(e.to_string()))?;
        let mut m = kp.stats.to_metrics();
        let mut sig: Vec<f64> = kp.sigma.iter().copied().filter(|v| !v.is_nan()).collect();
        if let Some(med) = median(&mut sig) {
            m.insert("sigma_median", med, "mm");
            m.insert("sigma_max", sig.iter().copied().fold(0.0, f64::max), "mm");
        }
        for (k, v) in &m.values {
            ctx.metric(k, v.value, &v.unit);
        }
        let st = &kp.stats;
        let lost = st.sectors - st.kept;
        let (gap, at) = st.largest_gap_deg;
        if st.bridged > 0 {
            ctx.warn(format!(
                "{lost} of {} sectors gave no key point from the data; {} points bridge the gaps \
                 on the cylinder model (largest gap {gap:.0}° from φ = {at:.0}°: no data there)",
                st.sectors, st.bridged
            ));
        } else if lost * 4 > st.sectors {
            ctx.warn(format!(
                "{lost} of {} sectors gave no key point; the spline bridges the gaps (largest \
                 {gap:.0}° from φ = {at:.0}°)",
                st.sectors
            ));
        }
        if st.unbridgeable > 0 {
            ctx.warn(format!(
                "{} bridge points fell where the cylinder model has no seam (the nozzle \
                 overhangs the main pipe there)",
                st.unbridgeable
            ));
        }
        Ok(Outputs::new()
            .with("keypoints", Value::Polyline(Arc::new(kp.polyline)))
            .with("metrics", Value::Metrics(Arc::new(m))))
    }
}
