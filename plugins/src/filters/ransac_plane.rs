//! `RansacPlane`: find the dominant plane (the work table) and remove it, or keep only it.
//!
//! RANSAC (Fischler & Bolles 1981) as PCL's `SACSegmentation` with `SACMODEL_PLANE` +
//! `SAC_RANSAC` and `setOptimizeCoefficients(true)`:
//! 1. draw 3 distinct points, the plane through them is a hypothesis; its score is the number
//!    of points within `distance` of it;
//! 2. after each batch of hypotheses, the iteration bound is lowered to
//!    k = log(1 − p) / log(1 − w³), with w the best inlier fraction so far and p =
//!    `probability` (PCL's adaptive stopping), never above `max_iterations`;
//! 3. the best hypothesis' inliers are refitted by least squares (PCA: the normal is the
//!    eigenvector of the smallest eigenvalue of their covariance, which minimises the sum of
//!    squared orthogonal distances), the inliers recomputed for the refitted plane, and this
//!    repeated (at most 3 times) until the inlier set no longer changes.
//!
//! Steps 1–2 are the shared loop of [`crate::ransac`] with the plane as its model.
//!
//! Deterministic: samples come from one SplitMix64 stream seeded by `seed`; hypotheses are
//! scored in fixed batches of 8 (points split over rayon threads, integer counts summed), and
//! the best is the highest count, ties to the lowest iteration index — the same result on any
//! number of threads. Scoring batches may run up to 7 iterations past PCL's bound; that only
//! ever improves the result.
//!
//! The plane is n·p + offset = 0 with a unit normal n oriented toward `normal_hint` when one
//! is given, else with a positive z component (ties: y, then x) — "up" for a table in the
//! robot base frame. With `normal_hint`, hypotheses tilted more than `max_angle_deg` from the
//! hint (either sign) are not counted, so a large planar face of the part cannot win over a
//! smaller table.

use std::sync::Arc;

use nalgebra::{Matrix3, Point3, Unit, Vector3};
use rayon::prelude::*;
use seamflow_core::geom::Pca;
use seamflow_core::params::Range;
use seamflow_core::rng::{Random, SplitMix64};
use seamflow_core::stage::{Inputs, Outputs, PortSpec, Stage, StageContext, StageError};
use seamflow_core::value::{Metrics, PortType};
use seamflow_core::{PointCloud, Value, stage_params};

use super::{FilterError, finite_input, in_range};
use crate::ransac::{self, Budget, Model};

stage_params! {
    /// Dominant plane by seeded RANSAC with adaptive stopping and a least-squares (PCA) refit
    /// on the inliers (PCL `SACSegmentation`, `SACMODEL_PLANE`, optimised coefficients).
    /// `mode` "remove" outputs the cloud without the plane (table removal), "keep" only the
    /// plane.
    pub struct RansacPlane {
        /// Inlier distance threshold from the plane.
        distance: f64 = 0.5, unit "mm" range > 0.0,
        /// Upper bound on the number of RANSAC hypotheses.
        max_iterations: usize = 1000, unit "" range >= 1,
        /// Stop once a plane at least this good would have been found with this probability.
        probability: f64 = 0.99, unit "" range > 0.0 and < 1.0,
        /// Seed of the sample generator; the same seed gives the same plane.
        seed: u64 = 0, unit "",
        /// "remove": `cloud` is everything but the plane; "keep": `cloud` is the plane.
        mode: String = "remove", unit "",
        /// Optional approximate normal [x, y, z] (e.g. [0, 0, 1] for a level table); empty:
        /// any orientation.
        normal_hint: Vec<f64> = Vec::new(), unit "",
        /// Largest angle between a hypothesis' normal and `normal_hint` (either sign).
        max_angle_deg: f64 = 10.0, unit "deg",
        /// Flatness test (0: off): if the refitted plane's inlier RMSE exceeds this, the best
        /// "plane" is a curved strip (of a pipe, when there is no table) — "remove" then removes
        /// nothing, with a warning; "keep" fails. Points scattered uniformly through the
        /// ±`distance` band have RMSE = distance/√3; a real plane's is about its noise.
        max_rmse: f64 = 0.0, unit "mm" range >= 0.0,
        /// Noise-relative band (0: off): the inlier distance is at least this many times the
        /// input's measured noise (median local thickness √λ₀ of 20-point neighbourhoods,
        /// reported as `noise`), and `max_rmse` grows in the same proportion: a scanner with
        /// 1 mm of noise needs a wider band than one with 0.05 mm, and its flat table is as
        /// rough as its noise.
        noise_scale: f64 = 0.0, unit "" range >= 0.0,
    }
}

