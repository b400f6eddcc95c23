//! `SurfaceVariationDetector`: the PCL-style baseline. The surface variation
//! σ = λ0 / (λ0 + λ1 + λ2) of the neighbourhood covariance (Pauly, Gross, Kobbelt 2002; PCL's
//! `curvature`; METHOD.md §9) is ~0 on a smooth surface (noise² / radius² plus a curvature
//! term) and rises toward 1/3 where two surfaces meet.
//!
//! σ comes from the cloud's `surface_variation` scalar (written by PcaNormals) when that was
//! computed over the same neighbourhood: `reuse = "auto"` recomputes σ over `radius` at up to
//! [`CHECK_POINTS`] points spread over the cloud and reuses the scalar only if at least 90 % of
//! them agree (|Δσ| ≤ 10⁻⁶ + 2 % of σ: relative, because σ on a smoothed surface is 10⁻⁵–10⁻³
//! and changes with the radius as radius²; PcaNormals' k-NN fallback for sparse points may
//! differ).
//! Otherwise σ is computed over `radius` (PcaNormals' batch radius grid).
//!
//! Threshold: T = max(0.005, median σ + 5 × 1.4826 × MAD σ) by default, then the
//! ≥ 2-normal-cluster test of BetaDetector (eq. 4). On the edge line of a dihedral whose normals
//! differ by γ, σ ≈ 0.14 sin²(γ/2) (two half-discs: λ0 = (1/4 − 16/(9π²)) R² sin²(γ/2), λ1 + λ2
//! ≈ R²/2), so 0.005 admits γ ≳ 22°: σ is quadratic in the dihedral and the shallow flanks of
//! r → R joints (γ ≈ 20–35°) are where this baseline loses the seam first.

use seamflow_core::PointCloud;
use seamflow_core::stage::{Inputs, Outputs, PortSpec, Stage, StageContext, StageError};
use seamflow_core::stage_params;

use super::common::{
    BandSettings, DetectError, Detection, band_params, finish, finite_input, neighbour_counts,
    output_ports, outputs, stage_error,
};
use crate::normals::{Neighborhood, estimate, estimate_subset};

/// Points at which a `surface_variation` scalar is checked before it is reused.
pub const CHECK_POINTS: usize = 64;

/// Everything [`surface_variation`] needs.
#[derive(Debug, Clone, PartialEq)]
pub struct SurfaceVariationSettings {
    pub band: BandSettings,
    /// Reuse a matching `surface_variation` scalar.
    pub reuse: bool,
}

impl Default for SurfaceVariationSettings {
    fn default() -> Self {
        SurfaceVariationDetector::default().settings()
    }
}

/// Whether the cloud's scalar `sv` is σ over `radius` (see the module doc).
pub fn scalar_matches(cloud: &PointCloud, sv: &[f32], radius: f64) -> bool {
    let n = cloud.len();
    if n == 0 || sv.len() != n {
        return false;
    }
    let step = n.div_ceil(CHECK_POINTS).max(1);
    let sample: Vec<u32> = (0..n).step_by(step).map(|i| i as u32).collect();
    let est = estimate_subset(
        cloud.points(),
        &cloud.kdtree(),
        Neighborhood::Radius(radius),
        Some(&sample),
    );
    let agree = sample
        .iter()
        .zip(&est.surface_variation)
        .filter(|&(&i, &b)| {
            let a = sv[i as usize];
            a.is_finite() && (a - b).abs() <= 1e-6 + 0.02 * a.abs().max(b.abs())
        })
        .count();
    agree * 10 >= sample.len() * 9
}

/// σ per point and the sets; also whether the cloud's scalar was reused.
pub fn surface_variation(
    cloud: &PointCloud,
    s: &SurfaceVariationSettings,
) -> Result<(Detection, bool), DetectError> {
    cloud.normals().ok_or(DetectError::NoNormals)?;
    let r = s.band.radius;
    let reused = s.reuse
        && cloud
            .scalar("surface_variation")
            .is_some_and(|sv| scalar_matches(cloud, sv, r));
    let (score, neighbors) = match cloud.scalar("surface_variation") {
        Some(sv) if reused => (sv.to_vec(), neighbour_counts(cloud, r)),
        _ => {
            let est = estimate(cloud, Neighborhood::Radius(r));
            let nb = est.neighbors.iter().map(|&c| c.saturating_sub(1)).collect();
            (est.surface_variation, nb)
        }
    };
    Ok((finish(cloud, score, neighbors, &s.band)?, reused))
}

