//! The run report (`report.json`): enough to reproduce and to compare runs.

use std::collections::BTreeMap;
use std::path::Path;

use serde::Serialize;

use super::{RunError, RunOptions};
use crate::graph::Plan;
use crate::graph::plan::PlanNode;
use crate::stage::{Outputs, StageLog};
use crate::value::Metrics;

/// Size of one output value.
#[derive(Debug, Clone, Serialize)]
pub struct OutputSize {
    #[serde(rename = "type")]
    pub ty: String,
    pub size: usize,
    pub unit: String,
}

/// One node's part of the report.
#[derive(Debug, Clone, Serialize)]
pub struct NodeReport {
    pub id: String,
    pub stage: String,
    pub wall_s: f64,
    pub outputs: BTreeMap<String, OutputSize>,
    pub warnings: Vec<String>,
    pub metrics: Metrics,
    /// The stage's decisions in words ([`StageLog::facts`]); absent when it made none.
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub facts: BTreeMap<String, String>,
    pub counts: BTreeMap<String, u64>,
    pub files: Vec<String>,
}

impl NodeReport {
    pub(crate) fn new(
        node: &PlanNode,
        stage: &str,
        wall_s: f64,
        out: Option<&Outputs>,
        log: &StageLog,
    ) -> Self {
        let outputs = out
            .map(|o| {
                o.ports
                    .iter()
                    .map(|(k, v)| {
                        (
                            k.clone(),
                            OutputSize {
                                ty: v.port_type().to_string(),
                                size: v.size(),
                                unit: v.size_unit().to_string(),
                            },
                        )
                    })
                    .collect()
            })
            .unwrap_or_default();
        Self {
            id: node.id.clone(),
            stage: stage.to_string(),
            wall_s,
            outputs,
            warnings: log.warnings.clone(),
            metrics: log.metrics.clone(),
            facts: log.facts.clone(),
            counts: log.counts.clone(),
            files: log.files.iter().map(|p| p.display().to_string()).collect(),
        }
    }
}

/// The whole report.
#[derive(Debug, Clone, Serialize)]
pub struct RunReport {
    pub seamflow_version: String,
    pub graph: String,
    pub graph_file: Option<String>,
    pub status: String,
    pub error: Option<String>,
    /// The node that failed (`None` on success or when writing the outputs failed).
    pub failed_node: Option<String>,
    /// The failed node's input cloud, written beside the report ([`super::FAILED_INPUT`]).
    pub failed_input: Option<String>,
    pub wall_s: f64,
    pub vars: BTreeMap<String, String>,
    /// Nodes in run order.
    pub nodes: Vec<NodeReport>,
    /// The effective graph (variants, overrides and defaults applied) as RON: running it
    /// again reproduces this run.
    pub effective_graph: String,
}

impl RunReport {
    pub(crate) fn new(plan: &Plan, opts: &RunOptions, nodes: Vec<NodeReport>, wall_s: f64) -> Self {
        Self {
            seamflow_version: env!("CARGO_PKG_VERSION").to_string(),
            graph: plan.name.clone(),
            graph_file: opts.graph_file.as_ref().map(|p| p.display().to_string()),
            status: "ok".into(),
            error: None,
            failed_node: None,
            failed_input: None,
            wall_s,
            vars: plan.effective.vars.clone(),
            nodes,
            effective_graph: plan.effective.to_ron(),
        }
    }

    pub(crate) fn fail(&mut self, e: &RunError) {
        self.status = "failed".into();
        self.error = Some(e.to_string());
        self.failed_node = match e {
            RunError::Stage { node, .. }
            | RunError::Panic { node, .. }
            | RunError::BadOutput { node, .. } => Some(node.clone()),
            RunError::Output { .. } | RunError::Locked(_) => None,
        };
    }

    /// The node report for `id`.
    pub fn node(&self, id: &str) -> Option<&NodeReport> {
        self.nodes.iter().find(|n| n.id == id)
    }

    /// Every metric of every node, as `node.metric` → value.
    pub fn all_metrics(&self) -> BTreeMap<String, f64> {
        self.nodes
            .iter()
            .flat_map(|n| {
                n.metrics
                    .values
                    .iter()
                    .map(move |(k, m)| (format!("{}.{k}", n.id), m.value))
            })
            .collect()
    }

    /// Write as pretty JSON, atomically (temp file, then rename).
    pub fn write(&self, path: &Path) -> std::io::Result<()> {
        let text = serde_json::to_string_pretty(self).map_err(std::io::Error::other)?;
        crate::fsutil::write_atomic(path, text.as_bytes())
    }
}
