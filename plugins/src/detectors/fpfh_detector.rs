//! `FpfhDetector`: seam points are those whose FPFH (Rusu et al. 2009, computed as Open3D's,
//! [`super::fpfh`]) is unlike the surface's.
//!
//! The rule:
//!
//! 1. FPFH of every point over `radius` (and `max_nn` if set). FPFH depends on the normals'
//!    signs (flipping one normal of a pair moves f₀ by π and f₁'s sign), and PCA leaves them
//!    ±. `orient` chooses the remedy: "local" (default) computes FPFH with each neighbour's
//!    normal flipped to the query's side ([`super::fpfh::fpfh_counts`] with `local_signs`),
//!    the FPFH of a consistently oriented cloud without orienting it; "mst" orients the cloud
//!    first (Hoppe et al.'s minimum spanning tree) and computes Open3D's FPFH exactly; "none"
//!    takes the normals as given (already oriented upstream).
//! 2. Each histogram is made sign-free: its f₀ and f₂ blocks are averaged with their mirror
//!    images (b ↔ 10 − b, what flipping every normal does), so p's own sign does not matter.
//! 3. The surface's histogram m is the per-bin median over all points: the seam band is a few
//!    percent of a scan, so each bin's median is the smooth surfaces' value.
//! 4. The score of p is the total-variation distance between its histogram and m, block by
//!    block: D = (1/3) Σ_blocks ½ Σ_{b ∈ block} |ĥ_b − m̂_b|, where ĥ and m̂ are the 11-bin
//!    blocks (f₀, f₁, f₂) each scaled to sum 1. D ∈ [0, 1]: 0 = the surface's histogram,
//!    1 = no bin in common.
//! 5. Candidates D ≥ T (default T = max(0.25, median D + 5 × 1.4826 × MAD D); 0.25 = a quarter
//!    of each block's mass moved to bins the surface does not use), then the ≥ 2-normal-cluster
//!    test of BetaDetector (eq. 4) over `radius`.
//!
//! FPFH's reach is two radii (the neighbours' SPFHs see their own neighbourhoods), so its band
//! is wider than β's at equal radius; the cluster test trims it back to within about one
//! radius of the seam.

use rayon::prelude::*;
use seamflow_core::PointCloud;
use seamflow_core::stage::{Inputs, Outputs, PortSpec, Stage, StageContext, StageError};
use seamflow_core::stage_params;

use super::common::{
    BandSettings, DetectError, Detection, band_params, finish, finite_input, output_ports, outputs,
    stage_error,
};
use super::fpfh::{FPFH_BINS, FPFH_LEN, FpfhError, FpfhSearch, Histogram, fpfh_counts, mirrored};
use crate::beta::threshold::quantile;
use crate::normals::orient::minimum_spanning_tree;

/// Neighbours per point in the orientation graph of `orient = "mst"`.
pub const ORIENT_K: usize = 10;

/// Everything [`detect_fpfh`] needs.
#[derive(Debug, Clone, PartialEq)]
pub struct FpfhSettings {
    /// `band.radius` is the FPFH radius too.
    pub band: BandSettings,
    pub max_nn: Option<usize>,
    pub orient: Orient,
}

/// How [`detect_fpfh`] deals with the normals' signs (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Orient {
    /// Neighbours' normals flipped to the query's side inside FPFH.
    Local,
    /// Minimum-spanning-tree orientation, then Open3D's FPFH.
    Mst,
    /// The normals as given, Open3D's FPFH.
    AsGiven,
}

impl Default for FpfhSettings {
    fn default() -> Self {
        FpfhDetector::default().settings()
    }
}

/// `h` with its f₀ and f₂ blocks averaged with their mirror images: the same for a point and
/// for the point with every normal flipped.
pub fn sign_free(h: &Histogram) -> Histogram {
    let mut out = [0.0; FPFH_LEN];
    for (j, o) in out.iter_mut().enumerate() {
        *o = 0.5 * (h[j] + h[mirrored(j)]);
    }
    out
}

/// The per-bin median histogram of `h` (points with an all-zero histogram skipped).
pub fn median_histogram(h: &[Histogram]) -> Histogram {
    let live: Vec<&Histogram> = h.iter().filter(|x| x.iter().any(|&v| v != 0.0)).collect();
    let mut m = [0.0; FPFH_LEN];
    let mut col = Vec::with_capacity(live.len());
    for (b, mb) in m.iter_mut().enumerate() {
        col.clear();
        col.extend(live.iter().map(|x| x[b] as f32));
        *mb = quantile(&col, 0.5).map(f64::from).unwrap_or(0.0);
    }
    m
}

/// Block-wise total-variation distance (1/3) Σ ½ Σ |ĥ − m̂| ∈ [0, 1]; an empty block of one side
/// counts as distance 1 for that block (unless both are empty: 0).
pub fn histogram_distance(h: &Histogram, m: &Histogram) -> f64 {
    let mut total = 0.0;
    for blk in 0..3 {
        let r = blk * FPFH_BINS..(blk + 1) * FPFH_BINS;
        let (sh, sm): (f64, f64) = (h[r.clone()].iter().sum(), m[r.clone()].iter().sum());
        total += match (sh > 0.0, sm > 0.0) {
            (true, true) => 0.5 * r.map(|b| (h[b] / sh - m[b] / sm).abs()).sum::<f64>(),
            (false, false) => 0.0,
            _ => 1.0,
        };
    }
    total / 3.0
}

