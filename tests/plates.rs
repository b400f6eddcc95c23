//! `graphs/fillet_plates.ron` end to end against analytic ground truth (issue 11, item 2):
//! synthetic T, corner and lap joints on a table, written to disk and read back as a user
//! would, then evaluated with `seamflow eval`'s protocol.
//! - Multi-view, σ ≤ 0.2 mm, random poses, the scanner's normals kept (`orient: "input"`, as
//!   for a fused scan): issue 11's targets — every case ME ≤ 0.30 mm per axis, RMSE ≤ 0.10
//!   mm, coverage ≥ 0.98; both seams of a T, one by `fit.seam=0`, the other by `fit.seam=1`.
//! - Real-like single view (the pipe-on-plate sensor of `bench/synth/`: 2.2 mm spacing,
//!   σ 0.8 mm, metres, shadows, clamps; normals toward the camera): observed points ME ≤
//!   0.8 mm per axis, observed coverage ≥ 0.9 of the visible truth, nothing marked observed
//!   that the sensor did not see on both plates.
//! - Normals not toward the sensor fail with the fix in the message, never a seam.

use std::path::{Path, PathBuf};

use seamflow_plugins::eval::{EvalOptions, eval_files};
use seamflow_plugins::synth::SynthConfig;
use seamflow_plugins::synth::joints::JointCase;
use seamflow_tests::{nearest_truth, run_graph_file_with, write_joint_case};

const ME_MM: f64 = 0.30;
const RMSE_MM: f64 = 0.10;
const COVERAGE: f64 = 0.98;
const OBSERVED_ME_MM: f64 = 0.8;
const OBSERVED_COVERAGE: f64 = 0.9;
const GRAPH: &str = "fillet_plates.ron";

fn config(base: serde_json::Value, set: &[(&str, serde_json::Value)]) -> SynthConfig {
    let mut v = base;
    for (k, x) in set {
        v[*k] = x.clone();
    }
    serde_json::from_value(v).unwrap()
}

/// Write the case; its scan file and the truth files by curve name.
fn write(root: &Path, name: &str, cfg: &SynthConfig) -> (JointCase, PathBuf, Vec<PathBuf>) {
    write_joint_case(root, name, cfg)
}

fn worst(v: &seamflow_plugins::eval::Axes) -> f64 {
    v.x.max(v.y).max(v.z)
}

#[test]
fn plate_joints_meet_the_targets_multi_view() {
    let root = tempfile::tempdir().unwrap();
    let base = serde_json::json!({"pose": "random", "normals": true, "table": true});
    // (name, joint, sigma, seams to follow)
    let cases = [
        ("tee_s005", "tee", 0.05, 2),
        ("tee_s020", "tee", 0.2, 2),
        ("corner_s010", "corner", 0.1, 1),
        ("lap_s010", "lap", 0.1, 1),
    ];
    let mut failures = Vec::new();
    for (seed, (name, joint, sigma, seams)) in cases.into_iter().enumerate() {
        let cfg = config(
            base.clone(),
            &[
                ("joint", joint.into()),
                ("noise_sigma", sigma.into()),
                ("seed", (seed as u64 + 21).into()),
            ],
        );
        let (_, scan, truths) = write(root.path(), name, &cfg);
        let mut matched = Vec::new();
        for k in 0..seams {
            let out = root.path().join(name).join(format!("out{k}"));
            let set = [
                "normals.orient=\"input\"".to_string(),
                format!("fit.seam={k}"),
            ];
            if let Err(e) = run_graph_file_with(GRAPH, &scan, &out, &set) {
                failures.push(format!("{name} seam {k}: run failed: {e}"));
                continue;
            }
            let (t, r) = nearest_truth(&truths, &out.join("seam.csv"));
            matched.push(t);
            let (me, rmse) = (worst(&r.me_mm), worst(&r.rmse_mm));
            println!(
                "{name:<12} seam {k} (truth {t}): ME {me:.3} mm  RMSE {rmse:.3} mm  coverage {:.3}",
                r.coverage
            );
            if me > ME_MM || rmse > RMSE_MM || r.coverage < COVERAGE {
                failures.push(format!(
                    "{name} seam {k}: ME {me:.3} mm, RMSE {rmse:.3} mm, coverage {:.3}",
                    r.coverage
                ));
            }
        }
        matched.sort_unstable();
        matched.dedup();
        if matched.len() != seams {
            failures.push(format!(
                "{name}: {seams} seams asked, they follow truths {matched:?}"
            ));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

fn real_like(joint: &str) -> SynthConfig {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../bench/synth/real_like_pipe_on_plate.json"),
    )
    .unwrap();
    let base: serde_json::Value = serde_json::from_str(&text).unwrap();
    config(base, &[("joint", joint.into())])
}

fn viewpoint(case: &JointCase) -> String {
    let c = case.meta.cameras[0].centre;
    format!("normals.viewpoint=[{}, {}, {}]", c[0], c[1], c[2])
}

#[test]
fn plate_joints_real_like_single_view_mark_only_what_they_saw() {
    let root = tempfile::tempdir().unwrap();
    let mut failures = Vec::new();
    for joint in ["tee", "corner"] {
        let (case, scan, truths) = write(root.path(), joint, &real_like(joint));
        let out = root.path().join(joint).join("out");
        if let Err(e) = run_graph_file_with(GRAPH, &scan, &out, &[viewpoint(&case)]) {
            failures.push(format!("{joint}: run failed: {e}"));
            continue;
        }
        // the camera sees one side of the T: the seam found is that side's
        let r = eval_files(&truths[0], &out.join("seam.csv"), &EvalOptions::default()).unwrap();
        let o = r
            .observed
            .as_ref()
            .expect("seam.csv has `observed`, truth `visible`");
        let me = worst(&o.me_mm);
        println!(
            "{joint:<8} observed {:.2} of the seam, visible {:.2} of the truth; observed ME \
             {me:.3} mm, coverage of the visible {:.2}, observed but not visible {:.3}",
            o.observed_fraction, o.visible_fraction, o.coverage_of_visible, o.observed_not_visible
        );
        if me > OBSERVED_ME_MM
            || o.coverage_of_visible < OBSERVED_COVERAGE
            || o.observed_not_visible > 0.0
        {
            failures.push(format!(
                "{joint}: observed ME {me:.3} mm, coverage of the visible {:.3}, \
                 observed-not-visible {:.3}",
                o.coverage_of_visible, o.observed_not_visible
            ));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

#[test]
fn normals_not_toward_the_sensor_fail_with_the_fix() {
    let root = tempfile::tempdir().unwrap();
    let (_, scan, _) = write(root.path(), "tee", &real_like("tee"));
    let out = root.path().join("tee").join("out");
    let e =
        run_graph_file_with(GRAPH, &scan, &out, &["normals.orient=\"none\"".into()]).unwrap_err();
    println!("{e}");
    // the eigen-solver's signs agree plane by plane, so the planes look oriented, wrongly:
    // convex edges only, and the message says what to set
    assert!(e.contains("`fit`") && e.contains("convex"), "{e}");
    assert!(e.contains("viewpoint"), "{e}");
    assert!(!out.join("seam.csv").exists());
}
