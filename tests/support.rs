//! Helpers shared by the workspace integration tests.

use std::path::{Path, PathBuf};

use seamflow_core::graph::{GraphError, LoadedGraph, Overrides, Plan};
use seamflow_core::registry::Registry;

/// The workspace's `graphs/` folder.
pub fn graphs_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../graphs")
}

/// Load and plan a graph file with variables set.
pub fn plan_file(path: &Path, vars: &[(&str, &str)]) -> Result<Plan, GraphError> {
    plan_file_with(path, vars, Overrides::default())
}

/// [`plan_file`] with further overrides (`--set`s).
fn plan_file_with(
    path: &Path,
    vars: &[(&str, &str)],
    mut o: Overrides,
) -> Result<Plan, GraphError> {
    seamflow_plugins::link();
    seamflow_robot::link();
    let mut g = LoadedGraph::load(path)?;
    for (k, v) in vars {
        o.vars.insert(k.to_string(), v.to_string());
    }
    g.apply(&o)?;
    Plan::build(&g, &Registry::builtin())
}

/// One synthetic case on disk: `scan.ply`, `truth.csv`, `meta.json`.
pub struct DiskCase {
    pub name: String,
    pub dir: PathBuf,
    pub files: seamflow_plugins::synth::write::CaseFiles,
}

/// Generate `cfg` and write it under `root/name`.
pub fn write_synth_case(
    root: &Path,
    name: &str,
    cfg: &seamflow_plugins::synth::SynthConfig,
) -> DiskCase {
    use seamflow_core::io::{WriteFormat, encode};
    let case = seamflow_plugins::synth::generate(cfg).unwrap_or_else(|e| panic!("{name}: {e}"));
    let dir = root.join(name);
    let files = seamflow_plugins::synth::write_case(&dir, &case, |p, c| {
        std::fs::write(p, encode(c, WriteFormat::Ply)).map_err(|e| e.to_string())
    })
    .unwrap_or_else(|e| panic!("{name}: {e}"));
    DiskCase {
        name: name.to_string(),
        dir,
        files,
    }
}

/// Plan `graph` (a file in `graphs/`) with `$input = scan` and run it into `out`.
pub fn run_graph_file(
    graph: &str,
    scan: &Path,
    out: &Path,
) -> Result<seamflow_core::run::RunResult, String> {
    run_graph_file_with(graph, scan, out, &[])
}

/// [`run_graph_file`] with `--set NODE.PARAM=VALUE` overrides, as on the command line.
pub fn run_graph_file_with(
    graph: &str,
    scan: &Path,
    out: &Path,
    set: &[String],
) -> Result<seamflow_core::run::RunResult, String> {
    run_graph_file_vars(graph, scan, out, set, &[])
}

/// [`run_graph_file_with`] with `--var NAME=VALUE`s too.
pub fn run_graph_file_vars(
    graph: &str,
    scan: &Path,
    out: &Path,
    set: &[String],
    vars: &[String],
) -> Result<seamflow_core::run::RunResult, String> {
    let o = Overrides::from_args(set, vars)?;
    let plan = plan_file_with(
        &graphs_dir().join(graph),
        &[("input", scan.to_str().expect("utf-8 path"))],
        o,
    )
    .map_err(|e| e.to_string())?;
    seamflow_core::run::execute(
        &plan,
        &seamflow_core::run::RunOptions {
            out_dir: Some(out.to_path_buf()),
            keep_outputs: false,
            graph_file: Some(graphs_dir().join(graph)),
        },
    )
    .map_err(|e| e.to_string())
}

/// Generate the joint case `cfg` (pipe on plate, plate joints, single views) and write it
/// under `root/name`: the case, its scan file and its truth files (a T has two seams).
pub fn write_joint_case(
    root: &Path,
    name: &str,
    cfg: &seamflow_plugins::synth::SynthConfig,
) -> (
    seamflow_plugins::synth::joints::JointCase,
    PathBuf,
    Vec<PathBuf>,
) {
    use seamflow_plugins::synth::joints::{generate, write_joint_case};
    let case = generate(cfg).unwrap_or_else(|e| panic!("{name}: {e}"));
    let files = write_joint_case(&root.join(name), &case).unwrap();
    let truths = case
        .meta
        .curves
        .iter()
        .map(|c| root.join(name).join(&c.file))
        .collect();
    (case, files[0].clone(), truths)
}

/// The truth curve nearest to `seam` (by mean 3-D error) and its evaluation.
pub fn nearest_truth(
    truths: &[PathBuf],
    seam: &Path,
) -> (usize, seamflow_plugins::eval::EvalReport) {
    use seamflow_plugins::eval::{EvalOptions, eval_files};
    truths
        .iter()
        .enumerate()
        .map(|(k, t)| (k, eval_files(t, seam, &EvalOptions::default()).unwrap()))
        .min_by(|a, b| a.1.mean_3d_mm.total_cmp(&b.1.mean_3d_mm))
        .unwrap()
}
