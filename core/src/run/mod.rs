//! Executing a plan: dependency-driven scheduling on the rayon pool (independent branches run
//! concurrently), one `tracing` span per stage, all-or-nothing file output, and the report.
//!
//! - [`engine`]: the one executor, shared with the batch runs (a lone plan is a merged plan
//!   of one).
//! - [`report`]: `report.json` — the effective graph, per-stage times, output sizes, metrics.
//! - [`lock`]: one run per output folder at a time.
//! - [`apply`]: one cloud → cloud stage on a file, outside a graph (`seamflow apply`).
//!
//! A failed run with an output folder also leaves [`FAILED_INPUT`]: the cloud that reached the
//! failed node, so a report can show the data up to the failure.

pub mod apply;
pub(crate) mod engine;
pub mod lock;
pub mod report;

use std::path::PathBuf;

use crate::batch::merge::MergedPlan;
use crate::graph::Plan;
use crate::stage::{Outputs, StageError};
use crate::value::Value;

pub use engine::NodeTiming;
pub(crate) use engine::panic_message;
pub use report::{NodeReport, OutputSize, RunReport};

/// The file a failed run writes into its output folder: the failed node's first cloud input
/// (binary PLY), when it had one.
pub const FAILED_INPUT: &str = "failed_input.ply";

/// How to run a plan.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Where relative output paths go and `report.json` is written; `None` = no files.
    pub out_dir: Option<PathBuf>,
    /// Keep every node's outputs in the result (otherwise a value is dropped as soon as its
    /// last consumer has read it, which bounds memory on long graphs).
    pub keep_outputs: bool,
    /// The graph file, recorded in the report.
    pub graph_file: Option<PathBuf>,
}

/// A run that failed: which node, and why.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error("node `{node}` ({stage}) failed: {source}")]
    Stage {
        node: String,
        stage: String,
        #[source]
        source: StageError,
    },
    #[error(
        "node `{node}` ({stage}) panicked: {msg} (this is a bug in the stage; please report it)"
    )]
    Panic {
        node: String,
        stage: String,
        msg: String,
    },
    #[error("node `{node}` ({stage}): output `{port}` {why} (a bug in the stage)")]
    BadOutput {
        node: String,
        stage: String,
        port: String,
        why: String,
    },
    #[error("cannot write {path}: {msg}")]
    Output { path: PathBuf, msg: String },
    #[error(transparent)]
    Locked(#[from] lock::LockError),
}

/// The outcome of a successful run.
#[derive(Debug)]
pub struct RunResult {
    pub report: RunReport,
    /// Each node's outputs, by node index (only with [`RunOptions::keep_outputs`], otherwise
    /// only for nodes whose outputs nobody consumed: the graph's sinks).
    pub outputs: Vec<Option<Outputs>>,
}

impl RunResult {
    /// The value on `node.port`, if kept.
    pub fn value(&self, plan: &Plan, node: &str, port: &str) -> Option<&Value> {
        self.outputs[plan.index_of(node)?].as_ref()?.get(port)
    }
}

/// Run `plan`. On failure every file the run staged is deleted and the error names the node;
/// `report.json` (when there is an output folder) records the failure too. This is the one
/// executor ([`engine`]) over a merged plan of one, with independent branches at once.
pub fn execute(plan: &Plan, opts: &RunOptions) -> Result<RunResult, RunError> {
    if let Some(d) = &opts.out_dir
        && let Err(e) = std::fs::create_dir_all(d)
    {
        return Err(RunError::Output {
            path: d.clone(),
            msg: e.to_string(),
        });
    }
    // Held until this function returns: the outputs and report.json land as one run's set.
    let _lock = match &opts.out_dir {
        Some(d) => Some(lock::FolderLock::acquire(d)?),
        None => None,
    };
    let merged = MergedPlan::single(plan);
    let run = engine::run_merged(
        &merged,
        &engine::EngineOptions {
            out_dirs: vec![opts.out_dir.clone()],
            graph_files: vec![opts.graph_file.clone()],
            probes: Vec::new(),
            mode: engine::Mode::Lone {
                keep_outputs: opts.keep_outputs,
            },
        },
    );
    let p = run.plans.into_iter().next().expect("one plan");
    match p.error {
        Some((_, e)) => Err(e),
        None => Ok(RunResult {
            report: p.report,
            outputs: p.outputs,
        }),
    }
}

impl RunError {
    /// What went wrong, without the node (for a batch, which names the node beside it).
    pub fn reason(&self) -> String {
        match self {
            RunError::Stage { source, .. } => source.to_string(),
            RunError::Panic { msg, .. } => {
                format!("panicked: {msg} (this is a bug in the stage; please report it)")
            }
            RunError::BadOutput { port, why, .. } => {
                format!("output `{port}` {why} (a bug in the stage)")
            }
            RunError::Output { .. } | RunError::Locked(_) => self.to_string(),
        }
    }
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::*;
    use crate::graph::LoadedGraph;
    use crate::registry::Registry;

    fn plan(text: &str) -> Plan {
        let g = LoadedGraph::from_text(text, Path::new("t.ron")).unwrap();
        Plan::build(&g, &Registry::builtin()).unwrap()
    }