/// Batch size of hypotheses scored in one pass over the points.
const BATCH: usize = 8;
/// Points per rayon task when scoring.
const CHUNK: usize = 16 * 1024;

/// What [`ransac_plane`] needs to know.
#[derive(Debug, Clone, PartialEq)]
pub struct RansacParams {
    /// Inlier threshold (mm).
    pub distance: f64,
    pub max_iterations: usize,
    pub probability: f64,
    pub seed: u64,
    /// Unit normal hint and the cosine of the largest accepted angle to it.
    pub hint: Option<(Unit<Vector3<f64>>, f64)>,
}

/// A fitted plane n·p + offset = 0 and its inliers.
#[derive(Debug, Clone, PartialEq)]
pub struct PlaneFit {
    pub normal: Unit<Vector3<f64>>,
    /// Signed offset (mm): the distance of the plane from the origin along −normal.
    pub offset: f64,
    /// Indices of the points within `distance` of the refitted plane, ascending.
    pub inliers: Vec<u32>,
    /// Root-mean-square distance of the inliers to the plane (mm).
    pub rmse: f64,
    /// Hypotheses drawn.
    pub iterations: usize,
    /// Inliers of the best hypothesis, before the refit.
    pub hypothesis_inliers: usize,
}

impl PlaneFit {
    /// Signed distance of `p` to the plane (mm).
    pub fn distance(&self, p: &Point3<f64>) -> f64 {
        self.normal.dot(&p.coords) + self.offset
    }
}

impl RansacPlane {
    fn params(&self) -> Result<RansacParams, FilterError> {
        in_range("distance", self.distance, "mm", Range::gt(0.0))?;
        if self.max_iterations == 0 {
            return Err(FilterError::param("max_iterations", "must be at least 1"));
        }
        if !(self.probability > 0.0 && self.probability < 1.0) {
            return Err(FilterError::param(
                "probability",
                format!("must be in (0, 1), got {}", self.probability),
            ));
        }
        if self.mode != "remove" && self.mode != "keep" {
            return Err(FilterError::param(
                "mode",
                format!("must be \"remove\" or \"keep\", got {:?}", self.mode),
            ));
        }
        let hint = match self.normal_hint.as_slice() {
            [] => None,
            &[x, y, z] => {
                let v = Vector3::new(x, y, z);
                if !(v.iter().all(|c| c.is_finite()) && v.norm() > 0.0) {
                    return Err(FilterError::param(
                        "normal_hint",
                        format!("must be a finite non-zero vector, got {v:?}"),
                    ));
                }
                if !(self.max_angle_deg > 0.0 && self.max_angle_deg <= 90.0) {
                    return Err(FilterError::param(
                        "max_angle_deg",
                        format!("must be in (0, 90] degrees, got {}", self.max_angle_deg),
                    ));
                }
                Some((
                    Unit::new_normalize(v),
                    self.max_angle_deg.to_radians().cos(),
                ))
            }
            other => {
                return Err(FilterError::param(
                    "normal_hint",
                    format!("must be empty or [x, y, z], got {} numbers", other.len()),
                ));
            }
        };
        Ok(RansacParams {
            distance: self.distance,
            max_iterations: self.max_iterations,
            probability: self.probability,
            seed: self.seed,
            hint,
        })
    }
}

