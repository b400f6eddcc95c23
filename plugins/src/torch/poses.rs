//! `TorchPoses`: the path with its surface normals → torch poses (METHOD.md §7).

use std::sync::Arc;

use seamflow_core::stage::{Inputs, Outputs, PortSpec, Stage, StageContext, StageError};
use seamflow_core::value::Metrics;
use seamflow_core::{PortType, Value, stage_params};

use super::TorchError;
use super::frame::{Direction, PoseOptions, torch_poses};

stage_params! {
    /// Torch poses along the seam, paper eqs. (9)–(10) corrected (METHOD.md §7): X = travel
    /// direction (the chord over `tangent_window`, orthogonalised against Z), Z =
    /// −(n1 + n2)/|n1 + n2| into the joint, Y = Z × X (det = +1); then work and travel angles
    /// and the stand-off.
    pub struct TorchPoses {
        /// Work angle from the bisector, about the travel direction; positive aims the torch
        /// more at the main pipe (its axis turns toward −n1), negative at the branch.
        work_angle: f64 = 0.0, unit "deg" range > -90.0 and < 90.0,
        /// Travel (lead/lag) angle about the torch Y axis; positive = push / lead (the torch
        /// leans forward along the travel direction), negative = drag / lag.
        travel_angle: f64 = 0.0, unit "deg" range > -90.0 and < 90.0,
        /// Distance of the pose origin (TCP) from the seam point, back along the torch axis
        /// (a negative one would put the TCP inside the material).
        standoff: f64 = 0.0, unit "mm" range >= 0.0,
        /// Travel direction: "ccw" / "cw" about the branch axis (pointing away from the main
        /// pipe), "as_is" / "reverse" (the path's order), or "auto" ("ccw" for a closed
        /// loop, "as_is" for an open line).
        direction: String = "ccw", unit "",
        /// Where n1 and n2 are further apart than this, the bisector is interpolated from the
        /// neighbouring poses.
        max_normal_angle: f64 = 160.0, unit "deg" range > 90.0 and <= 180.0,
        /// Warn when neighbouring poses differ by more than this rotation beyond the local
        /// turn rate (the median of the 4 pairs on either side): a steady turn is the
        /// geometry's (57.3°/r per mm on a branch of radius r), a sudden one a glitch.
        warn_jump: f64 = 5.0, unit "deg" range > 0.0,
        /// Travel direction from the chord between the path points ±window/2 away by arc
        /// length, instead of the 1-point central difference: exact on a circle, and it damps
        /// the lateral wobble of a path through noisy key points, which would spin the torch
        /// about its axis (frame.rs module doc). 0 = central difference. 5 mm by measurement
        /// (seamflow eval --trajectory, 18-case suite + 14 held-out scans): saddle_beta.ron's
        /// largest jump in excess of the true frames' 13.1° → 2.5° (X error 12.3° → 5.4°),
        /// saddle.ron's X error max 0.77° → 0.65° (its chord bias on r ≈ 11 mm branches;
        /// 8 mm doubles it), Z unchanged (the bisector's noise is ≤ 0.6°: not smoothed).
        tangent_window: f64 = super::frame::DEFAULT_TANGENT_WINDOW_MM, unit "mm" range >= 0.0,
    }
}

impl TorchPoses {
    fn options(&self) -> Result<PoseOptions, String> {
        let o = PoseOptions {
            work_angle_deg: self.work_angle,
            travel_angle_deg: self.travel_angle,
            standoff_mm: self.standoff,
            direction: Direction::parse(&self.direction)?,
            max_normal_angle_deg: self.max_normal_angle,
            tangent_window_mm: self.tangent_window,
        };
        o.check().map_err(|e| e.to_string())?;
        Ok(o)
    }
}

impl Stage for TorchPoses {
    fn inputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::new(
            "path",
            PortType::Polyline,
            "the resampled seam (~1 mm) with the surface normals n1 (main) and n2 (branch), outward",
        )]
    }
    fn outputs(&self) -> Vec<PortSpec> {
        vec![
            PortSpec::new(
                "trajectory",
                PortType::Trajectory,
                "one pose per path point (torch frame → base frame, mm)",
            ),
            PortSpec::new(
                "metrics",
                PortType::Metrics,
                "max jump between neighbouring poses, det range, interpolated bisectors",
            ),
        ]
    }
    /// Beyond the declared ranges: the choice of `direction` (`PoseOptions::check` repeats
    /// the ranges for callers of the library that do not come through the registry).
    fn validate(&self) -> Result<(), String> {
        self.options().map(|_| ())
    }
    fn run(&self, inputs: &Inputs, ctx: &mut StageContext) -> Result<Outputs, StageError> {
        let path = inputs.polyline("path")?;
        let opts = self.options().map_err(StageError::Failed)?;
        let r = torch_poses(path, &opts).map_err(|e| match e {
            TorchError::Path(msg) => StageError::Input {
                port: "path".into(),
                msg,
            },
            other => StageError::failed(other.to_string()),
        })?;
        let s = &r.stats;
        let mut m = Metrics::default();
        m.insert("poses", s.poses as f64, "");
        m.insert("max_jump_deg", s.max_jump_deg, "deg");
        m.insert("max_jump_at", s.max_jump_at as f64, "");
        m.insert("max_excess_jump_deg", s.max_excess_jump_deg, "deg");
        m.insert("max_excess_jump_at", s.max_excess_jump_at as f64, "");
        m.insert("min_det", s.min_det, "");
        m.insert("max_det", s.max_det, "");
        m.insert(
            "interpolated_bisectors",
            s.interpolated_bisectors as f64,
            "",
        );
        m.insert("max_tangent_tilt_deg", s.max_tangent_tilt_deg, "deg");
        m.insert("side_mismatches", s.side_mismatches as f64, "");
        m.insert("reversed", f64::from(u8::from(s.reversed)), "");
        if let Some(w) = s.winding_deg {
            m.insert("winding_deg", w, "deg");
        }
        for (name, v) in &m.values {
            ctx.metric(name, v.value, &v.unit);
        }
        if s.max_excess_jump_deg > self.warn_jump {
            ctx.warn(format!(
                "the torch turns {:.2}° more between poses {} and {} than between their \
                 neighbours (more than warn_jump = {}°)",
                s.max_excess_jump_deg,
                s.max_excess_jump_at,
                (s.max_excess_jump_at + 1) % s.poses,
                self.warn_jump
            ));
        }
        if s.interpolated_bisectors > 0 {
            ctx.warn(format!(
                "{} of {} bisectors interpolated: n1 and n2 are more than {}° apart there",
                s.interpolated_bisectors, s.poses, self.max_normal_angle
            ));
        }
        if s.side_mismatches > 0 {
            ctx.warn(format!(
                "at {} poses the main pipe's normal lies on the branch's side: n1 and n2 \
                 swapped upstream?",
                s.side_mismatches
            ));
        }
        Ok(Outputs::new()
            .with("trajectory", Value::Trajectory(Arc::new(r.trajectory)))
            .with("metrics", Value::Metrics(Arc::new(m))))
    }
}