    const OK: &str = r#"Graph(name: "ok", nodes: [
        Node(id: "a", stage: TestSource(n: 4)),
        Node(id: "b", stage: TestScale(), inputs: {"cloud": "a"}),
        Node(id: "c", stage: TestScale(factor: 3.0), inputs: {"cloud": "a"}),
        Node(id: "s", stage: TestSink(path: "count.txt"), inputs: {"clouds": ["b", "c"]}),
    ])"#;

    #[test]
    fn runs_branches_and_writes_files_and_report() {
        let d = tempfile::tempdir().unwrap();
        let p = plan(OK);
        let opts = RunOptions {
            out_dir: Some(d.path().to_path_buf()),
            keep_outputs: true,
            graph_file: None,
        };
        let r = execute(&p, &opts).unwrap();
        match r.value(&p, "c", "cloud").unwrap() {
            Value::Cloud(c) => assert_eq!(c.points()[1].x, 3.0),
            v => panic!("{v:?}"),
        }
        assert_eq!(
            std::fs::read_to_string(d.path().join("count.txt")).unwrap(),
            "8"
        );
        let report: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(d.path().join("report.json")).unwrap())
                .unwrap();
        assert_eq!(report["status"], "ok");
        assert_eq!(report["nodes"].as_array().unwrap().len(), 4);
        assert_eq!(report["nodes"][0]["id"], "a");
        assert_eq!(report["nodes"][0]["outputs"]["cloud"]["size"], 4);
        assert!(report["nodes"][3]["wall_s"].as_f64().unwrap() >= 0.0);
        assert_eq!(r.report.all_metrics()["s.points"], 8.0);
        assert!(
            report["effective_graph"]
                .as_str()
                .unwrap()
                .contains("TestScale(factor: 3.0")
        );
        // nothing temporary left behind
        let names: Vec<String> = std::fs::read_dir(d.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert!(names.iter().all(|n| !n.ends_with(".tmp")), "{names:?}");
    }

    #[test]
    fn intermediate_values_are_released_unless_kept() {
        let d = tempfile::tempdir().unwrap();
        let p = plan(OK);
        let opts = RunOptions {
            out_dir: Some(d.path().to_path_buf()),
            ..Default::default()
        };
        let r = execute(&p, &opts).unwrap();
        assert!(r.outputs[p.index_of("a").unwrap()].is_none());
        assert!(
            r.outputs[p.index_of("s").unwrap()].is_some(),
            "sinks are kept"
        );
    }

    #[test]
    fn a_failing_stage_names_its_node_and_leaves_no_outputs() {
        let d = tempfile::tempdir().unwrap();
        let text = OK.replace(
            "TestScale(factor: 3.0)",
            "TestScale(fail: \"no seam here\")",
        );
        // the sink must not run; but make the sink's file come from an earlier branch too
        let p = plan(&text);
        let opts = RunOptions {
            out_dir: Some(d.path().to_path_buf()),
            ..Default::default()
        };
        let e = execute(&p, &opts).unwrap_err().to_string();
        assert_eq!(e, "node `c` (TestScale) failed: no seam here");
        assert!(!d.path().join("count.txt").exists());
        let report: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(d.path().join("report.json")).unwrap())
                .unwrap();
        assert_eq!(report["status"], "failed");
        assert!(report["error"].as_str().unwrap().contains("no seam here"));
        assert_eq!(report["failed_node"], "c");
        // the cloud that reached `c`: TestSource's 4 points, unscaled
        assert_eq!(report["failed_input"], FAILED_INPUT);
        let kept = crate::io::read_cloud(d.path().join(FAILED_INPUT), &Default::default())
            .unwrap()
            .cloud;
        let source: Vec<_> = (0..4)
            .map(|i| nalgebra::Point3::new(i as f32, 0.0, 0.0))
            .collect();
        assert_eq!(kept.points(), &source[..]);
    }

    #[test]
    fn staged_files_of_finished_nodes_are_discarded_when_a_later_node_fails() {
        let d = tempfile::tempdir().unwrap();
        let p = plan(
            r#"Graph(nodes: [
                Node(id: "a", stage: TestSource()),
                Node(id: "w", stage: TestSink(path: "early.txt"), inputs: {"clouds": ["a"]}),
                Node(id: "f", stage: TestScale(fail: "late"), inputs: {"cloud": "a"}),
                Node(id: "g", stage: TestScale(), inputs: {"cloud": "f"}),
            ])"#,
        );
        let opts = RunOptions {
            out_dir: Some(d.path().to_path_buf()),
            ..Default::default()
        };
        assert!(execute(&p, &opts).is_err());
        let mut names: Vec<String> = std::fs::read_dir(d.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        // the folder lock stays (an unlocked file; removing it would race a waiting run)
        assert_eq!(names, [".seamflow.lock", FAILED_INPUT, "report.json"]);
    }

    #[test]
    fn a_broken_output_is_refused_where_it_was_made() {
        let p = plan(
            r#"Graph(nodes: [Node(id: "a", stage: TestSource(n: 3)), Node(id: "l", stage: TestLine(short_attr: true), inputs: {"cloud": "a"})])"#,
        );
        let e = execute(&p, &RunOptions::default()).unwrap_err().to_string();
        assert_eq!(
            e,
            "node `l` (TestLine): output `line` attribute `weight` has 2 values for 3 points (a bug in the stage)"
        );
    }

    #[test]
    fn a_panicking_stage_is_an_error_not_a_crash() {
        let p = plan(
            r#"Graph(nodes: [Node(id: "a", stage: TestSource()), Node(id: "p", stage: TestScale(panic: true), inputs: {"cloud": "a"})])"#,
        );
        let e = execute(&p, &RunOptions::default()).unwrap_err().to_string();
        assert!(
            e.starts_with("node `p` (TestScale) panicked: test panic"),
            "{e}"
        );
    }

    #[test]
    fn an_empty_cloud_is_refused_by_name() {
        let p = plan(
            r#"Graph(nodes: [Node(id: "a", stage: TestSource(n: 0)), Node(id: "b", stage: TestScale(), inputs: {"cloud": "a"})])"#,
        );
        let e = execute(&p, &RunOptions::default()).unwrap_err().to_string();
        assert!(e.contains("node `b`") && e.contains("empty"), "{e}");
    }
}
