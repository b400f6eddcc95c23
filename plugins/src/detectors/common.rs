//! What every seam-feature detector (`BetaDetector` and the alternates) shares: from one score
//! per point to the two point sets (candidates PE, band PW), and from those to the stage's four
//! output ports.
//!
//! 1. Edge points: fewer than `min_neighbors` neighbours within the radius (the point itself
//!    excluded), or a non-finite normal. The default (`None`) is BetaDetector's rule,
//!    max(4, ⌈0.2 × median neighbour count⌉): a fifth of a typical neighbourhood at any density.
//!    Edge points get score 0 and join neither set.
//! 2. Candidates: score ≥ T over the non-edge points, T by [`Threshold`].
//! 3. Band: the candidates whose neighbourhood normals form at least two clusters
//!    ([`crate::beta::cluster`], the paper's eq. 4), when the cluster test is on; otherwise the
//!    candidates themselves. Only candidates are clustered (one more radius query each), so
//!    the scalar `clusters` is 0 on every point that is not a candidate. `BetaDetector` counts
//!    them at every point within its β query instead ([`finish_counted`]).

use std::sync::Arc;

use nalgebra::Vector3;
use rayon::prelude::*;
use seamflow_core::PointCloud;
use seamflow_core::stage::{Outputs, PortSpec, StageContext, StageError};
use seamflow_core::value::{Metrics, PortType, Value};

use crate::beta::cluster::{ClusterScratch, count_clusters};
use crate::beta::threshold::{otsu_log, quantile};

/// MAD → standard deviation of a normal distribution (1 / Φ⁻¹(3/4)).
pub const MAD_TO_SIGMA: f64 = 1.482_602_218_505_602;

/// The `Median` rule's multiple of the median score: a smooth surface's β is the weighted
/// variance of its normals' noise and curvature, which the median measures (the seam band is a
/// few percent of the points); the band's β is one to two orders of magnitude above it.
pub const MEDIAN_FACTOR: f64 = 20.0;

/// How T is chosen from the non-edge scores.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Threshold {
    /// T as given (in the score's unit).
    Fixed(f64),
    /// T = this quantile of the scores (nearest rank).
    Quantile(f64),
    /// T = max(`floor`, median + `k` × 1.4826 × MAD): a robust z-score. The seam band is a few
    /// percent of a scan, so the median and the MAD describe the smooth surfaces alone (their
    /// noise and curvature); a point `k` robust standard deviations above them is unlike the
    /// surface. The floor keeps T meaningful on noise-free clouds, where MAD → 0.
    RobustZ { k: f64, floor: f64 },
    /// T = Otsu's split of log₁₀ of the scores, but at least `floor` (BetaDetector's "otsu").
    Otsu { floor: f64 },
    /// T = [`MEDIAN_FACTOR`] × the median score, but at least `floor` (BetaDetector's default).
    Median { floor: f64 },
}

impl Threshold {
    /// The threshold from stage parameters: a fixed value wins, then a quantile, then the
    /// robust rule.
    pub fn from_params(fixed: Option<f64>, q: Option<f64>, k: f64, floor: f64) -> Self {
        match (fixed, q) {
            (Some(t), _) => Threshold::Fixed(t),
            (None, Some(q)) => Threshold::Quantile(q),
            (None, None) => Threshold::RobustZ { k, floor },
        }
    }

    /// T over `scores` (non-finite values ignored); +∞ when there are none.
    pub fn resolve(&self, scores: &[f32]) -> f64 {
        match *self {
            Threshold::Fixed(t) => t,
            Threshold::Quantile(q) => quantile(scores, q).map(f64::from).unwrap_or(f64::INFINITY),
            Threshold::RobustZ { k, floor } => match median_mad(scores) {
                Some((med, mad)) => (med + k * MAD_TO_SIGMA * mad).max(floor),
                None => f64::INFINITY,
            },
            Threshold::Otsu { floor } => {
                otsu_log(scores).map(f64::from).unwrap_or(floor).max(floor)
            }
            Threshold::Median { floor } => quantile(scores, 0.5)
                .map(|m| MEDIAN_FACTOR * f64::from(m))
                .unwrap_or(floor)
                .max(floor),
        }
    }
}

/// Median and median absolute deviation of the finite `values`.
pub fn median_mad(values: &[f32]) -> Option<(f64, f64)> {
    let med = f64::from(quantile(values, 0.5)?);
    let dev: Vec<f32> = values
        .iter()
        .filter(|v| v.is_finite())
        .map(|&v| (f64::from(v) - med).abs() as f32)
        .collect();
    Some((med, f64::from(quantile(&dev, 0.5)?)))
}

