//! `BetaDetector`: the paper's seam-feature detector (Fang et al. 2024, §3.2, eqs. 1–4;
//! METHOD.md §4).
//!
//! For every point p_i with (unoriented) normal n_i and its neighbours p_j within R_s:
//!
//! - eq. (1): θ_ij = arccos |n_i · n_j| ∈ [0, π/2] (unoriented normals, so the absolute value);
//! - eq. (2): d_ij = |p_i − p_j|;
//! - eq. (3): β_i = Σ_j w(d_ij) θ_ij² / n, n the number of neighbours (p_i itself excluded),
//!   with the distance kernel the paper leaves open: Gaussian w = exp(−d²/(2σ²)), σ = R_s/2
//!   (default: smooth, and a neighbour at the sphere's edge still counts 0.135), or linear
//!   w = 1 − d/R_s (the tent kernel; 0 at the edge);
//! - edge points: fewer than `min_neighbors` neighbours. The paper's n < 4 is for its density;
//!   the default (0 = auto) is max(4, ⌈0.2 × median neighbour count⌉), so a point with a fifth
//!   of a typical neighbourhood (a scan border, an isolated blob) is an edge point at any
//!   density. Edge points get β = 0 and `clusters` = 0 and join neither set;
//! - β_i ≥ T puts p_i in the candidate set PE. T is fixed, a quantile, or (default) automatic:
//!   20 × the median β, floored at 0.01 rad² (see the `auto_threshold` parameter for why not
//!   Otsu, and [`super::threshold`]);
//! - eq. (4): the normals of p_i's neighbourhood are clustered ([`super::cluster`]); W(p_i) = 1
//!   iff at least two clusters hold `min_cluster_fraction` of the neighbourhood or more.
//!   PW = {p ∈ PE : W(p) = 1} is the seam feature band.
//!
//! Speed: one kd-tree (the cloud's own), one radius query per point that accumulates β and
//! gathers the neighbour normals in a per-task buffer (rayon `map_init`), so a point costs one
//! tree walk, one `acos` per neighbour and a few dot products per neighbour for clustering.

use nalgebra::Vector3;
use rayon::prelude::*;
use seamflow_core::PointCloud;
use seamflow_core::stage::{Inputs, Outputs, PortSpec, Stage, StageContext, StageError};
use seamflow_core::stage_params;

use super::cluster::{ClusterScratch, count_clusters};
use crate::detectors::common::{
    BandSettings, finish_counted, finite_input, output_ports, outputs, stage_error, validate_common,
};
pub use crate::detectors::common::{
    DetectError as BetaError, Detection as BetaResult, MEDIAN_FACTOR, Threshold,
};

/// The distance weight of eq. (3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Kernel {
    /// w = exp(−d²/(2σ²)), σ = R_s/2.
    Gaussian,
    /// w = 1 − d/R_s.
    Linear,
}

/// Everything [`detect`] needs.
#[derive(Debug, Clone, PartialEq)]
pub struct BetaSettings {
    /// R_s (mm).
    pub radius: f64,
    pub kernel: Kernel,
    /// Edge-point rule; `None` = max(4, ⌈0.2 × median neighbour count⌉).
    pub min_neighbors: Option<usize>,
    pub threshold: Threshold,
    /// Largest angle between a normal and its cluster's mean (radians).
    pub cluster_angle: f64,
    /// Clusters smaller than this share of the neighbourhood are ignored.
    pub min_cluster_fraction: f64,
}

impl Default for BetaSettings {
    fn default() -> Self {
        let d = BetaDetector::default();
        d.settings()
    }
}

/// Run eqs. (1)–(4) on `cloud` (which must have normals; non-finite normals make their point
/// an edge point).
pub fn detect(cloud: &PointCloud, s: &BetaSettings) -> Result<BetaResult, BetaError> {
    let normals = cloud.normals().ok_or(BetaError::NoNormals)?;
    let points = cloud.points();
    let index = cloud.kdtree();
    let r = s.radius as f32;
    let inv_two_sigma2 = {
        let sigma = 0.5 * r;
        1.0 / (2.0 * sigma * sigma)
    };
    let kernel = s.kernel;
    let cos_tol = s.cluster_angle.cos() as f32;
    let frac = s.min_cluster_fraction;

    struct Scratch {
        normals: Vec<Vector3<f32>>,
        clusters: ClusterScratch,
    }
    let rows: Vec<(f32, u32, u32)> = (0..points.len())
        .into_par_iter()
        .map_init(
            || Scratch {
                normals: Vec::with_capacity(64),
                clusters: ClusterScratch::default(),
            },
            |sc, i| {
                let ni = normals[i];
                if !ni.iter().all(|v| v.is_finite()) {
                    return (0.0, 0, 0);
                }
                sc.normals.clear();
                let mut sum = 0.0f32;
                let mut n = 0u32;
                index.visit_within(&points[i], r, |j, _, d2| {
                    let j = j as usize;
                    let nj = normals[j];
                    if !nj.iter().all(|v| v.is_finite()) {
                        return;
                    }
                    sc.normals.push(nj);
                    if j == i {
                        return;
                    }
                    let c = ni.dot(&nj).abs().min(1.0);
                    let theta = c.acos();
                    let w = match kernel {
                        Kernel::Gaussian => (-d2 * inv_two_sigma2).exp(),
                        Kernel::Linear => (1.0 - d2.sqrt() / r).max(0.0),
                    };
                    sum += w * theta * theta;
                    n += 1;
                });
                let beta = if n > 0 { sum / n as f32 } else { 0.0 };
                let min_size = (frac * sc.normals.len() as f64).ceil() as u32;
                let k = count_clusters(&sc.normals, &ni, cos_tol, min_size, &mut sc.clusters);
                (beta, k, n)
            },
        )
        .collect();

    let beta: Vec<f32> = rows.iter().map(|r| r.0).collect();
    let clusters: Vec<u32> = rows.iter().map(|r| r.1).collect();
    let neighbors: Vec<u32> = rows.iter().map(|r| r.2).collect();
    let band = BandSettings {
        radius: s.radius,
        min_neighbors: s.min_neighbors,
        threshold: s.threshold,
        clusters: None,
    };
    finish_counted(cloud, beta, neighbors, clusters, &band)
}

