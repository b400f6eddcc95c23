//! Torch poses on the analytic tee and on synthetic laterals, against closed-form frames.

use seamflow_core::value::attributes::{N1, N2};
use std::f64::consts::PI;
use std::sync::Arc;

use nalgebra::{Isometry3, Point3, Rotation3, Vector3};
use seamflow_core::Value;
use seamflow_core::registry::Registry;
use seamflow_core::stage::{Inputs, StageContext};
use seamflow_core::value::Polyline;

use super::frame::rotation_angle;
use super::testutil::{Tee, tee};
use super::*;

fn angle(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.cross(b).norm().atan2(a.dot(b))
}

fn axis(p: &Isometry3<f64>, k: usize) -> Vector3<f64> {
    p.rotation
        .to_rotation_matrix()
        .matrix()
        .column(k)
        .into_owned()
}

fn opts() -> PoseOptions {
    PoseOptions::default()
}

/// The analytic tangent d/dφ of the tee seam (ccw), normalised.
fn tangent(t: &Tee, phi: f64) -> Vector3<f64> {
    let h = 1e-6;
    (t.point(phi + h) - t.point(phi - h)).normalize()
}

#[test]
fn tee_poses_are_rotations_on_the_bisector_and_smooth() {
    let t = tee();
    let phis = t.phis(1.0);
    let path = t.path(&phis);
    // the three-point central difference (no tangent window)
    let central = PoseOptions {
        tangent_window_mm: 0.0,
        ..opts()
    };
    let r = torch_poses(&path, &central).unwrap();
    let poses = &r.trajectory.poses;
    assert_eq!(poses.len(), phis.len());
    assert!(r.trajectory.closed && !r.stats.reversed);
    assert!((r.stats.winding_deg.unwrap() - 360.0).abs() < 1e-6);
    let (mut max_z, mut max_x): (f64, f64) = (0.0, 0.0);
    for (i, p) in poses.iter().enumerate() {
        let m = p.rotation.to_rotation_matrix();
        assert!((m.matrix().determinant() - 1.0).abs() < 1e-12, "pose {i}");
        // the torch axis is the inward bisector
        max_z = max_z.max(angle(&axis(p, 2), &-t.bisector(phis[i])));
        // X is the travel direction: the analytic tangent, orthogonal to the bisector
        max_x = max_x.max(angle(&axis(p, 0), &tangent(&t, phis[i])));
        // origin on the seam point (no stand-off)
        assert!((p.translation.vector - t.point(phis[i]).coords).norm() < 1e-12);
    }
    let (s, closing) = (
        &r.stats,
        rotation_angle(&poses[poses.len() - 1].rotation, &poses[0].rotation),
    );
    let neighbours: Vec<f64> = poses
        .windows(2)
        .map(|w| rotation_angle(&w[0].rotation, &w[1].rotation).to_degrees())
        .collect();
    let open_max = neighbours.iter().cloned().fold(0.0, f64::max);
    println!(
        "tee R=57 r=30, {} poses at 1 mm: max |Z − (−bisector)| = {:.2e}°, max |X − tangent| = \
         {:.2e}°, max jump = {:.3}° (closing pair {:.3}°), det ∈ [{}, {}]",
        poses.len(),
        max_z.to_degrees(),
        max_x.to_degrees(),
        s.max_jump_deg,
        closing.to_degrees(),
        s.min_det,
        s.max_det
    );
    assert!(max_z.to_degrees() < 0.01);
    // the central difference is second order: far below the forward difference's ~1°
    assert!(max_x.to_degrees() < 0.05, "{}", max_x.to_degrees());
    assert!((s.min_det - 1.0).abs() < 1e-12 && (s.max_det - 1.0).abs() < 1e-12);
    assert!(s.max_conversion_error < 1e-12);
    assert!(s.max_jump_deg < 5.0);
    assert!(s.max_jump_deg >= open_max - 1e-12);
    // across the loop closure the frame continues as between any two neighbours
    let near_closure = neighbours[neighbours.len() - 1].max(neighbours[0]);
    assert!(
        (closing.to_degrees() - near_closure).abs() < 0.1,
        "{closing} vs {near_closure}"
    );
    // quaternion signs continuous, the first with w >= 0
    assert!(poses[0].rotation.w >= 0.0);
    for w in poses.windows(2) {
        assert!(w[0].rotation.coords.dot(&w[1].rotation.coords) > 0.0);
    }

    // and check_trajectory agrees, against a dense truth of the same tee
    let truth = t.path(&t.phis(0.1));
    let rep = check_trajectory(&r.trajectory, &truth).unwrap();
    println!("check_trajectory: {rep:?}");
    assert!(rep.max_det_error < 1e-12);
    assert!(rep.max_bisector_error_deg < 0.01, "{rep:?}");
    assert!(rep.max_axis_distance_mm < 1e-3, "{rep:?}");
    assert!((rep.max_jump_deg - s.max_jump_deg).abs() < 1e-9);
    assert_eq!(rep.poses, poses.len());
}