/// The normal-cluster test of eq. (4), as in `BetaDetector`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClusterTest {
    /// Largest angle between a normal and its cluster's mean (radians).
    pub angle: f64,
    /// Clusters smaller than this share of the neighbourhood are ignored.
    pub min_fraction: f64,
}

/// Settings every alternate detector has.
#[derive(Debug, Clone, PartialEq)]
pub struct BandSettings {
    /// Neighbourhood radius (mm) of the edge rule and the cluster test.
    pub radius: f64,
    /// Edge-point rule; `None` = max(4, ⌈0.2 × median neighbour count⌉).
    pub min_neighbors: Option<usize>,
    pub threshold: Threshold,
    /// `None`: the band is the candidates.
    pub clusters: Option<ClusterTest>,
}

/// Scores and the two point sets.
#[derive(Debug, Clone, Default)]
pub struct Detection {
    /// The detector's score per point; 0 for edge points.
    pub score: Vec<f32>,
    /// Normal clusters around each candidate; 0 elsewhere (and everywhere without the test).
    pub clusters: Vec<u32>,
    /// Neighbours within the radius, the point itself excluded.
    pub neighbors: Vec<u32>,
    /// The edge-point limit used and the median neighbour count.
    pub min_neighbors: usize,
    pub median_neighbors: u32,
    /// T used.
    pub threshold: f64,
    pub edge_points: usize,
    /// PE: non-edge indices with score ≥ T, ascending.
    pub candidates: Vec<u32>,
    /// PW, ascending.
    pub band: Vec<u32>,
}

/// Why a detector cannot run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DetectError {
    #[error("the cloud has no normals: run PcaNormals (or another normal estimator) first")]
    NoNormals,
    #[error(
        "`radius` = {radius} mm is too small: every point is an edge point (the most neighbours \
         any point has is {max}, fewer than {need}); increase `radius` or lower `min_neighbors`"
    )]
    AllEdge { radius: f64, max: u32, need: usize },
}

/// True when all three components are finite.
#[inline]
pub fn finite(n: &Vector3<f32>) -> bool {
    n.iter().all(|v| v.is_finite())
}

/// Neighbours of every point within `radius` (the point itself excluded).
pub fn neighbour_counts(cloud: &PointCloud, radius: f64) -> Vec<u32> {
    let index = cloud.kdtree();
    let r = radius as f32;
    cloud
        .points()
        .par_iter()
        .map(|p| index.count_within(p, r).saturating_sub(1) as u32)
        .collect()
}

/// From per-point `score` and `neighbors` (within `s.radius`, self excluded) to the sets.
/// Points with a non-finite normal or score are edge points.
pub fn finish(
    cloud: &PointCloud,
    score: Vec<f32>,
    neighbors: Vec<u32>,
    s: &BandSettings,
) -> Result<Detection, DetectError> {
    finish_with(cloud, score, neighbors, None, s)
}

/// As [`finish`], with the normal clusters already counted around every point (BetaDetector
/// counts them in the same radius query as β): `s.clusters` is not used, and the counts of
/// edge points become 0.
pub fn finish_counted(
    cloud: &PointCloud,
    score: Vec<f32>,
    neighbors: Vec<u32>,
    clusters: Vec<u32>,
    s: &BandSettings,
) -> Result<Detection, DetectError> {
    finish_with(cloud, score, neighbors, Some(clusters), s)
}

