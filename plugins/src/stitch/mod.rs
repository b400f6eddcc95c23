//! Stitching (METHOD.md §1): move each camera frame into the robot base frame with
//! [`transform::Transform`] (`base_T_flange(pose) * flange_T_camera`), refine it against its
//! neighbours with [`icp::Icp`], then fan in with [`crate::merge::Merge`].
//!
//! - [`transform`]: the `Transform` stage and rigid-matrix helpers.
//! - [`icp`]: the `Icp` stage and the [`icp::icp`] function.

pub mod icp;
pub mod transform;

/// Test data: deterministic random numbers (no `rand` dependency) and a sampled pipe tee.
#[cfg(test)]
pub(crate) mod testing {
    use nalgebra::{Point3, Vector3};

    pub(crate) use seamflow_core::rng::{Random, SplitMix64};

    /// Main pipe radius (axis x) and branch pipe radius (axis z), mm.
    pub(crate) const R_MAIN: f64 = 40.0;
    pub(crate) const R_BRANCH: f64 = 20.0;
    pub(crate) const HALF_LENGTH: f64 = 80.0;
    pub(crate) const BRANCH_TOP: f64 = 80.0;

    /// A pipe tee: the upper half of the main pipe (|x| ≤ 80 mm) outside the branch, and the
    /// branch from the intersection up to z = 80 mm; points with their outward normals, sampled
    /// on a grid of step `h` in arc length, kept when `keep(point)`.
    pub(crate) fn tee(
        h: f64,
        keep: impl Fn(&Point3<f64>) -> bool,
    ) -> Vec<(Point3<f64>, Vector3<f64>)> {
        let mut v = Vec::new();
        let na = (std::f64::consts::PI * R_MAIN / h).round() as usize;
        let nx = (2.0 * HALF_LENGTH / h).round() as usize;
        for i in 0..=nx {
            let x = -HALF_LENGTH + i as f64 * h;
            for j in 0..=na {
                let phi = -std::f64::consts::FRAC_PI_2 + j as f64 * h / R_MAIN;
                let n = Vector3::new(0.0, phi.sin(), phi.cos());
                let p = Point3::new(x, R_MAIN * n.y, R_MAIN * n.z);
                if x * x + p.y * p.y >= R_BRANCH * R_BRANCH && keep(&p) {
                    v.push((p, n));
                }
            }
        }
        let nb = (std::f64::consts::TAU * R_BRANCH / h).round() as usize;
        for j in 0..nb {
            let psi = j as f64 * std::f64::consts::TAU / nb as f64;
            let n = Vector3::new(psi.cos(), psi.sin(), 0.0);
            let (x, y) = (R_BRANCH * n.x, R_BRANCH * n.y);
            let z0 = (R_MAIN * R_MAIN - y * y).sqrt();
            let mut z = z0;
            while z <= BRANCH_TOP {
                let p = Point3::new(x, y, z);
                if keep(&p) {
                    v.push((p, n));
                }
                z += h;
            }
        }
        v
    }

    /// Gaussian noise σ on every coordinate; subsample to a share `keep` of the points.
    pub(crate) fn noisy(
        samples: &[(Point3<f64>, Vector3<f64>)],
        sigma: f64,
        keep: f64,
        rng: &mut SplitMix64,
    ) -> Vec<(Point3<f64>, Vector3<f64>)> {
        let mut out = Vec::new();
        for (p, n) in samples {
            if rng.uniform() < keep {
                out.push((p + rng.gaussian3(sigma), *n));
            }
        }
        out
    }
    /// A random quarter of the tee sampled at `h`/2 (about one point per `h`² mm²): not a
    /// lattice, so sliding the source by one grid step does not look like a fit.
    pub(crate) fn tee_random(
        h: f64,
        rng: &mut SplitMix64,
        keep: impl Fn(&Point3<f64>) -> bool,
    ) -> Vec<(Point3<f64>, Vector3<f64>)> {
        noisy(&tee(h / 2.0, keep), 0.0, 0.25, rng)
    }
}

