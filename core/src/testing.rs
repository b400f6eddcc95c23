//! Stages used only by the core's own tests (the real stages live in seamflow-plugins).

use std::sync::Arc;

use nalgebra::Point3;

use crate::stage::{Inputs, Outputs, PortSpec, Stage, StageContext, StageError};
use crate::value::{Metrics, PortType, Value};
use crate::{PointCloud, stage_params};

stage_params! {
    /// Test source: `n` points along x.
    pub struct TestSource {
        /// Number of points.
        n: usize = 10, unit "",
        /// Spacing.
        spacing: f64 = 1.0, unit "mm" range > 0.0,
    }
}

impl Stage for TestSource {
    fn inputs(&self) -> Vec<PortSpec> {
        vec![]
    }
    fn outputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::cloud("cloud", "points")]
    }
    fn run(&self, _: &Inputs, _: &mut StageContext) -> Result<Outputs, StageError> {
        let pts = (0..self.n)
            .map(|i| Point3::new(i as f32 * self.spacing as f32, 0.0, 0.0))
            .collect();
        Ok(Outputs::cloud(PointCloud::from_points(pts)))
    }
}

stage_params! {
    /// Test filter: scales coordinates; optionally fails or panics.
    pub struct TestScale {
        /// Factor.
        factor: f64 = 2.0, unit "",
        /// Fail with this message when non-empty.
        fail: String = "", unit "",
        /// Panic instead.
        panic: bool = false, unit "",
    }
}

impl Stage for TestScale {
    fn inputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::cloud("cloud", "in")]
    }
    fn outputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::cloud("cloud", "out")]
    }
    fn run(&self, inputs: &Inputs, _: &mut StageContext) -> Result<Outputs, StageError> {
        if self.panic {
            panic!("test panic");
        }
        if !self.fail.is_empty() {
            return Err(StageError::failed(self.fail.clone()));
        }
        let c = inputs.nonempty_cloud("cloud")?;
        let f = self.factor as f32;
        Ok(Outputs::cloud(
            c.with_points(c.points().iter().map(|p| p * f).collect()),
        ))
    }
}

stage_params! {
    /// Test sink: counts points of all inputs, writes a file when `path` is set.
    pub struct TestSink {
        /// File to write (relative to the output folder).
        path: String = "", unit "",
    }
}

impl Stage for TestSink {
    fn inputs(&self) -> Vec<PortSpec> {
        vec![
            PortSpec::cloud("clouds", "any number").many(),
            PortSpec::new("extra", PortType::Metrics, "optional").optional(),
        ]
    }
    fn outputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::new("metrics", PortType::Metrics, "point count")]
    }
    fn run(&self, inputs: &Inputs, ctx: &mut StageContext) -> Result<Outputs, StageError> {
        let n: usize = inputs.clouds("clouds")?.iter().map(|c| c.len()).sum();
        if !self.path.is_empty() {
            let p = ctx.output_path(&self.path)?;
            std::fs::write(&p, n.to_string()).map_err(|e| StageError::file(&p, e))?;
        }
        let mut m = Metrics::default();
        m.insert("points", n as f64, "");
        ctx.metric("points", n as f64, "");
        Ok(Outputs::new().with("metrics", Value::Metrics(Arc::new(m))))
    }
}
