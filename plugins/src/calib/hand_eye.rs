//! Eye-in-hand calibration: solve AX = XB for X = flange_T_camera (METHOD.md §1).
//!
//! Input: for each station i, the robot pose F_i = base_T_flange and the calibration target
//! seen by the camera C_i = camera_T_target. The target is fixed, so F_i X C_i = base_T_target
//! for every i, and each pair i < j gives one motion equation
//! `A X = X B` with `A = F_j⁻¹ F_i` (flange motion) and `B = C_j C_i⁻¹` (camera motion).
//! All pairs are used, as OpenCV's `calibrateHandEye` does.
//!
//! Solvers (both closed form, rotation first, then translation by linear least squares
//! `(R_A − I) t_X = R_X t_B − t_A`):
//! - [`solve_tsai_lenz`]: Tsai & Lenz 1989, the paper's method; modified Rodrigues vectors
//!   P = 2 sin(θ/2) u give `skew(P_A + P_B) g = P_B − P_A` for the Gibbs vector
//!   g = tan(θ_X/2) u_X.
//! - [`solve_park_martin`]: Park & Martin 1994; log-map rotation vectors α_i, β_i and
//!   `R_X = (MᵀM)^(-1/2) Mᵀ`, `M = Σ β_i α_iᵀ`, computed as the orthogonal polar factor (SVD).

use nalgebra::{DMatrix, DVector, Isometry3, Matrix3, SymmetricEigen, Translation3};
use nalgebra::{UnitQuaternion, Vector3};

use super::CalibError;
use crate::stitch::transform::nearest_rotation;

/// Fewest poses that determine X (two motions about different axes).
pub const MIN_POSES: usize = 3;
/// Rotation axes of the robot motions must spread by at least this much (degrees).
pub const MIN_AXIS_SPREAD_DEG: f64 = 1.0;
/// The robot must rotate by at least this much (degrees) in some motion.
pub const MIN_ROTATION_DEG: f64 = 0.5;

/// One motion equation A X = X B between stations `i` and `j`.
#[derive(Debug, Clone, PartialEq)]
pub struct MotionPair {
    pub i: usize,
    pub j: usize,
    /// Flange motion F_j⁻¹ F_i.
    pub a: Isometry3<f64>,
    /// Camera motion C_j C_i⁻¹.
    pub b: Isometry3<f64>,
}

/// The motion pairs of all stations i < j, after checking the inputs can determine X.
pub fn motion_pairs(
    robot: &[Isometry3<f64>],
    target: &[Isometry3<f64>],
) -> Result<Vec<MotionPair>, CalibError> {
    if robot.len() != target.len() {
        return Err(CalibError::Input(format!(
            "{} robot poses but {} target poses: each station needs one of each, in the same order",
            robot.len(),
            target.len()
        )));
    }
    if robot.len() < MIN_POSES {
        return Err(CalibError::Degenerate(format!(
            "{} poses given; hand-eye calibration needs at least {MIN_POSES} (two motions about \
             different axes), 10–20 are usual",
            robot.len()
        )));
    }
    for (which, poses) in [("robot", robot), ("target", target)] {
        if let Some(k) = poses.iter().position(|p| !is_finite(p)) {
            return Err(CalibError::Input(format!(
                "{which} pose {} has a non-finite value",
                k + 1
            )));
        }
    }
    let mut pairs = Vec::with_capacity(robot.len() * (robot.len() - 1) / 2);
    for i in 0..robot.len() {
        for j in i + 1..robot.len() {
            pairs.push(MotionPair {
                i,
                j,
                a: robot[j].inverse() * robot[i],
                b: target[j] * target[i].inverse(),
            });
        }
    }
    check_rotation_spread(&pairs)?;
    Ok(pairs)
}

/// Spread of the robot motions' rotation axes (degrees), weighted by rotation angle: from the
/// scatter S = Σ α αᵀ of the rotation vectors, 2·atan(√(λ₂/λ₁)) with λ₁ ≥ λ₂ the two largest
/// eigenvalues — exactly the angle between the axes for two equal rotations.
pub fn rotation_axis_spread_deg(pairs: &[MotionPair]) -> f64 {
    let s = pairs.iter().fold(Matrix3::zeros(), |s, p| {
        let a = p.a.rotation.scaled_axis();
        s + a * a.transpose()
    });
    let mut ev: Vec<f64> = SymmetricEigen::new(s).eigenvalues.iter().copied().collect();
    ev.sort_by(|a, b| b.total_cmp(a));
    if ev[0].is_nan() || ev[0] <= 0.0 {
        return 0.0;
    }
    (2.0 * (ev[1].max(0.0) / ev[0]).sqrt().atan()).to_degrees()
}