impl Stage for RansacPlane {
    fn inputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::cloud("cloud", "cloud holding a dominant plane")]
    }
    fn outputs(&self) -> Vec<PortSpec> {
        vec![
            PortSpec::cloud(
                "cloud",
                "\"remove\": the points off the plane; \"keep\": the plane's inliers",
            ),
            PortSpec::cloud(
                "removed",
                "the other part (the plane, or the points off it)",
            ),
            PortSpec::new(
                "fit",
                PortType::Metrics,
                "normal_x/y/z, offset (mm), inliers, rmse (mm), iterations",
            ),
        ]
    }
    fn validate(&self) -> Result<(), String> {
        self.params().map(|_| ()).map_err(|e| e.to_string())
    }
    fn run(&self, inputs: &Inputs, ctx: &mut StageContext) -> Result<Outputs, StageError> {
        let mut params = self.params()?;
        let cloud = finite_input(inputs, "cloud", ctx)?;
        let mut max_rmse = self.max_rmse;
        if self.noise_scale > 0.0
            && let Some(noise) = seamflow_core::noise::surface_noise(&cloud)
        {
            ctx.metric("noise", noise, "mm");
            let wide = self.noise_scale * noise;
            if wide > params.distance {
                tracing::info!(
                    noise,
                    "distance {} mm -> {wide:.3} mm ({} x the measured noise {noise:.3} mm)",
                    self.distance,
                    self.noise_scale
                );
                max_rmse *= wide / params.distance;
                params.distance = wide;
            }
            ctx.metric("distance", params.distance, "mm");
        }
        let mut fit = ransac_plane(&cloud, &params)?;
        if max_rmse > 0.0 && fit.rmse > max_rmse {
            let msg = format!(
                "the best plane ({} inliers) has an RMSE of {:.3} mm > max_rmse {:.3} mm: not \
                 flat, so not a plane (a strip of a curved surface?)",
                fit.inliers.len(),
                fit.rmse,
                max_rmse
            );
            if self.mode == "keep" {
                return Err(StageError::failed(msg));
            }
            ctx.warn(format!("{msg}; nothing removed"));
            fit.inliers.clear();
        }
        let mut on = vec![false; cloud.len()];
        for &i in &fit.inliers {
            on[i as usize] = true;
        }
        let off: Vec<u32> = (0..cloud.len() as u32)
            .filter(|&i| !on[i as usize])
            .collect();
        let (kept, removed) = if self.mode == "keep" {
            (&fit.inliers, &off)
        } else {
            (&off, &fit.inliers)
        };
        if kept.is_empty() {
            return Err(StageError::failed(format!(
                "every one of the {} points lies within {:.3} mm of the plane, so nothing is \
                 left after removing it (lower `distance`, or use mode \"keep\")",
                cloud.len(),
                params.distance
            )));
        }
        let mut m = Metrics::default();
        let n = fit.normal;
        for (name, value, unit) in [
            ("normal_x", n.x, ""),
            ("normal_y", n.y, ""),
            ("normal_z", n.z, ""),
            ("offset", fit.offset, "mm"),
            ("inliers", fit.inliers.len() as f64, "points"),
            ("rmse", fit.rmse, "mm"),
            ("iterations", fit.iterations as f64, ""),
        ] {
            m.insert(name, value, unit);
            ctx.metric(&format!("plane_{name}"), value, unit);
        }
        ctx.count("plane_inliers", fit.inliers.len() as u64);
        Ok(Outputs::cloud(cloud.select(kept))
            .with("removed", Value::Cloud(Arc::new(cloud.select(removed))))
            .with("fit", Value::Metrics(Arc::new(m))))
    }
}

/// A candidate plane in the local frame: n·q + d = 0 for q = p − centre.
#[derive(Debug, Clone, Copy)]
struct Plane {
    n: Vector3<f64>,
    d: f64,
}

/// The cloud's points relative to the centre of its bounding box, as f32 columns (SoA) for
/// fast scoring, plus the centre.
struct Local {
    centre: Vector3<f64>,
    x: Vec<f32>,
    y: Vec<f32>,
    z: Vec<f32>,
}

impl Local {
    fn new(cloud: &PointCloud) -> Self {
        let (lo, hi) = cloud.bounds().unwrap_or_default();
        let centre = (lo.coords.cast::<f64>() + hi.coords.cast::<f64>()) / 2.0;
        let pts = cloud.points();
        let col = |a: usize| -> Vec<f32> {
            pts.par_iter()
                .map(|p| (f64::from(p[a]) - centre[a]) as f32)
                .collect()
        };
        Self {
            centre,
            x: col(0),
            y: col(1),
            z: col(2),
        }
    }

    fn len(&self) -> usize {
        self.x.len()
    }

    fn point(&self, i: usize) -> Vector3<f64> {
        Vector3::new(self.x[i], self.y[i], self.z[i]).cast()
    }

