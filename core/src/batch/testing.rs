//! Stages for the batch module's own tests: a writer without outputs and a cloud-to-polyline.

use std::sync::Arc;

use crate::stage::{Inputs, Outputs, PortSpec, Stage, StageContext, StageError};
use crate::stage_params;
use crate::value::{Polyline, PortType, Value};

stage_params! {
    /// Test writer: writes the point count to `path`; no outputs.
    pub struct TestWrite {
        /// File to write (relative to the output folder).
        path: String = "count.txt", unit "",
    }
}

impl Stage for TestWrite {
    fn inputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::cloud("cloud", "in")]
    }
    fn outputs(&self) -> Vec<PortSpec> {
        vec![]
    }
    fn run(&self, inputs: &Inputs, ctx: &mut StageContext) -> Result<Outputs, StageError> {
        let n = inputs.cloud("cloud")?.len();
        let p = ctx.output_path(&self.path)?;
        std::fs::write(&p, n.to_string()).map_err(|e| StageError::file(&p, e))?;
        Ok(Outputs::new())
    }
}

stage_params! {
    /// Test polyline: the cloud's points, in order, as a polyline.
    pub struct TestLine {
        /// Whether the polyline is closed.
        closed: bool = false, unit "",
        /// Give the polyline an attribute one value short (a broken stage).
        short_attr: bool = false, unit "",
    }
}

impl Stage for TestLine {
    fn inputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::cloud("cloud", "in")]
    }
    fn outputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::new("line", PortType::Polyline, "the points")]
    }
    fn run(&self, inputs: &Inputs, _: &mut StageContext) -> Result<Outputs, StageError> {
        let c = inputs.nonempty_cloud("cloud")?;
        let pts: Vec<_> = c.points().iter().map(|p| p.cast::<f64>()).collect();
        let mut line = Polyline::new(pts, self.closed);
        if self.short_attr {
            line.attrs
                .set_scalars("weight", vec![1.0; line.points.len() - 1]);
        }
        Ok(Outputs::new().with("line", Value::Polyline(Arc::new(line))))
    }
}

stage_params! {
    /// Test reader: the file at `path` holds a number n; outputs n points along x.
    pub struct TestRead {
        /// The file.
        path: String = "", unit "",
    }
}

impl Stage for TestRead {
    fn inputs(&self) -> Vec<PortSpec> {
        vec![]
    }
    fn outputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::cloud("cloud", "points")]
    }
    fn run(&self, _: &Inputs, _: &mut StageContext) -> Result<Outputs, StageError> {
        let p = std::path::Path::new(&self.path);
        let text = std::fs::read_to_string(p).map_err(|e| StageError::file(p, e))?;
        let n: usize = text
            .trim()
            .parse()
            .map_err(|e| StageError::file(p, format!("not a count: {e}")))?;
        let pts = (0..n)
            .map(|i| nalgebra::Point3::new(i as f32, 0.0, 0.0))
            .collect();
        Ok(Outputs::cloud(crate::PointCloud::from_points(pts)))
    }
}
