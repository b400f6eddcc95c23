//! FK ∘ IK on random poses for every built-in model, against the generating joints.

use std::f64::consts::PI;

use seamflow_core::rng::{Random, SplitMix64};

use super::model::{BUILTIN, Joints, Robot};

fn angle_diff(a: f64, b: f64) -> f64 {
    super::model::wrap(a - b).abs()
}

#[test]
fn fk_of_every_ik_solution_is_the_pose_on_random_poses_for_every_model() {
    for (name, _) in BUILTIN {
        let robot = Robot::load(name).unwrap();
        let mut rng = SplitMix64::new(7);
        let (mut total, mut eight, mut worst_mm, mut worst_rad) = (0usize, 0usize, 0.0f64, 0.0f64);
        for _ in 0..2000 {
            let q: Joints = std::array::from_fn(|_| rng.range(-PI, PI));
            let pose = robot.fk(&q);
            let sols = robot.ik(&pose);
            assert!(!sols.is_empty(), "{name}: no solution for FK({q:?})");
            total += sols.len();
            eight += usize::from(sols.len() == 8);
            for s in &sols {
                let back = robot.fk(s);
                let dp = (back.translation.vector - pose.translation.vector).norm();
                let dr = back.rotation.angle_to(&pose.rotation);
                worst_mm = worst_mm.max(dp);
                worst_rad = worst_rad.max(dr);
                assert!(
                    dp < 1e-6,
                    "{name}: |FK(IK) − pose| = {dp} mm for {s:?} (from {q:?})"
                );
                assert!(
                    dr < 1e-9,
                    "{name}: rotation error {dr} rad for {s:?} (from {q:?})"
                );
            }
            // the generating joints are among the solutions
            let best = sols
                .iter()
                .map(|s| (0..6).map(|j| angle_diff(s[j], q[j])).fold(0.0, f64::max))
                .fold(f64::INFINITY, f64::min);
            assert!(
                best < 1e-6,
                "{name}: {q:?} not among {sols:?} (closest {best} rad)"
            );
        }
        // generic poses have all 8 (a few random ones fall outside an arm triangle's reach)
        assert!(
            eight > 1500,
            "{name}: only {eight} of 2000 poses had 8 solutions"
        );
        eprintln!("{name}: {total} solutions, worst {worst_mm:.1e} mm / {worst_rad:.1e} rad");
    }
}

mod reach_tests {
    use seamflow_core::value::Trajectory;
    use seamflow_plugins::torch::{PoseOptions, torch_poses};

    use super::super::bench::tee_seam;
    use super::super::config::controller_config;
    use super::super::model::{Joints, Robot};
    use super::super::reach::{Blocked, ReachOptions, pose_xyz_rpy, reach};

    /// The pipeline's own torch poses on the tee's saddle seam (R = main, r = branch).
    fn tee_trajectory(main: f64, branch: f64, n: usize) -> Trajectory {
        torch_poses(&tee_seam(main, branch, n), &PoseOptions::default())
            .unwrap()
            .trajectory
    }

    /// A UR5e on the table 500 mm behind the tee (the scan's −x), its base 200 mm below the
    /// branch's foot; a straight torch with the TCP 200 mm out along the flange's Z.
    fn ur_options(dx: f64) -> ReachOptions {
        ReachOptions {
            base: pose_xyz_rpy([-dx, 0.0, -200.0], [0.0, 0.0, 0.0]),
            tool: pose_xyz_rpy([0.0, 0.0, 200.0], [0.0, 0.0, 0.0]),
            ..ReachOptions::default()
        }
    }

    fn check_path(
        robot: &Robot,
        traj: &Trajectory,
        opts: &ReachOptions,
        joints: &[Option<Joints>],
        rows: &[usize],
    ) {
        for (q, &i) in joints.iter().zip(rows) {
            let Some(q) = q else { continue };
            assert!(robot.within_limits(q), "{q:?} outside the ranges");
            let tcp = opts.base * robot.fk(q) * opts.tool;
            let want = traj.poses[i];
            assert!((tcp.translation.vector - want.translation.vector).norm() < 1e-6);
            assert!(tcp.rotation.angle_to(&want.rotation) < 1e-9);
        }
    }