    /// Inlier counts of up to [`BATCH`] planes (integers: deterministic however split).
    fn score(&self, planes: &[Plane], t: f32) -> [usize; BATCH] {
        let coeffs: Vec<(usize, [f32; 4])> = planes
            .iter()
            .enumerate()
            .map(|(h, p)| (h, [p.n.x as f32, p.n.y as f32, p.n.z as f32, p.d as f32]))
            .collect();
        let n = self.len();
        (0..n.div_ceil(CHUNK))
            .into_par_iter()
            .map(|c| {
                let r = c * CHUNK..((c + 1) * CHUNK).min(n);
                let (xs, ys, zs) = (&self.x[r.clone()], &self.y[r.clone()], &self.z[r]);
                let mut out = [0usize; BATCH];
                for &(h, [a, b, cc, d]) in &coeffs {
                    out[h] = xs
                        .iter()
                        .zip(ys)
                        .zip(zs)
                        .filter(|((x, y), z)| (a * **x + b * **y + cc * **z + d).abs() <= t)
                        .count();
                }
                out
            })
            .reduce(|| [0; BATCH], |a, b| std::array::from_fn(|h| a[h] + b[h]))
    }

    /// Indices of the points within `t` of `plane` (f64 test), ascending.
    fn inliers(&self, plane: &Plane, t: f64) -> Vec<u32> {
        (0..self.len() as u32)
            .into_par_iter()
            .filter(|&i| (plane.n.dot(&self.point(i as usize)) + plane.d).abs() <= t)
            .collect()
    }
}

/// The plane through three local points, `None` if they are (nearly) collinear.
fn plane_through(a: Vector3<f64>, b: Vector3<f64>, c: Vector3<f64>) -> Option<Plane> {
    let (e1, e2) = (b - a, c - a);
    let n = e1.cross(&e2);
    let len = n.norm();
    // |e1 × e2| = |e1||e2| sin θ: reject sin θ below 1e-6 (and NaN).
    if len.is_nan() || len <= 1e-6 * e1.norm() * e2.norm() {
        return None;
    }
    let n = n / len;
    Some(Plane { n, d: -n.dot(&a) })
}

/// Least-squares plane of the given points (exact f64 offsets from the centre): PCA normal
/// through the centroid. Two passes over fixed chunks: deterministic.
fn refit(cloud: &PointCloud, centre: &Vector3<f64>, idx: &[u32]) -> Option<Plane> {
    if idx.len() < 3 {
        return None;
    }
    let pts = cloud.points();
    let q = |i: u32| pts[i as usize].coords.cast::<f64>() - centre;
    let sums: Vec<Vector3<f64>> = idx
        .par_chunks(CHUNK)
        .map(|ch| ch.iter().map(|&i| q(i)).sum())
        .collect();
    let mean = sums.iter().sum::<Vector3<f64>>() / idx.len() as f64;
    let scatters: Vec<Matrix3<f64>> = idx
        .par_chunks(CHUNK)
        .map(|ch| {
            ch.iter()
                .map(|&i| {
                    let v = q(i) - mean;
                    v * v.transpose()
                })
                .sum()
        })
        .collect();
    let cov = scatters.iter().sum::<Matrix3<f64>>() / idx.len() as f64;
    let pca = Pca::from_covariance(Point3::from(mean), &cov);
    let n = pca.normal().into_inner();
    if !n.iter().all(|v| v.is_finite()) {
        return None;
    }
    Some(Plane {
        n,
        d: -n.dot(&mean),
    })
}

/// The plane as a RANSAC [`Model`]: three distinct points (redrawn a few times when they
/// coincide), within the hint's cone if one is given, scored by inlier count; at least 3
/// inliers to count, PCL's adaptive bound as the stopping rule.
struct PlaneModel<'a> {
    local: &'a Local,
    t: f32,
    hint: Option<(Unit<Vector3<f64>>, f64)>,
    probability: f64,
}

impl Model for PlaneModel<'_> {
    type Hypothesis = Plane;

    fn draw(&self, rng: &mut SplitMix64) -> Option<Plane> {
        let n = self.local.len();
        let i = rng.below(n);
        let mut j = rng.below(n);
        let mut k = rng.below(n);
        // Distinct indices; a handful of retries suffice unless n is tiny.
        for _ in 0..64 {
            if j != i && k != i && k != j {
                break;
            }
            j = rng.below(n);
            k = rng.below(n);
        }
        if j == i || k == i || k == j {
            return None;
        }
        let p = plane_through(
            self.local.point(i),
            self.local.point(j),
            self.local.point(k),
        )?;
        match self.hint {
            Some((h, cos_max)) if p.n.dot(&h).abs() < cos_max => None,
            _ => Some(p),
        }
    }

    fn score(&self, batch: &[Plane]) -> Vec<f64> {
        let counts = self.local.score(batch, self.t);
        counts[..batch.len()].iter().map(|&c| c as f64).collect()
    }

    fn eligible(&self, count: f64) -> bool {
        count >= 3.0
    }

    fn draws_needed(&self, count: f64) -> f64 {
        iterations_needed(count as usize, self.local.len(), self.probability)
    }
}