stage_params! {
    /// The PCL-style baseline: surface variation σ = λ0/(λ0+λ1+λ2) over `radius` (Pauly et
    /// al. 2002; reused from PcaNormals' `surface_variation` when it matches), candidates
    /// σ ≥ T, band = candidates with ≥ 2 normal clusters (eq. 4). Writes the scalars
    /// `surface_variation` and `clusters`.
    pub struct SurfaceVariationDetector {
        /// Neighbourhood radius of σ, the edge rule and the cluster test.
        radius: f64 = 2.5, unit "mm" range > 0.0,
        /// "auto": reuse the cloud's `surface_variation` scalar if it was computed over
        /// `radius` (checked at 64 points); "never": always compute σ here.
        reuse: String = "auto", unit "",
        /// Edge points have fewer neighbours than this (self excluded); 0 = auto,
        /// max(4, ⌈0.2 × median neighbour count⌉).
        min_neighbors: usize = 0, unit "",
        /// A fixed T on σ, in [0, 1/3] (overrides the automatic rule).
        threshold: Option<f64> = None, unit "" range >= 0.0,
        /// T as a quantile of σ over the non-edge points, in (0, 1).
        threshold_quantile: Option<f64> = None, unit "" range > 0.0 and < 1.0,
        /// The automatic rule: T = max(`min_threshold`, median + robust_k × 1.4826 × MAD).
        robust_k: f64 = 5.0, unit "" range > 0.0,
        /// Floor of the automatic T; σ ≈ 0.14 sin²(γ/2) on a dihedral edge of angle γ, so 0.005
        /// admits γ ≳ 22°.
        min_threshold: f64 = 0.005, unit "" range >= 0.0,
        /// The ≥ 2-normal-cluster test on the candidates (BetaDetector's eq. 4).
        cluster_test: bool = true, unit "",
        /// Normals within this angle of a cluster's mean belong to it (eq. 4).
        cluster_angle: f64 = 15.0, unit "deg" range > 0.0 and < 90.0,
        /// Clusters smaller than this share of the neighbourhood are ignored (eq. 4); under
        /// 0.5, so that two clusters fit.
        min_cluster_fraction: f64 = 0.1, unit "" range > 0.0 and < 0.5,
    }
}

band_params!(SurfaceVariationDetector);

impl SurfaceVariationDetector {
    /// The library settings these parameters describe (call after `validate`).
    pub fn settings(&self) -> SurfaceVariationSettings {
        SurfaceVariationSettings {
            band: self.band_settings(),
            reuse: self.reuse == "auto",
        }
    }
}

impl Stage for SurfaceVariationDetector {
    fn inputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::cloud(
            "cloud",
            "points with normals (for the cluster test), e.g. from PcaNormals",
        )]
    }
    fn outputs(&self) -> Vec<PortSpec> {
        output_ports("surface_variation", "λ0/Σλ")
    }
    /// Beyond the declared ranges: one threshold rule at most, the choice of `reuse`, and
    /// `threshold` ≤ 1/3 (σ never exceeds 1/3; a decimal literal of 1/3 would not read).
    fn validate(&self) -> Result<(), String> {
        self.validate_band()?;
        if !["auto", "never"].contains(&self.reuse.as_str()) {
            return Err(format!(
                "`reuse` must be \"auto\" or \"never\", got \"{}\"",
                self.reuse
            ));
        }
        if let Some(t) = self.threshold
            && t > 1.0 / 3.0
        {
            return Err(format!(
                "parameter `threshold`: must be in [0, 1/3], got {t}"
            ));
        }
        Ok(())
    }
    fn run(&self, inputs: &Inputs, ctx: &mut StageContext) -> Result<Outputs, StageError> {
        let cloud = finite_input(inputs.nonempty_cloud("cloud")?, ctx)?;
        let (d, reused) = surface_variation(&cloud, &self.settings()).map_err(stage_error)?;
        let extra = [("reused_scalar", f64::from(u8::from(reused)), "")];
        outputs(cloud, d, "surface_variation", "", self.radius, &extra, ctx)
    }
}
