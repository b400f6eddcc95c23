//! `graphs/saddle_shapes.ron` on out-of-shape parts (issue 11, item 5) against their exact truth
//! (`synth::warp`: the seam solved numerically on the actual surfaces): a bent main pipe, a
//! dented one, an oval branch, a tilted oval branch — each multi-view at σ = 0.2 mm, random
//! poses, a table, written to disk and read back as a user would, scored with `seamflow eval`'s
//! protocol against issue 11's targets: every case ME ≤ 0.30 mm per axis, RMSE ≤ 0.10 mm,
//! coverage ≥ 0.98. A bevelled branch runs `graphs/saddle_bevel.ron`: its seam is scored
//! against the groove root, and its groove edges against the edge truths. The bevel face looks
//! outwards and down (at the bevel angle below the horizontal), so those cases scan from 25°
//! elevation, not the default 55° (from which a 40° face is not in view at all).
//!
//! `SEAMFLOW_KEEP_CASES=1` keeps the case folders (scans, truths, run outputs) and prints
//! where.

use seamflow_plugins::eval::{EvalOptions, eval_files};
use seamflow_plugins::synth::SynthConfig;
use seamflow_tests::{run_graph_file, write_synth_case};

const ME_MM: f64 = 0.30;
const RMSE_MM: f64 = 0.10;
const COVERAGE: f64 = 0.98;
/// The groove edges: issue 11 sets no target; these are the seam's, loosened by the edge
/// heights' extra error (a slope fit extrapolated to the top of the face).
const EDGE_ME_MM: f64 = 0.50;
const EDGE_RMSE_MM: f64 = 0.15;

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
            "bevel_40deg_2mm",
            vec![
                ("bevel_angle_deg", 40.0.into()),
                ("bevel_width", 2.0.into()),
                ("view_elevation_deg", 25.0.into()),
            ],
        ),
        (
            "bevel_30deg_3mm_tilted",
            vec![
                ("bevel_angle_deg", 30.0.into()),
                ("bevel_width", 3.0.into()),
                ("view_elevation_deg", 25.0.into()),
                ("axis_angle_deg", 75.0.into()),
                ("branch_length", 200.0.into()),
            ],
        ),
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

/// Cases whose groove edges are printed but not held: a 40° × 2 mm bevel face seen from 25°
/// is grazed, and its top edge on the branch, extrapolated from the face's slope, is 0.5–1.4
/// mm off over three seeds (BENCHMARKS.md "Bent, dented, oval and bevelled parts"); its root,
/// the seam, is held at the targets like every other case.
const OPEN_EDGES: [&str; 1] = ["bevel_40deg_2mm"];

fn config(set: &[(&str, serde_json::Value)], seed: u64) -> SynthConfig {
    let mut v = serde_json::to_value(SynthConfig::default()).unwrap();
    v["noise_sigma"] = 0.2.into();
    v["seed"] = seed.into();
    for (k, x) in set {
        v[*k] = x.clone();
    }
    serde_json::from_value(v).unwrap()
}

/// Scores `seam` against `truth` with `seamflow eval`'s protocol: (worst-axis ME, worst-axis
/// RMSE, coverage).
fn score(truth: &std::path::Path, seam: &std::path::Path) -> (f64, f64, f64) {
    let r = eval_files(truth, seam, &EvalOptions::default()).unwrap();
    (
        r.me_mm.x.max(r.me_mm.y).max(r.me_mm.z),
        r.rmse_mm.x.max(r.rmse_mm.y).max(r.rmse_mm.z),
        r.coverage,
    )
}

#[test]
fn saddle_graph_follows_bent_dented_and_oval_parts() {
    let dir = tempfile::tempdir().unwrap();
    let root = if std::env::var_os("SEAMFLOW_KEEP_CASES").is_some() {
        let kept = dir.keep();
        println!("cases kept in {}", kept.display());
        kept
    } else {
        dir.path().to_path_buf()
    };
    let mut failures = Vec::new();
    for (i, (name, set)) in shape_cases().into_iter().enumerate() {
        let cfg = config(&set, 31 + i as u64);
        let case = write_synth_case(&root, name, &cfg);
        let out = case.dir.join("out");
        let graph = if case.files.groove.is_some() {
            "saddle_bevel.ron"
        } else {
            "saddle_shapes.ron"
        };
        if let Err(e) = run_graph_file(graph, &case.files.scan, &out) {
            failures.push(format!("{name}: run failed: {e}"));
            continue;
        }
        let (me, rmse, coverage) = score(&case.files.truth, &out.join("seam.csv"));
        println!("{name:<24} ME {me:.3} mm  RMSE {rmse:.3} mm  coverage {coverage:.3}");
        if me > ME_MM || rmse > RMSE_MM || coverage < COVERAGE {
            failures.push(format!(
                "{name}: ME {me:.3} mm, RMSE {rmse:.3} mm, coverage {coverage:.3}"
            ));
        }
        let open = OPEN_EDGES.contains(&name);
        if let Some([branch, main]) = &case.files.groove {
            for (edge, truth, file) in [
                ("edge on the branch", branch, "groove_edge_branch.csv"),
                ("edge on the main", main, "groove_edge_main.csv"),
            ] {
                let (me, rmse, coverage) = score(truth, &out.join(file));
                println!(
                    "{:<24} ME {me:.3} mm  RMSE {rmse:.3} mm  coverage {coverage:.3}{}",
                    format!("  {edge}"),
                    if open { "  (open: not held)" } else { "" }
                );
                if !open && (me > EDGE_ME_MM || rmse > EDGE_RMSE_MM || coverage < COVERAGE) {
                    failures.push(format!(
                        "{name} {edge}: ME {me:.3} mm, RMSE {rmse:.3} mm, coverage {coverage:.3}"
                    ));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}
