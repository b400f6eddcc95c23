//! The recommended graph (`graphs/saddle.ron`) end to end against analytic ground truth, on
//! the quick synthetic suite (tee, 45° lateral, eccentric tee, r = 0.95 R with tack welds and a
//! fit-up gap, oval main pipe; ~120k points each, random poses, noise, a table): issue 4's
//! accuracy targets per case and its torch-pose targets, read back from the written files as a
//! user would. Then scans with no seam must fail with a message, never give a curve.

use std::path::Path;

use nalgebra::{Point3, Vector3};
use seamflow_core::PointCloud;
use seamflow_core::io::{WriteFormat, encode};
use seamflow_core::rng::{Random, SplitMix64};
use seamflow_plugins::eval::{EvalOptions, eval_files, read_curve_csv};
use seamflow_plugins::synth::quick_suite;
use seamflow_plugins::torch::check_trajectory;
use seamflow_plugins::torch::writers::read_trajectory_csv;
use seamflow_tests::{run_graph_file, write_synth_case};

/// Issue 4: every case ME ≤ 0.30 mm on each axis, RMSE ≤ 0.10 mm, coverage ≥ 0.98.
const ME_MM: f64 = 0.30;
const RMSE_MM: f64 = 0.10;
const COVERAGE: f64 = 0.98;
/// Issue 4's pose targets: Z within 2° of the true bisector; smoothness as the excess of each
/// neighbour jump over the true frames' jump at the same two places (the geometry alone turns
/// the torch by ≈ 57.3°/r per mm on a branch of radius r, so a fixed 5° per 1 mm limit would
/// fail a perfect trajectory on small branches). A flip is ~180°, a wobble several degrees;
/// saddle.ron measured ≤ 0.24° on 32 suite and held-out scans.
const BISECTOR_DEG: f64 = 2.0;
const EXCESS_JUMP_DEG: f64 = 1.0;

