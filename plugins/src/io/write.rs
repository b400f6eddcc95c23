//! `WriteCloud`: save a cloud as PLY, PCD or XYZ/CSV (see [`seamflow_core::io::write_cloud`]).

use std::path::Path;

use seamflow_core::io::{WriteFormat, write_cloud};
use seamflow_core::stage::{Inputs, Outputs, PortSpec, Stage, StageContext, StageError};
use seamflow_core::stage_params;

stage_params! {
    /// Write the cloud to a file; the runner moves it into place only when the whole run
    /// succeeds. Format `auto` follows the extension (.ply binary, .pcd binary, .xyz/.txt, .csv).
    pub struct WriteCloud {
        /// The file; a relative path resolves in the run's output folder.
        path: String = "", unit "",
        /// auto, ply, ply_ascii, pcd, pcd_compressed, pcd_ascii, xyz or csv.
        format: String = "auto", unit "",
    }
}

impl WriteCloud {
    fn resolved_format(&self) -> Result<WriteFormat, String> {
        if self.format.eq_ignore_ascii_case("auto") {
            WriteFormat::for_path(Path::new(&self.path)).map_err(|e| format!("path: {e}"))
        } else {
            WriteFormat::parse(&self.format).map_err(|e| format!("format: {e}"))
        }
    }
}

impl Stage for WriteCloud {
    fn inputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::cloud("cloud", "the cloud to write")]
    }
    fn outputs(&self) -> Vec<PortSpec> {
        Vec::new()
    }
    fn validate(&self) -> Result<(), String> {
        if self.path.trim().is_empty() {
            return Err("path: give the file to write".into());
        }
        self.resolved_format().map(|_| ())
    }
    fn run(&self, inputs: &Inputs, ctx: &mut StageContext) -> Result<Outputs, StageError> {
        let cloud = inputs.cloud("cloud")?;
        let format = self.resolved_format().map_err(StageError::Failed)?;
        let tmp = ctx.output_path(&self.path)?;
        write_cloud(&tmp, cloud, format).map_err(|e| StageError::Failed(e.to_string()))?;
        Ok(Outputs::new())
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use nalgebra::{Point3, Vector3};
    use seamflow_core::io::{ReadOptions, read_cloud};
    use seamflow_core::registry::Registry;
    use seamflow_core::{PointCloud, Value};
    use serde_json::json;

    use super::*;

    fn params(v: serde_json::Value) -> serde_json::Map<String, serde_json::Value> {
        v.as_object().unwrap().clone()
    }

    #[test]
    fn writes_only_when_committed() {
        let dir = tempfile::tempdir().unwrap();
        let cloud = PointCloud::from_points(vec![Point3::new(1.0, 2.0, 3.0)])
            .with_normals(vec![Vector3::z()])
            .unwrap();
        let inputs = Inputs::new().with("cloud", Value::Cloud(Arc::new(cloud)));
        for (name, format) in [("out/a.pcd", "auto"), ("b.txt", "ply_ascii")] {
            let stage = Registry::builtin()
                .instantiate(
                    "WriteCloud",
                    &params(json!({"path": name, "format": format})),
                )
                .unwrap();
            let mut ctx = StageContext::new("w", Some(dir.path().to_path_buf()));
            let out = stage.run(&inputs, &mut ctx).unwrap();
            assert!(out.ports.is_empty());
            let target = dir.path().join(name);
            assert!(!target.exists(), "written before the run committed");
            ctx.commit_files().unwrap();
            // `b.txt` holds a PLY: read it back under a .ply name.
            let check = if name.ends_with(".txt") {
                let p = dir.path().join("b.ply");
                std::fs::copy(&target, &p).unwrap();
                p
            } else {
                target
            };
            let r = read_cloud(&check, &ReadOptions::default()).unwrap();
            assert_eq!(r.cloud.points(), &[Point3::new(1.0, 2.0, 3.0)]);
            assert_eq!(r.cloud.normals().unwrap(), &[Vector3::z()]);
        }
    }

    #[test]
    fn discarded_runs_leave_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let inputs = Inputs::new().with(
            "cloud",
            Value::Cloud(Arc::new(PointCloud::from_points(vec![Point3::origin()]))),
        );
        let stage = Registry::builtin()
            .instantiate("WriteCloud", &params(json!({"path": "c.ply"})))
            .unwrap();
        let mut ctx = StageContext::new("w", Some(dir.path().to_path_buf()));
        stage.run(&inputs, &mut ctx).unwrap();
        ctx.discard_files();
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }

    #[test]
    fn parameters_are_validated() {
        let reg = Registry::builtin();
        let e = reg
            .instantiate("WriteCloud", &params(json!({"path": "a.las"})))
            .unwrap_err()
            .to_string();
        assert!(e.contains("path") && e.contains(".las"), "{e}");
        let e = reg
            .instantiate(
                "WriteCloud",
                &params(json!({"path": "a.ply", "format": "vtk"})),
            )
            .unwrap_err()
            .to_string();
        assert!(e.contains("format") && e.contains("`vtk`"), "{e}");
    }
}