fn check_rotation_spread(pairs: &[MotionPair]) -> Result<(), CalibError> {
    let max_rot = pairs
        .iter()
        .map(|p| p.a.rotation.angle().to_degrees())
        .fold(0.0, f64::max);
    if max_rot < MIN_ROTATION_DEG {
        return Err(CalibError::Degenerate(format!(
            "the robot poses differ by at most {max_rot:.3}° of rotation: X cannot be \
             determined; rotate the flange between stations (10–40° about different axes)"
        )));
    }
    let spread = rotation_axis_spread_deg(pairs);
    if spread < MIN_AXIS_SPREAD_DEG {
        return Err(CalibError::Degenerate(format!(
            "all robot motions rotate about (nearly) parallel axes (spread {spread:.3}°, at \
             least {MIN_AXIS_SPREAD_DEG}° needed): the translation along that axis is \
             undetermined; rotate the flange about at least two different axes"
        )));
    }
    Ok(())
}

/// Tsai–Lenz (1989) for eye-in-hand poses: `robot` = base_T_flange, `target` = camera_T_target,
/// one of each per station. Returns X = flange_T_camera.
pub fn solve_tsai_lenz(
    robot: &[Isometry3<f64>],
    target: &[Isometry3<f64>],
) -> Result<Isometry3<f64>, CalibError> {
    let pairs = motion_pairs(robot, target)?;
    tsai_lenz_from_pairs(&pairs)
}

/// Park–Martin (1994) for the same inputs as [`solve_tsai_lenz`].
pub fn solve_park_martin(
    robot: &[Isometry3<f64>],
    target: &[Isometry3<f64>],
) -> Result<Isometry3<f64>, CalibError> {
    let pairs = motion_pairs(robot, target)?;
    park_martin_from_pairs(&pairs)
}

/// Tsai–Lenz rotation then translation from checked motion pairs.
pub fn tsai_lenz_from_pairs(pairs: &[MotionPair]) -> Result<Isometry3<f64>, CalibError> {
    let m = pairs.len();
    let mut lhs = DMatrix::zeros(3 * m, 3);
    let mut rhs = DVector::zeros(3 * m);
    for (k, p) in pairs.iter().enumerate() {
        let pa = modified_rodrigues(&p.a.rotation);
        let pb = modified_rodrigues(&p.b.rotation);
        lhs.fixed_view_mut::<3, 3>(3 * k, 0)
            .copy_from(&(pa + pb).cross_matrix());
        rhs.fixed_rows_mut::<3>(3 * k).copy_from(&(pb - pa));
    }
    let g = least_squares(lhs, rhs, "Tsai–Lenz rotation")?;
    let g = Vector3::new(g[0], g[1], g[2]);
    let gn = g.norm();
    let r = if gn > 0.0 {
        UnitQuaternion::from_scaled_axis(g * (2.0 * gn.atan() / gn))
    } else {
        UnitQuaternion::identity()
    };
    translation_for(pairs, r)
}

/// Park–Martin rotation then translation from checked motion pairs.
pub fn park_martin_from_pairs(pairs: &[MotionPair]) -> Result<Isometry3<f64>, CalibError> {
    // Minimise Σ |R β − α|² (α = log R_A, β = log R_B): Kabsch on M = Σ β αᵀ. When M has full
    // rank its polar factor is Park & Martin's (MᵀM)^(-1/2)Mᵀ; the determinant fix keeps it a
    // rotation when the axes span only a plane.
    let m = pairs.iter().fold(Matrix3::zeros(), |m, p| {
        let alpha = p.a.rotation.scaled_axis();
        let beta = p.b.rotation.scaled_axis();
        m + beta * alpha.transpose()
    });
    let r = nearest_rotation(&m.transpose());
    translation_for(pairs, UnitQuaternion::from_rotation_matrix(&r))
}

/// The translation of X given its rotation: least squares over `(R_A − I) t = R_X t_B − t_A`.
fn translation_for(
    pairs: &[MotionPair],
    r: UnitQuaternion<f64>,
) -> Result<Isometry3<f64>, CalibError> {
    let m = pairs.len();
    let mut lhs = DMatrix::zeros(3 * m, 3);
    let mut rhs = DVector::zeros(3 * m);
    for (k, p) in pairs.iter().enumerate() {
        let ra = p.a.rotation.to_rotation_matrix().into_inner();
        lhs.fixed_view_mut::<3, 3>(3 * k, 0)
            .copy_from(&(ra - Matrix3::identity()));
        rhs.fixed_rows_mut::<3>(3 * k)
            .copy_from(&(r * p.b.translation.vector - p.a.translation.vector));
    }
    let t = least_squares(lhs, rhs, "translation")?;
    Ok(Isometry3::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        r,
    ))
}