const KERNELS: [&str; 2] = ["gaussian", "linear"];

stage_params! {
    /// The paper's seam detector (Fang et al. 2024 §3.2, eqs. 1–4): β_i = Σ w(d_ij) θ_ij² / n
    /// over the neighbours within `radius` (θ from unoriented normals), candidates PE = {β ≥ T},
    /// feature band PW = candidates whose neighbourhood normals form ≥ 2 clusters. Writes the
    /// scalars `beta` (rad²) and `clusters` (0 = edge point).
    pub struct BetaDetector {
        /// Neighbourhood radius R_s of eqs. (1)–(4). About 2–3 voxel leaves; larger widens the
        /// band and lets it see shallower seams, smaller keeps it off curved surfaces.
        radius: f64 = 2.5, unit "mm" range > 0.0,
        /// Distance weight of eq. (3): "gaussian" (σ = R_s/2) or "linear" (1 − d/R_s).
        kernel: String = "gaussian", unit "",
        /// Edge points have fewer neighbours than this (the point itself excluded) and are
        /// excluded; 0 = auto, max(4, ⌈0.2 × median neighbour count⌉) (the paper's 4, scaled
        /// with density).
        min_neighbors: usize = 0, unit "",
        /// A fixed T on β (overrides the automatic rule).
        threshold: Option<f64> = None, unit "rad²" range >= 0.0,
        /// T as a quantile of β over the non-edge points, in (0, 1) (e.g. 0.97; overrides the
        /// automatic rule).
        threshold_quantile: Option<f64> = None, unit "" range > 0.0 and < 1.0,
        /// The rule when neither `threshold` nor `threshold_quantile` is set: "median"
        /// (T = 20 × median β, which follows the scan's noise level) or "otsu" (Otsu's split of
        /// log β; the seam band is only a few percent of a scan, and Otsu then tends to split
        /// the smooth surfaces' own distribution, so this is not the default). Both are
        /// floored at `min_threshold`.
        auto_threshold: String = "median", unit "",
        /// Lower bound on an automatic T. 0.01 rad² is a weighted RMS normal deviation of
        /// 5.7°: well above a smooth scanned surface, well below a seam (dihedral ≥ 20°).
        min_threshold: f64 = 0.01, unit "rad²" range >= 0.0,
        /// Normals within this angle of a cluster's mean belong to it (eq. 4). Must exceed the
        /// normals' spread on one smooth surface (≈ R_s / pipe radius + noise) and stay below
        /// the shallowest seam dihedral to be detected.
        cluster_angle: f64 = 15.0, unit "deg" range > 0.0 and < 90.0,
        /// Clusters smaller than this share of the neighbourhood are ignored (eq. 4); under
        /// 0.5, so that two clusters fit.
        min_cluster_fraction: f64 = 0.1, unit "" range > 0.0 and < 0.5,
    }
}

impl BetaDetector {
    /// The library settings these parameters describe (call after `validate`).
    pub fn settings(&self) -> BetaSettings {
        BetaSettings {
            radius: self.radius,
            kernel: if self.kernel == "linear" {
                Kernel::Linear
            } else {
                Kernel::Gaussian
            },
            min_neighbors: (self.min_neighbors > 0).then_some(self.min_neighbors),
            threshold: match (self.threshold, self.threshold_quantile) {
                (Some(t), _) => Threshold::Fixed(t),
                (None, Some(q)) => Threshold::Quantile(q),
                (None, None) if self.auto_threshold == "otsu" => Threshold::Otsu {
                    floor: self.min_threshold,
                },
                (None, None) => Threshold::Median {
                    floor: self.min_threshold,
                },
            },
            cluster_angle: self.cluster_angle.to_radians(),
            min_cluster_fraction: self.min_cluster_fraction,
        }
    }
}

impl Stage for BetaDetector {
    fn inputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::cloud(
            "cloud",
            "points with normals (unoriented is fine), e.g. from PcaNormals",
        )]
    }
    fn outputs(&self) -> Vec<PortSpec> {
        output_ports("beta", "rad²")
    }
    fn validate(&self) -> Result<(), String> {
        // Beyond the declared ranges: one threshold rule at most, and the string choices.
        validate_common(self.threshold, self.threshold_quantile)?;
        if !KERNELS.contains(&self.kernel.as_str()) {
            return Err(format!(
                "`kernel` must be \"gaussian\" or \"linear\", got \"{}\"",
                self.kernel
            ));
        }
        if !["median", "otsu"].contains(&self.auto_threshold.as_str()) {
            return Err(format!(
                "`auto_threshold` must be \"median\" or \"otsu\", got \"{}\"",
                self.auto_threshold
            ));
        }
        Ok(())
    }
    fn run(&self, inputs: &Inputs, ctx: &mut StageContext) -> Result<Outputs, StageError> {
        let cloud = finite_input(inputs.nonempty_cloud("cloud")?, ctx)?;
        let r = detect(&cloud, &self.settings()).map_err(stage_error)?;
        outputs(cloud, r, "beta", "rad²", self.radius, &[], ctx)
    }
}