#[test]
fn check_trajectory_catches_flipped_and_tilted_frames() {
    let t = tee();
    let phis = t.phis(1.0);
    let truth = t.path(&t.phis(0.1));
    let mut traj = torch_poses(&t.path(&phis), &opts()).unwrap().trajectory;
    // a 3° tilt at one pose shows as the bisector error and as a jump
    let tilt = Rotation3::from_axis_angle(&Vector3::x_axis(), 3f64.to_radians());
    traj.poses[7].rotation *= nalgebra::UnitQuaternion::from_rotation_matrix(&tilt);
    let rep = check_trajectory(&traj, &truth).unwrap();
    assert!((rep.max_bisector_error_deg - 3.0).abs() < 0.01, "{rep:?}");
    assert!(rep.max_jump_deg > 3.0);
    // a torch turned upside down (Z out of the joint) is 180° off
    traj.poses[9].rotation *= nalgebra::UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI);
    let rep = check_trajectory(&traj, &truth).unwrap();
    assert!(rep.max_bisector_error_deg > 179.0, "{rep:?}");
    // a non-unit quaternion shows as a det error
    let q = traj.poses[3].rotation.into_inner() * 1.01;
    traj.poses[3].rotation = nalgebra::UnitQuaternion::new_unchecked(q);
    let rep = check_trajectory(&traj, &truth).unwrap();
    assert!(rep.max_det_error > 0.05, "{rep:?}");
    // a truth without normals is refused with a message
    let bare = Polyline::new(truth.points.clone(), true);
    let e = check_trajectory(&traj, &bare).unwrap_err().to_string();
    assert!(e.contains("normals"), "{e}");
}

#[test]
fn direction_orders_the_path_and_keeps_the_start() {
    let t = tee();
    let phis = t.phis(1.0);
    let fwd = t.path(&phis);
    let mut back = fwd.clone();
    back.points.reverse();
    back.attrs.vectors_mut(N1).unwrap().reverse();
    back.attrs.vectors_mut(N2).unwrap().reverse();
    let n = phis.len();

    let a = torch_poses(&fwd, &opts()).unwrap();
    // ccw on a cw input: reversed, start kept (the input's point 0 = phis[n-1])
    let b = torch_poses(&back, &opts()).unwrap();
    assert!(b.stats.reversed);
    assert_eq!(b.order[0], 0);
    assert_eq!(b.order[1], n - 1);
    assert!((b.stats.winding_deg.unwrap() - 360.0).abs() < 1e-6);
    for k in 0..n {
        let (pa, pb) = (&a.trajectory.poses[(k + n - 1) % n], &b.trajectory.poses[k]);
        assert!((pa.translation.vector - pb.translation.vector).norm() < 1e-12);
        assert!(rotation_angle(&pa.rotation, &pb.rotation) < 1e-9);
    }
    // cw: travel against φ; as_is and reverse do what they say
    let cw = |d: Direction| PoseOptions {
        direction: d,
        ..opts()
    };
    let c = torch_poses(&fwd, &cw(Direction::Cw)).unwrap();
    assert!(c.stats.reversed && c.stats.winding_deg.unwrap() < -359.0);
    assert!(axis(&c.trajectory.poses[0], 0).dot(&tangent(&t, phis[0])) < -0.99);
    let d = torch_poses(&back, &cw(Direction::AsIs)).unwrap();
    assert!(!d.stats.reversed && d.stats.winding_deg.is_none());
    assert!(axis(&d.trajectory.poses[0], 0).dot(&tangent(&t, phis[n - 1])) < -0.99);
    let e = torch_poses(&fwd, &cw(Direction::Reverse)).unwrap();
    assert_eq!(e.trajectory.poses, c.trajectory.poses);
    // every variant is right-handed and smooth
    for r in [&a, &b, &c, &d, &e] {
        assert!((r.stats.min_det - 1.0).abs() < 1e-12 && (r.stats.max_det - 1.0).abs() < 1e-12);
        assert!(r.stats.max_jump_deg < 5.0);
    }
}

#[test]
fn open_half_loop_uses_one_sided_ends() {
    let t = tee();
    let phis: Vec<f64> = t.phis(1.0).into_iter().filter(|&f| f <= PI).collect();
    let mut path = t.path(&phis);
    path.closed = false;
    let r = torch_poses(&path, &opts()).unwrap();
    assert!(!r.trajectory.closed && !r.stats.reversed);
    assert!((r.stats.winding_deg.unwrap() - phis[phis.len() - 1].to_degrees()).abs() < 1e-6);
    for (i, p) in r.trajectory.poses.iter().enumerate() {
        assert!(angle(&axis(p, 2), &-t.bisector(phis[i])).to_degrees() < 0.01);
    }
    // the end tangents are chords: within a step's turning angle of the true tangent
    let ends = [0, phis.len() - 1];
    for i in ends {
        let a = angle(&axis(&r.trajectory.poses[i], 0), &tangent(&t, phis[i])).to_degrees();
        assert!(a < 3.0, "end {i}: {a}°");
    }
    // a quarter-degree arc is too short to tell ccw from cw
    let mut short = t.path(&[0.0, 0.002, 0.004]);
    short.closed = false;
    let e = torch_poses(&short, &opts()).unwrap_err().to_string();
    assert!(e.contains("as_is"), "{e}");
}

