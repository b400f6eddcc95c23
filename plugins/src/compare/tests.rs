//! Summaries, comparisons and rankings on hand-made runs with known figures.

use std::path::PathBuf;

use seamflow_core::batch::{Case, CaseRun, NodeFailure, NodeTiming, VariantRun};

use super::report::{Eval, ReportHeader, SuiteReport, VariantInfo};
use super::{Targets, render};
use crate::eval::{Axes, EvalOptions, EvalReport};

/// An evaluation with per-axis ME `me`, per-axis RMSE `rmse`, 3-D RMSE `r3`, the coverage and
/// the Hausdorff distance.
fn eval(me: f64, rmse: f64, r3: f64, coverage: f64, h: f64) -> EvalReport {
    let a = |v| Axes { x: v, y: v, z: v };
    EvalReport {
        samples: 300,
        seed: 1,
        me_mm: a(me),
        rmse_mm: a(rmse),
        mean_3d_mm: r3,
        rmse_3d_mm: r3,
        max_3d_mm: me,
        coverage,
        coverage_tolerance_mm: 1.0,
        hausdorff_mm: h,
        hausdorff_seam_to_truth_mm: h,
        hausdorff_truth_to_seam_mm: h,
        hausdorff_resolution_mm: 0.025,
        truth_length_mm: 200.0,
        seam_length_mm: 200.0,
        truth_closed: true,
        seam_closed: true,
        segments: Vec::new(),
        observed: None,
    }
}

fn ok(label: &str, e: EvalReport, time: f64) -> VariantRun<Eval> {
    VariantRun {
        label: label.into(),
        error: None,
        nodes: vec![
            NodeTiming {
                id: "read".into(),
                stage: "ReadCloud".into(),
                wall_s: 0.1,
                shared: true,
            },
            NodeTiming {
                id: "detect".into(),
                stage: "X".into(),
                wall_s: time - 0.1,
                shared: false,
            },
        ],
        stage_time_s: time,
        eval: Some(Ok(Some(e))),
        out_dir: None,
    }
}

fn failed(label: &str, node: &str) -> VariantRun<Eval> {
    VariantRun {
        label: label.into(),
        error: Some(NodeFailure {
            node: node.into(),
            stage: "X".into(),
            message: "no | seam".into(),
        }),
        nodes: Vec::new(),
        stage_time_s: 0.0,
        eval: None,
        out_dir: None,
    }
}

fn case(name: &str, variants: Vec<VariantRun<Eval>>) -> CaseRun<Eval> {
    let n = variants.len();
    CaseRun {
        case: Case {
            name: name.into(),
            dir: PathBuf::from(name),
            scan: PathBuf::from(name).join("scan.ply"),
            truth: Some(PathBuf::from(name).join("truth.csv")),
            product: None,
            graph: None,
            tags: Vec::new(),
        },
        variants,
        node_runs: 2 * n - 1,
        separate_runs: 2 * n,
        saved_s: 0.1 * (n - 1) as f64,
        stage_time_s: 0.0,
        wall_s: 0.0,
    }
}

fn header(command: &str, labels: &[&str]) -> ReportHeader {
    ReportHeader {
        command: command.into(),
        cases_dir: "cases".into(),
        jobs: 1,
        wall_s: 1.0,
        seam: "test".into(),
        eval: EvalOptions::default(),
        targets: Targets::default(),
        variants: labels
            .iter()
            .map(|l| VariantInfo {
                label: l.to_string(),
                graph: format!("g{l}"),
                file: format!("{l}.ron"),
                set: vec![format!("x.p={l}")],
            })
            .collect(),
        skipped_folders: Vec::new(),
    }
}

