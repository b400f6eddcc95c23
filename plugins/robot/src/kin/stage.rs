//! The `Reach` stage and the files it writes: `reach.json` (the [`ReachReport`] with units and
//! frames spelled out) and `joints.csv` (the chosen joints per path row, degrees).

use std::path::Path;

use nalgebra::Isometry3;
use seamflow_core::stage::{Inputs, Outputs, PortSpec, Stage, StageContext, StageError};
use seamflow_core::{PortType, stage_params};

use std::sync::Arc;

use seamflow_core::Value;

use super::KinError;
use super::clearance::{ClearanceOptions, TiltBounds, TorchModel};
use super::joint_path::{JOINT_PATH, JointPath};
use super::model::Robot;
use super::path::PathOptions;
use super::reach::{ReachOptions, ReachReport, SpinRange, pose_xyz_rpy, reach};

/// `reach.json`: the report plus its units and frame conventions.
pub fn reach_json(report: &ReachReport) -> Result<String, KinError> {
    let mut v = serde_json::to_value(report).map_err(|e| KinError::Input(e.to_string()))?;
    if let Some(obj) = v.as_object_mut() {
        obj.insert("format".into(), "seamflow-reach".into());
        obj.insert("version".into(), 1.into());
        obj.insert(
            "units".into(),
            serde_json::json!({
                "lengths": "mm", "angles": "deg", "joint_motion": "rad (weighted sum)",
                "step_deg_per_mm": "largest joint step / TCP travel",
            }),
        );
        obj.insert(
            "frames".into(),
            serde_json::json!({
                "base": "robot base frame in the scan frame: p_scan = base · p_robot",
                "tool": "TCP frame in the flange frame",
                "flange_target": "base⁻¹ · pose · Rz(spin) · tool⁻¹",
                "config": "front|back (wrist centre vs axis 1) / up|down (elbow) / wrist± (sign of the model's θ5)",
            }),
        );
    }
    serde_json::to_string_pretty(&v).map_err(|e| KinError::Input(e.to_string()))
}

/// Write `reach.json` and `joints.csv` into `dir` (each atomically: temporary, then rename).
pub fn write_reach_files(report: &ReachReport, dir: &Path) -> Result<(), KinError> {
    let io = |path: &Path, e: std::io::Error| KinError::File {
        path: path.to_path_buf(),
        msg: e.to_string(),
    };
    std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
    let json = reach_json(report)?;
    let (jp, cp) = (dir.join("reach.json"), dir.join("joints.csv"));
    seamflow_core::fsutil::write_atomic(&jp, json.as_bytes()).map_err(|e| io(&jp, e))?;
    seamflow_core::fsutil::write_atomic(&cp, report.joints_csv().as_bytes())
        .map_err(|e| io(&cp, e))?;
    Ok(())
}

/// A pose from `[x, y, z]` (mm) or `[x, y, z, roll, pitch, yaw]` (mm, deg; see
/// [`pose_xyz_rpy`]).
pub fn parse_pose(name: &str, v: &[f64]) -> Result<Isometry3<f64>, String> {
    if v.iter().any(|x| !x.is_finite()) {
        return Err(format!("{name} must be finite numbers"));
    }
    match v.len() {
        0 => Ok(Isometry3::identity()),
        3 => Ok(pose_xyz_rpy([v[0], v[1], v[2]], [0.0; 3])),
        6 => Ok(pose_xyz_rpy([v[0], v[1], v[2]], [v[3], v[4], v[5]])),
        n => Err(format!(
            "{name} has {n} values: expected [x, y, z] (mm) or [x, y, z, roll, pitch, yaw] (mm, deg)"
        )),
    }
}