    #[test]
    fn a_tee_in_front_of_a_ur5e_is_reachable_all_round() {
        let robot = Robot::load("ur5e").unwrap();
        let traj = tee_trajectory(57.0, 30.0, 200);
        let opts = ur_options(500.0);
        let r = reach(&robot, &traj, &opts, None).unwrap();
        eprint!("{}", r.summary());
        assert!(r.ok(), "{}", r.summary());
        r.require_reachable().unwrap();
        assert_eq!(r.reachable_poses, 200);
        assert_eq!(r.path.len(), 201, "a closed loop returns to its start");
        assert_eq!(r.path[200].index, r.start_index);
        // the torch turns once about the branch: joint 6 ends a full turn (± wobble) away
        let (q0, q1) = (r.joints[0].unwrap(), r.joints[200].unwrap());
        let rows: Vec<usize> = r.path.iter().map(|p| p.index).collect();
        check_path(&robot, &traj, &opts, &r.joints, &rows);
        let largest = r.largest_step.as_ref().unwrap();
        assert!(largest.deg < 20.0, "{largest:?}");
        // one segment unless a reorientation was needed; every reorientation is reported
        assert_eq!(r.segments.len(), r.reorientations.len() + 1);
        eprintln!(
            "joint 6: {:.1} → {:.1} deg",
            q0[5].to_degrees(),
            q1[5].to_degrees()
        );
        let csv = r.joints_csv();
        assert_eq!(csv.lines().count(), 202);
        assert!(csv.starts_with("index,s_mm,segment,j1,j2,j3,j4,j5,j6,spin_deg\n"));
    }

    #[test]
    fn a_wrist_range_shorter_than_the_loop_splits_it_with_a_reported_reorientation() {
        // the UR5e with joint 6 limited to ±180°: a full turn about the branch cannot be done
        // in one go (the torch's X turns 360° about the branch axis)
        let text = super::super::model::BUILTIN[0]
            .1
            .replace("(-360, 360)]", "(-180, 180)]");
        let robot = Robot::parse(&text, "ur5e-short-wrist").unwrap();
        let traj = tee_trajectory(57.0, 30.0, 200);
        let opts = ur_options(500.0);
        let r = reach(&robot, &traj, &opts, None).unwrap();
        eprint!("{}", r.summary());
        assert!(r.blocked.is_empty(), "{}", r.summary());
        assert!(!r.reorientations.is_empty());
        assert_eq!(r.segments.len(), r.reorientations.len() + 1);
        let rows: Vec<usize> = r.path.iter().map(|p| p.index).collect();
        check_path(&robot, &traj, &opts, &r.joints, &rows);
        // within a segment no step exceeds the limit
        for w in r.path.windows(2) {
            if w[0].segment == w[1].segment {
                let (a, b) = (w[0].joints_deg.unwrap(), w[1].joints_deg.unwrap());
                assert!((0..6).all(|j| (a[j] - b[j]).abs() <= 20.0 + 1e-9));
            }
        }
    }

    #[test]
    fn a_tee_beyond_the_reach_fails_naming_the_stretch() {
        let robot = Robot::load("ur5e").unwrap();
        let traj = tee_trajectory(57.0, 30.0, 200);
        // move the robot back until part of the loop is out of reach
        let (opts, r) = (500..1500)
            .step_by(10)
            .map(|d| {
                let o = ur_options(d as f64);
                let r = reach(&robot, &traj, &o, None).unwrap();
                (o, r)
            })
            .find(|(_, r)| r.reachable_poses < 200)
            .unwrap();
        eprint!("{}", r.summary());
        assert!(
            r.reachable_poses > 0,
            "the first distance with losses still reaches some"
        );
        let e = r.require_reachable().unwrap_err().to_string();
        assert!(e.contains("out of reach") && e.contains("mm"), "{e}");
        // every pose named blocked has no IK solution, every other one has
        let mut blocked = [false; 200];
        for b in &r.blocked {
            assert_eq!(b.reason, Blocked::OutOfReach);
            assert!(
                e.contains(&format!("poses {}–{}", b.stretch.first, b.stretch.last)),
                "{e}"
            );
            let mut i = b.stretch.first;
            for _ in 0..b.stretch.poses {
                blocked[i] = true;
                i = (i + 1) % 200;
            }
        }
        for (i, p) in traj.poses.iter().enumerate() {
            let flange = opts.base.inverse() * p * opts.tool.inverse();
            assert_eq!(robot.ik(&flange).is_empty(), blocked[i], "pose {i}");
        }
        // and far away nothing is reachable
        let r = reach(&robot, &traj, &ur_options(3000.0), None).unwrap();
        let e = r.require_reachable().unwrap_err().to_string();
        assert!(
            e.contains("200 of 200 poses unreachable") && e.contains("poses 0–199"),
            "{e}"
        );
    }

