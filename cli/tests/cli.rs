//! The real binary, driven as a user would.

mod common;

use common::{seamflow, text};

const SMALL: &str = r#"// a small synthetic pipeline
Graph(
    name: "small",
    nodes: [
        Node(id: "scan", stage: SynthScan(target_points: 20000, seed: 3)),
        Node(id: "voxel", stage: VoxelGrid(leaf: 1.0), inputs: {"cloud": "scan.cloud"}),
        Node(id: "sor", stage: StatisticalOutlierRemoval(mean_k: 10), inputs: {"cloud": "voxel"}),
        Node(id: "eval", stage: EvaluateAgainstTruth(), inputs: {"seam": "scan.truth", "truth": "scan.truth"}),
    ],
)
"#;

#[test]
fn stages_lists_and_describes_with_units() {
    let d = tempfile::tempdir().unwrap();
    let o = seamflow(&["stages"], d.path());
    assert!(o.status.success());
    let (out, _) = text(&o);
    for s in [
        "VoxelGrid",
        "PcaNormals",
        "RansacPlane",
        "SynthScan",
        "Merge",
    ] {
        assert!(out.contains(s), "{s} missing from:\n{out}");
    }
    let o = seamflow(&["stages", "VoxelGrid"], d.path());
    let (out, _) = text(&o);
    assert!(out.contains("leaf") && out.contains("mm"), "{out}");
    // the declared range, with its unit
    assert!(out.contains("= 1.0 mm, > 0 mm"), "{out}");
    let o = seamflow(&["stages", "VoxelGird"], d.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).1.contains("did you mean `VoxelGrid`"));
}

#[test]
fn run_writes_report_with_effective_graph_and_overrides() {
    let d = tempfile::tempdir().unwrap();
    std::fs::write(d.path().join("small.ron"), SMALL).unwrap();
    let o = seamflow(
        &["run", "small.ron", "--out", "o", "--set", "voxel.leaf=2.0"],
        d.path(),
    );
    let (out, err) = text(&o);
    assert!(o.status.success(), "{out}\n{err}");
    assert!(out.contains("voxel") && out.contains(" s "), "{out}");
    assert!(out.contains("eval.coverage = 1"), "{out}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.path().join("o/report.json")).unwrap())
            .unwrap();
    assert_eq!(report["status"], "ok");
    let eff = report["effective_graph"].as_str().unwrap();
    assert!(eff.contains("VoxelGrid(leaf: 2.0"), "{eff}");
    // the effective graph runs again and reproduces the same sizes
    std::fs::write(d.path().join("eff.ron"), eff).unwrap();
    let o2 = seamflow(&["run", "eff.ron", "--out", "o2"], d.path());
    assert!(o2.status.success(), "{:?}", text(&o2));
    let r2: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.path().join("o2/report.json")).unwrap())
            .unwrap();
    assert_eq!(report["nodes"][2]["outputs"], r2["nodes"][2]["outputs"]);
}

#[test]
fn invalid_graphs_exit_2_with_positions() {
    let d = tempfile::tempdir().unwrap();
    let bad = SMALL
        .replace("VoxelGrid(leaf: 1.0)", "VoxelGrid(lef: 1.0)")
        .replace("\"voxel\"}", "\"voxl\"}");
    std::fs::write(d.path().join("bad.ron"), bad).unwrap();
    let o = seamflow(&["check", "bad.ron"], d.path());
    assert_eq!(o.status.code(), Some(2));
    let (_, err) = text(&o);
    assert!(
        err.contains("bad.ron:6:") && err.contains("no parameter `lef` (did you mean `leaf`?)"),
        "{err}"
    );
    assert!(err.contains("no node `voxl`"), "{err}");
    std::fs::write(
        d.path().join("syntax.ron"),
        "Graph(nodes: [Node(id: \"a\" stage: Merge())])",
    )
    .unwrap();
    let o = seamflow(&["run", "syntax.ron"], d.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).1.contains("syntax.ron:1:"), "{:?}", text(&o));
}

#[test]
fn check_prints_the_plan_and_dot_the_graph() {
    let d = tempfile::tempdir().unwrap();
    std::fs::write(d.path().join("small.ron"), SMALL).unwrap();
    let o = seamflow(&["check", "small.ron"], d.path());
    assert!(o.status.success());
    let (out, _) = text(&o);
    assert!(
        out.contains("1. scan (SynthScan)") && out.contains("<- scan.cloud"),
        "{out}"
    );
    let o = seamflow(&["dot", "small.ron"], d.path());
    assert!(text(&o).0.contains("\"scan\" -> \"voxel\""));
}

#[test]
fn a_failed_run_exits_1_and_names_the_node() {
    let d = tempfile::tempdir().unwrap();
    let g = SMALL.replace(
        "Node(id: \"sor\"",
        "Node(id: \"crop\", stage: CropBox(min: [1e6, 1e6, 1e6], max: [2e6, 2e6, 2e6]), inputs: {\"cloud\": \"voxel\"}),\n        Node(id: \"sor2\", stage: StatisticalOutlierRemoval(), inputs: {\"cloud\": \"crop\"}),\n        Node(id: \"sor\"",
    );
    std::fs::write(d.path().join("fail.ron"), g).unwrap();
    let o = seamflow(&["run", "fail.ron", "--out", "o"], d.path());
    assert_eq!(o.status.code(), Some(1), "{:?}", text(&o));
    let (_, err) = text(&o);
    assert!(
        err.contains("node `crop` (CropBox) failed: no point is inside the box"),
        "{err}"
    );
    let report = std::fs::read_to_string(d.path().join("o/report.json")).unwrap();
    assert!(report.contains("\"status\": \"failed\""));
}

#[test]
fn synth_then_eval_and_apply() {
    let d = tempfile::tempdir().unwrap();
    let o = seamflow(
        &["synth", "--out", "case", "--set", "target_points=20000"],
        d.path(),
    );
    assert!(o.status.success(), "{:?}", text(&o));
    for f in ["scan.ply", "truth.csv", "meta.json"] {
        assert!(d.path().join("case").join(f).exists(), "{f}");
    }
    let o = seamflow(
        &[
            "eval",
            "--truth",
            "case/truth.csv",
            "--seam",
            "case/truth.csv",
            "--json",
        ],
        d.path(),
    );
    assert!(o.status.success(), "{:?}", text(&o));
    let r: serde_json::Value = serde_json::from_str(&text(&o).0).unwrap();
    assert_eq!(r["coverage"], 1.0);
    let o = seamflow(
        &[
            "apply",
            "VoxelGrid",
            "leaf=2",
            "--input",
            "case/scan.ply",
            "--output",
            "v.pcd",
        ],
        d.path(),
    );
    let (out, err) = text(&o);
    assert!(o.status.success(), "{out}{err}");
    assert!(
        out.starts_with("VoxelGrid: ") && out.contains(" s"),
        "{out}"
    );
    let o = seamflow(
        &[
            "apply",
            "VoxelGrid",
            "leaf=-1",
            "--input",
            "case/scan.ply",
            "--output",
            "v.pcd",
        ],
        d.path(),
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).1.contains("leaf"), "{:?}", text(&o));
    let o = seamflow(
        &["synth", "--out", "c2", "--set", "branch_radius=99"],
        d.path(),
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).1.contains("branch_radius"), "{:?}", text(&o));
}