stage_params! {
    /// Reachability of the torch poses on a robot: every IK solution per pose, the joint path
    /// chosen for continuity (DP over the solutions of consecutive poses, joint ranges
    /// honoured, a closed loop's start chosen, reorientations where the wrist would run past
    /// its range), unreachable stretches by arc length, singularity distances, joint steps
    /// per mm, configuration changes; with a cloud, the torch's clearance. Writes
    /// `reach.json` and `joints.csv`.
    pub struct Reach {
        /// A built-in model (ur5e, ur10e, irb2600, kr6_r700, r2000ib) or a RON model file.
        robot: String = "ur5e", unit "",
        /// The robot base in the scan frame: [x, y, z] or [x, y, z, roll, pitch, yaw]
        /// (R = Rz(yaw)·Ry(pitch)·Rx(roll)).
        base: Vec<f64> = vec![0.0, 0.0, 0.0, 0.0, 0.0, 0.0], unit "mm, deg",
        /// The TCP in the flange frame, same form as `base`.
        tool: Vec<f64> = vec![0.0, 0.0, 0.0, 0.0, 0.0, 0.0], unit "mm, deg",
        /// A joint move larger than this between neighbouring poses is a reorientation.
        max_step: f64 = 20.0, unit "deg",
        /// Weights of the six joints' motion in the path cost.
        weights: Vec<f64> = vec![1.0, 1.0, 1.0, 1.0, 1.0, 1.0], unit "",
        /// Free rotation about the torch axis as [min, max, step]; [] = none.
        spin: Vec<f64> = Vec::<f64>::new(), unit "deg",
        /// Start points tried on a closed loop that needs a reorientation from pose 0.
        start_candidates: usize = 12, unit "",
        /// Check the torch against the `cloud` input.
        clearance: bool = false, unit "",
        /// Nozzle radius at the tip.
        tip_radius: f64 = 8.0, unit "mm",
        /// Nozzle radius where the cone meets the body.
        nozzle_radius: f64 = 12.5, unit "mm",
        /// Nozzle cone length.
        nozzle_length: f64 = 30.0, unit "mm",
        /// Body cylinder radius.
        body_radius: f64 = 20.0, unit "mm",
        /// Body cylinder length.
        body_length: f64 = 150.0, unit "mm",
        /// Points this close to the seam point are the joint itself.
        exclude_radius: f64 = 3.0, unit "mm",
        /// TCP to seam point along the torch axis (as `TorchPoses.standoff`).
        standoff: f64 = 0.0, unit "mm",
        /// Tilt a colliding pose about its seam point by up to this work angle (about the
        /// travel direction) to clear it; 0 with `tilt_travel` 0 = report only.
        tilt_work: f64 = 0.0, unit "deg",
        /// ... and up to this travel angle (about the torch's Y axis).
        tilt_travel: f64 = 0.0, unit "deg",
        /// Sampling step of the tilts.
        tilt_step: f64 = 2.0, unit "deg",
        /// Fail (naming the stretches) when a pose is unreachable or the torch collides.
        require_reachable: bool = false, unit "",
        /// Report file; "" skips it.
        json_path: String = "reach.json", unit "",
        /// Joint file; "" skips it.
        csv_path: String = "joints.csv", unit "",
    }
}

impl Reach {
    fn options(&self) -> Result<ReachOptions, String> {
        let weights: [f64; 6] = self
            .weights
            .as_slice()
            .try_into()
            .map_err(|_| format!("weights has {} values, expected 6", self.weights.len()))?;
        let spin = match self.spin.as_slice() {
            [] => None,
            [min, max, step] => Some(SpinRange {
                min: *min,
                max: *max,
                step: *step,
            }),
            v => {
                return Err(format!(
                    "spin has {} values: expected [] or [min, max, step]",
                    v.len()
                ));
            }
        };
        let o = ReachOptions {
            base: parse_pose("base", &self.base)?,
            tool: parse_pose("tool", &self.tool)?,
            path: PathOptions {
                weights,
                max_step: self.max_step.to_radians(),
            },
            spin,
            start_candidates: self.start_candidates,
            clearance: self.clearance.then_some(ClearanceOptions {
                torch: TorchModel {
                    tip_radius: self.tip_radius,
                    nozzle_radius: self.nozzle_radius,
                    nozzle_length: self.nozzle_length,
                    body_radius: self.body_radius,
                    body_length: self.body_length,
                },
                exclude_radius: self.exclude_radius,
                standoff: self.standoff,
                tilt: (self.tilt_work > 0.0 || self.tilt_travel > 0.0).then_some(TiltBounds {
                    work: self.tilt_work,
                    travel: self.tilt_travel,
                    step: self.tilt_step,
                }),
                ..ClearanceOptions::default()
            }),
            ..ReachOptions::default()
        };
        o.check().map_err(|e| e.to_string())?;
        Ok(o)
    }
}