    #[test]
    fn controller_configuration_of_known_positions() {
        let abb = Robot::load("irb2600").unwrap();
        let d = |v: [f64; 6]| -> Joints { std::array::from_fn(|j| v[j].to_radians()) };
        let c = controller_config(&abb, &d([0.0; 6])).unwrap();
        assert_eq!((c.abb.cf1, c.abb.cf4, c.abb.cf6, c.abb.cfx), (0, 0, 0, 0));
        assert_eq!(c.fanuc.ls_string(), "N U T, 0, 0, 0");
        let c = controller_config(&abb, &d([100.0, 0.0, 0.0, -10.0, -30.0, 200.0])).unwrap();
        assert_eq!((c.abb.cf1, c.abb.cf4, c.abb.cf6, c.abb.cfx), (1, -1, 2, 1));
        // J5 = −30°: no flip (Fanuc shows F for J5 > 0)
        assert_eq!(c.fanuc.ls_string(), "N U T, 0, 0, 1");
        // the elbow bent back past straight (axis 3 below −81.8°): "backward" (cfx bit 1)
        let c = controller_config(&abb, &d([0.0, 40.0, -100.0, 0.0, 30.0, 0.0])).unwrap();
        assert_eq!(c.abb.cfx, 2);
        // KUKA's HOME {A1 0, A2 -90, A3 90, A4 0, A5 0, A6 0}: S 'B010', T 'B000010'
        let kuka = Robot::load("kr6_r700").unwrap();
        let c = controller_config(&kuka, &d([0.0, -90.0, 90.0, 0.0, 0.0, 0.0])).unwrap();
        assert_eq!((c.kuka.s, c.kuka.t), (2, 2));
        let c = controller_config(&kuka, &d([-30.0, -90.0, 90.0, 10.0, -45.0, -5.0])).unwrap();
        assert_eq!((c.kuka.s, c.kuka.t), (6, 1 | 2 | 16 | 32));
        // reaching over backwards: the wrist centre behind axis 1 (S bit 0, ABB cfx bit 2)
        let c = controller_config(&abb, &d([0.0, -60.0, -150.0, 0.0, 30.0, 0.0])).unwrap();
        assert!(!c.flags.front && c.abb.cfx >= 4, "{c:?}");
        assert!(controller_config(&Robot::load("ur5e").unwrap(), &[0.0; 6]).is_none());
    }

    /// The first `k` poses of the tee loop (a third of it: the torch turns 120° about the
    /// branch), `passes` times in a row as one open trajectory; with `segment` values, each
    /// repetition is its own pass.
    fn repeated_arc(k: usize, passes: usize, segmented: bool) -> Trajectory {
        let loop_ = tee_trajectory(57.0, 30.0, 200);
        let poses: Vec<_> = (0..passes)
            .flat_map(|_| loop_.poses[..k].to_vec())
            .collect();
        let mut t = Trajectory::new(poses, false);
        if segmented {
            let seg: Vec<f64> = (0..passes * k).map(|i| (i / k) as f64).collect();
            t.attrs
                .set_scalars(seamflow_core::value::attributes::SEGMENT, seg);
        }
        t
    }