#[test]
fn saddle_graph_meets_the_accuracy_and_pose_targets_on_the_quick_suite() {
    let root = tempfile::tempdir().unwrap();
    let mut failures = Vec::new();
    for (name, cfg) in quick_suite(7) {
        let case = write_synth_case(root.path(), &name, &cfg);
        let out = case.dir.join("out");
        if let Err(e) = run_graph_file("saddle.ron", &case.files.scan, &out) {
            failures.push(format!("{name}: run failed: {e}"));
            continue;
        }
        for f in [
            "seam.csv",
            "keypoints.csv",
            "trajectory.csv",
            "trajectory.json",
            "report.json",
        ] {
            assert!(out.join(f).is_file(), "{name}: {f} missing");
        }
        let r = eval_files(
            &case.files.truth,
            &out.join("seam.csv"),
            &EvalOptions::default(),
        )
        .unwrap();
        let me = r.me_mm.x.max(r.me_mm.y).max(r.me_mm.z);
        let rmse = r.rmse_mm.x.max(r.rmse_mm.y).max(r.rmse_mm.z);
        println!(
            "{name:<22} ME {me:.3} mm  RMSE {rmse:.3} mm  coverage {:.3}  Hausdorff {:.3} mm",
            r.coverage, r.hausdorff_mm
        );
        if me > ME_MM || rmse > RMSE_MM || r.coverage < COVERAGE {
            failures.push(format!(
                "{name}: ME {me:.3} mm, RMSE {rmse:.3} mm, coverage {:.3}",
                r.coverage
            ));
        }
        // torch poses: right-handed, Z on the true bisector, turning as the true frames do
        let traj = read_trajectory_csv(&out.join("trajectory.csv")).unwrap();
        let truth = read_curve_csv(&case.files.truth).unwrap();
        let p = check_trajectory(&traj, &truth).unwrap();
        println!(
            "{:<22} poses {}  bisector max {:.2}°  jump max {:.2}° (true frames {:.2}°, \
             excess {:.2}°)  |det-1| {:.1e}",
            "",
            p.poses,
            p.max_bisector_error_deg,
            p.max_jump_deg,
            p.max_true_jump_deg,
            p.max_excess_jump_deg,
            p.max_det_error
        );
        if p.max_det_error > 1e-6
            || p.max_bisector_error_deg > BISECTOR_DEG
            || p.max_excess_jump_deg > EXCESS_JUMP_DEG
        {
            failures.push(format!("{name}: poses {p:?}"));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// The paper's pipeline (`graphs/saddle_beta.ron`) on the same quick suite: the accuracy
/// targets on every case. Its 45° lateral and r = 0.95 R cases pass through the cylinder-model
/// bridge across the sectors without a β band (BENCHMARKS.md), which is counted and warned
/// about in the report; the test also checks that warning. (At these ~120k-point scans the
/// band is sparser than at the suite's 400k: even the tees bridge 14–31 of 72 sectors.)
#[test]
fn saddle_beta_graph_meets_the_accuracy_targets_on_the_quick_suite() {
    let root = tempfile::tempdir().unwrap();
    let mut failures = Vec::new();
    for (name, cfg) in quick_suite(7) {
        let case = write_synth_case(root.path(), &name, &cfg);
        let out = case.dir.join("out");
        let run = match run_graph_file("saddle_beta.ron", &case.files.scan, &out) {
            Ok(r) => r,
            Err(e) => {
                failures.push(format!("{name}: run failed: {e}"));
                continue;
            }
        };
        let r = eval_files(
            &case.files.truth,
            &out.join("seam.csv"),
            &EvalOptions::default(),
        )
        .unwrap();
        let me = r.me_mm.x.max(r.me_mm.y).max(r.me_mm.z);
        let rmse = r.rmse_mm.x.max(r.rmse_mm.y).max(r.rmse_mm.z);
        let keys = run.report.node("keys").expect("keys node in the report");
        let bridged = keys.metrics.get("bridged").unwrap_or(f64::NAN);
        println!(
            "{name:<22} ME {me:.3} mm  RMSE {rmse:.3} mm  coverage {:.3}  bridged {bridged}",
            r.coverage
        );
        if me > ME_MM || rmse > RMSE_MM || r.coverage < COVERAGE {
            failures.push(format!(
                "{name}: ME {me:.3} mm, RMSE {rmse:.3} mm, coverage {:.3}",
                r.coverage
            ));
        }
        // the key points, not the model, must carry the curve: measured ≤ 36 bridged of 72
        if bridged.is_nan() || bridged > 45.0 {
            failures.push(format!("{name}: {bridged} of 72 sectors bridged (> 45)"));
        }
        if bridged > 0.0 && !keys.warnings.iter().any(|w| w.contains("bridge")) {
            failures.push(format!(
                "{name}: {bridged} sectors bridged without a warning"
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

fn write_ply(dir: &Path, name: &str, pts: Vec<Point3<f32>>) -> std::path::PathBuf {
    let path = dir.join(name);
    std::fs::write(
        &path,
        encode(&PointCloud::from_points(pts), WriteFormat::Ply),
    )
    .unwrap();
    path
}

/// A deterministic hash in [0, 1) for test noise: the first draw of SplitMix64 seeded with `i`.
fn h(i: u64) -> f64 {
    SplitMix64(i).uniform()
}

#[test]
fn scans_without_a_seam_fail_with_a_reason_and_write_nothing() {
    let d = tempfile::tempdir().unwrap();
    // a lone pipe (R = 50 mm, 300 mm long, upper half visible)
    let pipe: Vec<Point3<f32>> = (0..60_000u64)
        .map(|i| {
            let a = std::f64::consts::PI * h(2 * i);
            let x = 300.0 * h(2 * i + 1) - 150.0;
            let v = Vector3::new(x, 50.0 * a.cos(), 50.0 * a.sin());
            Point3::from(v.cast::<f32>())
        })
        .collect();
    // a plane with noise
    let plane: Vec<Point3<f32>> = (0..40_000u64)
        .map(|i| {
            Point3::new(
                (200.0 * h(3 * i) - 100.0) as f32,
                (200.0 * h(3 * i + 1) - 100.0) as f32,
                (0.05 * (h(3 * i + 2) - 0.5)) as f32,
            )
        })
        .collect();
    // (file, node that must fail, what its message must say)
    let cases = [
        ("pipe.ply", pipe, "node `pipes`", "one pipe"),
        ("plane.ply", plane, "node `table`", "nothing is left"),
    ];
    for (name, pts, node, reason) in cases {
        let scan = write_ply(d.path(), name, pts);
        let out = d.path().join(format!("out-{name}"));
        let e = run_graph_file("saddle.ron", &scan, &out).expect_err(name);
        println!("{name}: {e}");
        assert!(e.contains(node), "{name}: the error names the node: {e}");
        assert!(e.contains(reason), "{name}: says what is missing: {e}");
        assert!(
            !out.join("seam.csv").exists() && !out.join("trajectory.csv").exists(),
            "{name}"
        );
    }
}
