//! Hand-eye calibration (METHOD.md §1): from robot poses and the calibration target's poses in
//! the camera, find X = flange_T_camera, the matrix the `Transform` stage composes as
//! `base_T_flange * flange_T_camera`.
//!
//! - [`hand_eye`]: the AX = XB solvers (Tsai–Lenz, Park–Martin) and their residuals.
//! - [`poses`]: reading pose files.
//!
//! [`hand_eye_report`] is what `seamflow calib hand-eye` prints.

pub mod hand_eye;
pub mod poses;

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use nalgebra::Isometry3;

use hand_eye::tsai_lenz_from_pairs;
use hand_eye::{
    Residuals, motion_pairs, park_martin_from_pairs, residuals, rotation_axis_spread_deg,
};

/// What can go wrong in calibration.
#[derive(Debug, thiserror::Error)]
pub enum CalibError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}:{line}: {msg}")]
    Parse {
        path: String,
        line: usize,
        msg: String,
    },
    #[error("{0}")]
    Input(String),
    /// The poses cannot determine X (too few, or rotations about one axis only).
    #[error("degenerate poses: {0}")]
    Degenerate(String),
    #[error("unknown hand-eye method `{0}`: use tsai-lenz or park-martin")]
    UnknownMethod(String),
}

/// The AX = XB solver.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HandEyeMethod {
    TsaiLenz,
    ParkMartin,
}

impl HandEyeMethod {
    /// `tsai-lenz` or `park-martin` (underscores accepted).
    pub fn parse(s: &str) -> Result<Self, CalibError> {
        match s.to_ascii_lowercase().replace('_', "-").as_str() {
            "tsai-lenz" | "tsai" => Ok(Self::TsaiLenz),
            "park-martin" | "park" => Ok(Self::ParkMartin),
            _ => Err(CalibError::UnknownMethod(s.to_string())),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::TsaiLenz => "Tsai–Lenz",
            Self::ParkMartin => "Park–Martin",
        }
    }

    fn other(self) -> Self {
        match self {
            Self::TsaiLenz => Self::ParkMartin,
            Self::ParkMartin => Self::TsaiLenz,
        }
    }
}

/// A solved calibration with its diagnostics.
#[derive(Debug, Clone, PartialEq)]
pub struct HandEyeCalibration {
    pub method: HandEyeMethod,
    /// flange_T_camera, mm.
    pub x: Isometry3<f64>,
    pub residuals: Residuals,
    pub poses: usize,
    pub pairs: usize,
    /// Spread of the robot motions' rotation axes (degrees); small means poorly conditioned.
    pub axis_spread_deg: f64,
    /// How far the other solver's X is (degrees, mm): a cheap consistency check.
    pub cross_check: (f64, f64),
}

/// Solve with `method` and compute the diagnostics.
pub fn calibrate(
    robot: &[Isometry3<f64>],
    target: &[Isometry3<f64>],
    method: HandEyeMethod,
) -> Result<HandEyeCalibration, CalibError> {
    let pairs = motion_pairs(robot, target)?;
    let solve = |m: HandEyeMethod| match m {
        HandEyeMethod::TsaiLenz => tsai_lenz_from_pairs(&pairs),
        HandEyeMethod::ParkMartin => park_martin_from_pairs(&pairs),
    };
    let x = solve(method)?;
    let other = solve(method.other())?;
    let cross_check = (
        x.rotation.angle_to(&other.rotation).to_degrees(),
        (x.translation.vector - other.translation.vector).norm(),
    );
    Ok(HandEyeCalibration {
        method,
        x,
        residuals: residuals(robot, target, &x)?,
        poses: robot.len(),
        pairs: pairs.len(),
        axis_spread_deg: rotation_axis_spread_deg(&pairs),
        cross_check,
    })
}