/// Least squares by SVD, refusing a rank-deficient system (which the spread check should
/// already have caught).
fn least_squares(a: DMatrix<f64>, b: DVector<f64>, what: &str) -> Result<DVector<f64>, CalibError> {
    let svd = a.svd(true, true);
    let sv = &svd.singular_values;
    let (max, min) = (sv.max(), sv.min());
    if !(max.is_finite() && min > 1e-12 * max) {
        return Err(CalibError::Degenerate(format!(
            "the {what} equations are rank deficient (singular values {max:.3e} … {min:.3e}): \
             the poses do not determine X"
        )));
    }
    svd.solve(&b, 0.0)
        .map_err(|e| CalibError::Degenerate(format!("{what}: {e}")))
}

/// P = 2 sin(θ/2) u, with θ in [0, π].
fn modified_rodrigues(q: &UnitQuaternion<f64>) -> Vector3<f64> {
    let q = if q.w < 0.0 {
        -q.into_inner()
    } else {
        q.into_inner()
    };
    q.imag() * 2.0
}

fn is_finite(p: &Isometry3<f64>) -> bool {
    p.translation.vector.iter().all(|v| v.is_finite())
        && p.rotation.coords.iter().all(|v| v.is_finite())
}

/// How well one motion pair satisfies A X = X B.
#[derive(Debug, Clone, PartialEq)]
pub struct PairResidual {
    pub i: usize,
    pub j: usize,
    /// Angle of (A X)⁻¹ (X B), degrees.
    pub rotation_deg: f64,
    /// |t(A X) − t(X B)|, mm (in the flange frame).
    pub translation_mm: f64,
}

/// How far one station's estimate of base_T_target = F_i X C_i is from the mean of all.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseResidual {
    pub index: usize,
    pub rotation_deg: f64,
    pub translation_mm: f64,
}

/// Residuals of a hand-eye solution, per motion pair and per station, with summaries.
#[derive(Debug, Clone, PartialEq)]
pub struct Residuals {
    pub pairs: Vec<PairResidual>,
    pub poses: Vec<PoseResidual>,
    pub rotation_rms_deg: f64,
    pub rotation_max_deg: f64,
    pub translation_rms_mm: f64,
    pub translation_max_mm: f64,
    /// RMS over stations of the target-in-base scatter.
    pub pose_rotation_rms_deg: f64,
    pub pose_translation_rms_mm: f64,
}

/// Residuals of `x` (flange_T_camera) on the given stations.
pub fn residuals(
    robot: &[Isometry3<f64>],
    target: &[Isometry3<f64>],
    x: &Isometry3<f64>,
) -> Result<Residuals, CalibError> {
    let pairs = motion_pairs(robot, target)?;
    let per_pair: Vec<PairResidual> = pairs
        .iter()
        .map(|p| {
            let ax = p.a * x;
            let xb = x * p.b;
            PairResidual {
                i: p.i,
                j: p.j,
                rotation_deg: ax.rotation.angle_to(&xb.rotation).to_degrees(),
                translation_mm: (ax.translation.vector - xb.translation.vector).norm(),
            }
        })
        .collect();
    // Where each station puts the target in the base frame, against their mean.
    let w: Vec<Isometry3<f64>> = robot.iter().zip(target).map(|(f, c)| f * x * c).collect();
    let mean_t = w.iter().map(|p| p.translation.vector).sum::<Vector3<f64>>() / w.len() as f64;
    let mean_r = nearest_rotation(
        &w.iter()
            .map(|p| p.rotation.to_rotation_matrix().into_inner())
            .sum::<Matrix3<f64>>(),
    );
    let mean_r = UnitQuaternion::from_rotation_matrix(&mean_r);
    let poses: Vec<PoseResidual> = w
        .iter()
        .enumerate()
        .map(|(index, p)| PoseResidual {
            index,
            rotation_deg: p.rotation.angle_to(&mean_r).to_degrees(),
            translation_mm: (p.translation.vector - mean_t).norm(),
        })
        .collect();
    let rms = |v: &mut dyn Iterator<Item = f64>| {
        let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x * x, n + 1));
        (s / n.max(1) as f64).sqrt()
    };
    let maxof = |v: &mut dyn Iterator<Item = f64>| v.fold(0.0, f64::max);
    Ok(Residuals {
        rotation_rms_deg: rms(&mut per_pair.iter().map(|p| p.rotation_deg)),
        rotation_max_deg: maxof(&mut per_pair.iter().map(|p| p.rotation_deg)),
        translation_rms_mm: rms(&mut per_pair.iter().map(|p| p.translation_mm)),
        translation_max_mm: maxof(&mut per_pair.iter().map(|p| p.translation_mm)),
        pose_rotation_rms_deg: rms(&mut poses.iter().map(|p| p.rotation_deg)),
        pose_translation_rms_mm: rms(&mut poses.iter().map(|p| p.translation_mm)),
        pairs: per_pair,
        poses,
    })
}

