//! `ReadCloud`: load a PLY, PCD or XYZ/CSV file (see [`seamflow_core::io::read_cloud`]),
//! in a given unit or with the unit decided from the extent (`units: "auto"`), and measure
//! the point spacing.
//!
//! **The `auto` rule.** The file is read unscaled; if its bounding-box diagonal is below
//! [`AUTO_METRES_BELOW`] (5 file units) it is taken as metres, else as mm. A weld part a few
//! hundred mm across has a diagonal well under 5 in metres and well over 5 in mm, and so does a
//! whole fixture scene up to ~3 m on a side. It fails for parts under 5 mm across written in mm
//! (read as metres: 1000× too big) and for scenes over 5 m across written in metres (read as
//! mm: 1000× too small); centimetre and inch files are never detected. The decision is logged
//! (tracing `info`, a warning and the metric `units_scale` in report.json), and a second
//! warning is given when the measured spacing under the decision falls outside 0.01–50 mm,
//! the range of real scanners: a hint that the rule guessed wrong.

use std::path::Path;

use seamflow_core::PointCloud;
use seamflow_core::io::{NonFinite, ReadOptions, read_cloud, unit_scale};
use seamflow_core::spacing::median_spacing;
use seamflow_core::stage::{Inputs, Outputs, PortSpec, Stage, StageContext, StageError};
use seamflow_core::stage_params;

/// `units: "auto"` takes a file whose bounding-box diagonal is below this (file units) as metres.
pub const AUTO_METRES_BELOW: f64 = 5.0;
/// Point spacings (mm) a real scanner plausibly delivers; outside, `auto` warns.
const PLAUSIBLE_SPACING_MM: (f64, f64) = (0.01, 50.0);

stage_params! {
    /// Read a point cloud from a PLY (ascii / binary), PCD (ascii / binary /
    /// binary_compressed) or XYZ/CSV/PTS file, chosen by extension; coordinates are scaled to mm.
    /// Reports the extent (bounding-box diagonal) and the median point spacing as metrics.
    pub struct ReadCloud {
        /// The file; a relative path resolves against the current directory.
        path: String = "", unit "",
        /// Length unit of the file's coordinates: mm, cm, m or in (PCL and ROS data are in m),
        /// or "auto": metres if the bounding-box diagonal is below 5 file units, else mm
        /// (the decision is logged as a warning).
        units: String = "mm", unit "",
        /// Points with a NaN/inf coordinate: `drop` (counted as dropped_non_finite) or `fail`.
        on_non_finite: String = "drop", unit "",
        /// Measure the median nearest-neighbour spacing (metric `median_spacing`, one k-NN pass).
        spacing: bool = true, unit "",
    }
}

/// What `units: "auto"` decided for a cloud read unscaled.
#[derive(Debug, Clone, PartialEq)]
pub struct AutoUnits {
    /// `"m"` or `"mm"`.
    pub unit: &'static str,
    /// mm per file unit: 1000 or 1.
    pub scale: f64,
    /// Bounding-box diagonal in file units.
    pub extent: f64,
}

/// The `auto` rule (see the module doc) for a cloud in file units.
pub fn auto_units(cloud: &PointCloud) -> AutoUnits {
    let extent = diagonal(cloud);
    if extent < AUTO_METRES_BELOW {
        AutoUnits {
            unit: "m",
            scale: 1000.0,
            extent,
        }
    } else {
        AutoUnits {
            unit: "mm",
            scale: 1.0,
            extent,
        }
    }
}

/// Bounding-box diagonal (0 for an empty cloud).
fn diagonal(cloud: &PointCloud) -> f64 {
    cloud
        .bounds()
        .map_or(0.0, |(lo, hi)| f64::from((hi - lo).norm()))
}

