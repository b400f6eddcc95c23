//! The one executor. `seamflow run` on one graph and a batch's merged plan of several variants
//! go through [`run_merged`]; a lone plan is a merged plan of one ([`MergedPlan::single`]).
//!
//! One code path per node: gather its inputs (dropping a value once its last consumer has
//! read it), run the stage in a `tracing` span, time it, catch a panic, check the outputs
//! against the declared ports ([`output_problem`]). A failure fails every plan that contains
//! the node and nothing else: the other plans run on. At the end the files, all-or-nothing
//! per plan: a shared node writes its files once and they are copied into the folders of the
//! other plans that contain it; files appear only for plans that succeed. Every plan with a
//! folder gets a `report.json`.
//!
//! The two callers differ only in [`Mode`]: a lone run runs independent branches at once; a
//! batch runs one node at a time (it runs several cases at once instead), so every stage time
//! is measured alone and the per-stage comparison between plans is fair.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::{FAILED_INPUT, NodeReport, RunError, RunOptions, RunReport};
use crate::batch::merge::{MergedNode, MergedPlan};
use crate::cloud::PointCloud;
use crate::graph::plan::PlanNode;
use crate::stage::{Inputs, Outputs, StageContext, StageError};
use crate::value::Value;

/// How the two kinds of run differ.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Mode {
    /// `seamflow run`: independent branches at once on the rayon pool; a failed run leaves
    /// [`FAILED_INPUT`]; the report's `wall_s` is the elapsed time; node values are handed
    /// back (every one with `keep_outputs`, otherwise those nobody consumed).
    Lone { keep_outputs: bool },
    /// A batch case: one node at a time in the merged order; each report's `wall_s` is the sum
    /// of its plan's stage times (what the plan costs on its own); only probes are handed back.
    Batch,
}

/// What to run with: per-plan folders, graph files and probes, and the [`Mode`].
#[derive(Debug, Clone)]
pub(crate) struct EngineOptions {
    /// Where each plan's relative output paths go and its `report.json` is written.
    pub out_dirs: Vec<Option<PathBuf>>,
    /// Each plan's graph file, recorded in its report.
    pub graph_files: Vec<Option<PathBuf>>,
    /// A value to hand back per plan: output `port` of the plan's node at index `node`.
    pub probes: Vec<Option<(usize, String)>>,
    pub mode: Mode,
}

/// One node's time in one plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NodeTiming {
    pub id: String,
    pub stage: String,
    pub wall_s: f64,
    /// Run once for this plan and at least one other.
    pub shared: bool,
}

/// The outcome for one plan.
#[derive(Debug)]
pub(crate) struct PlanOutcome {
    /// The plan's failing node (its index in the plan) and why.
    pub error: Option<(usize, RunError)>,
    pub report: RunReport,
    /// The nodes that ran for this plan, in the merged order (up to the failing one).
    pub timings: Vec<NodeTiming>,
    /// Node values by plan node index ([`Mode::Lone`] only).
    pub outputs: Vec<Option<Outputs>>,
    pub probe: Option<Value>,
}

/// The outcome of a merged run.
#[derive(Debug)]
pub(crate) struct EngineRun {
    pub plans: Vec<PlanOutcome>,
    /// Merged nodes that ran.
    pub node_runs: usize,
    /// Node runs the plans would have made one by one (each up to where it failed).
    pub separate_runs: usize,
    /// Stage time sharing saved: every shared run's time × (plans it served − 1).
    pub saved_s: f64,
    /// Stage time spent.
    pub stage_time_s: f64,
}

/// One merged node's value and its counters.
struct Slot {
    outputs: Mutex<Option<Outputs>>,
    /// Distinct upstream nodes not finished yet ([`Mode::Lone`]'s scheduling).
    pending_inputs: AtomicUsize,
    /// Consumers that have not read the value yet.
    pending_consumers: AtomicUsize,
}

/// One plan's progress.
#[derive(Default)]
struct PlanState {
    failed: AtomicBool,
    error: Mutex<Option<(usize, RunError)>>,
    /// The first cloud input of the node in `error` ([`Mode::Lone`]).
    failed_input: Mutex<Option<Arc<PointCloud>>>,
    /// (merged node, its report, its timing) for every node that ran for this plan.
    nodes: Mutex<Vec<(usize, NodeReport, NodeTiming)>>,
    probe: Mutex<Option<Value>>,
}

#[derive(Default)]
struct Totals {
    node_runs: usize,
    separate_runs: usize,
    saved_s: f64,
    spent_s: f64,
}