#[cfg(test)]
pub(crate) mod tests {
    use nalgebra::Unit;

    use super::*;
    use crate::stitch::testing::{Random, SplitMix64};

    /// A hand-eye matrix close to the paper's (camera looking along −x of the flange), in mm.
    pub(crate) fn true_x() -> Isometry3<f64> {
        let r = UnitQuaternion::from_axis_angle(
            &Unit::new_normalize(Vector3::new(0.55, -0.57, 0.6)),
            2.2,
        );
        Isometry3::from_parts(Translation3::new(-136.9, 85.93, 31.19), r)
    }

    /// `n` stations: the flange tilts by up to ±`tilt_deg` about random axes around a
    /// looking-down pose and moves within ±200 mm; the target sits 600 mm below.
    /// Camera measurements get Gaussian noise (σ of angle about a random axis, σ per axis).
    pub(crate) fn stations(
        n: usize,
        tilt_deg: f64,
        rot_noise_deg: f64,
        trans_noise_mm: f64,
        seed: u64,
    ) -> (Vec<Isometry3<f64>>, Vec<Isometry3<f64>>) {
        let mut rng = SplitMix64(seed);
        let x = true_x();
        let base_t_target = Isometry3::from_parts(
            Translation3::new(800.0, 50.0, -100.0),
            UnitQuaternion::from_euler_angles(0.1, -0.2, 0.7),
        );
        let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let (mut robot, mut target) = (Vec::new(), Vec::new());
        for _ in 0..n {
            let tilt = UnitQuaternion::from_axis_angle(
                &Unit::new_normalize(rng.unit_vector()),
                rng.range(-tilt_deg, tilt_deg).to_radians(),
            );
            let f = Isometry3::from_parts(
                Translation3::new(
                    800.0 + rng.range(-200.0, 200.0),
                    50.0 + rng.range(-200.0, 200.0),
                    500.0 + rng.range(-100.0, 100.0),
                ),
                tilt * down,
            );
            let mut c = (f * x).inverse() * base_t_target;
            if rot_noise_deg > 0.0 || trans_noise_mm > 0.0 {
                let dr = UnitQuaternion::from_axis_angle(
                    &Unit::new_normalize(rng.unit_vector()),
                    (rot_noise_deg * rng.gaussian()).to_radians(),
                );
                let dt =
                    Vector3::new(rng.gaussian(), rng.gaussian(), rng.gaussian()) * trans_noise_mm;
                c = Isometry3::from_parts(
                    Translation3::from(c.translation.vector + dt),
                    dr * c.rotation,
                );
            }
            robot.push(f);
            target.push(c);
        }
        (robot, target)
    }

    fn errors(got: &Isometry3<f64>, want: &Isometry3<f64>) -> (f64, f64) {
        (
            got.rotation.angle_to(&want.rotation).to_degrees(),
            (got.translation.vector - want.translation.vector).norm(),
        )
    }

    type Solver = fn(&[Isometry3<f64>], &[Isometry3<f64>]) -> Result<Isometry3<f64>, CalibError>;
    const SOLVERS: [(&str, Solver); 2] = [
        ("tsai-lenz", solve_tsai_lenz),
        ("park-martin", solve_park_martin),
    ];

    /// Exact data: X to rounding, < 1e-9 (rad and mm) from 10–20 stations; the minimal three
    /// stations are worse conditioned (measured 5e-9 mm), < 1e-7 mm.
    #[test]
    fn both_solvers_recover_x_exactly_without_noise() {
        for (n, tol_mm) in [(3, 1e-7), (10, 1e-9), (15, 1e-9), (20, 1e-9)] {
            let (robot, target) = stations(n, 30.0, 0.0, 0.0, 7 + n as u64);
            for (name, solve) in SOLVERS {
                let x = solve(&robot, &target).unwrap();
                let (dr, dt) = errors(&x, &true_x());
                assert!(
                    dr.to_radians() < 1e-9 && dt < tol_mm,
                    "{name}, {n} poses: {:e} rad, {dt:e} mm",
                    dr.to_radians()
                );
                let res = residuals(&robot, &target, &x).unwrap();
                assert!(
                    res.rotation_max_deg < 1e-8 && res.translation_max_mm < 1e-7,
                    "{res:?}"
                );
            }
        }
    }