    #[test]
    fn each_pass_of_a_segmented_trajectory_starts_fresh() {
        let robot = Robot::load("ur5e").unwrap();
        let opts = ur_options(500.0);
        let k = 67;
        // read as one path, the jump from the end of an arc back to its start is a 120° turn
        // of the wrist in one step: a reorientation at each of the two joins
        let joined = reach(&robot, &repeated_arc(k, 3, false), &opts, None).unwrap();
        eprint!("{}", joined.summary());
        assert_eq!(joined.reorientations.len(), 2, "{}", joined.summary());
        assert_eq!(
            joined
                .reorientations
                .iter()
                .map(|r| r.index)
                .collect::<Vec<_>>(),
            [k, 2 * k]
        );
        assert!(joined.passes.is_empty());
        // as three passes: no reorientation, three joint-path segments, one per pass
        let traj = repeated_arc(k, 3, true);
        let r = reach(&robot, &traj, &opts, None).unwrap();
        eprint!("{}", r.summary());
        assert!(r.ok() && r.reorientations.is_empty(), "{}", r.summary());
        assert_eq!(r.segments.len(), 3);
        assert_eq!(r.passes.len(), 3);
        let rows: Vec<usize> = r.path.iter().map(|p| p.index).collect();
        assert_eq!(rows, (0..3 * k).collect::<Vec<_>>());
        check_path(&robot, &traj, &opts, &r.joints, &rows);
        let arc = r.passes[0].length_mm;
        for (i, p) in r.passes.iter().enumerate() {
            assert_eq!((p.first, p.last, p.poses), (i * k, i * k + k - 1, k));
            assert_eq!(
                (p.reachable_poses, p.segments, p.reorientations, p.blocked),
                (k, 1, 0, 0)
            );
            assert!(p.largest_step_deg.unwrap() < 20.0, "{p:?}");
            // every pass is the same arc: the same travel and the same joints
            assert!((p.length_mm - arc).abs() < 1e-9);
            assert!((p.joint_motion - r.passes[0].joint_motion).abs() < 1e-9);
        }
        // the gap is not travel: the total is three arcs, the joined path adds two chords
        assert!((r.length_mm - 3.0 * arc).abs() < 1e-9);
        assert!(joined.length_mm > r.length_mm + 2.0 * 30.0);
        // a pass's first pose has no step from the pass before; a pass's joints repeat
        assert!(r.path[k].step_deg_per_mm.is_none() && r.path[2 * k].step_deg_per_mm.is_none());
        assert_eq!(r.path[k].joints_deg, r.path[0].joints_deg);
        assert_eq!(r.path[k].segment, Some(1));
        assert!(
            r.summary().contains("pass 2: poses 134–200"),
            "{}",
            r.summary()
        );
        let json = serde_json::to_value(&r).unwrap();
        assert_eq!(json["passes"].as_array().unwrap().len(), 3);
        assert!(
            serde_json::to_value(&joined)
                .unwrap()
                .get("passes")
                .is_none()
        );
    }

    #[test]
    fn a_pass_out_of_reach_is_blocked_alone_and_bad_segments_are_refused() {
        let robot = Robot::load("ur5e").unwrap();
        let opts = ur_options(500.0);
        let k = 40;
        // the middle pass 3 m away; passes 1 and 3 as before
        let mut traj = repeated_arc(k, 3, true);
        for p in &mut traj.poses[k..2 * k] {
            p.translation.vector.x += 3000.0;
        }
        let r = reach(&robot, &traj, &opts, None).unwrap();
        eprint!("{}", r.summary());
        assert_eq!(r.blocked.len(), 1);
        let b = &r.blocked[0].stretch;
        assert_eq!((b.first, b.last, b.poses), (k, 2 * k - 1, k));
        let reach_of: Vec<usize> = r.passes.iter().map(|p| p.reachable_poses).collect();
        assert_eq!(reach_of, [k, 0, k]);
        assert_eq!(r.passes[1].segments, 0);
        assert_eq!(r.passes[1].blocked, 1);
        assert!(r.passes[1].largest_step_deg.is_none());
        assert_eq!((r.passes[0].segments, r.passes[2].segments), (1, 1));
        // two adjacent blocked passes stay two stretches
        for p in &mut traj.poses[2 * k..] {
            p.translation.vector.x += 3000.0;
        }
        let r = reach(&robot, &traj, &opts, None).unwrap();
        assert_eq!(r.blocked.len(), 2, "{}", r.summary());
        // a closed loop is one pass; segment values must not decrease; one per pose
        let mut closed = repeated_arc(k, 2, true);
        closed.closed = true;
        let e = reach(&robot, &closed, &opts, None).unwrap_err().to_string();
        assert!(
            e.contains("closed trajectory is one pass") && e.contains("2"),
            "{e}"
        );
        let mut bad = repeated_arc(k, 2, true);
        let seg = seamflow_core::value::attributes::SEGMENT;
        let mut v = bad.attrs.scalars(seg).unwrap().to_vec();
        v[k + 1] = 0.0;
        bad.attrs.set_scalars(seg, v.clone());
        let e = reach(&robot, &bad, &opts, None).unwrap_err().to_string();
        assert!(e.contains("must not decrease"), "{e}");
        v.pop();
        bad.attrs.set_scalars(seg, v);
        let e = reach(&robot, &bad, &opts, None).unwrap_err().to_string();
        assert!(e.contains("poses but"), "{e}");
    }
}