struct Engine<'a> {
    m: &'a MergedPlan<'a>,
    opts: &'a EngineOptions,
    consumers: Vec<Vec<usize>>,
    slots: Vec<Slot>,
    plans: Vec<PlanState>,
    /// (merged node, owner plan, context) of nodes that staged files.
    staged: Mutex<Vec<(usize, usize, StageContext)>>,
    totals: Mutex<Totals>,
}

/// Lock `m`, recovering the data of a poisoned lock (a stage's panic is caught and reported;
/// the data under the lock is still whole).
fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// Run `m` (see the module doc).
pub(crate) fn run_merged(m: &MergedPlan, opts: &EngineOptions) -> EngineRun {
    let started = Instant::now();
    let consumers = m.consumers();
    let slots = m
        .nodes
        .iter()
        .enumerate()
        .map(|(k, n)| Slot {
            outputs: Mutex::new(None),
            pending_inputs: AtomicUsize::new(sources(n).len()),
            pending_consumers: AtomicUsize::new(consumers[k].len()),
        })
        .collect();
    let engine = Engine {
        m,
        opts,
        consumers,
        slots,
        plans: (0..m.plans.len()).map(|_| PlanState::default()).collect(),
        staged: Mutex::new(Vec::new()),
        totals: Mutex::new(Totals::default()),
    };
    match opts.mode {
        Mode::Lone { .. } => rayon::in_place_scope(|scope| {
            for (k, n) in m.nodes.iter().enumerate() {
                if sources(n).is_empty() {
                    let engine = &engine;
                    scope.spawn(move |s| engine.run_spawning(s, k));
                }
            }
        }),
        Mode::Batch => (0..m.nodes.len()).for_each(|k| {
            engine.step(k);
        }),
    }
    engine.finish(started)
}

/// The distinct merged nodes `n` reads from.
fn sources(n: &MergedNode) -> Vec<usize> {
    let mut s: Vec<usize> = n.inputs.values().flatten().map(|e| e.src).collect();
    s.sort_unstable();
    s.dedup();
    s
}

impl<'a> Engine<'a> {
    fn out_dir(&self, p: usize) -> Option<PathBuf> {
        self.opts.out_dirs.get(p).cloned().flatten()
    }

    fn keep_all(&self) -> bool {
        matches!(self.opts.mode, Mode::Lone { keep_outputs: true })
    }