#[test]
fn paired_comparison_counts_wins_and_gives_the_t_interval() {
    // Hausdorff A = 1, 2, 3, 4; B − A = -0.5, -0.2, 0, +0.3 (case 5: B failed)
    let d = [-0.5, -0.2, 0.0, 0.3];
    let mut runs: Vec<CaseRun<Eval>> = (0..4)
        .map(|i| {
            let ha = 1.0 + i as f64;
            case(
                &format!("c{i}"),
                vec![
                    ok("A", eval(0.1, 0.05, 0.04, 0.99, ha), 1.0),
                    ok("B", eval(0.1, 0.05, 0.04, 1.0, ha + d[i]), 2.0),
                ],
            )
        })
        .collect();
    runs.push(case(
        "c4",
        vec![
            ok("A", eval(0.1, 0.05, 0.04, 0.99, 9.0), 1.0),
            failed("B", "detect"),
        ],
    ));
    let r = SuiteReport::build(header("ab", &["A", "B"]), runs, true, false);
    let c = r.comparison.as_ref().unwrap();
    let h = c.metrics.iter().find(|m| m.key == "hausdorff_mm").unwrap();
    assert_eq!((h.n, h.b_better, h.b_worse, h.ties), (4, 2, 1, 1));
    let diff = h.diff.unwrap();
    assert!((diff.mean + 0.1).abs() < 1e-12);
    // sd = √(0.34 / 3); t(0.975, 3) = 3.182446305
    let half = 3.182_446_305 * (0.34f64 / 3.0).sqrt() / 2.0;
    let [lo, hi] = diff.ci.unwrap();
    assert!((lo - (-0.1 - half)).abs() < 1e-8 && (hi - (-0.1 + half)).abs() < 1e-8);
    // coverage: higher is better, so B wins every finished case
    let cov = c.metrics.iter().find(|m| m.key == "coverage").unwrap();
    assert_eq!((cov.b_better, cov.b_worse), (4, 0));
    // time: B is slower by exactly 1 s in every case — a zero-width interval
    let t = c.metrics.iter().find(|m| m.key == "time_s").unwrap();
    assert_eq!(t.b_worse, 4);
    let [lo, hi] = t.diff.unwrap().ci.unwrap();
    assert!((lo - 1.0).abs() < 1e-12 && (hi - 1.0).abs() < 1e-12);
    assert_eq!(c.failed_b_only, ["c4"]);
    assert!(c.failed_a_only.is_empty() && c.failed_both.is_empty());
    // summaries: worst values and their cases; B's failure listed
    let (sa, sb) = (&r.summary[0], &r.summary[1]);
    let worst = sa.metric("hausdorff_mm").unwrap();
    assert_eq!(
        (worst.worst, worst.worst_case.as_deref()),
        (Some(9.0), Some("c4"))
    );
    assert_eq!(sa.metric("hausdorff_mm").unwrap().n, 5);
    assert_eq!(sb.metric("hausdorff_mm").unwrap().n, 4);
    let cov_worst = sa.metric("coverage").unwrap();
    assert_eq!(cov_worst.worst, Some(0.99), "lowest coverage is the worst");
    assert_eq!((sb.ok, sb.failed, sb.passed), (4, 1, 4));
    assert_eq!(sb.failures[0].case, "c4");
    assert!(r.any_failed() && !r.all_pass());
    // per-stage means and sharing
    assert_eq!(sa.stages[0].id, "read");
    assert_eq!(sa.stages[0].shared_runs, 5);
    assert!((sb.stages[1].mean_s - 1.9).abs() < 1e-12);
    assert_eq!(r.sharing.shared_nodes[0].id, "read");
    assert_eq!(r.sharing.shared_nodes[0].cases, 5);
    assert_eq!(r.sharing.shared_runs, 5);
    // the Markdown lists the failure with its message, the case table names the node
    let md = render::markdown(&r);
    assert!(
        md.contains("- B failed on `c4`: node `detect` (X): no | seam"),
        "{md}"
    );
    assert!(
        md.contains("| c4 | B | – |") && md.contains("failed at `detect` (X)"),
        "{md}"
    );
    let text = render::summary_text(&r);
    assert!(
        text.contains("B failed on `c4`: node `detect` (X): no | seam"),
        "{text}"
    );
}

#[test]
fn targets_bound_every_axis_and_coverage() {
    let t = Targets::default();
    assert!(t.check(&eval(0.30, 0.10, 0.05, 0.98, 0.3)).pass);
    let mut e = eval(0.2, 0.05, 0.05, 0.99, 0.3);
    e.me_mm.y = 0.31;
    e.rmse_mm.z = f64::NAN;
    let c = t.check(&e);
    assert!(!c.pass);
    assert_eq!(c.misses.len(), 2, "{:?}", c.misses);
    assert!(
        c.misses[0].starts_with("ME y 0.310 > 0.30"),
        "{:?}",
        c.misses
    );
    assert!(c.misses[1].starts_with("RMSE z NaN"), "{:?}", c.misses);
    let c = t.check(&eval(0.1, 0.05, 0.05, 0.97, 0.3));
    assert_eq!(c.misses, ["coverage 0.970 < 0.98"]);
}