mod stage_tests {
    use std::f64::consts::PI;
    use std::sync::Arc;

    use nalgebra::Point3;
    use seamflow_core::registry::Registry;
    use seamflow_core::stage::{Inputs, StageContext};
    use seamflow_core::{PointCloud, Value};
    use seamflow_plugins::torch::{PoseOptions, torch_poses};

    use super::super::bench::tee_seam;
    use super::super::clearance::ClearanceOptions;
    use super::super::model::Robot;
    use super::super::reach::{ReachOptions, pose_xyz_rpy, reach};

    /// The tee's surfaces as points about 1 mm apart: the main pipe (R = 57, axis x) outside
    /// the branch, the branch (r = 30, axis z) above the main pipe.
    fn tee_cloud() -> PointCloud {
        let (rr, r) = (57.0f64, 30.0f64);
        let mut pts = Vec::new();
        for i in 0..=160 {
            let x = -80.0 + i as f64;
            for k in 0..=180 {
                let a = PI * k as f64 / 180.0; // upper half
                let (y, z) = (rr * a.cos(), rr * a.sin());
                if x * x + y * y > r * r {
                    pts.push(Point3::new(x as f32, y as f32, z as f32));
                }
            }
        }
        for k in 0..188 {
            let a = 2.0 * PI * k as f64 / 188.0;
            let (x, y) = (r * a.cos(), r * a.sin());
            let z0 = (rr * rr - y * y).sqrt();
            for h in 0..80 {
                pts.push(Point3::new(x as f32, y as f32, (z0 + h as f64) as f32));
            }
        }
        PointCloud::from_points(pts)
    }

    #[test]
    fn torch_clearance_on_the_tee_depends_on_the_standoff() {
        let robot = Robot::load("ur5e").unwrap();
        let cloud = tee_cloud();
        let tree = cloud.kdtree();
        for (standoff, collides) in [(15.0, false), (0.0, true)] {
            let poses = PoseOptions {
                standoff_mm: standoff,
                ..PoseOptions::default()
            };
            let traj = torch_poses(&tee_seam(57.0, 30.0, 100), &poses)
                .unwrap()
                .trajectory;
            let opts = ReachOptions {
                base: pose_xyz_rpy([-500.0, 0.0, -200.0], [0.0; 3]),
                tool: pose_xyz_rpy([0.0, 0.0, 200.0], [0.0; 3]),
                clearance: Some(ClearanceOptions {
                    standoff,
                    ..ClearanceOptions::default()
                }),
                ..ReachOptions::default()
            };
            let r = reach(&robot, &traj, &opts, Some((&tree, cloud.points()))).unwrap();
            let c = r.clearance.as_ref().unwrap();
            eprintln!("standoff {standoff}: {}", r.summary());
            assert_eq!(!c.collisions.is_empty(), collides, "{}", r.summary());
            if collides {
                // the nozzle (Ø16 mm at the tip) sits in a corner of ≥ 90°: it cuts both walls
                assert!(c.min_margin_mm < -1.0);
                let e = r.require_reachable().unwrap_err().to_string();
                assert!(e.contains("hits the scan"), "{e}");
                // the whole loop collides: named once, its revisited start counted once
                assert_eq!(c.collisions.len(), 1, "{e}");
                assert_eq!(
                    (c.collisions[0].first, c.collisions[0].poses),
                    (r.start_index, 100)
                );
                assert!(
                    e.contains("0 of 100 poses unreachable, 100 with the torch in collision"),
                    "{e}"
                );
            } else {
                // 15 mm back, the Ø16 → Ø25 mm nozzle clears the walls of a ≥ 90° corner
                assert!(
                    c.min_margin_mm > 0.0 && c.min_margin_mm < 15.0,
                    "{}",
                    c.min_margin_mm
                );
            }
        }
        // clearance asked for without a cloud: refused
        let traj = torch_poses(&tee_seam(57.0, 30.0, 20), &PoseOptions::default())
            .unwrap()
            .trajectory;
        let opts = ReachOptions {
            clearance: Some(ClearanceOptions::default()),
            ..ReachOptions::default()
        };
        assert!(reach(&robot, &traj, &opts, None).is_err());
    }