    /// [`Self::step`], then start every consumer whose inputs are all there.
    fn run_spawning<'s>(&'s self, scope: &rayon::Scope<'s>, k: usize) {
        if self.step(k) {
            for &c in &self.consumers[k] {
                if self.slots[c].pending_inputs.fetch_sub(1, Ordering::SeqCst) == 1 {
                    scope.spawn(move |s| self.run_spawning(s, c));
                }
            }
        }
    }

    /// Run merged node `k` for the plans containing it that have not failed; whether it
    /// produced its outputs.
    fn step(&self, k: usize) -> bool {
        let mn = &self.m.nodes[k];
        let live: Vec<(usize, usize)> = mn
            .users
            .iter()
            .copied()
            .filter(|&(p, _)| !self.plans[p].failed.load(Ordering::SeqCst))
            .collect();
        let Some(&(owner, owner_node)) = live.first() else {
            // every plan with this node has failed
            self.release_inputs(mn);
            return false;
        };
        let node = &self.m.plans[mn.plan].nodes[mn.node];
        let owner_id = &self.m.plans[owner].nodes[owner_node].id;
        let stage_name = node.stage.stage_name().to_string();
        let inputs = self.gather(mn);
        let span = tracing::info_span!("stage", node = %owner_id, stage = %stage_name);
        let _guard = span.enter();
        let mut ctx = StageContext::new(owner_id, self.out_dir(owner));
        let t0 = Instant::now();
        let result = catch_unwind(AssertUnwindSafe(|| node.stage.run(&inputs, &mut ctx)));
        let wall = t0.elapsed().as_secs_f64();
        let outcome: Result<Outputs, Why> = match result {
            Ok(Ok(out)) => match output_problem(node, &out) {
                Some((port, why)) => Err(Why::BadOutput(port.to_string(), why)),
                None => Ok(out),
            },
            Ok(Err(e)) => Err(Why::Stage(e)),
            Err(panic) => Err(Why::Panic(panic_message(&*panic))),
        };
        let kept = match (&outcome, self.opts.mode) {
            (Err(_), Mode::Lone { .. }) => first_cloud(node, &inputs),
            _ => None,
        };
        drop(inputs);
        tracing::info!(
            seconds = wall,
            "{owner_id} ({stage_name}) finished in {wall:.3} s"
        );
        {
            let mut t = lock(&self.totals);
            t.node_runs += 1;
            t.separate_runs += live.len();
            t.spent_s += wall;
            t.saved_s += wall * (live.len() - 1) as f64;
        }
        for &(p, i) in &live {
            self.record(
                p,
                i,
                k,
                owner,
                &stage_name,
                wall,
                live.len() > 1,
                &outcome,
                &ctx,
            );
        }
        if !ctx.staged.is_empty() {
            lock(&self.staged).push((k, owner, ctx));
        }
        match outcome {
            Ok(out) => {
                if !self.consumers[k].is_empty() || matches!(self.opts.mode, Mode::Lone { .. }) {
                    *lock(&self.slots[k].outputs) = Some(out);
                }
                true
            }
            Err(why) => {
                // the other plans get a copy that reads the same; the owner's error moves
                for &(p, i) in &live[1..] {
                    self.fail(p, i, &stage_name, why.copy(), kept.clone());
                }
                self.fail(owner, owner_node, &stage_name, why, kept);
                if let Some((_, e)) = lock(&self.plans[owner].error).as_ref() {
                    // a lone run's failure is the run's error; a batch reports its failed
                    // cases itself, in its summary
                    match self.opts.mode {
                        Mode::Lone { .. } => tracing::error!("{e}"),
                        Mode::Batch => tracing::warn!(
                            "node `{owner_id}` ({stage_name}) failed: {}",
                            e.reason()
                        ),
                    }
                }
                false
            }
        }
    }

    /// Plan `p` failed at its node `i` (the first failure is the one kept).
    fn fail(&self, p: usize, i: usize, stage: &str, why: Why, input: Option<Arc<PointCloud>>) {
        let state = &self.plans[p];
        state.failed.store(true, Ordering::SeqCst);
        let mut slot = lock(&state.error);
        if slot.is_none() {
            *slot = Some((i, why.at(&self.m.plans[p].nodes[i], stage)));
            *lock(&state.failed_input) = input;
        }
    }

    /// Node `k`'s report and timing for plan `p` (its node `i`), and its probe.
    #[allow(clippy::too_many_arguments)]
    fn record(
        &self,
        p: usize,
        i: usize,
        k: usize,
        owner: usize,
        stage_name: &str,
        wall: f64,
        shared: bool,
        outcome: &Result<Outputs, Why>,
        ctx: &StageContext,
    ) {
        let node = &self.m.plans[p].nodes[i];
        let out = outcome.as_ref().ok();
        let mut r = NodeReport::new(node, stage_name, wall, out, ctx.log());
        if p != owner {
            let (from, to) = (self.out_dir(owner), self.out_dir(p));
            for f in &mut r.files {
                *f = remap(Path::new(f), from.as_deref(), to.as_deref())
                    .display()
                    .to_string();
            }
        }
        let timing = NodeTiming {
            id: node.id.clone(),
            stage: stage_name.to_string(),
            wall_s: wall,
            shared,
        };
        let state = &self.plans[p];
        lock(&state.nodes).push((k, r, timing));
        if let (Some(out), Some(Some((pi, port)))) = (out, self.opts.probes.get(p))
            && *pi == i
        {
            *lock(&state.probe) = out.get(port).cloned();
        }
    }

    /// Node `mn`'s inputs; upstream values nobody else will read are dropped.
    fn gather(&self, mn: &MergedNode) -> Inputs {
        let mut inputs = Inputs::new();
        for (port, edges) in &mn.inputs {
            for e in edges {
                if let Some(v) = lock(&self.slots[e.src].outputs)
                    .as_ref()
                    .and_then(|o| o.get(&e.port))
                {
                    inputs.push(port, v.clone());
                }
            }
        }
        self.release_inputs(mn);
        inputs
    }

    /// Count one read of each of `mn`'s inputs; drop values nobody else will read.
    fn release_inputs(&self, mn: &MergedNode) {
        if self.keep_all() {
            return;
        }
        for s in sources(mn) {
            if self.slots[s]
                .pending_consumers
                .fetch_sub(1, Ordering::SeqCst)
                == 1
            {
                lock(&self.slots[s].outputs).take();
            }
        }
    }

    /// Commit the files, write the reports, hand back the outcomes.
    fn finish(self, started: Instant) -> EngineRun {
        let m = self.m;
        let mut staged = self.staged.into_inner().unwrap_or_else(|p| p.into_inner());
        staged.sort_by_key(|(k, _, _)| *k);
        let mut errors: Vec<Option<(usize, RunError)>> =
            self.plans.iter().map(|s| lock(&s.error).take()).collect();
        {
            // An interrupt (SIGINT/SIGTERM) waits for this: every output lands, or none.
            let _commit = crate::fsutil::commit_lock();
            commit_files(m, &mut staged, &mut errors, &|p| {
                self.opts.out_dirs.get(p).cloned().flatten()
            });
        }
        let values: Vec<Option<Outputs>> = self
            .slots
            .into_iter()
            .map(|s| s.outputs.into_inner().ok().flatten())
            .collect();
        let t = self.totals.into_inner().unwrap_or_else(|p| p.into_inner());
        let elapsed = started.elapsed().as_secs_f64();
        let plans = self
            .plans
            .into_iter()
            .zip(errors)
            .enumerate()
            .map(|(p, (state, error))| {
                let plan = m.plans[p];
                let mut nodes = state.nodes.into_inner().unwrap_or_else(|e| e.into_inner());
                nodes.sort_by_key(|(k, _, _)| *k);
                let (mut reports, timings): (Vec<NodeReport>, Vec<NodeTiming>) =
                    nodes.into_iter().map(|(_, r, t)| (r, t)).unzip();
                let stage_time_s: f64 = timings.iter().map(|t| t.wall_s).sum();
                let run_opts = RunOptions {
                    out_dir: self.opts.out_dirs.get(p).cloned().flatten(),
                    keep_outputs: false,
                    graph_file: self.opts.graph_files.get(p).cloned().flatten(),
                };
                if error.is_some() {
                    for r in &mut reports {
                        r.files.clear();
                    }
                }
                let wall = match self.opts.mode {
                    Mode::Lone { .. } => elapsed,
                    Mode::Batch => stage_time_s,
                };
                let mut report = RunReport::new(plan, &run_opts, reports, wall);
                if let Some((_, e)) = &error {
                    report.fail(e);
                }
                if let Some(d) = &run_opts.out_dir {
                    if error.is_some()
                        && let Some(cloud) = state.failed_input.into_inner().ok().flatten()
                    {
                        let path = d.join(FAILED_INPUT);
                        match crate::io::write_cloud(&path, &cloud, crate::io::WriteFormat::Ply) {
                            Ok(()) => report.failed_input = Some(FAILED_INPUT.into()),
                            Err(e) => tracing::error!("cannot write {}: {e}", path.display()),
                        }
                    }
                    let write = std::fs::create_dir_all(d)
                        .and_then(|()| report.write(&d.join("report.json")));
                    if let Err(e) = write {
                        tracing::error!("cannot write {}: {e}", d.join("report.json").display());
                    }
                }
                let outputs = match self.opts.mode {
                    Mode::Lone { .. } => m.map[p]
                        .iter()
                        .map(|k| k.and_then(|k| values[k].clone()))
                        .collect(),
                    Mode::Batch => Vec::new(),
                };
                PlanOutcome {
                    error,
                    report,
                    timings,
                    outputs,
                    probe: state.probe.into_inner().ok().flatten(),
                }
            })
            .collect();
        EngineRun {
            plans,
            node_runs: t.node_runs,
            separate_runs: t.separate_runs,
            saved_s: t.saved_s,
            stage_time_s: t.spent_s,
        }
    }
}

