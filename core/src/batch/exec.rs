//! Running a [`MergedPlan`]: each merged node once, for every plan that contains it — the
//! batch face of the one executor ([`crate::run::engine`], which `seamflow run` uses too).
//!
//! Nodes run one at a time in the merged topological order (each stage is itself parallel on
//! the rayon pool; a batch runs several cases at once instead of several nodes), so every
//! stage time is measured alone and the per-stage comparison between plans is fair. A value is
//! dropped as soon as its last consumer has read it. A node that fails (an error or a panic)
//! fails every plan that contains it and nothing else: the other plans run on.
//!
//! Files: each plan writes into its own output folder. A shared node that writes a file
//! writes it once and the file is copied into the folders of the other plans that contain
//! the node. As in [`crate::run::execute`], files appear only for plans that succeed, and
//! every plan with a folder gets a `report.json` — the same report a lone run writes.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::merge::MergedPlan;
use crate::run::RunReport;
use crate::run::engine::{EngineOptions, Mode, run_merged};
use crate::value::Value;

pub use crate::run::NodeTiming;

/// Per-plan settings of a merged run.
#[derive(Debug, Clone, Default)]
pub struct ExecOptions {
    /// Where each plan's relative output paths go and its `report.json` is written
    /// (`None`: no files; missing entries count as `None`).
    pub out_dirs: Vec<Option<PathBuf>>,
    /// Each plan's graph file, recorded in its report.
    pub graph_files: Vec<Option<PathBuf>>,
    /// A value to hand back per plan: output `port` of the plan's node at index `node`
    /// (e.g. the seam to evaluate).
    pub probes: Vec<Option<(usize, String)>>,
}

/// Why a plan failed: the node (the plan's own id for it), its stage, the message.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NodeFailure {
    pub node: String,
    pub stage: String,
    pub message: String,
}

impl std::fmt::Display for NodeFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "node `{}` ({}): {}", self.node, self.stage, self.message)
    }
}

/// The outcome for one plan.
#[derive(Debug)]
pub struct PlanRun {
    pub error: Option<NodeFailure>,
    /// The nodes that ran for this plan, in run order (up to the failing one).
    pub nodes: Vec<NodeTiming>,
    /// The sum of their times: what the plan costs on its own, one node at a time.
    pub stage_time_s: f64,
    /// The same report `seamflow run` writes (written as `report.json` with an output folder).
    pub report: RunReport,
    /// The probed value, if the plan got that far and the node produced it.
    pub probe: Option<Value>,
}

/// The outcome of a merged run.
#[derive(Debug)]
pub struct MergedRun {
    pub plans: Vec<PlanRun>,
    /// Merged nodes that ran.
    pub node_runs: usize,
    /// Node runs the plans would have made one by one (each up to where it failed).
    pub separate_runs: usize,
    /// Stage time sharing saved: every shared run's time × (plans it served − 1).
    pub saved_s: f64,
    /// Stage time spent.
    pub stage_time_s: f64,
}