/// Iterations PCL's adaptive rule still asks for after finding `inliers` of `n` points.
fn iterations_needed(inliers: usize, n: usize, probability: f64) -> f64 {
    let w = inliers as f64 / n as f64;
    let p_good = w.powi(3);
    if p_good >= 1.0 {
        return 0.0;
    }
    let denom = (1.0 - p_good).ln();
    if denom >= 0.0 {
        return f64::INFINITY;
    }
    (1.0 - probability).ln() / denom
}

/// Fit the dominant plane of `cloud` (every point finite) by RANSAC (see the module doc).
pub fn ransac_plane(cloud: &PointCloud, params: &RansacParams) -> Result<PlaneFit, FilterError> {
    in_range("distance", params.distance, "mm", Range::gt(0.0))?;
    let n = cloud.len();
    if n < 3 {
        return Err(FilterError::data(format!(
            "a plane needs at least 3 points; the cloud has {n}"
        )));
    }
    let local = Local::new(cloud);
    let model = PlaneModel {
        local: &local,
        t: params.distance as f32,
        hint: params.hint,
        probability: params.probability,
    };
    let found = ransac::run(
        &model,
        &mut SplitMix64(params.seed),
        &Budget::draws(params.max_iterations, BATCH),
    );
    let done = found.draws;
    let Some((hyp_count, mut plane)) = found.best() else {
        return Err(FilterError::data(match params.hint {
            Some(_) => format!(
                "no plane within the `max_angle_deg` cone around `normal_hint` has 3 inliers \
                 in {done} hypotheses ({n} points)"
            ),
            None => format!(
                "no plane found in {done} hypotheses: the {n} points are (nearly) collinear or \
                 coincident"
            ),
        }));
    };
    // an exact count (below 2⁵³) carried as the loop's f64 score
    let hyp_count = hyp_count as usize;

    let mut inliers = local.inliers(&plane, params.distance);
    for _ in 0..3 {
        let Some(refined) = refit(cloud, &local.centre, &inliers) else {
            break;
        };
        let next = local.inliers(&refined, params.distance);
        if next.len() < 3 {
            break;
        }
        plane = refined;
        let same = next == inliers;
        inliers = next;
        if same {
            break;
        }
    }

    let pts = cloud.points();
    let ss: f64 = inliers
        .iter()
        .map(|&i| {
            let q = pts[i as usize].coords.cast::<f64>() - local.centre;
            (plane.n.dot(&q) + plane.d).powi(2)
        })
        .sum();
    let rmse = (ss / inliers.len() as f64).sqrt();

    // Orientation: toward the hint, else z up (ties: y, then x).
    let mut normal = plane.n;
    let flip = match params.hint {
        Some((h, _)) => normal.dot(&h) < 0.0,
        None => {
            let lead = [normal.z, normal.y, normal.x]
                .into_iter()
                .find(|v| v.abs() > 1e-12)
                .unwrap_or(1.0);
            lead < 0.0
        }
    };
    let mut d = plane.d;
    if flip {
        normal = -normal;
        d = -d;
    }
    // n·(p − c) + d = 0  ⇔  n·p + (d − n·c) = 0.
    let offset = d - normal.dot(&local.centre);
    Ok(PlaneFit {
        normal: Unit::new_normalize(normal),
        offset,
        inliers,
        rmse,
        iterations: done,
        hypothesis_inliers: hyp_count,
    })
}

#[cfg(test)]
mod tests {
    use serde_json::json;

    use super::*;
    use crate::filters::testutil::{Random, SplitMix64, cloud, out_cloud, param_error, run_stage};

    fn params(distance: f64, seed: u64) -> RansacParams {
        RansacParams {
            distance,
            max_iterations: 1000,
            probability: 0.99,
            seed,
            hint: None,
        }
    }