    #[test]
    fn the_reach_stage_writes_reach_json_and_joints_csv() {
        let traj = torch_poses(&tee_seam(57.0, 30.0, 120), &PoseOptions::default())
            .unwrap()
            .trajectory;
        let reg = Registry::builtin();
        let params = serde_json::json!({
            "robot": "ur5e", "base": [-500.0, 0.0, -200.0], "tool": [0.0, 0.0, 200.0],
            "spin": [-30.0, 30.0, 15.0],
        });
        let st = reg
            .instantiate("Reach", params.as_object().unwrap())
            .unwrap();
        let dir = tempfile::tempdir().unwrap();
        let mut ctx = StageContext::new("reach", Some(dir.path().to_path_buf()));
        let inputs = Inputs::new().with("trajectory", Value::Trajectory(Arc::new(traj)));
        st.run(&inputs, &mut ctx).unwrap();
        ctx.commit_files().unwrap();
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.path().join("reach.json")).unwrap())
                .unwrap();
        assert_eq!(json["format"], "seamflow-reach");
        assert_eq!(json["reachable_poses"], 120);
        assert_eq!(json["path"].as_array().unwrap().len(), 121);
        // spin samples multiply the candidates: 5 spins
        let spins: Vec<f64> = json["path"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["spin_deg"].as_f64().unwrap())
            .collect();
        assert!(
            spins
                .iter()
                .all(|s| [-30.0, -15.0, 0.0, 15.0, 30.0].contains(s))
        );
        let csv = std::fs::read_to_string(dir.path().join("joints.csv")).unwrap();
        assert_eq!(csv.lines().count(), 122);
        assert!(ctx.log().metrics.get("reachable_fraction").is_some());
        // bad parameters are refused when the graph is planned
        for (k, v, want) in [
            ("robot", serde_json::json!("nope"), "no robot model"),
            ("base", serde_json::json!([1.0, 2.0]), "base has 2 values"),
            ("spin", serde_json::json!([0.0, 10.0]), "spin has 2 values"),
            ("weights", serde_json::json!([1.0]), "weights has 1"),
        ] {
            let mut p = serde_json::Map::new();
            p.insert(k.into(), v);
            let e = reg.instantiate("Reach", &p).unwrap_err().to_string();
            assert!(e.contains(want), "{k}: {e}");
        }
    }
}

/// The R-2000iB's OPW parameters against the chain they were read from: ROS-Industrial's
/// r2000ib210f URDF (joint origins in m, axes ±x/±y/z), built here joint by joint. The
/// positions agree and the flange rotations differ by one constant rotation (the URDF's
/// flange has x out of the faceplate, the OPW flange z).
#[test]
fn r2000ib_matches_the_urdf_chain_it_was_read_from() {
    use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
    let robot = Robot::load("r2000ib").unwrap();
    let urdf = |q: &Joints| -> Isometry3<f64> {
        let joint = |xyz: [f64; 3], axis: Vector3<f64>, a: f64| {
            Isometry3::from_parts(
                Translation3::new(xyz[0] * 1e3, xyz[1] * 1e3, xyz[2] * 1e3),
                UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(axis), a),
            )
        };
        joint([0.0, 0.0, 0.670], Vector3::z(), q[0])
            * joint([0.312, 0.0, 0.0], Vector3::y(), q[1])
            * joint([0.0, 0.0, 1.075], -Vector3::y(), q[2])
            * joint([0.0, 0.0, 0.225], -Vector3::x(), q[3])
            * joint([1.280, 0.0, 0.0], -Vector3::y(), q[4])
            * joint([0.235, 0.0, 0.0], -Vector3::x(), q[5])
    };
    let c = urdf(&[0.0; 6]).rotation.inverse() * robot.fk(&[0.0; 6]).rotation;
    let mut rng = SplitMix64::new(11);
    for _ in 0..500 {
        let q: Joints = std::array::from_fn(|_| rng.range(-PI, PI));
        let (a, b) = (robot.fk(&q), urdf(&q));
        let dp = (a.translation.vector - b.translation.vector).norm();
        assert!(dp < 1e-9, "{q:?}: positions differ by {dp} mm");
        let dr = a.rotation.angle_to(&(b.rotation * c));
        assert!(
            dr < 1e-9,
            "{q:?}: rotations differ by {dr} rad beyond the constant"
        );
    }
}