    /// 15 stations, camera-pose noise σ = 0.1° (about a random axis) and 0.5 mm (per axis):
    /// over 10 seeds both solvers stay within 0.4° and 4 mm of the true X (measured worst, on
    /// the `seamflow_core::rng` stream: Tsai–Lenz 0.31° / 2.1 mm, Park–Martin 0.23° / 2.2 mm;
    /// tilts of ±30° leave the translation the weaker part).
    #[test]
    fn both_solvers_are_accurate_with_noise() {
        let mut worst = [(0.0f64, 0.0f64); 2];
        for seed in 0..10 {
            let (robot, target) = stations(15, 30.0, 0.1, 0.5, 100 + seed);
            for (k, (name, solve)) in SOLVERS.into_iter().enumerate() {
                let x = solve(&robot, &target).unwrap();
                let (dr, dt) = errors(&x, &true_x());
                worst[k] = (worst[k].0.max(dr), worst[k].1.max(dt));
                assert!(
                    dr < 0.4 && dt < 4.0,
                    "{name}, seed {seed}: {dr} deg, {dt} mm"
                );
                let res = residuals(&robot, &target, &x).unwrap();
                // Residuals reflect the injected noise: non-zero, and of its size.
                assert!(
                    res.rotation_rms_deg > 0.02 && res.rotation_rms_deg < 0.5,
                    "{res:?}"
                );
                assert!(
                    res.translation_rms_mm > 0.1 && res.translation_rms_mm < 10.0,
                    "{res:?}"
                );
            }
        }
        eprintln!("worst (deg, mm): {worst:?}");
    }

    #[test]
    fn degenerate_inputs_are_refused() {
        let (robot, target) = stations(2, 30.0, 0.0, 0.0, 1);
        assert!(matches!(
            solve_tsai_lenz(&robot, &target),
            Err(CalibError::Degenerate(_))
        ));

        let (robot, target) = stations(10, 30.0, 0.0, 0.0, 1);
        assert!(matches!(
            solve_park_martin(&robot, &target[..9]),
            Err(CalibError::Input(_))
        ));

        // All stations rotated about the flange's z axis only.
        let x = true_x();
        let w = Isometry3::translation(800.0, 0.0, 0.0);
        let (mut robot, mut target) = (Vec::new(), Vec::new());
        for k in 0..10 {
            let f = Isometry3::from_parts(
                Translation3::new(700.0 + 20.0 * k as f64, -30.0 * k as f64, 500.0),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.2 * k as f64),
            );
            robot.push(f);
            target.push((f * x).inverse() * w);
        }
        for (name, solve) in SOLVERS {
            match solve(&robot, &target) {
                Err(CalibError::Degenerate(msg)) => assert!(msg.contains("parallel"), "{msg}"),
                other => panic!("{name}: expected a degenerate-input error, got {other:?}"),
            }
        }

        // Pure translations.
        let robot: Vec<_> = (0..5)
            .map(|k| Isometry3::translation(k as f64 * 10.0, 0.0, 0.0))
            .collect();
        let target: Vec<_> = robot.iter().map(|f| (f * x).inverse() * w).collect();
        match solve_tsai_lenz(&robot, &target) {
            Err(CalibError::Degenerate(msg)) => assert!(msg.contains("rotate"), "{msg}"),
            other => panic!("expected a degenerate-input error, got {other:?}"),
        }
    }

    #[test]
    fn axis_spread_is_the_angle_between_two_axes() {
        let mk = |axis: Vector3<f64>| MotionPair {
            i: 0,
            j: 1,
            a: Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(&Unit::new_normalize(axis), 0.3),
            ),
            b: Isometry3::identity(),
        };
        let a = 40f64.to_radians();
        let spread =
            rotation_axis_spread_deg(&[mk(Vector3::x()), mk(Vector3::new(a.cos(), a.sin(), 0.0))]);
        assert!((spread - 40.0).abs() < 1e-9, "{spread}");
    }

    #[test]
    fn wrong_pose_convention_shows_in_the_residuals() {
        // Target poses inverted (target_T_camera instead of camera_T_target).
        let (robot, target) = stations(12, 30.0, 0.0, 0.0, 3);
        let inverted: Vec<_> = target.iter().map(|c| c.inverse()).collect();
        let x = solve_tsai_lenz(&robot, &inverted).unwrap();
        let res = residuals(&robot, &inverted, &x).unwrap();
        assert!(res.rotation_rms_deg > 1.0, "{res:?}");
    }
}
