//! `Transform`: move a cloud by a rigid transform — a robot pose, optionally composed with the
//! hand-eye matrix, `base_T_camera = base_T_flange(pose) * flange_T_camera` (METHOD.md §1).
//!
//! Also the rigid-matrix helpers shared with [`crate::calib`]: parsing a row-major 4×4 into an
//! [`Isometry3`] with an orthonormality check, and projecting a rounded matrix onto the nearest
//! rotation.

use nalgebra::Vector3;
use nalgebra::{Isometry3, Matrix3, Point3, Quaternion, Rotation3, Translation3, UnitQuaternion};
use rayon::prelude::*;
use seamflow_core::params::{InRange, Range};
use seamflow_core::stage::{Inputs, Outputs, PortSpec, Stage, StageContext, StageError};
use seamflow_core::{PointCloud, PortType, Value, stage_params};

/// Largest deviation of `RᵀR` from `I` (and of `det R` from 1) accepted as rigid.
pub const RIGID_TOLERANCE: f64 = 1e-6;
/// Largest deviation that `orthonormalize` will repair (rounded printouts, like the paper's
/// 4-digit hand-eye matrix, deviate by ~2e-4); beyond it the matrix has scale or shear.
pub const ORTHONORMALIZE_LIMIT: f64 = 1e-2;

stage_params! {
    /// Rigid transform of a cloud (positions and normals). The pose is given as a row-major 4×4
    /// `matrix`, or as `translation` plus `quaternion` or `rpy_deg`; with `hand_eye`
    /// (flange_T_camera) the applied transform is `pose * hand_eye`, the paper's
    /// `base_T_flange * flange_T_camera`. A connected `transform` input is applied after that.
    /// Nothing given: identity.
    pub struct Transform {
        /// Pose as 16 values, a row-major 4×4 rigid matrix (last row 0 0 0 1).
        matrix: Vec<f64> = Vec::new(), unit "",
        /// Pose translation [x, y, z] (multiplied by `translation_scale`).
        translation: Vec<f64> = Vec::new(), unit "mm",
        /// Pose rotation as a quaternion [w, x, y, z]; normalised, must not be zero.
        quaternion: Vec<f64> = Vec::new(), unit "",
        /// Pose rotation as [roll, pitch, yaw] about the fixed axes X, then Y, then Z:
        /// R = Rz(yaw)·Ry(pitch)·Rx(roll) (URDF/ROS rpy; Fanuc W,P,R; KUKA A,B,C is [C, B, A]).
        rpy_deg: Vec<f64> = Vec::new(), unit "deg",
        /// Factor applied to the pose's translation, e.g. 1000 for a pose given in metres.
        translation_scale: f64 = 1.0, unit "" range > 0.0,
        /// Hand-eye matrix flange_T_camera, 16 values row-major; composed as `pose * hand_eye`.
        hand_eye: Vec<f64> = Vec::new(), unit "",
        /// Factor for the hand-eye translation; defaults to `translation_scale`; > 0 (checked
        /// only with a `hand_eye`).
        hand_eye_translation_scale: Option<f64> = None, unit "",
        /// Project slightly non-orthonormal matrices (rounded printouts, deviation up to 1e-2)
        /// onto the nearest rotation instead of refusing them.
        orthonormalize: bool = false, unit "",
    }
}

impl Transform {
    /// The transform given by the parameters (before the optional input port).
    /// (`translation_scale`'s range is declared; the checks here are of the vectors' shapes,
    /// of which of them are given together, and of the hand-eye scale, which only matters with
    /// a `hand_eye`.)
    pub fn param_transform(&self) -> Result<Isometry3<f64>, String> {
        let pose = self.pose()?;
        if self.hand_eye.is_empty() {
            return Ok(pose);
        }
        self.hand_eye_translation_scale.check_range(
            "hand_eye_translation_scale",
            "",
            Range::gt(0.0),
        )?;
        let scale = self
            .hand_eye_translation_scale
            .unwrap_or(self.translation_scale);
        let he = isometry_from_row_major(&self.hand_eye, scale, self.rigid_tolerance())
            .map_err(|e| self.rigid_hint("hand_eye", e))?;
        Ok(pose * he)
    }

    fn rigid_tolerance(&self) -> f64 {
        if self.orthonormalize {
            ORTHONORMALIZE_LIMIT
        } else {
            RIGID_TOLERANCE
        }
    }