/// Why a node failed, before it is told per plan (each plan names the node by its own id).
enum Why {
    Stage(StageError),
    Panic(String),
    BadOutput(String, String),
}

impl Why {
    /// The same failure for another plan: it reads the same (a [`crate::cloud::CloudError`]
    /// becomes its message).
    fn copy(&self) -> Why {
        match self {
            Why::Stage(e) => Why::Stage(match e {
                StageError::Input { port, msg } => StageError::Input {
                    port: port.clone(),
                    msg: msg.clone(),
                },
                StageError::File { path, msg } => StageError::File {
                    path: path.clone(),
                    msg: msg.clone(),
                },
                other => StageError::Failed(other.to_string()),
            }),
            Why::Panic(m) => Why::Panic(m.clone()),
            Why::BadOutput(p, w) => Why::BadOutput(p.clone(), w.clone()),
        }
    }

    /// The error naming `node`.
    fn at(self, node: &PlanNode, stage: &str) -> RunError {
        let (node, stage) = (node.id.clone(), stage.to_string());
        match self {
            Why::Stage(source) => RunError::Stage {
                node,
                stage,
                source,
            },
            Why::Panic(msg) => RunError::Panic { node, stage, msg },
            Why::BadOutput(port, why) => RunError::BadOutput {
                node,
                stage,
                port,
                why,
            },
        }
    }
}