#[test]
fn the_best_setting_meets_the_targets_first_then_has_the_lowest_rmse() {
    // s1: lowest RMSE but one case misses the ME target; s2 and s3 pass both, s3 is better
    let runs = vec![
        case(
            "c0",
            vec![
                ok("s1", eval(0.5, 0.01, 0.01, 1.0, 0.5), 1.0),
                ok("s2", eval(0.2, 0.05, 0.05, 1.0, 0.2), 1.0),
                ok("s3", eval(0.2, 0.04, 0.03, 1.0, 0.2), 3.0),
            ],
        ),
        case(
            "c1",
            vec![
                ok("s1", eval(0.1, 0.01, 0.01, 1.0, 0.1), 1.0),
                ok("s2", eval(0.2, 0.05, 0.05, 1.0, 0.2), 1.0),
                ok("s3", eval(0.2, 0.04, 0.03, 1.0, 0.2), 3.0),
            ],
        ),
    ];
    let r = SuiteReport::build(header("sweep", &["s1", "s2", "s3"]), runs, false, true);
    let b = r.best.as_ref().unwrap();
    assert_eq!(b.label, "s3");
    assert_eq!(b.ranking, ["s3", "s2", "s1"]);
    assert_eq!(b.set, ["x.p=s3"]);
    assert!(r.comparison.is_none());
    assert_eq!(r.summary[0].me_axis.worst, Some(0.5));
    assert_eq!(r.summary[0].passed, 1);
    // a failure outranks a lower RMSE
    let runs = vec![case(
        "c0",
        vec![
            failed("s1", "detect"),
            ok("s2", eval(0.4, 0.2, 0.2, 0.5, 1.0), 1.0),
        ],
    )];
    let r = SuiteReport::build(header("sweep", &["s1", "s2"]), runs, false, true);
    assert_eq!(r.best.unwrap().label, "s2");
}

#[test]
fn tables_align_as_text_and_markdown() {
    let runs = vec![case(
        "c0",
        vec![ok("A", eval(0.1, 0.05, 0.04, 1.0, 0.2), 1.0)],
    )];
    let r = SuiteReport::build(header("bench", &["A"]), runs, false, false);
    let t = render::verdict_table(&r);
    assert_eq!(t.text(), "case  A\nc0    pass\n");
    assert_eq!(t.markdown(), "| case | A |\n|---|---|\n| c0 | pass |\n");
    let mut t = t.clone();
    t.rows[0][1] = "a|b".into();
    assert!(
        t.markdown().ends_with("| c0 | a\\|b |\n"),
        "{}",
        t.markdown()
    );
    let csv = render::cases_csv(&r);
    assert!(
        csv.lines()
            .nth(1)
            .unwrap()
            .starts_with("c0,A,gA,ok,,,,0.1,"),
        "{csv}"
    );
}

/// A part in `dir` for shard `i/n` of the case set `ids` holding `cases`, written and read
/// back through the files.
fn part(
    dir: &std::path::Path,
    (i, n): (usize, usize),
    digest: &str,
    ids: &[&str],
    cases: &[super::report::CaseReport],
) -> Result<parts::Part, String> {
    let h = parts::PartHeader {
        format: parts::FORMAT,
        seamflow_version: "0.1.0".into(),
        digest: digest.into(),
        shard: i,
        shards: n,
        shard_source: format!("--shard {i}/{n}"),
        case_ids: ids.iter().map(|s| s.to_string()).collect(),
        report: ReportHeader {
            wall_s: 0.0,
            ..header("ab", &["A", "B"])
        },
        finished: false,
    };
    let key = |c: &str| parts::CaseKey {
        case: c.into(),
        scan: format!("{c}/scan.ply"),
        truth: None,
        digest: digest.into(),
        seamflow_version: "0.1.0".into(),
    };
    let keys = cases
        .iter()
        .map(|c| (c.case.clone(), key(&c.case)))
        .collect();
    let mut w = parts::PartWriter::start(dir, h, &keys, false)?;
    for c in cases {
        w.write_case(&key(&c.case), c)?;
    }
    w.finish(2.0)?;
    parts::read_part(dir)
}

use super::parts;