    /// 7000 points on a tilted plane (σ noise along the normal) and 3000 uniform outliers in
    /// the surrounding box. Returns the cloud, the true normal and offset.
    fn tilted_plane(sigma: f64, seed: u64) -> (PointCloud, Vector3<f64>, f64) {
        let n = Vector3::new(0.3, -0.2, 0.93).normalize();
        let u = n.cross(&Vector3::x()).normalize();
        let v = n.cross(&u);
        let o = Vector3::new(120.0, -40.0, 35.0);
        let mut rng = SplitMix64(seed);
        let mut pts = Vec::new();
        for _ in 0..7000 {
            let p = o
                + u * rng.range(-50.0, 50.0)
                + v * rng.range(-50.0, 50.0)
                + n * (sigma * rng.gaussian());
            pts.push(Point3::from(p.cast::<f32>()));
        }
        for _ in 0..3000 {
            let p = o + Vector3::new(
                rng.range(-60.0, 60.0),
                rng.range(-60.0, 60.0),
                rng.range(-60.0, 60.0),
            );
            pts.push(Point3::from(p.cast::<f32>()));
        }
        (cloud(pts), n, -n.dot(&o))
    }

    #[test]
    fn recovers_a_tilted_plane_through_30_percent_outliers() {
        let (c, n, d) = tilted_plane(0.01, 1);
        let fit = ransac_plane(&c, &params(0.05, 42)).unwrap();
        let angle = fit.normal.dot(&n).clamp(-1.0, 1.0).acos().to_degrees();
        assert!(angle < 0.1, "normal off by {angle}°");
        assert!(
            (fit.offset - d).abs() < 0.01,
            "offset {} vs {d}",
            fit.offset
        );
        // All 7000 plane points are within 5σ; a few outliers fall into the slab too.
        assert!(
            fit.inliers.len() >= 7000 && fit.inliers.len() < 7100,
            "{}",
            fit.inliers.len()
        );
        assert!((fit.rmse - 0.01).abs() < 0.003, "rmse {}", fit.rmse);
        assert!(
            fit.iterations < 1000,
            "adaptive stop did not trigger: {}",
            fit.iterations
        );
    }

    #[test]
    fn same_seed_same_plane_on_any_number_of_threads() {
        let (c, _, _) = tilted_plane(0.05, 2);
        let p = params(0.2, 7);
        let a = ransac_plane(&c, &p).unwrap();
        let b = ransac_plane(&c, &p).unwrap();
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap()
            .install(|| ransac_plane(&c, &p).unwrap());
        let three = rayon::ThreadPoolBuilder::new()
            .num_threads(3)
            .build()
            .unwrap()
            .install(|| ransac_plane(&c, &p).unwrap());
        assert_eq!(a, b);
        assert_eq!(a, one);
        assert_eq!(a, three);
    }

    /// A 200×200 mm table (z = 0, σ = 0.05 mm) under a standing cylinder (r = 30, 80 high).
    fn table_and_cylinder() -> PointCloud {
        noisy_table_and_cylinder(0.05)
    }

    /// A table (z = 0) and a standing cylinder (r = 30), both with noise `sigma` (mm);
    /// scalar `label` 0 on the table, 1 on the cylinder.
    fn noisy_table_and_cylinder(sigma: f64) -> PointCloud {
        let mut rng = SplitMix64(9);
        let mut pts = Vec::new();
        let mut label = Vec::new();
        for _ in 0..20_000 {
            let (x, y) = (rng.range(-100.0, 100.0), rng.range(-100.0, 100.0));
            if x * x + y * y < 30.0 * 30.0 {
                continue; // under the cylinder: not visible
            }
            pts.push(Point3::new(
                x as f32,
                y as f32,
                (sigma * rng.gaussian()) as f32,
            ));
            label.push(0.0);
        }
        for _ in 0..10_000 {
            let a = rng.range(0.0, std::f64::consts::TAU);
            let r = 30.0 + sigma * rng.gaussian();
            let z = rng.range(0.0, 80.0);
            pts.push(Point3::new(
                (r * a.cos()) as f32,
                (r * a.sin()) as f32,
                z as f32,
            ));
            label.push(1.0);
        }
        cloud(pts).with_scalar("label", label).unwrap()
    }