impl Stage for Reach {
    fn inputs(&self) -> Vec<PortSpec> {
        vec![
            PortSpec::new(
                "trajectory",
                PortType::Trajectory,
                "torch poses (TorchPoses.trajectory)",
            ),
            PortSpec::cloud(
                "cloud",
                "the scan, for the torch clearance (clearance: true)",
            )
            .optional(),
        ]
    }
    fn outputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::new(
            "joints",
            PortType::Custom(JOINT_PATH),
            "the chosen joints with the base and tool they solve, for a Write* stage's `joints`",
        )]
    }
    fn validate(&self) -> Result<(), String> {
        self.options()?;
        Robot::load(&self.robot).map_err(|e| e.to_string())?;
        Ok(())
    }
    fn run(&self, inputs: &Inputs, ctx: &mut StageContext) -> Result<Outputs, StageError> {
        let opts = self.options().map_err(StageError::failed)?;
        let robot = Robot::load(&self.robot).map_err(|e| StageError::failed(e.to_string()))?;
        let traj = inputs.trajectory("trajectory")?;
        let cloud = inputs.cloud_opt("cloud")?;
        if opts.clearance.is_some() && cloud.is_none() {
            return Err(StageError::Input {
                port: "cloud".into(),
                msg: "clearance: true needs the scan on this port".into(),
            });
        }
        let tree = cloud.map(|c| c.kdtree());
        let pts = cloud.map(|c| c.points());
        let cl = tree.as_deref().zip(pts);
        let report = reach(&robot, traj, &opts, cl).map_err(|e| StageError::Input {
            port: "trajectory".into(),
            msg: e.to_string(),
        })?;
        if self.require_reachable {
            report
                .require_reachable()
                .map_err(|e| StageError::failed(e.to_string()))?;
        } else if let Err(e) = report.require_reachable() {
            ctx.warn(e.to_string());
        }
        let json = (!self.json_path.trim().is_empty())
            .then(|| reach_json(&report))
            .transpose()
            .map_err(|e| StageError::failed(e.to_string()))?;
        let csv = (!self.csv_path.trim().is_empty()).then(|| report.joints_csv());
        for (path, text) in [(&self.json_path, json), (&self.csv_path, csv)] {
            if let Some(text) = text {
                let tmp = ctx.output_path(path)?;
                std::fs::write(&tmp, text).map_err(|e| StageError::file(&tmp, e))?;
            }
        }
        ctx.metric(
            "reachable_fraction",
            report.reachable_poses as f64 / report.poses as f64,
            "",
        );
        ctx.count("reorientations", report.reorientations.len() as u64);
        ctx.count("config_changes", report.config_changes.len() as u64);
        ctx.count("blocked_stretches", report.blocked.len() as u64);
        if let Some(l) = &report.largest_step {
            ctx.metric("largest_joint_step", l.deg, "deg");
        }
        if let Some(c) = &report.clearance {
            ctx.metric("min_torch_clearance", c.min_margin_mm, "mm");
            ctx.count("collision_stretches", c.collisions.len() as u64);
        }
        let path = JointPath::from_report(&robot, &report, &opts);
        Ok(Outputs::new().with("joints", Value::Custom(Arc::new(path))))
    }
}