fn finish_with(
    cloud: &PointCloud,
    mut score: Vec<f32>,
    neighbors: Vec<u32>,
    counted: Option<Vec<u32>>,
    s: &BandSettings,
) -> Result<Detection, DetectError> {
    let normals = cloud.normals().ok_or(DetectError::NoNormals)?;
    let n = cloud.len();
    let median_neighbors = quantile(
        &neighbors.iter().map(|&c| c as f32).collect::<Vec<_>>(),
        0.5,
    )
    .unwrap_or(0.0) as u32;
    let min_neighbors = s
        .min_neighbors
        .unwrap_or_else(|| 4usize.max((0.2 * f64::from(median_neighbors)).ceil() as usize));
    let edge: Vec<bool> = (0..n)
        .map(|i| {
            (neighbors[i] as usize) < min_neighbors || !finite(&normals[i]) || !score[i].is_finite()
        })
        .collect();
    let edge_points = edge.iter().filter(|&&e| e).count();
    if edge_points == n {
        return Err(DetectError::AllEdge {
            radius: s.radius,
            max: neighbors.iter().copied().max().unwrap_or(0),
            need: min_neighbors,
        });
    }
    for (v, &e) in score.iter_mut().zip(&edge) {
        if e {
            *v = 0.0;
        }
    }
    let inner: Vec<f32> = (0..n).filter(|&i| !edge[i]).map(|i| score[i]).collect();
    let threshold = s.threshold.resolve(&inner);
    let candidates: Vec<u32> = (0..n as u32)
        .filter(|&i| !edge[i as usize] && f64::from(score[i as usize]) >= threshold)
        .collect();
    // `None`: no cluster test, the band is the candidates
    let counts: Option<Vec<u32>> = match (counted, s.clusters) {
        (Some(mut counts), _) => {
            for (c, &e) in counts.iter_mut().zip(&edge) {
                if e {
                    *c = 0;
                }
            }
            Some(counts)
        }
        (None, Some(ct)) => {
            let mut counts = vec![0u32; n];
            for (&i, c) in candidates
                .iter()
                .zip(cluster_counts(cloud, &candidates, s.radius, ct))
            {
                counts[i as usize] = c;
            }
            Some(counts)
        }
        (None, None) => None,
    };
    let band = match &counts {
        Some(c) => candidates
            .iter()
            .copied()
            .filter(|&i| c[i as usize] >= 2)
            .collect(),
        None => candidates.clone(),
    };
    let clusters = counts.unwrap_or_else(|| vec![0u32; n]);
    Ok(Detection {
        score,
        clusters,
        neighbors,
        min_neighbors,
        median_neighbors,
        threshold,
        edge_points,
        candidates,
        band,
    })
}

/// Normal clusters (eq. 4) in the `radius` neighbourhood of each point of `subset`.
pub fn cluster_counts(
    cloud: &PointCloud,
    subset: &[u32],
    radius: f64,
    ct: ClusterTest,
) -> Vec<u32> {
    let Some(normals) = cloud.normals() else {
        return vec![0; subset.len()];
    };
    let points = cloud.points();
    let index = cloud.kdtree();
    let r = radius as f32;
    let cos_tol = ct.angle.cos() as f32;
    subset
        .par_iter()
        .map_init(
            || {
                (
                    Vec::<Vector3<f32>>::with_capacity(64),
                    ClusterScratch::default(),
                )
            },
            |(buf, sc), &i| {
                let i = i as usize;
                buf.clear();
                index.visit_within(&points[i], r, |j, _, _| {
                    let nj = normals[j as usize];
                    if finite(&nj) {
                        buf.push(nj);
                    }
                });
                let min_size = (ct.min_fraction * buf.len() as f64).ceil() as u32;
                count_clusters(buf, &normals[i], cos_tol, min_size, sc)
            },
        )
        .collect()
}

/// The four output ports every detector has (BetaDetector's).
pub fn output_ports(score: &str, unit: &str) -> Vec<PortSpec> {
    vec![
        PortSpec::cloud(
            "cloud",
            &format!("all points, with scalars `{score}` ({unit}) and `clusters`"),
        ),
        PortSpec::cloud("candidates", "PE: points with score ≥ T"),
        PortSpec::cloud(
            "band",
            "PW: candidates with ≥ 2 normal clusters (or all candidates without the cluster \
             test), the seam feature band",
        ),
        PortSpec::new(
            "metrics",
            PortType::Metrics,
            "threshold, edge-point limit and the sizes of PE and PW",
        ),
    ]
}

/// The cloud a detector works on: non-finite points dropped (and counted), never empty.
pub fn finite_input(input: &PointCloud, ctx: &mut StageContext) -> Result<PointCloud, StageError> {
    let (cloud, dropped) = input.drop_non_finite();
    if dropped > 0 {
        ctx.count("non_finite_dropped", dropped as u64);
        ctx.warn(format!(
            "dropped {dropped} points with a NaN or infinite coordinate"
        ));
    }
    if cloud.is_empty() {
        return Err(StageError::Input {
            port: "cloud".into(),
            msg: "every point has a non-finite coordinate".into(),
        });
    }
    if cloud.normals().is_none() {
        return Err(StageError::Input {
            port: "cloud".into(),
            msg: DetectError::NoNormals.to_string(),
        });
    }
    Ok(cloud)
}

/// A [`DetectError`] as a stage error (missing normals are the input's fault).
pub fn stage_error(e: DetectError) -> StageError {
    match e {
        DetectError::NoNormals => StageError::Input {
            port: "cloud".into(),
            msg: e.to_string(),
        },
        other => StageError::failed(other.to_string()),
    }
}