/// Read both pose files (translations × `scale`), solve, and render the result for the CLI:
/// X as a 4×4 matrix in mm, its quaternion and rpy, the `hand_eye` parameter for `Transform`,
/// and the residuals with units.
pub fn hand_eye_report(
    robot_path: impl AsRef<Path>,
    target_path: impl AsRef<Path>,
    method: &str,
    scale: f64,
) -> Result<String, CalibError> {
    let method = HandEyeMethod::parse(method)?;
    let robot = poses::read_poses(robot_path.as_ref(), scale)?;
    let target = poses::read_poses(target_path.as_ref(), scale)?;
    let cal = calibrate(&robot, &target, method)?;
    Ok(render(&cal))
}

/// The text report of a calibration.
pub fn render(cal: &HandEyeCalibration) -> String {
    let mut s = String::new();
    let x = cal.x.to_homogeneous();
    let q = cal.x.rotation;
    let (roll, pitch, yaw) = q.euler_angles();
    let r = &cal.residuals;
    let _ = writeln!(
        s,
        "hand-eye calibration, eye-in-hand (AX = XB), method {}",
        cal.method.name()
    );
    let _ = writeln!(
        s,
        "stations: {} ({} motion pairs); rotation-axis spread {:.1} deg",
        cal.poses, cal.pairs, cal.axis_spread_deg
    );
    let _ = writeln!(s, "\nX = flange_T_camera (translation in mm):");
    for i in 0..4 {
        let _ = writeln!(
            s,
            "  [ {:>10.6} {:>10.6} {:>10.6} {:>12.4} ]",
            x[(i, 0)],
            x[(i, 1)],
            x[(i, 2)],
            x[(i, 3)]
        );
    }
    let _ = writeln!(
        s,
        "quaternion (w, x, y, z): {:.9} {:.9} {:.9} {:.9}",
        q.w, q.i, q.j, q.k
    );
    let _ = writeln!(
        s,
        "rpy_deg (fixed X, Y, Z): {:.6} {:.6} {:.6}",
        roll.to_degrees(),
        pitch.to_degrees(),
        yaw.to_degrees()
    );
    let values: Vec<String> = x.transpose().iter().map(|v| format!("{v:.9}")).collect();
    let _ = writeln!(
        s,
        "Transform parameter:  hand_eye: [{}],",
        values.join(", ")
    );
    let _ = writeln!(
        s,
        "\nresiduals |A X - X B| over {} pairs: rotation rms {:.4} deg, max {:.4} deg; \
         translation rms {:.4} mm, max {:.4} mm",
        r.pairs.len(),
        r.rotation_rms_deg,
        r.rotation_max_deg,
        r.translation_rms_mm,
        r.translation_max_mm
    );
    let _ = writeln!(
        s,
        "target in the base frame, per station vs their mean: rotation rms {:.4} deg, \
         translation rms {:.4} mm",
        r.pose_rotation_rms_deg, r.pose_translation_rms_mm
    );
    let mut worst: Vec<_> = r.poses.iter().collect();
    worst.sort_by(|a, b| b.translation_mm.total_cmp(&a.translation_mm));
    let _ = writeln!(s, "stations farthest from the mean (1-based):");
    for p in worst.iter().take(5) {
        let _ = writeln!(
            s,
            "  station {:>3}: {:.4} deg, {:.4} mm",
            p.index + 1,
            p.rotation_deg,
            p.translation_mm
        );
    }
    let _ = writeln!(
        s,
        "cross-check: {} gives an X {:.4} deg and {:.4} mm away",
        cal.method.other().name(),
        cal.cross_check.0,
        cal.cross_check.1
    );
    if r.rotation_rms_deg > 1.0 {
        let _ = writeln!(
            s,
            "WARNING: rotation residuals above 1 deg: check that robot poses are base_T_flange \
             and target poses camera_T_target (not inverted), listed in the same station order"
        );
    }
    if cal.axis_spread_deg < 10.0 {
        let _ = writeln!(
            s,
            "WARNING: the robot motions rotate about nearly parallel axes ({:.1} deg spread): X \
             is poorly conditioned; add stations tilted about other axes",
            cal.axis_spread_deg
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::hand_eye::tests::{stations, true_x};
    use super::*;

    fn write_quaternions(path: &Path, poses: &[Isometry3<f64>], metres: bool) {
        let k = if metres { 1e-3 } else { 1.0 };
        let mut s = String::from("# x, y, z, qw, qx, qy, qz\nx,y,z,qw,qx,qy,qz\n");
        for p in poses {
            let t = p.translation.vector * k;
            let q = p.rotation;
            let _ = writeln!(
                s,
                "{:.15e},{:.15e},{:.15e},{:.17},{:.17},{:.17},{:.17}",
                t.x, t.y, t.z, q.w, q.i, q.j, q.k
            );
        }
        std::fs::write(path, s).unwrap();
    }

    fn write_matrices(path: &Path, poses: &[Isometry3<f64>], metres: bool) {
        let k = if metres { 1e-3 } else { 1.0 };
        let mut s = String::new();
        for p in poses {
            let mut m = p.to_homogeneous();
            for i in 0..3 {
                m[(i, 3)] *= k;
            }
            let v: Vec<String> = m.transpose().iter().map(|v| format!("{v:.17e}")).collect();
            let _ = writeln!(s, "{}", v.join(" "));
        }
        std::fs::write(path, s).unwrap();
    }

    #[test]
    fn report_from_files_recovers_x() {
        let dir = tempfile::tempdir().unwrap();
        let (robot, target) = stations(12, 30.0, 0.0, 0.0, 42);
        let (rp, tp) = (dir.path().join("robot.csv"), dir.path().join("target.txt"));
        write_quaternions(&rp, &robot, true);
        write_matrices(&tp, &target, true);
        let text = hand_eye_report(&rp, &tp, "tsai-lenz", 1000.0).unwrap();
        assert!(text.contains("method Tsai–Lenz"), "{text}");
        assert!(text.contains("stations: 12 (66 motion pairs)"), "{text}");
        // The matrix translation column, in mm.
        assert!(text.contains("-136.9000 ]"), "{text}");
        assert!(text.contains("hand_eye: ["), "{text}");
        assert!(!text.contains("WARNING"), "{text}");

        let robot2 = poses::read_poses(&rp, 1000.0).unwrap();
        let target2 = poses::read_poses(&tp, 1000.0).unwrap();
        for m in [HandEyeMethod::TsaiLenz, HandEyeMethod::ParkMartin] {
            let cal = calibrate(&robot2, &target2, m).unwrap();
            assert!(cal.x.rotation.angle_to(&true_x().rotation) < 1e-9);
            assert!((cal.x.translation.vector - true_x().translation.vector).norm() < 1e-7);
            assert!(cal.cross_check.1 < 1e-7);
        }
        assert!(matches!(
            hand_eye_report(&rp, &tp, "daniilidis", 1000.0),
            Err(CalibError::UnknownMethod(_))
        ));
    }

    /// The `hand_eye` line of the report is accepted by the `Transform` stage as is.
    #[test]
    fn report_hand_eye_line_feeds_the_transform_stage() {
        let (robot, target) = stations(8, 30.0, 0.0, 0.0, 5);
        let cal = calibrate(&robot, &target, HandEyeMethod::ParkMartin).unwrap();
        let text = render(&cal);
        let line = text.lines().find(|l| l.contains("hand_eye: [")).unwrap();
        let inner = line.split('[').nth(1).unwrap().split(']').next().unwrap();
        let v: Vec<f64> = inner
            .split(',')
            .map(|t| t.trim().parse().unwrap())
            .collect();
        let mut p = serde_json::Map::new();
        p.insert("hand_eye".into(), serde_json::json!(v));
        let reg = seamflow_core::registry::Registry::builtin();
        assert!(reg.instantiate("Transform", &p).is_ok());
    }
}