    fn rigid_hint(&self, param: &str, e: String) -> String {
        if self.orthonormalize || !e.contains("not orthonormal") {
            format!("`{param}`: {e}")
        } else {
            format!("`{param}`: {e}; if it is a rounded printout, set `orthonormalize: true`")
        }
    }

    fn pose(&self) -> Result<Isometry3<f64>, String> {
        let components =
            !self.translation.is_empty() || !self.quaternion.is_empty() || !self.rpy_deg.is_empty();
        if !self.matrix.is_empty() {
            if components {
                return Err("give the pose either as `matrix` or as `translation` with \
                            `quaternion`/`rpy_deg`, not both"
                    .into());
            }
            return isometry_from_row_major(
                &self.matrix,
                self.translation_scale,
                self.rigid_tolerance(),
            )
            .map_err(|e| self.rigid_hint("matrix", e));
        }
        if !self.quaternion.is_empty() && !self.rpy_deg.is_empty() {
            return Err(
                "give the rotation either as `quaternion` or as `rpy_deg`, not both".into(),
            );
        }
        let t = match self.translation.len() {
            0 => Vector3::zeros(),
            3 => finite_vec("translation", &self.translation)
                .map(|v| Vector3::new(v[0], v[1], v[2]) * self.translation_scale)?,
            n => return Err(format!("`translation` needs 3 values [x, y, z], got {n}")),
        };
        let r = if !self.quaternion.is_empty() {
            quaternion_wxyz(&self.quaternion).map_err(|e| format!("`quaternion`: {e}"))?
        } else if !self.rpy_deg.is_empty() {
            if self.rpy_deg.len() != 3 {
                return Err(format!(
                    "`rpy_deg` needs 3 values [roll, pitch, yaw], got {}",
                    self.rpy_deg.len()
                ));
            }
            let a = finite_vec("rpy_deg", &self.rpy_deg)?;
            UnitQuaternion::from_rotation_matrix(&rpy_fixed_xyz(
                a[0].to_radians(),
                a[1].to_radians(),
                a[2].to_radians(),
            ))
        } else {
            UnitQuaternion::identity()
        };
        Ok(Isometry3::from_parts(Translation3::from(t), r))
    }
}

impl Stage for Transform {
    fn inputs(&self) -> Vec<PortSpec> {
        vec![
            PortSpec::cloud("cloud", "the cloud to move"),
            PortSpec::new(
                "transform",
                PortType::Transform,
                "applied after the parameter transform (e.g. an ICP correction)",
            )
            .optional(),
        ]
    }
    fn outputs(&self) -> Vec<PortSpec> {
        vec![
            PortSpec::cloud(
                "cloud",
                "the moved cloud; normals rotated, other attributes kept",
            ),
            PortSpec::new("transform", PortType::Transform, "the transform applied"),
        ]
    }
    fn validate(&self) -> Result<(), String> {
        self.param_transform().map(|_| ())
    }
    fn run(&self, inputs: &Inputs, _ctx: &mut StageContext) -> Result<Outputs, StageError> {
        let cloud = inputs.nonempty_cloud("cloud")?;
        let mut t = self.param_transform().map_err(StageError::Failed)?;
        if let Some(after) = inputs.transform_opt("transform")? {
            t = after * t;
        }
        let moved = transform_cloud(cloud, &t)?;
        Ok(Outputs::cloud(moved).with("transform", Value::Transform(t)))
    }
}

/// `cloud` moved by `t`: positions (computed in f64) and normals transformed, colours and
/// scalars carried over. The identity returns the same arrays (and kd-tree).
pub fn transform_cloud(cloud: &PointCloud, t: &Isometry3<f64>) -> Result<PointCloud, StageError> {
    if *t == Isometry3::identity() {
        return Ok(cloud.clone());
    }
    let points: Vec<Point3<f32>> = cloud
        .points()
        .par_iter()
        .map(|p| (t * p.cast::<f64>()).cast::<f32>())
        .collect();
    let mut out = PointCloud::from_points(points);
    if let Some(normals) = cloud.normals() {
        let r = t.rotation;
        out = out.with_normals(
            normals
                .par_iter()
                .map(|n| (r * n.cast::<f64>()).cast::<f32>())
                .collect(),
        )?;
    }
    if let Some(colors) = cloud.colors() {
        out = out.with_colors(colors.to_vec())?;
    }
    for (name, values) in cloud.scalars() {
        out = out.add_scalar(name, values.to_vec())?;
    }
    Ok(out)
}