/// `path` under `from` moved under `to` (unchanged if it is not under `from`: an absolute
/// output path is the same file for every plan).
fn remap(path: &Path, from: Option<&Path>, to: Option<&Path>) -> PathBuf {
    match (from, to) {
        (Some(f), Some(t)) => match path.strip_prefix(f) {
            Ok(rel) => t.join(rel),
            Err(_) => path.to_path_buf(),
        },
        _ => path.to_path_buf(),
    }
}

/// All-or-nothing files per plan: copy every shared node's staged files for the other plans
/// that succeeded (a failed copy fails that plan), then move into place the files of plans
/// that succeeded and delete the rest.
fn commit_files(
    m: &MergedPlan,
    staged: &mut [(usize, usize, StageContext)],
    errors: &mut [Option<(usize, RunError)>],
    out_dir: &dyn Fn(usize) -> Option<PathBuf>,
) {
    let cannot_write = |path: &Path, e: std::io::Error| RunError::Output {
        path: path.to_path_buf(),
        msg: e.to_string(),
    };
    // (plan, its node, temporary, target)
    let mut moves: Vec<(usize, usize, PathBuf, PathBuf)> = Vec::new();
    for (k, owner, ctx) in staged.iter_mut() {
        let mn = &m.nodes[*k];
        let owner_node = mn
            .users
            .iter()
            .find(|(p, _)| p == owner)
            .map_or(mn.node, |u| u.1);
        for (tmp, target) in ctx.staged.drain(..) {
            for &(p, i) in &mn.users {
                if p == *owner || errors[p].is_some() || !tmp.exists() {
                    continue;
                }
                let t = remap(&target, out_dir(*owner).as_deref(), out_dir(p).as_deref());
                if t == target {
                    continue;
                }
                let copy = crate::fsutil::temp_beside(&t);
                let done = t
                    .parent()
                    .map_or(Ok(()), std::fs::create_dir_all)
                    .and_then(|()| std::fs::copy(&tmp, &copy).map(|_| ()));
                match done {
                    Ok(()) => moves.push((p, i, copy, t)),
                    Err(e) => {
                        let _ = std::fs::remove_file(&copy);
                        crate::fsutil::forget(&copy);
                        errors[p] = Some((i, cannot_write(&t, e)));
                    }
                }
            }
            moves.push((*owner, owner_node, tmp, target));
        }
    }
    for (p, i, tmp, target) in moves {
        if errors[p].is_some() || !tmp.exists() {
            let _ = std::fs::remove_file(&tmp);
            crate::fsutil::forget(&tmp);
            continue;
        }
        if let Err(e) = crate::fsutil::rename_durable(&tmp, &target) {
            let _ = std::fs::remove_file(&tmp);
            crate::fsutil::forget(&tmp);
            errors[p] = Some((i, cannot_write(&target, e)));
        }
    }
}

/// The first cloud among `node`'s inputs (ports in name order).
fn first_cloud(node: &PlanNode, inputs: &Inputs) -> Option<Arc<PointCloud>> {
    node.inputs.keys().find_map(|port| {
        inputs.all(port).iter().find_map(|v| match v {
            Value::Cloud(c) => Some(c.clone()),
            _ => None,
        })
    })
}

/// The first output of `node` that is missing (when not optional), of another type than
/// declared, or broken inside ([`crate::Value::check`]: attributes as long as the points), with
/// what is wrong: a bug in the stage, never the user's.
pub(crate) fn output_problem<'a>(node: &'a PlanNode, out: &Outputs) -> Option<(&'a str, String)> {
    node.outputs.iter().find_map(|spec| {
        let why = match out.get(&spec.name) {
            None if spec.optional => return None,
            None => "was not produced".to_string(),
            Some(v) if v.port_type() != spec.ty => {
                format!("is a {}, not the declared {}", v.port_type(), spec.ty)
            }
            Some(v) => v.check().err()?,
        };
        Some((spec.name.as_str(), why))
    })
}

/// The text of a caught panic (`panic!` payloads are `&str` or `String`).
pub(crate) fn panic_message(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic without a message".into())
}
