//! `graphs/auto.ron` end to end (issue 11, item 3): one graph for every joint seamflow knows.
//! Each synthetic case must be recognised (`fit.joint` in the report) and its seam must meet
//! the targets the joint's own graph meets (`tests/saddle.rs`, `joints.rs`, `plates.rs`):
//! - multi-view, σ ≤ 0.2 mm, random poses, the scanner's normals kept: worst-axis ME ≤ 0.30
//!   mm, RMSE ≤ 0.10 mm, coverage ≥ 0.98 (against the nearest truth: a T has two seams);
//! - real-like single view (2.2 mm spacing, σ 0.8 mm, metres, normals toward the camera):
//!   observed points ME ≤ 0.8 mm per axis, nothing marked observed that the sensor did not
//!   see on both surfaces;
//! - a scene with no joint in it fails, naming each model's reason.

use std::path::{Path, PathBuf};

use nalgebra::Point3;
use seamflow_core::PointCloud;
use seamflow_core::io::{WriteFormat, encode};
use seamflow_plugins::synth::SynthConfig;
use seamflow_plugins::synth::joints::{JointCase, handles};
use seamflow_tests::{nearest_truth, run_graph_file_with, write_joint_case, write_synth_case};

const ME_MM: f64 = 0.30;
const RMSE_MM: f64 = 0.10;
const COVERAGE: f64 = 0.98;
const OBSERVED_ME_MM: f64 = 0.8;
const GRAPH: &str = "auto.ron";