/// The stage outputs for `d` on `cloud`: the score as scalar `score_name` plus `clusters`;
/// metrics logged into `ctx` too. An empty band is an error that says why.
pub fn outputs(
    cloud: PointCloud,
    d: Detection,
    score_name: &str,
    unit: &str,
    radius: f64,
    extra: &[(&str, f64, &str)],
    ctx: &mut StageContext,
) -> Result<Outputs, StageError> {
    let mut m = Metrics::default();
    m.insert("threshold", d.threshold, unit);
    m.insert("min_neighbors", d.min_neighbors as f64, "");
    m.insert("median_neighbors", f64::from(d.median_neighbors), "");
    m.insert("edge_points", d.edge_points as f64, "points");
    m.insert("candidates", d.candidates.len() as f64, "points");
    m.insert("band", d.band.len() as f64, "points");
    for &(k, v, u) in extra {
        m.insert(k, v, u);
    }
    for (k, v) in &m.values {
        ctx.metric(k, v.value, &v.unit);
    }
    if d.band.is_empty() {
        return Err(StageError::failed(format!(
            "no seam feature band: {} of {} points have {score_name} ≥ T = {:.4} {unit}, and \
             none of them has two or more normal clusters within {radius} mm (a lone pipe, a \
             plane or noise? otherwise lower the threshold or `cluster_angle`)",
            d.candidates.len(),
            cloud.len(),
            d.threshold,
        )));
    }
    let all = cloud
        .with_scalar(score_name, d.score)?
        .with_scalar("clusters", d.clusters.iter().map(|&c| c as f32).collect())?;
    let pe = all.select(&d.candidates);
    let pw = all.select(&d.band);
    Ok(Outputs::new()
        .with("cloud", Value::Cloud(Arc::new(all)))
        .with("candidates", Value::Cloud(Arc::new(pe)))
        .with("band", Value::Cloud(Arc::new(pw)))
        .with("metrics", Value::Metrics(Arc::new(m))))
}

/// The one check of the parameters every detector (BetaDetector too) has that their declared
/// ranges cannot say, as it involves two parameters: at most one fixed threshold rule.
pub fn validate_common(
    threshold: Option<f64>,
    threshold_quantile: Option<f64>,
) -> Result<(), String> {
    if threshold.is_some() && threshold_quantile.is_some() {
        return Err("set at most one of `threshold` and `threshold_quantile`".into());
    }
    Ok(())
}

/// `band_settings()` and `validate_band()` for a band detector (entropy, FPFH, surface
/// variation): its parameters include, by the same names, `radius`, `min_neighbors`,
/// `threshold`, `threshold_quantile`, `robust_k`, `min_threshold`, `cluster_test`,
/// `cluster_angle` (deg) and `min_cluster_fraction`.
macro_rules! band_params {
    ($stage:ty) => {
        impl $stage {
            /// The shared settings these parameters describe (call after `validate`).
            fn band_settings(&self) -> $crate::detectors::common::BandSettings {
                use $crate::detectors::common::{BandSettings, ClusterTest, Threshold};
                BandSettings {
                    radius: self.radius,
                    min_neighbors: (self.min_neighbors > 0).then_some(self.min_neighbors),
                    threshold: Threshold::from_params(
                        self.threshold,
                        self.threshold_quantile,
                        self.robust_k,
                        self.min_threshold,
                    ),
                    clusters: self.cluster_test.then_some(ClusterTest {
                        angle: self.cluster_angle.to_radians(),
                        min_fraction: self.min_cluster_fraction,
                    }),
                }
            }

            /// The cross-parameter check of the shared parameters (the rest are ranges).
            fn validate_band(&self) -> Result<(), String> {
                $crate::detectors::common::validate_common(self.threshold, self.threshold_quantile)
            }
        }
    };
}
pub(crate) use band_params;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn robust_z_is_median_plus_k_sigma_and_floored() {
        // 1..=99: median 50, MAD 25
        let v: Vec<f32> = (1..=99).map(|i| i as f32).collect();
        assert_eq!(median_mad(&v), Some((50.0, 25.0)));
        let t = Threshold::RobustZ { k: 2.0, floor: 0.0 }.resolve(&v);
        assert!((t - (50.0 + 2.0 * MAD_TO_SIGMA * 25.0)).abs() < 1e-9);
        // constant scores: MAD = 0, the floor decides
        let t = Threshold::RobustZ { k: 5.0, floor: 0.3 }.resolve(&[0.1; 50]);
        assert!((t - 0.3).abs() < 1e-7);
        assert_eq!(
            Threshold::RobustZ { k: 5.0, floor: 0.3 }.resolve(&[]),
            f64::INFINITY
        );
        assert_eq!(
            Threshold::from_params(Some(1.0), Some(0.5), 3.0, 0.0),
            Threshold::Fixed(1.0)
        );
        assert_eq!(
            Threshold::from_params(None, Some(0.5), 3.0, 0.0),
            Threshold::Quantile(0.5)
        );
    }
}