/// Explicit rotations: R = R₀ · Rx(−σ·work) · Ry(travel), σ = +1 on the ccw tee.
#[test]
fn work_and_travel_angles_rotate_as_documented() {
    let t = tee();
    let phis = t.phis(1.0);
    let path = t.path(&phis);
    let base = torch_poses(&path, &opts()).unwrap().trajectory.poses;
    let with = |work: f64, travel: f64, dir: Direction| {
        torch_poses(
            &path,
            &PoseOptions {
                work_angle_deg: work,
                travel_angle_deg: travel,
                direction: dir,
                ..opts()
            },
        )
        .unwrap()
    };
    let rx = |deg: f64| Rotation3::from_axis_angle(&Vector3::x_axis(), f64::to_radians(deg));
    let ry = |deg: f64| Rotation3::from_axis_angle(&Vector3::y_axis(), f64::to_radians(deg));

    let w = with(20.0, 0.0, Direction::Ccw);
    for (i, (p, b)) in w.trajectory.poses.iter().zip(&base).enumerate() {
        let expect = b.rotation.to_rotation_matrix() * rx(-20.0);
        assert!((p.rotation.to_rotation_matrix().matrix() - expect.matrix()).amax() < 1e-12);
        // the torch axis turned toward −n1 by 20°, staying across the seam (the normals are
        // taken in that plane: the central-difference tangent is ~4e-5 off their normal)
        let x0 = axis(b, 0);
        let across = |v: Vector3<f64>| (v - x0 * v.dot(&x0)).normalize();
        let (n1, n2) = t.normals(phis[i]);
        let (n1, n2) = (across(n1), across(n2));
        let half = angle(&n1, &n2) / 2.0;
        let z = axis(p, 2);
        let d1 = angle(&z, &-n1) - (half - 20f64.to_radians());
        let d2 = angle(&z, &-n2) - (half + 20f64.to_radians());
        assert!(
            d1.abs() < 1e-12 && d2.abs() < 1e-12,
            "pose {i}: {d1:e} {d2:e}"
        );
        assert!(z.dot(&axis(b, 0)).abs() < 1e-12);
        assert!((axis(p, 0) - axis(b, 0)).norm() < 1e-12);
        assert!((p.rotation.to_rotation_matrix().matrix().determinant() - 1.0).abs() < 1e-12);
    }
    // at φ = 0 the normals are 90° apart: ±45° aims the torch straight at one pipe
    assert!(phis[0] == 0.0);
    let main = with(45.0, 0.0, Direction::Ccw).trajectory.poses[0];
    assert!((axis(&main, 2) - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
    let branch = with(-45.0, 0.0, Direction::Ccw).trajectory.poses[0];
    assert!((axis(&branch, 2) - Vector3::new(-1.0, 0.0, 0.0)).norm() < 1e-12);
    // ... whichever way the torch travels (σ = −1 there)
    let cw = with(45.0, 0.0, Direction::Cw);
    assert_eq!(cw.order[0], 0);
    assert!((axis(&cw.trajectory.poses[0], 2) - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
    let cw0 = with(0.0, 0.0, Direction::Cw).trajectory.poses[0];
    let expect = cw0.rotation.to_rotation_matrix() * rx(45.0);
    assert!(
        (cw.trajectory.poses[0]
            .rotation
            .to_rotation_matrix()
            .matrix()
            - expect.matrix())
        .amax()
            < 1e-12
    );

    // travel angle: positive leans the torch forward (push), Z·X₀ = sin(travel)
    let tr = with(0.0, 10.0, Direction::Ccw);
    for (p, b) in tr.trajectory.poses.iter().zip(&base) {
        let expect = b.rotation.to_rotation_matrix() * ry(10.0);
        assert!((p.rotation.to_rotation_matrix().matrix() - expect.matrix()).amax() < 1e-12);
        assert!((axis(p, 2).dot(&axis(b, 0)) - 10f64.to_radians().sin()).abs() < 1e-12);
        assert!((axis(p, 1) - axis(b, 1)).norm() < 1e-12);
    }
    // both: work first (about X), then travel about the tilted Y; each angle stays exact
    let both = with(15.0, -8.0, Direction::Ccw);
    for (p, b) in both.trajectory.poses.iter().zip(&base) {
        let expect = b.rotation.to_rotation_matrix() * rx(-15.0) * ry(-8.0);
        assert!((p.rotation.to_rotation_matrix().matrix() - expect.matrix()).amax() < 1e-12);
        let z = axis(p, 2);
        let x0 = axis(b, 0);
        assert!((z.dot(&x0) - (-8f64).to_radians().sin()).abs() < 1e-12);
        let across = (z - x0 * z.dot(&x0)).normalize();
        assert!((angle(&across, &axis(b, 2)) - 15f64.to_radians()).abs() < 1e-9);
    }
    assert!(both.stats.max_jump_deg < 5.0);
}

#[test]
fn standoff_moves_the_origin_back_along_the_torch_axis() {
    let t = tee();
    let phis = t.phis(1.0);
    let path = t.path(&phis);
    let r = torch_poses(
        &path,
        &PoseOptions {
            standoff_mm: 15.0,
            work_angle_deg: 10.0,
            travel_angle_deg: 5.0,
            ..opts()
        },
    )
    .unwrap();
    for (i, p) in r.trajectory.poses.iter().enumerate() {
        let o = Point3::from(p.translation.vector);
        let seam = t.point(phis[i]);
        assert!(((seam - o).norm() - 15.0).abs() < 1e-12);
        // the torch axis from the origin hits the seam point after 15 mm
        assert!((o + axis(p, 2) * 15.0 - seam).norm() < 1e-12);
        // the TCP is out in the open corner, outside both pipes
        assert!(
            o.y.hypot(o.z) > t.main && o.x.hypot(o.y) > t.branch,
            "pose {i}"
        );
    }
    // check_trajectory still finds the seam point along the axis
    let rep = check_trajectory(&r.trajectory, &t.path(&t.phis(0.1))).unwrap();
    assert!(rep.max_axis_distance_mm < 1e-3, "{rep:?}");
}

#[test]
fn missing_or_bad_normals_and_paths_are_clear_errors() {
    let t = tee();
    let phis = t.phis(1.0);
    let good = t.path(&phis);
    let mut bare = good.clone();
    bare.attrs.remove(N2);
    let e = torch_poses(&bare, &opts()).unwrap_err().to_string();
    assert!(
        e.contains("attribute n2") && e.contains("hint") && e.contains("ResampleArcLength"),
        "{e}"
    );
    bare.attrs.remove(N1);
    let e = torch_poses(&bare, &opts()).unwrap_err().to_string();
    assert!(e.contains("attributes n1 and n2"), "{e}");

    let mut nan = good.clone();
    nan.points[5].y = f64::NAN;
    let e = torch_poses(&nan, &opts()).unwrap_err().to_string();
    assert!(e.contains("point 5") && e.contains("not finite"), "{e}");
    let mut nan = good.clone();
    nan.attrs.vectors_mut(N1).unwrap()[4] = Vector3::new(f64::INFINITY, 0.0, 0.0);
    let e = torch_poses(&nan, &opts()).unwrap_err().to_string();
    assert!(e.contains("n1[4]"), "{e}");
    let mut flip = good.clone();
    flip.attrs.vectors_mut(N2).unwrap()[8] *= -1.0;
    let e = torch_poses(&flip, &opts()).unwrap_err().to_string();
    assert!(e.contains("oriented consistently"), "{e}");
    let mut dup = good.clone();
    dup.points[3] = dup.points[2];
    let e = torch_poses(&dup, &opts()).unwrap_err().to_string();
    assert!(e.contains("points 2 and 3 coincide"), "{e}");
    let mut short = good.clone();
    short.points.truncate(2);
    short.attrs.vectors_mut(N1).unwrap().truncate(2);
    short.attrs.vectors_mut(N2).unwrap().truncate(2);
    let e = torch_poses(&short, &opts()).unwrap_err().to_string();
    assert!(e.contains("at least 3"), "{e}");
    let mut len = good.clone();
    len.attrs.vectors_mut(N1).unwrap().pop();
    let e = torch_poses(&len, &opts()).unwrap_err().to_string();
    assert!(e.contains("entries"), "{e}");
    // normals unrelated to the path: the tangent runs along the bisector
    let mut along = Polyline::new(
        (0..5).map(|i| Point3::new(0.0, 0.0, i as f64)).collect(),
        false,
    );
    along
        .attrs
        .set_vectors(N1, vec![Vector3::new(0.0, 1.0, 1.0); 5]);
    along
        .attrs
        .set_vectors(N2, vec![Vector3::new(0.0, -1.0, 1.0); 5]);
    let e = torch_poses(
        &along,
        &PoseOptions {
            direction: Direction::AsIs,
            ..opts()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("along the normals' bisector"), "{e}");

    // through the stage: the error names the port and keeps the hint
    let reg = Registry::builtin();
    let st = reg.instantiate("TorchPoses", &Default::default()).unwrap();
    let mut ctx = StageContext::new("poses", None);
    let e = st
        .run(
            &Inputs::new().with(
                "path",
                Value::Polyline(Arc::new(Polyline::new(good.points.clone(), true))),
            ),
            &mut ctx,
        )
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("input `path`:") && e.contains("hint"), "{e}");
}

#[test]
fn parameters_are_range_checked_by_name() {
    let reg = Registry::builtin();
    let make = |k: &str, v: serde_json::Value| {
        let mut p = serde_json::Map::new();
        p.insert(k.into(), v);
        reg.instantiate("TorchPoses", &p)
            .map(|_| ())
            .map_err(|e| e.to_string())
    };
    for (k, v) in [
        ("work_angle", serde_json::json!(90.0)),
        ("travel_angle", serde_json::json!(-95.0)),
        ("standoff", serde_json::json!(-1.0)),
        ("direction", serde_json::json!("up")),
        ("max_normal_angle", serde_json::json!(45.0)),
        ("warn_jump", serde_json::json!(0.0)),
        ("tangent_window", serde_json::json!(-1.0)),
    ] {
        let e = make(k, v).unwrap_err();
        assert!(e.contains(k), "{k}: {e}");
    }
    assert!(make("direction", serde_json::json!("cw")).is_ok());
    assert!(make("standoff", serde_json::json!(12.5)).is_ok());
}

/// Nearly opposite normals (a fin-like corner): the bisector there is bridged from the
/// well-conditioned neighbours; the exact bisector here is +z everywhere.
#[test]
fn nearly_opposite_normals_are_bridged() {
    let n = 61;
    let mut path = Polyline::new(
        (0..n).map(|i| Point3::new(i as f64, 0.0, 0.0)).collect(),
        false,
    );
    // half-opening a: 40° at the ends down to 4° in the middle (normals 172° apart)
    let a = |i: usize| {
        let u = (i as f64 / (n - 1) as f64 - 0.5) * 2.0;
        (4.0 + 36.0 * u * u).to_radians()
    };
    path.attrs.set_vectors(
        N1,
        (0..n)
            .map(|i| Vector3::new(0.0, a(i).cos(), a(i).sin()))
            .collect(),
    );
    path.attrs.set_vectors(
        N2,
        (0..n)
            .map(|i| Vector3::new(0.0, -a(i).cos(), a(i).sin()))
            .collect(),
    );
    let o = PoseOptions {
        direction: Direction::AsIs,
        ..opts()
    };
    let r = torch_poses(&path, &o).unwrap();
    let expected = (0..n)
        .filter(|&i| 180.0 - 2.0 * a(i).to_degrees() > 160.0)
        .count();
    assert!(expected > 5);
    assert_eq!(r.stats.interpolated_bisectors, expected);
    for p in &r.trajectory.poses {
        assert!((axis(p, 2) - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
        assert!((axis(p, 0) - Vector3::x()).norm() < 1e-12);
    }
    // with the limit at 180° nothing is bridged (and here the raw bisector is still exact)
    let all = PoseOptions {
        max_normal_angle_deg: 180.0,
        ..o.clone()
    };
    assert_eq!(
        torch_poses(&path, &all)
            .unwrap()
            .stats
            .interpolated_bisectors,
        0
    );
    // normals opposite everywhere: no bisector at all
    path.attrs
        .set_vectors(N2, path.n1().unwrap().iter().map(|v| -v).collect());
    let e = torch_poses(&path, &o).unwrap_err().to_string();
    assert!(e.contains("every path point"), "{e}");
}

#[test]
fn stage_outputs_trajectory_and_metrics() {
    let t = tee();
    let path = t.path(&t.phis(1.0));
    let reg = Registry::builtin();
    let mut p = serde_json::Map::new();
    p.insert("standoff".into(), 12.0.into());
    p.insert("travel_angle".into(), 7.0.into());
    let st = reg.instantiate("TorchPoses", &p).unwrap();
    let mut ctx = StageContext::new("poses", None);
    let out = st
        .run(
            &Inputs::new().with("path", Value::Polyline(Arc::new(path.clone()))),
            &mut ctx,
        )
        .unwrap();
    let Some(Value::Trajectory(traj)) = out.get("trajectory") else {
        panic!("no trajectory")
    };
    assert_eq!(traj.poses.len(), path.points.len());
    let Some(Value::Metrics(m)) = out.get("metrics") else {
        panic!("no metrics")
    };
    assert_eq!(m.get("poses"), Some(path.points.len() as f64));
    assert!((m.get("min_det").unwrap() - 1.0).abs() < 1e-12);
    assert!(m.get("max_jump_deg").unwrap() < 5.0);
    assert_eq!(ctx.log().metrics.get("reversed"), Some(0.0));
    assert!(ctx.log().warnings.is_empty(), "{:?}", ctx.log().warnings);
}

/// Laterals, eccentric nozzles and r → R from the synthetic-scan geometry (exact seams and
/// normals, including the main-pipe ovality): Z on the bisector, the jumps measured.
#[test]
fn synthetic_joints_laterals_eccentric_and_near_tangent() {
    use crate::synth::{Joint, SynthConfig};
    let cases = [
        ("tee r/R 0.53", 30.15, 90.0, 0.0, 0.0, 5.0),
        ("lateral 45°", 30.15, 45.0, 0.0, 0.0, 5.0),
        ("lateral 60°, r/R 0.8", 45.7, 60.0, 0.0, 0.0, 5.0),
        ("eccentric 15 mm", 30.15, 90.0, 15.0, 0.0, 5.0),
        ("oval 3%", 30.15, 90.0, 0.0, 0.03, 5.0),
        ("tee r/R 0.95", 54.3, 90.0, 0.0, 0.0, 5.0),
        // r = R: the seam is two ellipses meeting at corners on the flanks (n1 = n2 there),
        // where the travel direction turns by 90°. The bisector is still exact, but the
        // torch must turn about its axis at the corner: pinned as a known limit.
        ("tee r = R", 57.15, 90.0, 0.0, 0.0, -20.0),
    ];
    for (name, r, alpha, offset, ovality, jump_limit) in cases {
        let cfg = SynthConfig {
            branch_radius: r,
            axis_angle_deg: alpha,
            axis_offset: offset,
            ovality,
            main_length: 600.0,
            branch_length: 300.0,
            ..SynthConfig::default()
        };
        let j = Joint::new(&cfg).unwrap();
        let poly = |spacing: f64| {
            let s = j.truth(spacing, 16);
            let mut p = Polyline::new(s.iter().map(|s| s.p).collect(), true);
            p.attrs
                .set_vectors(N1, s.iter().map(|s| s.n_main).collect());
            p.attrs
                .set_vectors(N2, s.iter().map(|s| s.n_branch).collect());
            p
        };
        let path = poly(1.0);
        let r = torch_poses(&path, &opts()).unwrap();
        let rep = check_trajectory(&r.trajectory, &poly(0.1)).unwrap();
        println!(
            "{name}: {} poses, max bisector error {:.2e}°, max jump {:.2}° at pose {}, det \
             [{}, {}], tangent tilt {:.2e}°",
            r.stats.poses,
            rep.max_bisector_error_deg,
            r.stats.max_jump_deg,
            r.stats.max_jump_at,
            r.stats.min_det,
            r.stats.max_det,
            r.stats.max_tangent_tilt_deg
        );
        assert!(rep.max_det_error < 1e-12, "{name}");
        assert!(rep.max_bisector_error_deg < 0.01, "{name}: {rep:?}");
        assert!(rep.max_axis_distance_mm < 1e-2, "{name}: {rep:?}");
        if jump_limit > 0.0 {
            assert!(
                r.stats.max_jump_deg < jump_limit,
                "{name}: {}",
                r.stats.max_jump_deg
            );
        } else {
            assert!(
                r.stats.max_jump_deg > -jump_limit,
                "{name}: {}",
                r.stats.max_jump_deg
            );
        }
        assert_eq!(r.stats.side_mismatches, 0, "{name}");
        // the branch goes round once, counter-clockwise
        assert!(
            (r.stats.winding_deg.unwrap() - 360.0).abs() < 1e-6,
            "{name}"
        );
    }
}

/// The excess jump: an exact trajectory turns exactly as the true frames do, even on a small
/// branch where the geometry itself needs more than 5° per mm; one pose spun about its own
/// axis (invisible to the bisector check) shows in full.
#[test]
fn excess_jump_is_zero_for_exact_poses_and_shows_a_spun_pose() {
    for t in [
        tee(),
        Tee {
            main: 30.15,
            branch: 11.41,
        },
    ] {
        let truth = t.path(&t.phis(0.1));
        let exact = torch_poses(&t.path(&t.phis(1.0)), &opts()).unwrap();
        let rep = check_trajectory(&exact.trajectory, &truth).unwrap();
        println!("R {} r {}: {rep:?}", t.main, t.branch);
        // (the default 5 mm tangent window: its chord is O(w²) off the tangent where the
        // curvature changes: 0.06° on the R 57 tee, 0.25° on the r 11.4 one, varying by
        // 0.07° along its loop)
        assert!(rep.max_excess_jump_deg.abs() < 0.03, "{rep:?}");
        assert!(rep.max_error_change_deg < 0.1, "{rep:?}");
        assert!(rep.max_tangent_error_deg < 0.5 && rep.max_frame_error_deg < 0.5);
        assert!((rep.max_true_jump_deg - rep.max_jump_deg).abs() < 0.1);
        // the geometry's own turning: 57.3°/r per mm at least where the seam is a circle
        // of radius ~r seen from the branch axis
        assert!(rep.max_true_jump_deg > 57.3 / t.branch * 0.9, "{rep:?}");
        let base = rep;

        // one pose spun 3° about its torch axis: Z still on the bisector, X off by 3°
        let mut spun = exact.trajectory.clone();
        let rz = nalgebra::UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 3f64.to_radians());
        spun.poses[7].rotation *= rz;
        let rep = check_trajectory(&spun, &truth).unwrap();
        assert!(rep.max_bisector_error_deg < 0.01, "{rep:?}");
        // (3° on top of the exact poses' own small errors)
        let slack = base.max_tangent_error_deg + 0.01;
        assert!((rep.max_tangent_error_deg - 3.0).abs() < slack, "{rep:?}");
        let slack = base.max_error_change_deg + 2.0 * base.max_frame_error_deg + 0.01;
        assert!((rep.max_error_change_deg - 3.0).abs() < slack, "{rep:?}");
        // the raw jump to a neighbour grows by between 3° − (true jump) and 3°... at
        // least the part of the spin not along the true turning
        assert!(rep.max_excess_jump_deg > 1.0, "{rep:?}");
        assert!(rep.max_excess_jump_deg <= rep.max_error_change_deg + 1e-9);
        assert!(rep.max_excess_jump_at == 6 || rep.max_excess_jump_at == 7);

        // a constant work and travel tilt is no jump at all
        let tilted = torch_poses(
            &t.path(&t.phis(1.0)),
            &PoseOptions {
                work_angle_deg: 12.0,
                travel_angle_deg: -7.0,
                ..opts()
            },
        )
        .unwrap();
        let rep = check_trajectory(&tilted.trajectory, &truth).unwrap();
        assert!(rep.max_bisector_error_deg > 13.0, "{rep:?}");
        assert!(rep.max_excess_jump_deg.abs() < 0.03, "{rep:?}");
        assert!(rep.max_error_change_deg < 0.1, "{rep:?}");

        // a flipped pose (torch turned over about X) is a jump of ~180° over the geometry
        let mut flip = exact.trajectory.clone();
        flip.poses[20].rotation *=
            nalgebra::UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI);
        let rep = check_trajectory(&flip, &truth).unwrap();
        assert!(rep.max_excess_jump_deg > 170.0, "{rep:?}");

        // travelling the other way round changes nothing
        let cw = torch_poses(
            &t.path(&t.phis(1.0)),
            &PoseOptions {
                direction: Direction::Cw,
                ..opts()
            },
        )
        .unwrap();
        let rep = check_trajectory(&cw.trajectory, &truth).unwrap();
        assert!(rep.max_excess_jump_deg.abs() < 0.03 && rep.max_frame_error_deg < 0.5);
    }
}

/// `tangent_window`: exact poses stay exact (the symmetric chord on the tee's seam), and a
/// path wobbling across the seam by ±0.1 mm every 8 mm (a spline through noisy key points)
/// no longer spins the torch about its axis.
#[test]
fn tangent_window_keeps_exact_poses_and_damps_a_wobble() {
    let t = tee();
    let phis = t.phis(1.0);
    let truth = t.path(&t.phis(0.1));
    let with = |path: &Polyline, w: f64| {
        let r = torch_poses(
            path,
            &PoseOptions {
                tangent_window_mm: w,
                ..opts()
            },
        )
        .unwrap();
        check_trajectory(&r.trajectory, &truth).unwrap()
    };
    let exact = t.path(&phis);
    for w in [2.0, 5.0, 8.0] {
        let rep = with(&exact, w);
        println!("exact path, window {w} mm: {rep:?}");
        assert!(rep.max_bisector_error_deg < 0.01, "{w}: {rep:?}");
        assert!(
            rep.max_tangent_error_deg < 0.05 * w * w / 4.0,
            "{w}: {rep:?}"
        );
        assert!(rep.max_excess_jump_deg.abs() < 0.05, "{w}: {rep:?}");
    }
    // the wobble: across the seam (⊥ tangent and bisector), amplitude 0.1 mm, λ = 8 mm
    let mut wobbly = exact.clone();
    let total: f64 = (0..phis.len())
        .map(|i| (exact.points[(i + 1) % phis.len()] - exact.points[i]).norm())
        .sum();
    let waves = (total / 8.0).round();
    let mut s = 0.0;
    for (i, &phi) in phis.iter().enumerate() {
        if i > 0 {
            s += (exact.points[i] - exact.points[i - 1]).norm();
        }
        let across = t.bisector(phi).cross(&tangent(&t, phi)).normalize();
        wobbly.points[i] += across * 0.1 * (std::f64::consts::TAU * waves * s / total).sin();
    }
    let raw = with(&wobbly, 0.0);
    let smooth = with(&wobbly, 8.0);
    println!("wobble ±0.1 mm / 8 mm: window 0 {raw:?}\nwindow 8 mm {smooth:?}");
    // 2πa/λ = 4.5°: the central difference follows it, the 8 mm chord averages it out
    assert!(raw.max_tangent_error_deg > 3.5, "{raw:?}");
    assert!(raw.max_excess_jump_deg > 2.0, "{raw:?}");
    assert!(smooth.max_tangent_error_deg < 0.5, "{smooth:?}");
    assert!(smooth.max_excess_jump_deg < 0.3, "{smooth:?}");
    // open paths: the window shrinks at the ends, nothing fails
    let half: Vec<f64> = phis.iter().copied().filter(|&f| f <= PI).collect();
    let mut open = t.path(&half);
    open.closed = false;
    let r = torch_poses(
        &open,
        &PoseOptions {
            tangent_window_mm: 6.0,
            ..opts()
        },
    )
    .unwrap();
    for (i, p) in r.trajectory.poses.iter().enumerate() {
        assert!(angle(&axis(p, 2), &-t.bisector(half[i])).to_degrees() < 0.01);
        let a = angle(&axis(p, 0), &tangent(&t, half[i])).to_degrees();
        assert!(a < 3.0, "pose {i}: {a}°");
    }
}

#[test]
fn a_steady_turn_is_no_excess_jump_and_a_glitch_is() {
    use super::frame::{max_excess_jump, max_jump, pair_jumps};
    use nalgebra::UnitQuaternion;
    // 60 poses turning 6° each about z (a closed loop): every pair turns 6°, none more than
    // its neighbours
    let ring: Vec<Isometry3<f64>> = (0..60)
        .map(|i| {
            let q =
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), (6.0 * i as f64).to_radians());
            Isometry3::from_parts(Vector3::zeros().into(), q)
        })
        .collect();
    let (raw, _) = max_jump(&ring, true);
    let (excess, _) = max_excess_jump(&pair_jumps(&ring, true), true);
    assert!((raw.to_degrees() - 6.0).abs() < 1e-9);
    assert!(excess.to_degrees() < 1e-9, "{}", excess.to_degrees());
    // one pose tilted 10° about x: the pairs on either side of it turn ~11.7° against 6°
    let mut glitch = ring.clone();
    glitch[20].rotation *= UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 10f64.to_radians());
    let (excess, at) = max_excess_jump(&pair_jumps(&glitch, true), true);
    assert!(
        (5.0..7.0).contains(&excess.to_degrees()),
        "{}",
        excess.to_degrees()
    );
    assert!(at == 19 || at == 20, "{at}");
    // open, the first and last pairs have neighbours on one side only; two poses: the jump
    let (open, _) = max_excess_jump(&pair_jumps(&ring[..30], false), false);
    assert!(open.to_degrees() < 1e-9);
    let (two, _) = max_excess_jump(&pair_jumps(&glitch[19..21], false), false);
    assert!((two - rotation_angle(&glitch[19].rotation, &glitch[20].rotation)).abs() < 1e-12);
}

/// The tee's loop cut to stretches (index ranges of its 1 mm path) as one open path with
/// `segment` 0, 1, ...; each stretch also as an open path of its own.
fn cut(t: &Tee, ranges: &[std::ops::Range<usize>]) -> (Polyline, Vec<Polyline>) {
    use seamflow_core::value::attributes::SEGMENT;
    let full = t.path(&t.phis(1.0));
    let part = |r: &std::ops::Range<usize>| {
        let idx: Vec<usize> = r.clone().collect();
        let mut p = Polyline::new(full.points[r.clone()].to_vec(), false);
        p.attrs = full.attrs.select(&idx);
        p
    };
    let parts: Vec<Polyline> = ranges.iter().map(part).collect();
    let idx: Vec<usize> = ranges.iter().flat_map(|r| r.clone()).collect();
    let mut p = Polyline::new(idx.iter().map(|&i| full.points[i]).collect(), false);
    p.attrs = full.attrs.select(&idx);
    let seg = ranges
        .iter()
        .enumerate()
        .flat_map(|(k, r)| std::iter::repeat_n(k as f64, r.len()))
        .collect();
    p.attrs.set_scalars(SEGMENT, seg);
    (p, parts)
}

#[test]
fn segments_get_poses_of_their_own_in_one_direction() {
    use seamflow_core::value::attributes::SEGMENT;
    let t = tee();
    // stretches on opposite sides of the branch: n2 turns by ~180° across each gap, which one
    // path would refuse ("n2 turns by more than 90°")
    let n = t.phis(1.0).len();
    let ranges = [5..40, n / 2..n / 2 + 30, n - 20..n - 2];
    let (path, parts) = cut(&t, &ranges);
    let mut joined = path.clone();
    joined.attrs.remove(SEGMENT);
    assert!(
        torch_poses(&joined, &opts())
            .unwrap_err()
            .to_string()
            .contains("more than 90°")
    );
    for dir in [
        Direction::Ccw,
        Direction::Cw,
        Direction::AsIs,
        Direction::Reverse,
    ] {
        let o = PoseOptions {
            direction: dir,
            ..opts()
        };
        let r = torch_poses(&path, &o).unwrap();
        let reversed = matches!(dir, Direction::Cw | Direction::Reverse);
        assert_eq!(r.stats.reversed, reversed, "{dir:?}");
        // each segment's poses are those of the segment alone, the segments in travel order
        let alone = PoseOptions {
            direction: if reversed {
                Direction::Reverse
            } else {
                Direction::AsIs
            },
            ..opts()
        };
        let mut want = Vec::new();
        let mut seg = Vec::new();
        let seq: Vec<usize> = if reversed {
            vec![2, 1, 0]
        } else {
            vec![0, 1, 2]
        };
        for (k, &s) in seq.iter().enumerate() {
            let one = torch_poses(&parts[s], &alone).unwrap();
            want.extend(one.trajectory.poses);
            seg.extend(std::iter::repeat_n(k as f64, parts[s].points.len()));
        }
        assert_eq!(r.trajectory.poses, want, "{dir:?}");
        assert_eq!(r.trajectory.attrs.scalars(SEGMENT).unwrap(), &seg[..]);
        assert!(!r.trajectory.closed);
        // no jump across a gap: the largest is a within-segment one
        assert!(r.stats.max_jump_deg < 5.0, "{:?}", r.stats);
        assert_eq!(r.order.len(), path.points.len());
        if let Some(w) = r.stats.winding_deg {
            // the turn about the branch within the stretches: (35 + 30 + 18 - 3) mm of 1 mm steps
            let want = 360.0 * (34 + 29 + 17) as f64 / n as f64;
            assert!((w.abs() - want).abs() < 2.0, "{w} vs {want}");
        }
    }
    // the poses checked against the truth: no pair across a gap
    let truth = t.path(
        &(0..20_000)
            .map(|i| TAU_F * i as f64 / 20_000.0)
            .collect::<Vec<_>>(),
    );
    let r = torch_poses(&path, &opts()).unwrap();
    let rep = check_trajectory(&r.trajectory, &truth).unwrap();
    assert!(
        rep.max_jump_deg < 5.0 && rep.max_excess_jump_deg < 0.5,
        "{rep:?}"
    );
    // a closed path is one piece; a segment of one point has no travel direction
    let mut closed = path.clone();
    closed.closed = true;
    let e = torch_poses(&closed, &opts()).unwrap_err().to_string();
    assert!(e.contains("closed path is one piece"), "{e}");
    let (short, _) = cut(&t, &[5..40, 50..51]);
    let e = torch_poses(&short, &opts()).unwrap_err().to_string();
    assert!(
        e.contains("segment 1 (path points 35-35)") && e.contains("at least 2"),
        "{e}"
    );
}

const TAU_F: f64 = 2.0 * PI;