impl ReadCloud {
    /// `None` scale: decide from the extent.
    fn options(&self) -> Result<(Option<f64>, ReadOptions), String> {
        let auto = self.units.trim().eq_ignore_ascii_case("auto");
        let scale = if auto {
            None
        } else {
            Some(unit_scale(&self.units).map_err(|e| format!("units: {e} or auto"))?)
        };
        let non_finite =
            NonFinite::parse(&self.on_non_finite).map_err(|e| format!("on_non_finite: {e}"))?;
        Ok((
            scale,
            ReadOptions {
                scale: scale.unwrap_or(1.0),
                non_finite,
            },
        ))
    }
}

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
        let (scale, opts) = self.options().map_err(StageError::Failed)?;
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
        let mut cloud = report.cloud;
        let scale = match scale {
            Some(s) => s,
            None => {
                let d = auto_units(&cloud);
                tracing::info!(
                    file = %path.display(), extent = d.extent, unit = d.unit,
                    "units auto: bounding-box diagonal {:.4} file units {} {AUTO_METRES_BELOW} → {}",
                    d.extent, if d.unit == "m" { "<" } else { "≥" }, d.unit
                );
                ctx.warn(format!(
                    "{}: units \"auto\": bounding-box diagonal {:.4} file units {} {AUTO_METRES_BELOW}, \
                     read as {} ({} mm per unit); set `units` to override",
                    path.display(),
                    d.extent,
                    if d.unit == "m" { "<" } else { "≥" },
                    if d.unit == "m" { "metres" } else { "millimetres" },
                    d.scale
                ));
                if d.scale != 1.0 {
                    cloud = cloud.scaled(d.scale as f32);
                }
                d.scale
            }
        };
        ctx.metric("units_scale", scale, "mm per file unit");
        ctx.metric("extent", diagonal(&cloud), "mm");
        if let Some(s) = self
            .spacing
            .then(|| median_spacing(cloud.points()))
            .flatten()
        {
            ctx.metric("median_spacing", s, "mm");
            let (lo, hi) = PLAUSIBLE_SPACING_MM;
            if !(lo..=hi).contains(&s) {
                ctx.warn(format!(
                    "{}: the median point spacing is {s:.4} mm, outside the {lo}–{hi} mm of \
                     real scanners: are the units ({}) right?",
                    path.display(),
                    self.units
                ));
            }
        }
        tracing::debug!(file = %path.display(), format = %report.format, "read");
        Ok(Outputs::cloud(cloud))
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
        // The dropped point, and two points 1.7 m apart: an implausible spacing.
        let w = &ctx.log().warnings;
        assert!(
            w.len() == 2 && w[0].contains("dropped 1") && w[1].contains("spacing"),
            "{w:?}"
        );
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
        assert!(
            e.contains("units") && e.contains("`ft`") && e.contains("auto"),
            "{e}"
        );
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

    fn run_read(p: &std::path::Path, units: &str) -> (seamflow_core::stage::StageLog, PointCloud) {
        let stage = Registry::builtin()
            .instantiate(
                "ReadCloud",
                &params(json!({"path": p.to_str().unwrap(), "units": units})),
            )
            .unwrap();
        let mut ctx = StageContext::new("read", None);
        let out = stage.run(&Inputs::new(), &mut ctx).unwrap();
        let seamflow_core::Value::Cloud(c) = out.get("cloud").unwrap() else {
            panic!("not a cloud")
        };
        (ctx.log().clone(), (**c).clone())
    }

    /// A 0.3 × 0.2 m plate sampled every 2 mm, written in `scale` units per mm.
    fn plate(scale: f32) -> PointCloud {
        let mut pts = Vec::new();
        for i in 0..150 {
            for j in 0..100 {
                pts.push(Point3::new(
                    i as f32 * 2.0 * scale,
                    j as f32 * 2.0 * scale,
                    5.0 * scale,
                ));
            }
        }
        PointCloud::from_points(pts)
    }

    #[test]
    fn auto_units_decide_from_the_extent_and_say_so() {
        let dir = tempfile::tempdir().unwrap();
        for (name, scale, unit) in [("m.pcd", 0.001f32, "m"), ("mm.pcd", 1.0, "mm")] {
            let p = dir.path().join(name);
            write_cloud(&p, &plate(scale), WriteFormat::Pcd).unwrap();
            let (log, c) = run_read(&p, "auto");
            // Read back in mm either way: the far corner is (298, 198, 5) mm.
            let far = c.points().iter().fold(0.0f32, |m, q| m.max(q.x));
            assert!((far - 298.0).abs() < 1e-2, "{name}: {far}");
            let expect = if unit == "m" { 1000.0 } else { 1.0 };
            assert_eq!(log.metrics.get("units_scale"), Some(expect), "{name}");
            let spacing = log.metrics.get("median_spacing").unwrap();
            assert!((spacing - 2.0).abs() < 1e-3, "{name}: {spacing}");
            let extent = log.metrics.get("extent").unwrap();
            assert!((extent - (298f64.hypot(198.0))).abs() < 0.05, "{extent}");
            assert!(
                log.warnings
                    .iter()
                    .any(|w| w.contains("auto") && w.contains(name)),
                "{:?}",
                log.warnings
            );
        }
        // The failure case the rule documents: a 4 mm part in mm is taken as metres, and the
        // implausible spacing (2 m) is flagged.
        let p = dir.path().join("tiny.xyz");
        std::fs::write(&p, "0 0 0\n2 0 0\n0 2 0\n2 2 0\n").unwrap();
        let (log, _) = run_read(&p, "auto");
        assert_eq!(log.metrics.get("units_scale"), Some(1000.0));
        assert!(
            log.warnings.iter().any(|w| w.contains("spacing")),
            "{:?}",
            log.warnings
        );
        // An explicit unit logs no decision.
        let (log, _) = run_read(&dir.path().join("mm.pcd"), "mm");
        assert!(log.warnings.is_empty(), "{:?}", log.warnings);
    }
}