/// A case: its name, its synth settings, the joint auto must name.
type Case = (
    &'static str,
    Vec<(&'static str, serde_json::Value)>,
    &'static str,
);

fn config(base: serde_json::Value, set: &[(&str, serde_json::Value)]) -> SynthConfig {
    let mut v = base;
    for (k, x) in set {
        v[*k] = x.clone();
    }
    serde_json::from_value(v).unwrap()
}

/// Write the case: its scan, its truth files, and (single views) the joint case for the
/// camera position.
fn write(root: &Path, name: &str, cfg: &SynthConfig) -> (PathBuf, Vec<PathBuf>, Option<JointCase>) {
    if !handles(cfg) {
        let c = write_synth_case(root, name, cfg);
        return (c.files.scan, vec![c.files.truth], None);
    }
    let (case, scan, truths) = write_joint_case(root, name, cfg);
    (scan, truths, Some(case))
}

fn worst(v: &seamflow_plugins::eval::Axes) -> f64 {
    v.x.max(v.y).max(v.z)
}

/// The joint `fit` chose, from the run's report.
fn chosen(r: &seamflow_core::run::RunResult) -> String {
    r.report
        .node("fit")
        .and_then(|n| n.facts.get("joint"))
        .cloned()
        .unwrap_or_else(|| "(no `joint` fact)".into())
}

#[test]
fn auto_recognises_each_joint_and_meets_its_targets_multi_view() {
    let root = tempfile::tempdir().unwrap();
    let base = serde_json::json!({"pose": "random", "normals": true, "noise_sigma": 0.2});
    // (name, synth joint, the joint auto must name)
    let cases = [
        ("saddle", "saddle", "pipe_on_pipe"),
        ("pipe_on_plate", "pipe_on_plate", "pipe_on_plate"),
        ("tee", "tee", "plate_plate"),
    ];
    let mut failures = Vec::new();
    for (seed, (name, joint, want)) in cases.into_iter().enumerate() {
        let cfg = config(
            base.clone(),
            &[("joint", joint.into()), ("seed", (seed as u64 + 31).into())],
        );
        let (scan, truths, _) = write(root.path(), name, &cfg);
        let out = root.path().join(name).join("out");
        let set = ["normals.orient=\"input\"".to_string()];
        let r = match run_graph_file_with(GRAPH, &scan, &out, &set) {
            Ok(r) => r,
            Err(e) => {
                failures.push(format!("{name}: run failed: {e}"));
                continue;
            }
        };
        let got = chosen(&r);
        let (_, e) = nearest_truth(&truths, &out.join("seam.csv"));
        let (me, rmse) = (worst(&e.me_mm), worst(&e.rmse_mm));
        println!(
            "{name:<14} joint {got:<14} ME {me:.3} mm  RMSE {rmse:.3} mm  coverage {:.3}",
            e.coverage
        );
        if got != want {
            failures.push(format!("{name}: joint {got}, expected {want}"));
        }
        if me > ME_MM || rmse > RMSE_MM || e.coverage < COVERAGE {
            failures.push(format!(
                "{name}: ME {me:.3} mm, RMSE {rmse:.3} mm, coverage {:.3}",
                e.coverage
            ));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

#[test]
fn auto_recognises_each_joint_in_real_like_single_views() {
    let root = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../bench/synth/real_like_pipe_on_plate.json"),
    )
    .unwrap();
    let base: serde_json::Value = serde_json::from_str(&text).unwrap();
    // (name, settings, the joint auto must name); a saddle has no base plate to clamp
    let cases: [Case; 4] = [
        (
            "saddle",
            vec![
                ("joint", "saddle".into()),
                ("clamps", 0.into()),
                ("table", false.into()),
            ],
            "pipe_on_pipe",
        ),
        (
            "pipe_on_plate_az120",
            vec![("view_azimuth_deg", 120.0.into())],
            "pipe_on_plate",
        ),
        ("tee", vec![("joint", "tee".into())], "plate_plate"),
        (
            "corner_el45",
            vec![
                ("joint", "corner".into()),
                ("view_elevation_deg", 45.0.into()),
            ],
            "plate_plate",
        ),
    ];
    let mut failures = Vec::new();
    for (name, set, want) in cases {
        let cfg = config(base.clone(), &set);
        let (scan, truths, case) = write(root.path(), name, &cfg);
        let c = case.expect("a single view is a joint case").meta.cameras[0].centre;
        let set = [format!("normals.viewpoint=[{}, {}, {}]", c[0], c[1], c[2])];
        let out = root.path().join(name).join("out");
        let r = match run_graph_file_with(GRAPH, &scan, &out, &set) {
            Ok(r) => r,
            Err(e) => {
                failures.push(format!("{name}: run failed: {e}"));
                continue;
            }
        };
        let got = chosen(&r);
        let (_, e) = nearest_truth(&truths, &out.join("seam.csv"));
        let o = e
            .observed
            .as_ref()
            .expect("seam `observed`, truth `visible`");
        let me = worst(&o.me_mm);
        println!(
            "{name:<20} joint {got:<14} observed {:.2} of the seam; observed ME {me:.3} mm, \
             observed but not visible {:.3}",
            o.observed_fraction, o.observed_not_visible
        );
        if got != want {
            failures.push(format!("{name}: joint {got}, expected {want}"));
        }
        if o.observed_fraction <= 0.0 || me > OBSERVED_ME_MM || o.observed_not_visible > 0.0 {
            failures.push(format!(
                "{name}: observed {:.2}, observed ME {me:.3} mm, observed-not-visible {:.3}",
                o.observed_fraction, o.observed_not_visible
            ));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

#[test]
fn auto_fails_naming_each_model_when_no_joint_is_in_view() {
    let root = tempfile::tempdir().unwrap();
    // one flat plate, 300 × 200 mm at 1.5 mm spacing, facing a sensor at the origin
    let mut pts = Vec::new();
    for i in 0..200 {
        for j in 0..134 {
            let (x, y) = (i as f32 * 1.5 - 150.0, j as f32 * 1.5 - 100.0);
            let z = -600.0 + 0.05 * ((i * 7 + j * 13) % 11) as f32;
            pts.push(Point3::new(x, y, z));
        }
    }
    let scan = root.path().join("plate.ply");
    std::fs::write(
        &scan,
        encode(&PointCloud::from_points(pts), WriteFormat::Ply),
    )
    .unwrap();
    let out = root.path().join("out");
    let e = run_graph_file_with(GRAPH, &scan, &out, &[]).expect_err("a lone plate has no joint");
    for model in ["pipe_on_pipe:", "pipe_on_plate:", "plate_plate:"] {
        assert!(e.contains(model), "no reason for {model} in: {e}");
    }
    assert!(e.contains("no joint model"), "{e}");
    assert!(!out.join("seam.csv").exists(), "a failed run wrote a seam");
}