    #[test]
    fn removes_the_table_under_a_cylinder() {
        let c = table_and_cylinder();
        let (out, ctx) = run_stage(
            "RansacPlane",
            json!({"distance": 0.5, "seed": 3}),
            c.clone(),
        )
        .unwrap();
        let rest = out_cloud(&out, "cloud");
        let table = out_cloud(&out, "removed");
        // No table point survives; every cylinder point clear of the slab does.
        assert!(rest.scalar("label").unwrap().iter().all(|&l| l == 1.0));
        let tall = c
            .points()
            .iter()
            .zip(c.scalar("label").unwrap())
            .filter(|(p, l)| **l == 1.0 && p.z > 0.6)
            .count();
        assert!(rest.points().iter().filter(|p| p.z > 0.6).count() == tall);
        assert_eq!(rest.len() + table.len(), c.len());
        let nz = ctx.log().metrics.get("plane_normal_z").unwrap();
        assert!(nz > (0.5f64).to_radians().cos(), "normal_z {nz}");
        assert!(ctx.log().metrics.get("plane_offset").unwrap().abs() < 0.01);
        match out.get("fit") {
            Some(Value::Metrics(m)) => assert_eq!(m.get("inliers"), Some(table.len() as f64)),
            other => panic!("fit: {other:?}"),
        }

        let (out, _) = run_stage(
            "RansacPlane",
            json!({"distance": 0.5, "seed": 3, "mode": "keep"}),
            c,
        )
        .unwrap();
        assert_eq!(out_cloud(&out, "cloud").len(), table.len());
    }

    #[test]
    fn a_noise_relative_band_removes_a_rough_table_and_still_spares_a_pipe() {
        // a real scanner's 0.8 mm: the fixed 1 mm band holds ~79 % of the table, whose RMSE
        // within it (~0.5 mm) fails max_rmse 0.35 — the table stays in
        let c = noisy_table_and_cylinder(0.8);
        let label = c.scalar("label").unwrap().to_vec();
        let on_table = label.iter().filter(|&&l| l == 0.0).count();
        let fixed = json!({"distance": 1.0, "seed": 1, "max_rmse": 0.35});
        let (out, ctx) = run_stage("RansacPlane", fixed, c.clone()).unwrap();
        assert!(out_cloud(&out, "removed").is_empty());
        assert!(ctx.log().warnings.iter().any(|w| w.contains("not flat")));
        // 4 × the measured noise: the table goes, the pipe stays (but its foot in the band)
        let scaled = json!({"distance": 1.0, "seed": 1, "max_rmse": 0.35, "noise_scale": 4.0});
        let (out, ctx) = run_stage("RansacPlane", scaled.clone(), c.clone()).unwrap();
        let noise = ctx.log().metrics.get("noise").unwrap();
        assert!(noise > 0.5 && noise < 0.85, "noise {noise} mm");
        let d = ctx.log().metrics.get("distance").unwrap();
        assert!((d - 4.0 * noise).abs() < 1e-9, "distance {d} mm");
        let removed = out_cloud(&out, "removed").len();
        assert!(
            removed as f64 > 0.99 * on_table as f64,
            "{removed} of {on_table}"
        );
        let pipe_kept = out_cloud(&out, "cloud").len();
        assert!(pipe_kept as f64 > 0.9 * (c.len() - on_table) as f64);
        // a lone rough pipe: the widened band's best strip is still not flat
        let pipe: Vec<u32> = (0..c.len() as u32)
            .filter(|&i| label[i as usize] == 1.0)
            .collect();
        let (out, ctx) = run_stage("RansacPlane", scaled, c.select(&pipe)).unwrap();
        assert!(
            out_cloud(&out, "removed").is_empty(),
            "a strip of the pipe was removed"
        );
        assert!(ctx.log().warnings.iter().any(|w| w.contains("not flat")));
    }

