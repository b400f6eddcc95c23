//! `EvaluateAgainstTruth`: the Table-1 evaluation as a graph stage.

use std::path::Path;
use std::sync::Arc;

use seamflow_core::stage::{Inputs, Outputs, PortSpec, Stage, StageContext, StageError};
use seamflow_core::{PortType, Value, stage_params};

use super::{EvalError, EvalOptions, evaluate, read_curve_csv};
use crate::torch::check_trajectory;

stage_params! {
    /// Seam accuracy against ground truth by the paper's protocol (§4.3, Table 1: per-axis ME
    /// and RMSE over random seam points), plus 3-D distances, coverage and Hausdorff distance;
    /// with a `trajectory`, the torch poses against the truth's analytic normals too
    /// ([`crate::torch::check_trajectory`]: Z vs. the true bisector, the jump in excess of
    /// the true frames').
    pub struct EvaluateAgainstTruth {
        /// Random points on the seam (the paper: 300).
        samples: usize = 300, unit "" range >= 1,
        /// Seed of the random points.
        seed: u64 = 1, unit "",
        /// Truth length within this distance of the seam counts as covered.
        coverage_tolerance: f64 = 1.0, unit "mm" range > 0.0,
        /// Spacing of the dense samples for coverage and Hausdorff (exact to half of it).
        dense_step: f64 = 0.05, unit "mm" range > 0.0,
        /// Truth curve CSV (`x,y,z`), read when the `truth` port is not connected.
        truth_path: String = "", unit "",
    }
}

impl EvaluateAgainstTruth {
    fn options(&self) -> EvalOptions {
        EvalOptions {
            samples: self.samples,
            seed: self.seed,
            coverage_tolerance_mm: self.coverage_tolerance,
            dense_step_mm: self.dense_step,
        }
    }
}

impl Stage for EvaluateAgainstTruth {
    fn inputs(&self) -> Vec<PortSpec> {
        vec![
            PortSpec::new("seam", PortType::Polyline, "the extracted seam (dense)"),
            PortSpec::new(
                "truth",
                PortType::Polyline,
                "the ground-truth curve (else `truth_path`)",
            )
            .optional(),
            PortSpec::new(
                "trajectory",
                PortType::Trajectory,
                "torch poses to check against the truth's normals (n1, n2), optional",
            )
            .optional(),
        ]
    }
    fn outputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::new(
            "metrics",
            PortType::Metrics,
            "Table-1 figures, 3-D distances, coverage, Hausdorff (mm); pose figures (deg)",
        )]
    }
    fn run(&self, inputs: &Inputs, ctx: &mut StageContext) -> Result<Outputs, StageError> {
        let seam = inputs.polyline("seam")?;
        let from_file;
        let truth = match inputs.polyline_opt("truth")? {
            Some(t) => {
                if !self.truth_path.is_empty() {
                    ctx.warn(format!(
                        "`truth` is connected: truth_path {:?} is ignored",
                        self.truth_path
                    ));
                }
                t.as_ref()
            }
            None if self.truth_path.is_empty() => {
                return Err(StageError::Input {
                    port: "truth".into(),
                    msg: "not connected and no truth_path given".into(),
                });
            }
            None => {
                let path = Path::new(&self.truth_path);
                from_file = read_curve_csv(path).map_err(|e| file_error(path, e))?;
                &from_file
            }
        };
        let report = evaluate(truth, seam, &self.options()).map_err(|e| match e {
            EvalError::Curve { which, msg } => StageError::Input {
                port: which.to_string(),
                msg,
            },
            other => StageError::failed(other.to_string()),
        })?;
        let mut metrics = report.to_metrics();
        if let Some(traj) = inputs.trajectory_opt("trajectory")? {
            let poses = check_trajectory(traj, truth).map_err(|e| StageError::Input {
                port: "trajectory".into(),
                msg: e.to_string(),
            })?;
            for (name, m) in poses.to_metrics().values {
                metrics.insert(&format!("pose_{name}"), m.value, &m.unit);
            }
        }
        for (name, m) in &metrics.values {
            ctx.metric(name, m.value, &m.unit);
        }
        Ok(Outputs::new().with("metrics", Value::Metrics(Arc::new(metrics))))
    }
}

fn file_error(path: &Path, e: EvalError) -> StageError {
    match e {
        EvalError::Io { source, .. } => StageError::file(path, source),
        EvalError::Parse { line, msg, .. } => StageError::file(path, format!("line {line}: {msg}")),
        EvalError::File { msg, .. } => StageError::file(path, msg),
        other => StageError::failed(other.to_string()),
    }
}

#[cfg(test)]
mod tests {
    use std::f64::consts::TAU;

    use nalgebra::Point3;
    use seamflow_core::registry::Registry;
    use seamflow_core::value::Polyline;

    use super::*;
    use crate::eval::write_curve_csv;
    use seamflow_core::value::attributes::N1;

