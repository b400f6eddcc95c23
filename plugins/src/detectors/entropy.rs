//! `EntropyDetector`: the Shannon entropy of the neighbour-normal angles (after Lu et al. 2022,
//! DDCLS; METHOD.md §9). The paper is not at hand, so this is the definition implemented:
//!
//! For every point p_i with (unoriented) normal n_i and its n neighbours p_j within `radius`
//! (p_i itself excluded; neighbours with a non-finite normal skipped):
//!
//! - θ_ij = arccos |n_i · n_j| ∈ [0°, 90°] (as BetaDetector's eq. 1: unoriented normals);
//! - the angles are counted into `bins` equal bins over [0°, 90°] (bin k holds
//!   [k·90°/bins, (k+1)·90°/bins); 90° itself falls in the last bin), c_k the counts;
//! - p_k = c_k / n and H_i = −Σ_k p_k log₂ p_k, in bits (0 log 0 = 0), so H ∈ [0, log₂ bins].
//!
//! On one smooth surface every θ is below the bin width as long as the width exceeds the
//! normals' spread over the neighbourhood (≈ radius / pipe radius + noise), so H ≈ 0; a point
//! with a share f of its neighbours on the other side of a seam has H ≥ h(f) = −f log₂ f −
//! (1 − f) log₂(1 − f) (more where the blended normals near the corner spread over the bins
//! between), up to 1 bit and beyond on the seam line itself. High entropy marks the band.
//!
//! Threshold: by default the robust z-score rule of [`super::common::Threshold::RobustZ`],
//! T = max(h(0.1) = 0.469 bits, median H + 5 × 1.4826 × MAD H): the floor is the entropy of a
//! neighbourhood with a tenth of its points across a seam (the cluster test's share); the
//! median/MAD term raises T where noise or a small pipe radius spreads the smooth surfaces'
//! angles over two bins. Then the same ≥ 2-cluster test as BetaDetector (eq. 4), which removes
//! the points where noise alone gave a high H.

use nalgebra::Vector3;
use rayon::prelude::*;
use seamflow_core::PointCloud;
use seamflow_core::stage::{Inputs, Outputs, PortSpec, Stage, StageContext, StageError};
use seamflow_core::stage_params;

use super::common::{
    BandSettings, DetectError, Detection, band_params, finish, finite, finite_input, output_ports,
    outputs, stage_error,
};

/// Everything [`entropy`] needs.
#[derive(Debug, Clone, PartialEq)]
pub struct EntropySettings {
    pub band: BandSettings,
    /// Histogram bins over [0°, 90°].
    pub bins: usize,
}

impl Default for EntropySettings {
    fn default() -> Self {
        EntropyDetector::default().settings()
    }
}

/// The binary entropy h(f) in bits.
pub fn binary_entropy(f: f64) -> f64 {
    let h = |p: f64| if p > 0.0 { -p * p.log2() } else { 0.0 };
    h(f) + h(1.0 - f)
}

/// H_i (bits) of every point and its neighbour count, then the sets (see the module doc).
pub fn entropy(cloud: &PointCloud, s: &EntropySettings) -> Result<Detection, DetectError> {
    let normals = cloud.normals().ok_or(DetectError::NoNormals)?;
    let points = cloud.points();
    let index = cloud.kdtree();
    let r = s.band.radius as f32;
    let bins = s.bins.max(1);
    let scale = bins as f32 / std::f32::consts::FRAC_PI_2;
    let (score, neighbors): (Vec<f32>, Vec<u32>) = (0..points.len())
        .into_par_iter()
        .map_init(
            || vec![0u32; bins],
            |hist, i| {
                let ni: Vector3<f32> = normals[i];
                if !finite(&ni) {
                    return (f32::NAN, 0);
                }
                hist.iter_mut().for_each(|c| *c = 0);
                let mut n = 0u32;
                index.visit_within(&points[i], r, |j, _, _| {
                    let j = j as usize;
                    let nj = normals[j];
                    if j == i || !finite(&nj) {
                        return;
                    }
                    let theta = ni.dot(&nj).abs().min(1.0).acos();
                    let b = ((theta * scale) as usize).min(bins - 1);
                    hist[b] += 1;
                    n += 1;
                });
                (shannon_bits(hist, n), n)
            },
        )
        .unzip();
    finish(cloud, score, neighbors, &s.band)
}