/// R = Rz(yaw)·Ry(pitch)·Rx(roll): rotations about the fixed X, Y, Z axes in that order.
pub fn rpy_fixed_xyz(roll: f64, pitch: f64, yaw: f64) -> Rotation3<f64> {
    Rotation3::from_axis_angle(&Vector3::z_axis(), yaw)
        * Rotation3::from_axis_angle(&Vector3::y_axis(), pitch)
        * Rotation3::from_axis_angle(&Vector3::x_axis(), roll)
}

/// A unit quaternion from [w, x, y, z], normalised; refuses zero and non-finite values.
pub fn quaternion_wxyz(q: &[f64]) -> Result<UnitQuaternion<f64>, String> {
    if q.len() != 4 {
        return Err(format!("needs 4 values [w, x, y, z], got {}", q.len()));
    }
    let q = finite_vec("quaternion", q)?;
    let raw = Quaternion::new(q[0], q[1], q[2], q[3]);
    let norm = raw.norm();
    if norm < 1e-12 {
        return Err("the quaternion is zero; it has no rotation".into());
    }
    Ok(UnitQuaternion::new_unchecked(raw / norm))
}

/// An isometry from 16 row-major values of a 4×4 rigid matrix; translation multiplied by
/// `translation_scale`.
///
/// Rigid means `RᵀR = I` and `det R = +1` within `tolerance` (max entry deviation), and a last
/// row `0 0 0 1`. An accepted rotation is replaced by its nearest rotation (orthogonal polar
/// factor, via SVD), so a matrix printed with few digits becomes exactly rigid.
pub fn isometry_from_row_major(
    m: &[f64],
    translation_scale: f64,
    tolerance: f64,
) -> Result<Isometry3<f64>, String> {
    if m.len() != 16 {
        return Err(format!(
            "needs 16 values (a row-major 4×4 matrix), got {}",
            m.len()
        ));
    }
    let m = finite_vec("matrix", m)?;
    let last = [m[12], m[13], m[14], m[15] - 1.0];
    if last.iter().any(|v| v.abs() > 1e-9) {
        return Err(format!(
            "the last row must be 0 0 0 1, got {} {} {} {}",
            m[12], m[13], m[14], m[15]
        ));
    }
    let r = Matrix3::new(m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]);
    let rot = checked_rotation(&r, tolerance)?;
    let t = Vector3::new(m[3], m[7], m[11]) * translation_scale;
    Ok(Isometry3::from_parts(
        Translation3::from(t),
        UnitQuaternion::from_rotation_matrix(&rot),
    ))
}

/// `r` as a rotation if it deviates from orthonormal by at most `tol` (max |RᵀR − I| entry
/// and |det R − 1|); the result is the nearest rotation to `r`, so exact input stays exact
/// to rounding.
pub fn checked_rotation(r: &Matrix3<f64>, tol: f64) -> Result<Rotation3<f64>, String> {
    let dev = (r.transpose() * r - Matrix3::identity()).abs().max();
    let det = r.determinant();
    if det < 0.0 {
        return Err(format!(
            "the rotation part has determinant {det:.6} (a reflection, not a rotation)"
        ));
    }
    if dev > tol || (det - 1.0).abs() > tol {
        return Err(format!(
            "the rotation part is not orthonormal: max |RᵀR − I| = {dev:.3e}, det = {det:.9} \
             (tolerance {tol:.0e})"
        ));
    }
    if dev <= 1e-15 {
        return Ok(Rotation3::from_matrix_unchecked(*r));
    }
    Ok(nearest_rotation(r))
}

/// The rotation nearest to `m` in the Frobenius norm: U·diag(1, 1, det(UVᵀ))·Vᵀ from the SVD.
pub fn nearest_rotation(m: &Matrix3<f64>) -> Rotation3<f64> {
    let svd = m.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Rotation3::identity();
    };
    let mut d = Matrix3::identity();
    if (u * v_t).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    Rotation3::from_matrix_unchecked(u * d * v_t)
}