/// Why [`detect_fpfh`] cannot run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FpfhDetectError {
    #[error(transparent)]
    Fpfh(#[from] FpfhError),
    #[error(transparent)]
    Detect(#[from] DetectError),
}

/// FPFH distance to the surface's histogram per point, then the sets (see the module doc).
/// Also returns the surface histogram m.
pub fn detect_fpfh(
    cloud: &PointCloud,
    s: &FpfhSettings,
) -> Result<(Detection, Histogram), FpfhDetectError> {
    let given = cloud.normals().ok_or(DetectError::NoNormals)?;
    let index = cloud.kdtree();
    let oriented;
    let normals = if s.orient == Orient::Mst {
        let mut n = given.to_vec();
        minimum_spanning_tree(cloud.points(), &mut n, &index, ORIENT_K);
        oriented = n;
        &oriented[..]
    } else {
        given
    };
    let (h, neighbors) = fpfh_counts(
        cloud.points(),
        normals,
        &index,
        &FpfhSearch {
            radius: s.band.radius,
            max_nn: s.max_nn,
        },
        s.orient == Orient::Local,
    )?;
    let h: Vec<Histogram> = h.par_iter().map(sign_free).collect();
    let m = median_histogram(&h);
    let score: Vec<f32> = h
        .par_iter()
        .map(|x| histogram_distance(x, &m) as f32)
        .collect();
    Ok((finish(cloud, score, neighbors, &s.band)?, m))
}

stage_params! {
    /// Seam points from FPFH (Rusu et al. 2009; exactly Open3D's `compute_fpfh_feature`):
    /// score = block-wise total-variation distance of a point's 33-bin histogram from the
    /// cloud's per-bin median histogram (the smooth surface's); candidates ≥ T, band =
    /// candidates with ≥ 2 normal clusters (eq. 4). Writes the scalars `fpfh_distance` and
    /// `clusters`.
    pub struct FpfhDetector {
        /// FPFH radius, also of the edge rule and the cluster test. Should exceed the normals'
        /// radius (the normals must be settled over it).
        radius: f64 = 2.5, unit "mm" range > 0.0,
        /// At most this many points per neighbourhood, the query included (Open3D's
        /// `KDTreeSearchParamHybrid`); 0 = no limit (`KDTreeSearchParamRadius`).
        max_nn: usize = 0, unit "" range >= 2 or 0,
        /// FPFH depends on the normals' signs: "local" flips each neighbour's normal to the
        /// query's side inside FPFH (no orientation pass); "mst" orients the cloud by a minimum
        /// spanning tree first, then Open3D's FPFH exactly; "none" uses the normals as given
        /// (already oriented, e.g. PcaNormals(orient: "mst")).
        orient: String = "local", unit "",
        /// Edge points have fewer neighbours than this (self excluded); 0 = auto,
        /// max(4, ⌈0.2 × median neighbour count⌉).
        min_neighbors: usize = 0, unit "",
        /// A fixed T on the distance, in [0, 1] (overrides the automatic rule).
        threshold: Option<f64> = None, unit "" range in 0.0..=1.0,
        /// T as a quantile of the distances over the non-edge points, in (0, 1).
        threshold_quantile: Option<f64> = None, unit "" range > 0.0 and < 1.0,
        /// The automatic rule: T = max(`min_threshold`, median + robust_k × 1.4826 × MAD).
        robust_k: f64 = 5.0, unit "" range > 0.0,
        /// Floor of the automatic T (a quarter of each block's mass away from the surface's bins).
        min_threshold: f64 = 0.25, unit "" range >= 0.0,
        /// The ≥ 2-normal-cluster test on the candidates (BetaDetector's eq. 4).
        cluster_test: bool = true, unit "",
        /// Normals within this angle of a cluster's mean belong to it (eq. 4).
        cluster_angle: f64 = 15.0, unit "deg" range > 0.0 and < 90.0,
        /// Clusters smaller than this share of the neighbourhood are ignored (eq. 4); under
        /// 0.5, so that two clusters fit.
        min_cluster_fraction: f64 = 0.1, unit "" range > 0.0 and < 0.5,
    }
}

band_params!(FpfhDetector);

impl FpfhDetector {
    /// The library settings these parameters describe (call after `validate`).
    pub fn settings(&self) -> FpfhSettings {
        FpfhSettings {
            band: self.band_settings(),
            max_nn: (self.max_nn > 0).then_some(self.max_nn),
            orient: match self.orient.as_str() {
                "mst" => Orient::Mst,
                "none" => Orient::AsGiven,
                _ => Orient::Local,
            },
        }
    }
}

impl Stage for FpfhDetector {
    fn inputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::cloud(
            "cloud",
            "points with normals (unoriented is fine), e.g. from PcaNormals",
        )]
    }
    fn outputs(&self) -> Vec<PortSpec> {
        output_ports("fpfh_distance", "0–1")
    }
    /// Beyond the declared ranges: one threshold rule at most, and the choice of `orient`.
    fn validate(&self) -> Result<(), String> {
        self.validate_band()?;
        if !["local", "mst", "none"].contains(&self.orient.as_str()) {
            return Err(format!(
                "`orient` must be \"local\", \"mst\" or \"none\", got \"{}\"",
                self.orient
            ));
        }
        Ok(())
    }
    fn run(&self, inputs: &Inputs, ctx: &mut StageContext) -> Result<Outputs, StageError> {
        let cloud = finite_input(inputs.nonempty_cloud("cloud")?, ctx)?;
        let (d, _) = detect_fpfh(&cloud, &self.settings()).map_err(|e| match e {
            FpfhDetectError::Detect(d) => stage_error(d),
            other => StageError::failed(other.to_string()),
        })?;
        outputs(cloud, d, "fpfh_distance", "", self.radius, &[], ctx)
    }
}