/// The stitching chain as a graph runs it: Transform (robot pose × hand-eye) per frame, Icp
/// coarse then fine (the fine one seeded through `init`), Merge.
#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
    use seamflow_core::registry::Registry;
    use seamflow_core::stage::{Inputs, Outputs, StageContext};
    use seamflow_core::{PointCloud, Value};
    use serde_json::json;

    use super::testing::{SplitMix64, noisy, tee_random};

    fn run(stage: &str, params: serde_json::Value, inputs: Inputs) -> Outputs {
        let s = Registry::builtin()
            .instantiate(stage, params.as_object().unwrap())
            .unwrap();
        s.run(&inputs, &mut StageContext::new(stage, None)).unwrap()
    }

    fn cloud_of(out: &Outputs, port: &str) -> Arc<PointCloud> {
        match out.get(port) {
            Some(Value::Cloud(c)) => c.clone(),
            other => panic!("{port}: {other:?}"),
        }
    }

    fn transform_of(out: &Outputs) -> Isometry3<f64> {
        match out.get("transform") {
            Some(Value::Transform(t)) => *t,
            other => panic!("transform: {other:?}"),
        }
    }

    /// Points seen by a camera at robot pose `f` with hand-eye `x`: camera coordinates.
    fn camera_frame(
        samples: &[(Point3<f64>, Vector3<f64>)],
        f: &Isometry3<f64>,
        x: &Isometry3<f64>,
    ) -> PointCloud {
        let base_t_camera_inv = (f * x).inverse();
        PointCloud::from_points(
            samples
                .iter()
                .map(|(p, _)| (base_t_camera_inv * p).cast())
                .collect(),
        )
        .with_normals(
            samples
                .iter()
                .map(|(_, n)| (base_t_camera_inv * n).cast())
                .collect(),
        )
        .unwrap()
    }

    fn pose_params(f: &Isometry3<f64>, hand_eye: &Isometry3<f64>) -> serde_json::Value {
        let t = f.translation.vector / 1000.0; // the robot reports metres
        let q = f.rotation;
        let he: Vec<f64> = hand_eye
            .to_homogeneous()
            .transpose()
            .iter()
            .copied()
            .collect();
        json!({
            "translation": [t.x, t.y, t.z],
            "quaternion": [q.w, q.i, q.j, q.k],
            "translation_scale": 1000.0,
            "hand_eye": he,
            "hand_eye_translation_scale": 1.0,
        })
    }

    /// Two frames (σ = 0.05 mm, overlapping by about half) placed with a hand-eye matrix that
    /// is 0.3° and 1 mm off: the frames disagree by 0.12° / 1.6 mm; after ICP the relative
    /// pose is right within 0.03° and 0.03 mm (measured 0.013° and 0.008 mm).
    #[test]
    fn two_frames_are_stitched_despite_hand_eye_error() {
        let mut rng = SplitMix64(21);
        let a = noisy(
            &tee_random(1.0, &mut rng, |p| p.x <= 20.0),
            0.05,
            1.0,
            &mut rng,
        );
        let b = noisy(
            &tee_random(1.0, &mut rng, |p| p.x >= -20.0),
            0.05,
            1.0,
            &mut rng,
        );
        let x = Isometry3::from_parts(
            Translation3::new(-136.9, 85.93, 31.19),
            UnitQuaternion::from_euler_angles(-1.5, -1.5, 3.1),
        );
        // The calibrated hand-eye is off by 0.3° and 1 mm.
        let x_cal = Isometry3::from_parts(
            Translation3::new(0.6, -0.5, 0.6),
            UnitQuaternion::from_axis_angle(
                &Unit::new_normalize(Vector3::new(1.0, 1.0, 0.0)),
                0.3f64.to_radians(),
            ),
        ) * x;
        let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let f_a = Isometry3::from_parts(
            Translation3::new(-150.0, 20.0, 450.0),
            UnitQuaternion::from_euler_angles(0.2, -0.1, 0.0) * down,
        );
        let f_b = Isometry3::from_parts(
            Translation3::new(150.0, -30.0, 430.0),
            UnitQuaternion::from_euler_angles(-0.15, 0.25, 0.4) * down,
        );
        let frame = |s: &[(Point3<f64>, Vector3<f64>)], f: &Isometry3<f64>| {
            let cam = Value::Cloud(Arc::new(camera_frame(s, f, &x)));
            cloud_of(
                &run(
                    "Transform",
                    pose_params(f, &x_cal),
                    Inputs::new().with("cloud", cam),
                ),
                "cloud",
            )
        };
        let (base_a, base_b) = (frame(&a, &f_a), frame(&b, &f_b));

        // Each frame is off by E_i = F_i X_cal X⁻¹ F_i⁻¹; ICP must find E_a E_b⁻¹.
        let e = |f: &Isometry3<f64>| f * x_cal * x.inverse() * f.inverse();
        let want = e(&f_a) * e(&f_b).inverse();
        assert!(want.rotation.angle().to_degrees() > 0.1 || want.translation.vector.norm() > 1.0);

        let icp_inputs = || {
            Inputs::new()
                .with("source", Value::Cloud(base_b.clone()))
                .with("target", Value::Cloud(base_a.clone()))
        };
        let coarse = run(
            "Icp",
            json!({"max_correspondence_distance": 10.0}),
            icp_inputs(),
        );
        let fine = run(
            "Icp",
            json!({"max_correspondence_distance": 1.0}),
            icp_inputs().with("init", Value::Transform(transform_of(&coarse))),
        );
        let got = transform_of(&fine);
        let d = got.inverse() * want;
        let (dr, dt) = (
            d.rotation.angle().to_degrees(),
            (got.translation.vector - want.translation.vector).norm(),
        );
        eprintln!(
            "stitch: misalignment {:.3} deg {:.3} mm, residual {dr:.4} deg {dt:.4} mm",
            want.rotation.angle().to_degrees(),
            want.translation.vector.norm()
        );
        assert!(
            dr < 0.03 && dt < 0.03,
            "{dr} deg, {dt} mm (misalignment was {want:?})"
        );

        let merged = run(
            "Merge",
            json!({}),
            Inputs::new()
                .with("clouds", Value::Cloud(base_a.clone()))
                .with("clouds", Value::Cloud(cloud_of(&fine, "cloud"))),
        );
        let merged = cloud_of(&merged, "cloud");
        assert_eq!(merged.len(), base_a.len() + base_b.len());
        assert!(merged.normals().is_some());
    }
}