/// −Σ p log₂ p of the histogram `counts` with total `n` (0 for n = 0).
pub fn shannon_bits(counts: &[u32], n: u32) -> f32 {
    if n == 0 {
        return 0.0;
    }
    let n = f64::from(n);
    // −Σ p log₂ p term by term: one occupied bin gives exactly 0
    let h: f64 = counts
        .iter()
        .filter(|&&c| c > 0)
        .map(|&c| {
            let p = f64::from(c) / n;
            -p * p.log2()
        })
        .sum();
    h.max(0.0) as f32
}

stage_params! {
    /// Shannon entropy of the neighbour-normal angles (after Lu et al. 2022):
    /// H_i = −Σ p_k log₂ p_k over `bins` bins of θ_ij = arccos|n_i·n_j| ∈ [0°, 90°] within
    /// `radius`; candidates H ≥ T, band = candidates with ≥ 2 normal clusters (eq. 4). Writes
    /// the scalars `entropy` (bits) and `clusters`.
    pub struct EntropyDetector {
        /// Neighbourhood radius of the histogram, the edge rule and the cluster test.
        radius: f64 = 2.5, unit "mm" range > 0.0,
        /// Bins over [0°, 90°]. The bin width (90°/bins) must exceed the normals' spread on one
        /// smooth surface (≈ radius / smallest pipe radius, in radians, plus noise) and stay
        /// below the shallowest seam dihedral to detect. 9 bins = 10° each.
        bins: usize = 9, unit "" range in 2..=90,
        /// Edge points have fewer neighbours than this (self excluded); 0 = auto,
        /// max(4, ⌈0.2 × median neighbour count⌉).
        min_neighbors: usize = 0, unit "",
        /// A fixed T (overrides the automatic rule).
        threshold: Option<f64> = None, unit "bits" range >= 0.0,
        /// T as a quantile of H over the non-edge points, in (0, 1).
        threshold_quantile: Option<f64> = None, unit "" range > 0.0 and < 1.0,
        /// The automatic rule: T = max(`min_threshold`, median + robust_k × 1.4826 × MAD).
        robust_k: f64 = 5.0, unit "" range > 0.0,
        /// Floor of the automatic T; the default is h(0.1), the entropy of a neighbourhood with
        /// a tenth of its points on the other surface.
        min_threshold: f64 = 0.469, unit "bits" range >= 0.0,
        /// The ≥ 2-normal-cluster test on the candidates (BetaDetector's eq. 4).
        cluster_test: bool = true, unit "",
        /// Normals within this angle of a cluster's mean belong to it (eq. 4).
        cluster_angle: f64 = 15.0, unit "deg" range > 0.0 and < 90.0,
        /// Clusters smaller than this share of the neighbourhood are ignored (eq. 4); under
        /// 0.5, so that two clusters fit.
        min_cluster_fraction: f64 = 0.1, unit "" range > 0.0 and < 0.5,
    }
}

band_params!(EntropyDetector);

impl EntropyDetector {
    /// The library settings these parameters describe (call after `validate`).
    pub fn settings(&self) -> EntropySettings {
        EntropySettings {
            band: self.band_settings(),
            bins: self.bins,
        }
    }
}

impl Stage for EntropyDetector {
    fn inputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::cloud(
            "cloud",
            "points with normals (unoriented is fine), e.g. from PcaNormals",
        )]
    }
    fn outputs(&self) -> Vec<PortSpec> {
        output_ports("entropy", "bits")
    }
    fn validate(&self) -> Result<(), String> {
        self.validate_band()
    }
    fn run(&self, inputs: &Inputs, ctx: &mut StageContext) -> Result<Outputs, StageError> {
        let cloud = finite_input(inputs.nonempty_cloud("cloud")?, ctx)?;
        let d = entropy(&cloud, &self.settings()).map_err(stage_error)?;
        outputs(cloud, d, "entropy", "bits", self.radius, &[], ctx)
    }
}