fn finite_vec<'a>(name: &str, v: &'a [f64]) -> Result<&'a [f64], String> {
    match v.iter().position(|x| !x.is_finite()) {
        None => Ok(v),
        Some(i) => Err(format!(
            "`{name}` value {i} is not a finite number ({})",
            v[i]
        )),
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use nalgebra::Vector3;
    use seamflow_core::registry::Registry;
    use serde_json::json;

    use super::*;

    fn stage(params: serde_json::Value) -> Result<Box<dyn Stage>, String> {
        let map = params.as_object().cloned().unwrap_or_default();
        Registry::builtin()
            .instantiate("Transform", &map)
            .map_err(|e| e.to_string())
    }

    fn run(stage: &dyn Stage, cloud: PointCloud) -> (Arc<PointCloud>, Isometry3<f64>) {
        let inputs = Inputs::new().with("cloud", Value::Cloud(Arc::new(cloud)));
        let out = stage
            .run(&inputs, &mut StageContext::new("t", None))
            .unwrap();
        let Some(Value::Cloud(c)) = out.get("cloud") else {
            panic!("no cloud")
        };
        let Some(Value::Transform(t)) = out.get("transform") else {
            panic!("no transform")
        };
        (c.clone(), *t)
    }

    fn unit_points() -> PointCloud {
        PointCloud::from_points(vec![
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
            Point3::new(0.0, 0.0, 1.0),
        ])
        .with_normals(vec![Vector3::x(), Vector3::y(), Vector3::z()])
        .unwrap()
        .with_scalar("s", vec![1.0, 2.0, 3.0])
        .unwrap()
    }

    /// 90° about z, then +10 mm in x: (1,0,0) → (10,1,0), (0,1,0) → (9,0,0), (0,0,1) → (10,0,1).
    #[test]
    fn matrix_quaternion_and_rpy_forms_agree_on_known_points() {
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let forms = [
            json!({"matrix": [0.0, -1.0, 0.0, 10.0,  1.0, 0.0, 0.0, 0.0,  0.0, 0.0, 1.0, 0.0,  0.0, 0.0, 0.0, 1.0]}),
            json!({"translation": [10.0, 0.0, 0.0], "quaternion": [h, 0.0, 0.0, h]}),
            json!({"translation": [10.0, 0.0, 0.0], "quaternion": [2.0 * h, 0.0, 0.0, 2.0 * h]}),
            json!({"translation": [0.01, 0.0, 0.0], "rpy_deg": [0.0, 0.0, 90.0], "translation_scale": 1000.0}),
        ];
        let want = [
            Point3::new(10.0, 1.0, 0.0),
            Point3::new(9.0, 0.0, 0.0),
            Point3::new(10.0, 0.0, 1.0),
        ];
        let want_n = [Vector3::y(), -Vector3::x(), Vector3::z()];
        for f in forms {
            let s = stage(f.clone()).unwrap();
            let (c, _) = run(s.as_ref(), unit_points());
            for (i, p) in c.points().iter().enumerate() {
                assert!(
                    (p.cast::<f64>() - want[i]).norm() < 1e-5,
                    "{f}: point {i} = {p}"
                );
                let n = c.normals().unwrap()[i].cast::<f64>();
                assert!((n - want_n[i]).norm() < 1e-6, "{f}: normal {i} = {n}");
            }
            assert_eq!(c.scalar("s").unwrap(), &[1.0, 2.0, 3.0]);
        }
    }

    /// Fixed-axis XYZ: roll 90° takes y to z; roll then pitch 90° takes y to z then z to x.
    #[test]
    fn rpy_is_fixed_axis_xyz() {
        let r = rpy_fixed_xyz(90f64.to_radians(), 0.0, 0.0);
        assert!((r * Vector3::y() - Vector3::z()).norm() < 1e-12);
        let r = rpy_fixed_xyz(90f64.to_radians(), 90f64.to_radians(), 0.0);
        assert!((r * Vector3::y() - Vector3::x()).norm() < 1e-12);
        let (a, b, c) = (0.3, -0.7, 2.1);
        assert!(
            (rpy_fixed_xyz(a, b, c).matrix() - Rotation3::from_euler_angles(a, b, c).matrix())
                .norm()
                < 1e-12
        );
    }

    #[test]
    fn hand_eye_composes_pose_times_hand_eye_and_port_applies_last() {
        // pose: translate 100 in x; hand-eye: rotate 90° about x. pose*X maps p to X p + (100,0,0).
        let s = stage(json!({
            "translation": [100.0, 0.0, 0.0],
            "hand_eye": [1.0, 0.0, 0.0, 0.0,  0.0, 0.0, -1.0, 0.0,  0.0, 1.0, 0.0, 0.0,  0.0, 0.0, 0.0, 1.0],
        }))
        .unwrap();
        let after = Isometry3::translation(0.0, 0.0, 5.0);
        let cloud = PointCloud::from_points(vec![Point3::new(0.0, 1.0, 0.0)]);
        let inputs = Inputs::new()
            .with("cloud", Value::Cloud(Arc::new(cloud)))
            .with("transform", Value::Transform(after));
        let out = s.run(&inputs, &mut StageContext::new("t", None)).unwrap();
        let Some(Value::Cloud(c)) = out.get("cloud") else {
            panic!()
        };
        // X (0,1,0) = (0,0,1); + (100,0,0); then + (0,0,5).
        assert!((c.points()[0].cast::<f64>() - Point3::new(100.0, 0.0, 6.0)).norm() < 1e-5);
        let Some(Value::Transform(t)) = out.get("transform") else {
            panic!()
        };
        assert!((t.translation.vector - Vector3::new(100.0, 0.0, 5.0)).norm() < 1e-12);
    }

    #[test]
    fn non_rigid_and_ambiguous_parameters_are_refused() {
        let scaled = json!({"matrix": [2.0, 0.0, 0.0, 0.0,  0.0, 1.0, 0.0, 0.0,  0.0, 0.0, 1.0, 0.0,  0.0, 0.0, 0.0, 1.0]});
        let e = stage(scaled).unwrap_err();
        assert!(e.contains("not orthonormal"), "{e}");
        let mirror = json!({"matrix": [-1.0, 0.0, 0.0, 0.0,  0.0, 1.0, 0.0, 0.0,  0.0, 0.0, 1.0, 0.0,  0.0, 0.0, 0.0, 1.0]});
        assert!(stage(mirror).unwrap_err().contains("reflection"));
        let bad_row = json!({"matrix": [1.0, 0.0, 0.0, 0.0,  0.0, 1.0, 0.0, 0.0,  0.0, 0.0, 1.0, 0.0,  0.0, 0.0, 1.0, 1.0]});
        assert!(stage(bad_row).unwrap_err().contains("last row"));
        assert!(
            stage(json!({"matrix": [1.0, 0.0]}))
                .unwrap_err()
                .contains("16 values")
        );
        assert!(
            stage(json!({"quaternion": [0.0, 0.0, 0.0, 0.0]}))
                .unwrap_err()
                .contains("zero")
        );
        assert!(
            stage(json!({"quaternion": [1.0, 0.0, 0.0, 0.0], "rpy_deg": [0.0, 0.0, 0.0]})).is_err()
        );
        assert!(
            stage(json!({"matrix": [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0], "translation": [1.0, 2.0, 3.0]}))
                .unwrap_err()
                .contains("not both")
        );
        assert!(stage(json!({"translation_scale": 0.0})).is_err());
        assert!(stage(json!({"translation": [1.0, f64::NAN, 0.0]})).is_err());
    }

    /// The paper's hand-eye matrix is printed to 4 digits, so it is rigid only to ~2e-4: refused
    /// as is, accepted with `orthonormalize` and then moved by less than the rounding.
    #[test]
    fn paper_hand_eye_needs_orthonormalize() {
        let g = [
            0.001865, -0.0100, -0.9999, -0.1369, 0.9999, -0.005405, 0.001921, 0.08593, -0.005424,
            -0.9999, 0.01008, 0.03119, 0.0, 0.0, 0.0, 1.0,
        ];
        let mut p = serde_json::Map::new();
        p.insert("hand_eye".into(), json!(g));
        p.insert("translation_scale".into(), json!(1000.0));
        let e = Registry::builtin()
            .instantiate("Transform", &p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("orthonormalize: true"), "{e}");
        p.insert("orthonormalize".into(), json!(true));
        assert!(Registry::builtin().instantiate("Transform", &p).is_ok());
        let iso = isometry_from_row_major(&g, 1000.0, ORTHONORMALIZE_LIMIT).unwrap();
        let r = iso.rotation.to_rotation_matrix();
        let given = Matrix3::new(g[0], g[1], g[2], g[4], g[5], g[6], g[8], g[9], g[10]);
        assert!((r.matrix() - given).abs().max() < 3e-4);
        assert!((iso.translation.vector - Vector3::new(-136.9, 85.93, 31.19)).norm() < 1e-9);
    }

    #[test]
    fn empty_parameters_are_identity_and_share_the_cloud() {
        let s = stage(json!({})).unwrap();
        let c = unit_points();
        let ptr = c.points().as_ptr();
        let (out, t) = run(s.as_ref(), c);
        assert_eq!(t, Isometry3::identity());
        assert!(std::ptr::eq(out.points().as_ptr(), ptr));
    }

    #[test]
    fn empty_cloud_is_an_error() {
        let s = stage(json!({})).unwrap();
        let inputs = Inputs::new().with("cloud", Value::Cloud(Arc::new(PointCloud::default())));
        assert!(s.run(&inputs, &mut StageContext::new("t", None)).is_err());
    }
}
