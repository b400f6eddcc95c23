//! `graphs/saddle.ron` on out-of-shape parts (issue 11, item 5) against their exact truth
//! (`synth::warp`: the seam solved numerically on the actual surfaces): a bent main pipe, a
//! dented one, an oval branch, a tilted oval branch — each multi-view at σ = 0.2 mm, random
//! poses, a table, written to disk and read back as a user would, scored with `seamflow eval`'s
//! protocol against issue 11's targets: every case ME ≤ 0.30 mm per axis, RMSE ≤ 0.10 mm,
//! coverage ≥ 0.98.

use seamflow_plugins::eval::{EvalOptions, eval_files};
use seamflow_plugins::synth::SynthConfig;
use seamflow_tests::{run_graph_file, write_synth_case};

const ME_MM: f64 = 0.30;
const RMSE_MM: f64 = 0.10;
const COVERAGE: f64 = 0.98;

/// The cases of BENCHMARKS.md "Bent, dented and oval parts", as `seamflow synth --set` lists.
fn shape_cases() -> Vec<(&'static str, Vec<(&'static str, serde_json::Value)>)> {
    vec![
        ("bent_main_8R", vec![("main_bend_radius", 457.2.into())]),
        (
            "bent_main_5R",
            vec![
                ("main_bend_radius", 285.75.into()),
                ("main_length", 240.0.into()),
            ],
        ),
        (
            "dent_crown",
            vec![("dent_depth", 1.5.into()), ("dent_width", 24.0.into())],
        ),
        (
            "dent_flank",
            vec![
                ("dent_depth", 2.0.into()),
                ("dent_width", 30.0.into()),
                ("dent_phi_deg", 60.0.into()),
            ],
        ),
        ("oval_branch", vec![("branch_ovality", 0.05.into())]),
        (
            "tilted_oval_branch",
            vec![
                ("axis_angle_deg", 60.0.into()),
                ("branch_ovality", 0.05.into()),
                ("branch_ovality_angle_deg", 45.0.into()),
                ("branch_length", 200.0.into()),
            ],
        ),
    ]
}

fn config(set: &[(&str, serde_json::Value)], seed: u64) -> SynthConfig {
    let mut v = serde_json::to_value(SynthConfig::default()).unwrap();
    v["noise_sigma"] = 0.2.into();
    v["seed"] = seed.into();
    for (k, x) in set {
        v[*k] = x.clone();
    }
    serde_json::from_value(v).unwrap()
}

#[test]
fn saddle_graph_follows_bent_dented_and_oval_parts() {
    let root = tempfile::tempdir().unwrap();
    let mut failures = Vec::new();
    for (i, (name, set)) in shape_cases().into_iter().enumerate() {
        let cfg = config(&set, 31 + i as u64);
        let case = write_synth_case(root.path(), name, &cfg);
        let out = case.dir.join("out");
        if let Err(e) = run_graph_file("saddle.ron", &case.files.scan, &out) {
            failures.push(format!("{name}: run failed: {e}"));
            continue;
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
            "{name:<20} ME {me:.3} mm  RMSE {rmse:.3} mm  coverage {:.3}",
            r.coverage
        );
        if me > ME_MM || rmse > RMSE_MM || r.coverage < COVERAGE {
            failures.push(format!(
                "{name}: ME {me:.3} mm, RMSE {rmse:.3} mm, coverage {:.3}",
                r.coverage
            ));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}