    fn circle(r: f64) -> Polyline {
        Polyline::new(
            (0..1000)
                .map(|i| {
                    let a = TAU * i as f64 / 1000.0;
                    Point3::new(r * a.cos(), r * a.sin(), 10.0)
                })
                .collect(),
            true,
        )
    }

    #[test]
    fn port_or_file_truth_and_metrics_logged() {
        let reg = Registry::builtin();
        let st = reg
            .instantiate("EvaluateAgainstTruth", &Default::default())
            .unwrap();
        let seam = Value::Polyline(Arc::new(circle(30.1)));
        let mut ctx = StageContext::new("eval", None);
        let out = st
            .run(
                &Inputs::new()
                    .with("seam", seam.clone())
                    .with("truth", Value::Polyline(Arc::new(circle(30.0)))),
                &mut ctx,
            )
            .unwrap();
        let Some(Value::Metrics(m)) = out.get("metrics") else {
            panic!("no metrics")
        };
        assert!((m.get("max_3d_mm").unwrap() - 0.1).abs() < 1e-4);
        assert_eq!(ctx.log().metrics.get("coverage"), Some(1.0));

        // no truth at all: a clear error naming the port
        let err = st
            .run(
                &Inputs::new().with("seam", seam.clone()),
                &mut StageContext::new("eval", None),
            )
            .unwrap_err();
        assert!(err.to_string().contains("truth"), "{err}");

        // truth from a file
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("truth.csv");
        write_curve_csv(&path, &circle(30.0)).unwrap();
        let mut p = serde_json::Map::new();
        p.insert(
            "truth_path".into(),
            path.to_string_lossy().into_owned().into(),
        );
        p.insert("samples".into(), 50.into());
        let st = reg.instantiate("EvaluateAgainstTruth", &p).unwrap();
        let mut ctx = StageContext::new("eval", None);
        st.run(&Inputs::new().with("seam", seam.clone()), &mut ctx)
            .unwrap();
        assert_eq!(ctx.log().metrics.get("samples"), Some(50.0));

        std::fs::write(&path, "x,y,z\n1,2\n").unwrap();
        let err = st
            .run(
                &Inputs::new().with("seam", seam),
                &mut StageContext::new("eval", None),
            )
            .unwrap_err();
        assert!(err.to_string().contains("line 2"), "{err}");

        p.insert("coverage_tolerance".into(), 0.0.into());
        assert!(reg.instantiate("EvaluateAgainstTruth", &p).is_err());
    }

    #[test]
    fn trajectory_port_adds_the_pose_figures() {
        use crate::torch::{PoseOptions, testutil::tee, torch_poses};
        let t = tee();
        let truth = t.path(&t.phis(0.1));
        let path = t.path(&t.phis(1.0));
        let mut traj = torch_poses(&path, &PoseOptions::default())
            .unwrap()
            .trajectory;
        let reg = Registry::builtin();
        let st = reg
            .instantiate("EvaluateAgainstTruth", &Default::default())
            .unwrap();
        let run = |traj: &seamflow_core::value::Trajectory| {
            let mut ctx = StageContext::new("eval", None);
            st.run(
                &Inputs::new()
                    .with("seam", Value::Polyline(Arc::new(path.clone())))
                    .with("truth", Value::Polyline(Arc::new(truth.clone())))
                    .with("trajectory", Value::Trajectory(Arc::new(traj.clone()))),
                &mut ctx,
            )
            .map(|_| ctx.log().metrics.clone())
        };
        let m = run(&traj).unwrap();
        assert!(m.get("pose_max_excess_jump_deg").unwrap().abs() < 0.01);
        assert!(m.get("pose_max_bisector_error_deg").unwrap() < 0.01);
        assert!(m.get("pose_max_true_jump_deg").unwrap() > 1.0);
        // one pose tilted 4° about its travel direction: Z error and excess both see it
        traj.poses[5].rotation *= nalgebra::UnitQuaternion::from_axis_angle(
            &nalgebra::Vector3::x_axis(),
            4f64.to_radians(),
        );
        let m = run(&traj).unwrap();
        assert!((m.get("pose_max_bisector_error_deg").unwrap() - 4.0).abs() < 0.01);
        assert!((m.get("pose_max_error_change_deg").unwrap() - 4.0).abs() < 0.05);
        // the tilt is partly across the true turning: the raw jump grows by less than 4°
        assert!(m.get("pose_max_excess_jump_deg").unwrap() > 1.5);
        // a truth without normals cannot judge poses: the error names the port
        let mut bare = truth.clone();
        bare.attrs.remove(N1);
        let mut ctx = StageContext::new("eval", None);
        let e = st
            .run(
                &Inputs::new()
                    .with("seam", Value::Polyline(Arc::new(path.clone())))
                    .with("truth", Value::Polyline(Arc::new(bare)))
                    .with("trajectory", Value::Trajectory(Arc::new(traj))),
                &mut ctx,
            )
            .unwrap_err()
            .to_string();
        assert!(e.contains("trajectory") && e.contains("normals"), "{e}");
    }
}