    #[test]
    fn flatness_test_keeps_a_lone_cylinder_and_passes_a_real_table() {
        // No table: the best "plane" through a bare cylinder (r = 30) is a strip of it, with
        // inliers spread through the band (RMSE near distance/√3 = 0.58 mm).
        let c = table_and_cylinder();
        let label = c.scalar("label").unwrap().to_vec();
        let pipe: Vec<u32> = (0..c.len() as u32)
            .filter(|&i| label[i as usize] == 1.0)
            .collect();
        let pipe = c.select(&pipe);
        let (out, ctx) = run_stage(
            "RansacPlane",
            json!({"distance": 1.0, "seed": 3, "max_rmse": 0.3}),
            pipe.clone(),
        )
        .unwrap();
        assert_eq!(out_cloud(&out, "cloud").len(), pipe.len());
        assert!(out_cloud(&out, "removed").is_empty());
        assert!(ctx.log().metrics.get("plane_rmse").unwrap() > 0.3);
        assert!(
            ctx.log().warnings.iter().any(|w| w.contains("not flat")),
            "{:?}",
            ctx.log().warnings
        );
        // without the test the strip goes
        let (out, _) = run_stage(
            "RansacPlane",
            json!({"distance": 1.0, "seed": 3}),
            pipe.clone(),
        )
        .unwrap();
        assert!(!out_cloud(&out, "removed").is_empty());
        // "keep" refuses to call the strip a plane
        let e = run_stage(
            "RansacPlane",
            json!({"distance": 1.0, "seed": 3, "max_rmse": 0.3, "mode": "keep"}),
            pipe,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("not flat"), "{e}");
        // the real table (σ = 0.05 mm) passes the same test and is removed
        let (out, _) = run_stage(
            "RansacPlane",
            json!({"distance": 1.0, "seed": 3, "max_rmse": 0.3}),
            c.clone(),
        )
        .unwrap();
        assert!(
            out_cloud(&out, "cloud")
                .scalar("label")
                .unwrap()
                .iter()
                .all(|&l| l == 1.0)
        );
        assert!(run_stage("RansacPlane", json!({"max_rmse": -1.0}), c).is_err());
    }

    #[test]
    fn normal_hint_rejects_a_bigger_wall() {
        // A wall (x = 0) with more points than the floor (z = 0): the hint picks the floor.
        let mut rng = SplitMix64(4);
        let mut pts = Vec::new();
        for _ in 0..6000 {
            pts.push(Point3::new(
                0.0,
                rng.range(0.0, 100.0) as f32,
                rng.range(1.0, 100.0) as f32,
            ));
        }
        for _ in 0..3000 {
            pts.push(Point3::new(
                rng.range(1.0, 100.0) as f32,
                rng.range(0.0, 100.0) as f32,
                0.0,
            ));
        }
        let c = cloud(pts);
        let free = ransac_plane(&c, &params(0.1, 1)).unwrap();
        assert!(free.normal.x.abs() > 0.999);
        let mut p = params(0.1, 1);
        p.hint = Some((Vector3::z_axis(), 10f64.to_radians().cos()));
        let hinted = ransac_plane(&c, &p).unwrap();
        assert!(hinted.normal.z > 0.999 && hinted.inliers.len() == 3000);
    }

    #[test]
    fn degenerate_input_and_bad_parameters_are_errors() {
        let line = cloud((0..50).map(|i| Point3::new(i as f32, 0.0, 0.0)).collect());
        let err = ransac_plane(&line, &params(0.1, 0)).unwrap_err();
        assert!(err.to_string().contains("collinear"), "{err}");
        let two = cloud(vec![Point3::origin(), Point3::new(1.0, 0.0, 0.0)]);
        assert!(ransac_plane(&two, &params(0.1, 0)).is_err());
        let flat = cloud(
            (0..100)
                .map(|i| Point3::new((i % 10) as f32, (i / 10) as f32, 0.0))
                .collect(),
        );
        let err = run_stage("RansacPlane", json!({}), flat).unwrap_err();
        assert!(err.to_string().contains("nothing is left"), "{err}");
        for (k, v) in [
            ("distance", json!(0.0)),
            ("max_iterations", json!(0)),
            ("probability", json!(1.0)),
            ("mode", json!("segment")),
            ("normal_hint", json!([0.0, 1.0])),
            ("normal_hint", json!([0.0, 0.0, 0.0])),
        ] {
            let e = param_error("RansacPlane", json!({ k: v }));
            assert!(e.contains(&format!("`{k}`")), "{k}: {e}");
        }
        let e = param_error(
            "RansacPlane",
            json!({"normal_hint": [0, 0, 1], "max_angle_deg": 0}),
        );
        assert!(e.contains("`max_angle_deg`"), "{e}");
        let err = run_stage("RansacPlane", json!({}), cloud(vec![])).unwrap_err();
        assert!(err.to_string().contains("input `cloud`"), "{err}");
    }

    #[test]
    fn adaptive_bound_follows_pcl() {
        // w = 0.5, p = 0.99: log(0.01) / log(1 - 0.125) = 34.4875.
        assert!((iterations_needed(50, 100, 0.99) - 34.4875).abs() < 1e-3);
        assert_eq!(iterations_needed(100, 100, 0.99), 0.0);
    }
}
