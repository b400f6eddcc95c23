//! `SynthScan`: a source stage that synthesises a scan with its ground truth (used by
//! `seamflow demo`). Parameters are the main [`SynthConfig`] knobs under the same names; the
//! rest keep their defaults.

use std::sync::Arc;

use seamflow_core::stage::{Inputs, Outputs, PortSpec, Stage, StageContext, StageError};
use seamflow_core::{PortType, Value, stage_params};

use super::config::{PoseMode, SynthConfig};
use super::{Joint, generate};

stage_params! {
    /// A synthetic saddle-joint scan (multi-view ray casting, range noise, misregistration,
    /// outliers, table) with the exact seam (intersection of the two outer surfaces) and the
    /// true cylinders. A DN100 × DN50 tee by default.
    pub struct SynthScan {
        /// Main pipe outer radius R.
        main_radius: f64 = 57.15, unit "mm" range > 0.0,
        /// Branch pipe outer radius r ≤ R.
        branch_radius: f64 = 30.15, unit "mm" range > 0.0,
        /// Angle between the axes: 90 = tee, 45–60 = lateral; under 15 the seam would run off
        /// along the main pipe.
        axis_angle_deg: f64 = 90.0, unit "deg" range >= 15.0 and <= 90.0,
        /// Distance between the axes (eccentric nozzle).
        axis_offset: f64 = 0.0, unit "mm",
        /// Range noise σ along each ray.
        noise_sigma: f64 = 0.05, unit "mm" range >= 0.0,
        /// Number of camera views around the joint.
        views: usize = 4, unit "" range in 1..=64,
        /// Approximate number of surface points.
        target_points: usize = 400000, unit "points",
        /// Number of tack welds on the seam.
        tacks: usize = 0, unit "" range <= 64,
        /// Fit-up gap of the branch along its axis.
        gap: f64 = 0.0, unit "mm" range >= 0.0,
        /// Main-pipe ovality (a − b)/R.
        ovality: f64 = 0.0, unit "" range in 0.0..0.2,
        /// Outliers as a fraction of the surface points.
        outlier_fraction: f64 = 0.002, unit "" range in 0.0..=0.5,
        /// Whether the main pipe lies on a (scanned) table.
        table: bool = true, unit "",
        /// Part pose in the scanner frame: "random" or "identity".
        pose: String = "random", unit "",
        /// Seed; the scan is a pure function of the parameters.
        seed: u64 = 1, unit "",
    }
}

impl SynthScan {
    /// The full generator config these parameters describe.
    pub fn config(&self) -> Result<SynthConfig, String> {
        let pose = match self.pose.as_str() {
            "random" => PoseMode::Random,
            "identity" => PoseMode::Identity,
            other => {
                return Err(format!(
                    "`pose` must be \"random\" or \"identity\", got {other:?}"
                ));
            }
        };
        Ok(SynthConfig {
            main_radius: self.main_radius,
            branch_radius: self.branch_radius,
            axis_angle_deg: self.axis_angle_deg,
            axis_offset: self.axis_offset,
            noise_sigma: self.noise_sigma,
            views: self.views,
            target_points: self.target_points,
            tacks: self.tacks,
            gap: self.gap,
            ovality: self.ovality,
            outlier_fraction: self.outlier_fraction,
            table: self.table,
            pose,
            seed: self.seed,
            ..SynthConfig::default()
        })
    }
}

impl Stage for SynthScan {
    fn inputs(&self) -> Vec<PortSpec> {
        Vec::new()
    }
    fn outputs(&self) -> Vec<PortSpec> {
        vec![
            PortSpec::cloud("cloud", "the merged multi-view scan (scanner frame)"),
            PortSpec::new(
                "truth",
                PortType::Polyline,
                "the exact seam, closed, with normals n1 (main) and n2 (branch)",
            ),
            PortSpec::new(
                "pipes",
                PortType::Surfaces,
                "the true main and branch cylinders",
            ),
        ]
    }
    /// Beyond the declared ranges: the generator's own checks across the fields (r ≤ R,
    /// |offset| + r ≤ R, the point budget) and of the geometry.
    fn validate(&self) -> Result<(), String> {
        let cfg = self.config()?;
        cfg.validate().map_err(|e| e.to_string())?;
        Joint::new(&cfg).map(|_| ()).map_err(|e| e.to_string())
    }
    fn run(&self, _inputs: &Inputs, ctx: &mut StageContext) -> Result<Outputs, StageError> {
        let cfg = self.config().map_err(StageError::failed)?;
        let case = generate(&cfg).map_err(|e| StageError::failed(e.to_string()))?;
        let c = &case.meta.counts;
        for (name, n) in [
            ("points", c.total),
            ("main_points", c.main),
            ("branch_points", c.branch),
            ("table_points", c.table),
            ("tack_points", c.tack),
            ("outliers", c.outliers),
        ] {
            ctx.count(name, n as u64);
        }
        ctx.metric("truth_length", case.meta.truth.length, "mm");
        ctx.metric("point_spacing", case.meta.point_spacing, "mm");
        Ok(Outputs::new()
            .with("cloud", Value::Cloud(Arc::new(case.scan)))
            .with("truth", Value::Polyline(Arc::new(case.truth)))
            .with("pipes", case.pipes.to_value()))
    }
}