/// Run `m` (see the module doc).
pub fn execute_merged(m: &MergedPlan, opts: &ExecOptions) -> MergedRun {
    let run = run_merged(
        m,
        &EngineOptions {
            out_dirs: opts.out_dirs.clone(),
            graph_files: opts.graph_files.clone(),
            probes: opts.probes.clone(),
            mode: Mode::Batch,
        },
    );
    let plans = run
        .plans
        .into_iter()
        .enumerate()
        .map(|(p, o)| {
            let error = o.error.map(|(i, e)| {
                let node = &m.plans[p].nodes[i];
                NodeFailure {
                    node: node.id.clone(),
                    stage: node.stage.stage_name().to_string(),
                    message: e.reason(),
                }
            });
            PlanRun {
                error,
                stage_time_s: o.timings.iter().map(|t| t.wall_s).sum(),
                nodes: o.timings,
                report: o.report,
                probe: o.probe,
            }
        })
        .collect();
    MergedRun {
        plans,
        node_runs: run.node_runs,
        separate_runs: run.separate_runs,
        saved_s: run.saved_s,
        stage_time_s: run.stage_time_s,
    }
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::*;
    use crate::batch::merge::MergeOptions;
    use crate::graph::{LoadedGraph, Overrides, Plan};
    use crate::registry::Registry;

    const G: &str = r#"Graph(name: "g", nodes: [
        Node(id: "src", stage: TestSource(n: 4)),
        Node(id: "early", stage: TestScale(factor: 2.0), inputs: {"cloud": "src"}),
        Node(id: "late", stage: TestScale(factor: 3.0), inputs: {"cloud": "early"}),
        Node(id: "line", stage: TestLine(), inputs: {"cloud": "late"}),
        Node(id: "write", stage: TestWrite(path: "n.txt"), inputs: {"cloud": "late"}),
        Node(id: "count", stage: TestSink(path: "shared.txt"), inputs: {"clouds": ["early"]}),
    ])"#;

    fn plan(sets: &[&str]) -> Plan {
        let mut g = LoadedGraph::from_text(G, Path::new("t.ron")).unwrap();
        let mut o = Overrides::default();
        for s in sets {
            o.set.push(Overrides::parse_set(s).unwrap());
        }
        g.apply(&o).unwrap();
        Plan::build(&g, &Registry::builtin()).unwrap()
    }

    fn opts(dirs: &[PathBuf], probe_node: usize) -> ExecOptions {
        ExecOptions {
            out_dirs: dirs.iter().cloned().map(Some).collect(),
            graph_files: vec![None; dirs.len()],
            probes: vec![Some((probe_node, "line".into())); dirs.len()],
        }
    }

    fn report(dir: &Path) -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap()
    }

    #[test]
    fn shared_nodes_run_once_and_each_plan_gets_its_files_and_report() {
        let d = tempfile::tempdir().unwrap();
        let (a, b) = (plan(&[]), plan(&["late.factor=5.0"]));
        let m = MergedPlan::new(&[&a, &b], MergeOptions::default());
        let dirs = [d.path().join("A"), d.path().join("B")];
        let r = execute_merged(&m, &opts(&dirs, a.index_of("line").unwrap()));
        // src, early, count shared; late, line, write per plan
        assert_eq!(r.node_runs, 3 + 2 * 3);
        assert_eq!(r.separate_runs, 12);
        for (p, factor) in [(0, 6.0), (1, 10.0)] {
            let pr = &r.plans[p];
            assert!(pr.error.is_none(), "{:?}", pr.error);
            let shared: Vec<&str> = pr
                .nodes
                .iter()
                .filter(|n| n.shared)
                .map(|n| n.id.as_str())
                .collect();
            assert_eq!(shared, ["src", "early", "count"]);
            assert_eq!(pr.nodes.len(), 6);
            let sum: f64 = pr.nodes.iter().map(|n| n.wall_s).sum();
            assert!((pr.stage_time_s - sum).abs() < 1e-12);
            match &pr.probe {
                Some(Value::Polyline(l)) => assert_eq!(l.points[1].x, factor),
                v => panic!("{v:?}"),
            }
            // the writer ran per plan; the shared counter's file reached both folders
            assert_eq!(std::fs::read_to_string(dirs[p].join("n.txt")).unwrap(), "4");
            assert_eq!(
                std::fs::read_to_string(dirs[p].join("shared.txt")).unwrap(),
                "4"
            );
            let rep = report(&dirs[p]);
            assert_eq!(rep["status"], "ok");
            assert_eq!(rep["nodes"].as_array().unwrap().len(), 6);
            let files = rep["nodes"][2]["files"].to_string();
            assert!(files.contains(&dirs[p].display().to_string()), "{files}");
        }
        // time saved: the three shared nodes' times, once each
        let shared_time: f64 = r.plans[0]
            .nodes
            .iter()
            .filter(|n| n.shared)
            .map(|n| n.wall_s)
            .sum();
        assert!((r.saved_s - shared_time).abs() < 1e-12);
        assert!(
            (r.stage_time_s + r.saved_s - r.plans[0].stage_time_s - r.plans[1].stage_time_s).abs()
                < 1e-9
        );
    }

    #[test]
    fn a_failing_node_fails_only_the_plans_that_contain_it() {
        let d = tempfile::tempdir().unwrap();
        let a = plan(&["late.fail=\"no seam here\""]);
        let b = plan(&[]);
        let c = plan(&["late.panic=true"]);
        let m = MergedPlan::new(&[&a, &b, &c], MergeOptions::default());
        let dirs = [d.path().join("A"), d.path().join("B"), d.path().join("C")];
        let r = execute_merged(&m, &opts(&dirs, a.index_of("line").unwrap()));
        let e = r.plans[0].error.as_ref().unwrap();
        assert_eq!((e.node.as_str(), e.stage.as_str()), ("late", "TestScale"));
        assert_eq!(e.message, "no seam here");
        assert_eq!(e.to_string(), "node `late` (TestScale): no seam here");
        let e = r.plans[2].error.as_ref().unwrap();
        assert!(e.message.starts_with("panicked: test panic"), "{e}");
        assert!(r.plans[1].error.is_none());
        assert!(r.plans[1].probe.is_some() && r.plans[0].probe.is_none());
        // the failed plans stop at the failing node and write nothing but their report
        assert_eq!(r.plans[0].nodes.last().unwrap().id, "late");
        for dir in [&dirs[0], &dirs[2]] {
            let names: Vec<String> = std::fs::read_dir(dir)
                .unwrap()
                .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .collect();
            assert_eq!(names, ["report.json"], "{}", dir.display());
            assert_eq!(report(dir)["status"], "failed");
        }
        assert!(
            report(&dirs[0])["error"]
                .as_str()
                .unwrap()
                .contains("no seam here")
        );
        // the survivor has every file, including the shared node's (owned by failed plan A)
        assert_eq!(
            std::fs::read_to_string(dirs[1].join("shared.txt")).unwrap(),
            "4"
        );
        assert!(dirs[1].join("n.txt").exists());
        // failed plans' downstream nodes did not run: 3 shared + late ×3 + line, write of B
        assert_eq!(r.node_runs, 3 + 3 + 2);
        assert_eq!(r.separate_runs, 3 * 3 + 3 + 2);
    }

    #[test]
    fn without_folders_nothing_is_written_and_pruned_writers_do_not_run() {
        let (a, b) = (plan(&[]), plan(&["early.factor=1.0"]));
        let m = MergedPlan::new(&[&a, &b], MergeOptions { prune_sinks: true });
        let o = ExecOptions {
            probes: vec![Some((a.index_of("line").unwrap(), "line".into())); 2],
            ..ExecOptions::default()
        };
        let r = execute_merged(&m, &o);
        // only src is shared; no `write`; `count` (TestSink) writes a file, which fails
        // without an output folder: that fails both plans at `count`
        for pr in &r.plans {
            assert!(pr.nodes.iter().all(|n| n.id != "write"));
            let e = pr.error.as_ref().unwrap();
            assert_eq!(e.node, "count");
            assert!(e.message.contains("no output folder"), "{e}");
        }
    }
}
