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
    seamflow_plugins::link();
    let mut g = LoadedGraph::load(path)?;
    let mut o = Overrides::default();
    for (k, v) in vars {
        o.vars.insert(k.to_string(), v.to_string());
    }
    g.apply(&o)?;
    Plan::build(&g, &Registry::builtin())
}
