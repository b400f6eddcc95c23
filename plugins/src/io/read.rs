//! `ReadCloud`: load a PLY, PCD or XYZ/CSV file (see [`seamflow_core::io::read_cloud`]).

use std::path::Path;

use seamflow_core::io::{NonFinite, ReadOptions, read_cloud, unit_scale};
use seamflow_core::stage::{Inputs, Outputs, PortSpec, Stage, StageContext, StageError};
use seamflow_core::stage_params;

stage_params! {
    /// Read a point cloud from a PLY (ascii / binary), PCD (ascii / binary /
    /// binary_compressed) or XYZ/CSV/PTS file, chosen by extension; coordinates are scaled to mm.
    pub struct ReadCloud {
        /// The file; a relative path resolves against the current directory.
        path: String = "", unit "",
        /// Length unit of the file's coordinates: mm, cm, m or in (PCL and ROS data are in m).
        units: String = "mm", unit "",
        /// Points with a NaN/inf coordinate: `drop` (counted as dropped_non_finite) or `fail`.
        on_non_finite: String = "drop", unit "",
    }
}

impl ReadCloud {
    fn options(&self) -> Result<ReadOptions, String> {
        let scale = unit_scale(&self.units).map_err(|e| format!("units: {e}"))?;
        let non_finite =
            NonFinite::parse(&self.on_non_finite).map_err(|e| format!("on_non_finite: {e}"))?;
        Ok(ReadOptions { scale, non_finite })
    }
}

#[typetag::deserialize]
impl Stage for ReadCloud {
    fn inputs(&self) -> Vec<PortSpec> {
        Vec::new()
    }
    fn outputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::cloud("cloud", "the points read, in mm")]
    }
    fn validate(&self) -> Result<(), String> {
        if self.path.trim().is_empty() {
            return Err("path: give the file to read".into());
        }
        self.options().map(|_| ())
    }
    fn run(&self, _inputs: &Inputs, ctx: &mut StageContext) -> Result<Outputs, StageError> {
        let opts = self.options().map_err(StageError::Failed)?;
        let path = Path::new(&self.path);
        let report = read_cloud(path, &opts).map_err(|e| StageError::Failed(e.to_string()))?;
        let dropped = report.dropped_non_finite;
        ctx.count("dropped_non_finite", dropped as u64);
        if dropped > 0 {
            ctx.warn(format!(
                "{}: dropped {dropped} points with NaN/inf coordinates",
                path.display()
            ));
        }
        if report.cloud.is_empty() {
            return Err(StageError::file(
                path,
                format!("no points to read ({})", report.format),
            ));
        }
        tracing::debug!(file = %path.display(), format = %report.format, "read");
        Ok(Outputs::cloud(report.cloud))
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::Point3;
    use seamflow_core::PointCloud;
    use seamflow_core::io::{WriteFormat, write_cloud};
    use seamflow_core::registry::Registry;
    use serde_json::json;

    use super::*;

    fn params(v: serde_json::Value) -> serde_json::Map<String, serde_json::Value> {
        v.as_object().unwrap().clone()
    }

    #[test]
    fn reads_in_metres_and_counts_dropped_points() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("scan.xyz");
        std::fs::write(&p, "0.001 0.002 0.003\nnan 0 0\n1 1 1\n").unwrap();
        let stage = Registry::builtin()
            .instantiate(
                "ReadCloud",
                &params(json!({"path": p.to_str().unwrap(), "units": "m"})),
            )
            .unwrap();
        let mut ctx = StageContext::new("read", None);
        let out = stage.run(&Inputs::new(), &mut ctx).unwrap();
        let seamflow_core::Value::Cloud(c) = out.get("cloud").unwrap() else {
            panic!("not a cloud")
        };
        assert_eq!(c.len(), 2);
        assert!((c.points()[0] - Point3::new(1.0, 2.0, 3.0)).norm() < 1e-5);
        assert_eq!(ctx.log().counts["dropped_non_finite"], 1);
        assert_eq!(ctx.log().warnings.len(), 1);
    }

    #[test]
    fn fail_mode_and_errors_name_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("bad.ply");
        let cloud = PointCloud::from_points(vec![Point3::new(f32::NAN, 0.0, 0.0)]);
        write_cloud(&p, &cloud, WriteFormat::PlyAscii).unwrap();
        let reg = Registry::builtin();
        let stage = reg
            .instantiate(
                "ReadCloud",
                &params(json!({"path": p.to_str().unwrap(), "on_non_finite": "fail"})),
            )
            .unwrap();
        let e = stage
            .run(&Inputs::new(), &mut StageContext::new("r", None))
            .unwrap_err()
            .to_string();
        assert!(e.contains("bad.ply") && e.contains("line 9"), "{e}");
        // Dropping the only point leaves nothing: a clear error, not an empty cloud.
        let stage = reg
            .instantiate("ReadCloud", &params(json!({"path": p.to_str().unwrap()})))
            .unwrap();
        let e = stage
            .run(&Inputs::new(), &mut StageContext::new("r", None))
            .unwrap_err()
            .to_string();
        assert!(e.contains("no points"), "{e}");
    }

    #[test]
    fn parameters_are_validated() {
        let reg = Registry::builtin();
        let e = reg
            .instantiate(
                "ReadCloud",
                &params(json!({"path": "a.ply", "units": "ft"})),
            )
            .unwrap_err()
            .to_string();
        assert!(e.contains("units") && e.contains("`ft`"), "{e}");
        let e = reg
            .instantiate(
                "ReadCloud",
                &params(json!({"path": "a.ply", "on_non_finite": "skip"})),
            )
            .unwrap_err()
            .to_string();
        assert!(e.contains("on_non_finite"), "{e}");
        assert!(reg.instantiate("ReadCloud", &params(json!({}))).is_err());
    }
}