#[test]
fn parts_keep_every_figure_and_merge_only_when_whole_and_of_one_run() {
    let t = Targets::default();
    let mut odd = eval(0.1, 0.05, 0.04, 0.99, 1.0 / 3.0);
    odd.hausdorff_mm = f64::NAN;
    odd.max_3d_mm = f64::INFINITY;
    let reports: Vec<_> = ["c0", "c1", "c2"]
        .iter()
        .enumerate()
        .map(|(i, name)| {
            let r = case(
                name,
                vec![
                    ok("A", eval(0.1 + i as f64 * 0.01, 0.05, 0.04, 0.99, 0.7), 1.0),
                    if i == 1 {
                        failed("B", "detect")
                    } else {
                        ok("B", odd.clone(), 2.0)
                    },
                ],
            );
            super::report::case_report(&r, &t)
        })
        .collect();
    let ids = ["c0", "c1", "c2"];
    let d = tempfile::tempdir().unwrap();
    let p1 = part(&d.path().join("p1"), (1, 2), "d1", &ids, &reports[..1]).unwrap();
    let p2 = part(&d.path().join("p2"), (2, 2), "d1", &ids, &reports[1..]).unwrap();
    // every figure reads back bit for bit, NaN and infinity included
    let back = &p2.cases[1].runs[1].metrics.as_ref().unwrap();
    assert!(back.hausdorff_mm.is_nan() && back.max_3d_mm == f64::INFINITY);
    assert_eq!(back.mean_3d_mm.to_bits(), (0.04f64).to_bits());
    assert_eq!(p2.header.report.wall_s, 2.0);
    assert!(p2.header.finished);
    // two parts merge into the report one part of everything gives
    let merged = parts::merge(&[p2, p1]).unwrap();
    let all = part(&d.path().join("all"), (1, 1), "d1", &ids, &reports).unwrap();
    let whole = parts::merge(&[all]).unwrap();
    assert_eq!(merged.parts, 2);
    assert_eq!(render::cases_csv(&merged), render::cases_csv(&whole));
    let names: Vec<&str> = merged.cases.iter().map(|c| c.case.as_str()).collect();
    assert_eq!(
        names, ids,
        "the case set's order, whatever the parts' order"
    );
    assert_eq!(merged.wall_s, 4.0, "summed over the parts");
    assert_eq!(merged.summary[1].failed, 1);
    // refused: another run's part, duplicated cases; incomplete: missing cases, by shard
    let read = |n: &str| parts::read_part(&d.path().join(n)).unwrap();
    let other = part(&d.path().join("o"), (2, 2), "d2", &ids, &reports[1..]).unwrap();
    let e = parts::merge(&[read("p1"), other]).unwrap_err().to_string();
    assert!(e.contains("different runs: digest d1 vs d2"), "{e}");
    let dup = part(&d.path().join("dup"), (2, 2), "d1", &ids, &reports[..2]).unwrap();
    let e = parts::merge(&[read("p1"), dup]).unwrap_err();
    assert!(matches!(e, parts::MergeError::Refused(_)));
    assert!(e.to_string().contains("`c0` ("), "{e}");
    let e = parts::merge(&[read("p1")]).unwrap_err();
    assert!(matches!(e, parts::MergeError::Incomplete(_)));
    let msg = e.to_string();
    assert!(msg.starts_with("2 of 3 case(s) missing"), "{msg}");
    let shard = seamflow_core::batch::Shard::of("c1", 2);
    assert!(msg.contains(&format!("shard {shard}/2")), "{msg}");
    let short = part(&d.path().join("s"), (2, 2), "d1", &ids[..2], &reports[1..2]).unwrap();
    let e = parts::merge(&[read("p1"), short]).unwrap_err().to_string();
    assert!(e.contains("different case sets (3 and 2 cases"), "{e}");
    // a stray result of another run inside a part is named
    std::fs::copy(
        d.path().join("o/cases/c1.ron"),
        d.path().join("p1/cases/c1.ron"),
    )
    .unwrap();
    let e = parts::read_part(&d.path().join("p1")).unwrap_err();
    assert!(e.contains("c1.ron") && e.contains("another run"), "{e}");
    assert!(
        parts::read_part(d.path())
            .unwrap_err()
            .contains("no part.ron")
    );
}

#[test]
fn resume_keeps_only_the_cases_stored_under_the_same_key() {
    let t = Targets::default();
    let reports: Vec<_> = ["c0", "c1"]
        .iter()
        .map(|n| {
            let r = case(n, vec![ok("A", eval(0.1, 0.05, 0.04, 0.99, 0.7), 1.0)]);
            super::report::case_report(&r, &t)
        })
        .collect();
    let d = tempfile::tempdir().unwrap();
    let dir = d.path().join("p");
    part(&dir, (1, 1), "d1", &["c0", "c1"], &reports).unwrap();
    let header = parts::read_part(&dir).unwrap().header;
    let key = |c: &str, scan: &str| parts::CaseKey {
        case: c.into(),
        scan: scan.into(),
        truth: None,
        digest: "d1".into(),
        seamflow_version: "0.1.0".into(),
    };
    // c1's scan moved: its result is stale; c0's is kept, and the part's time accumulates
    let keys = [
        ("c0".to_string(), key("c0", "c0/scan.ply")),
        ("c1".to_string(), key("c1", "elsewhere/scan.ply")),
    ]
    .into_iter()
    .collect();
    let w = parts::PartWriter::start(&dir, header.clone(), &keys, true).unwrap();
    assert_eq!(w.done, ["c0"]);
    assert_eq!(w.header.report.wall_s, 2.0 + header.report.wall_s);
    assert!(!dir.join("cases/c1.ron").exists() && dir.join("cases/c0.ron").exists());
    assert!(!w.header.finished);
    // without --resume the part starts afresh
    let w = parts::PartWriter::start(&dir, header, &keys, false).unwrap();
    assert!(w.done.is_empty() && !dir.join("cases/c0.ron").exists());
}
