//! The one trait every stage implements, and what a stage sees while it runs.
//!
//! A stage declares typed ports ([`PortSpec`]) and parameters ([`ParamSpec`]) up front, so the
//! planner can check every edge before anything runs (GStreamer's pad templates, in spirit).
//! Built-in stages are registered once, in [`crate::registry`]: the [`crate::stage_params!`]
//! macro writes the parameter struct and the entry that both describes the stage and makes it
//! from its parameters.

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use nalgebra::Isometry3;
use serde::Serialize;

use crate::cloud::{CloudError, PointCloud};
use crate::curve::BSpline;
use crate::value::{CustomValue, Metrics, Polyline, PortType, Surfaces, Trajectory, Value};

/// A named, typed input or output of a stage.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PortSpec {
    pub name: String,
    pub ty: PortType,
    /// Accepts any number of edges (fan-in), e.g. `Merge.clouds`.
    pub many: bool,
    /// May be left unconnected.
    pub optional: bool,
    pub doc: String,
}

impl PortSpec {
    pub fn new(name: &str, ty: PortType, doc: &str) -> Self {
        Self {
            name: name.to_string(),
            ty,
            many: false,
            optional: false,
            doc: doc.to_string(),
        }
    }

    /// Shorthand for a cloud port.
    pub fn cloud(name: &str, doc: &str) -> Self {
        Self::new(name, PortType::Cloud, doc)
    }

    pub fn many(mut self) -> Self {
        self.many = true;
        self
    }

    pub fn optional(mut self) -> Self {
        self.optional = true;
        self
    }
}

/// A parameter of a stage, as documented to users.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ParamSpec {
    pub name: String,
    /// Rust type as written (`f64`, `usize`, `String`, `bool`, `Vec<f64>`, ...).
    pub ty: String,
    pub default: serde_json::Value,
    /// Unit of the value ("mm", "deg", ...); empty for dimensionless values.
    pub unit: String,
    /// The values allowed, where declared (checked before the stage's own `validate`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub range: Option<crate::params::Range>,
    pub doc: String,
}

/// Everything known about a stage without running it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StageInfo {
    pub name: String,
    pub doc: String,
    pub inputs: Vec<PortSpec>,
    pub outputs: Vec<PortSpec>,
    pub params: Vec<ParamSpec>,
    /// "built-in", or the path of the shared library that provided it.
    pub origin: String,
}

/// What went wrong inside a stage. The runner adds the node id.
#[derive(Debug, thiserror::Error)]
pub enum StageError {
    #[error("input `{port}`: {msg}")]
    Input { port: String, msg: String },
    #[error("{path}: {msg}")]
    File { path: PathBuf, msg: String },
    #[error(transparent)]
    Cloud(#[from] CloudError),
    /// The data cannot give what the stage promises (no seam, too few points, ...).
    #[error("{0}")]
    Failed(String),
}

impl StageError {
    pub fn failed(msg: impl Into<String>) -> Self {
        StageError::Failed(msg.into())
    }

    pub fn file(path: &Path, msg: impl fmt::Display) -> Self {
        StageError::File {
            path: path.to_path_buf(),
            msg: msg.to_string(),
        }
    }
}

/// The metadata half of a stage, implemented for every [`StageParams`] type by a blanket impl
/// (and by hand for stages from shared libraries).
pub trait StageMeta {
    /// The registered name, as written in graph files.
    fn stage_name(&self) -> &str;
    /// All parameters with their current values (defaults filled in), for the effective graph.
    fn params_json(&self) -> serde_json::Value;
}

/// A processing stage: typed ports in, typed ports out.
pub trait Stage: StageMeta + Send + Sync + fmt::Debug {
    fn inputs(&self) -> Vec<PortSpec>;
    fn outputs(&self) -> Vec<PortSpec>;
    /// Check parameter ranges before the run (leaf > 0, k > 0, ...). Message names the
    /// parameter.
    fn validate(&self) -> Result<(), String> {
        Ok(())
    }
    fn run(&self, inputs: &Inputs, ctx: &mut StageContext) -> Result<Outputs, StageError>;
}

/// Compile-time description of a built-in stage's parameters; written by
/// [`crate::stage_params!`].
pub trait StageParams: Serialize + Default + 'static {
    const NAME: &'static str;
    fn doc() -> String;
    fn param_specs() -> Vec<ParamSpec>;
    /// The ranges declared next to the parameters; the message names the parameter, its unit,
    /// the bound and the value.
    fn check_ranges(&self) -> Result<(), String>;
}

impl<T: StageParams> StageMeta for T {
    fn stage_name(&self) -> &str {
        T::NAME
    }
    fn params_json(&self) -> serde_json::Value {
        serde_json::to_value(self).unwrap_or(serde_json::Value::Null)
    }
}

/// The values arriving at a stage's input ports (a `many` port may hold several).
#[derive(Debug, Clone, Default)]
pub struct Inputs {
    ports: BTreeMap<String, Vec<Value>>,
}

macro_rules! typed_getters {
    ($( $get:ident, $opt:ident, $variant:ident, $t:ty );* $(;)?) => {
        $(
            #[doc = concat!("The `", stringify!($variant), "` on `port`, or an error naming the port.")]
            pub fn $get(&self, port: &str) -> Result<&$t, StageError> {
                match self.get(port)? {
                    Value::$variant(v) => Ok(v),
                    other => Err(self.wrong(port, PortType::$variant, other)),
                }
            }
            #[doc = concat!("The `", stringify!($variant), "` on an optional `port`, if connected.")]
            pub fn $opt(&self, port: &str) -> Result<Option<&$t>, StageError> {
                if self.all(port).is_empty() { return Ok(None); }
                self.$get(port).map(Some)
            }
        )*
    };
}

impl Inputs {
    pub fn new() -> Self {
        Self::default()
    }

    /// Add a value to `port` (builder style, for tests and callers of [`Stage::run`]).
    pub fn with(mut self, port: &str, value: Value) -> Self {
        self.push(port, value);
        self
    }

    pub fn push(&mut self, port: &str, value: Value) {
        self.ports.entry(port.to_string()).or_default().push(value);
    }

    /// Every value on `port` (empty when unconnected).
    pub fn all(&self, port: &str) -> &[Value] {
        self.ports.get(port).map(|v| &v[..]).unwrap_or(&[])
    }

    /// The single value on `port`.
    pub fn get(&self, port: &str) -> Result<&Value, StageError> {
        self.all(port).first().ok_or_else(|| StageError::Input {
            port: port.to_string(),
            msg: "not connected".into(),
        })
    }

    /// Every cloud on a `many` port.
    pub fn clouds(&self, port: &str) -> Result<Vec<&Arc<PointCloud>>, StageError> {
        self.all(port)
            .iter()
            .map(|v| match v {
                Value::Cloud(c) => Ok(c),
                other => Err(self.wrong(port, PortType::Cloud, other)),
            })
            .collect()
    }

    /// The cloud on `port`, refusing an empty one: every cloud stage needs points.
    pub fn nonempty_cloud(&self, port: &str) -> Result<&Arc<PointCloud>, StageError> {
        let c = self.cloud(port)?;
        if c.is_empty() {
            return Err(StageError::Input {
                port: port.to_string(),
                msg: "the cloud is empty (an upstream stage removed every point?)".into(),
            });
        }
        Ok(c)
    }

    typed_getters! {
        cloud, cloud_opt, Cloud, Arc<PointCloud>;
        indices, indices_opt, Indices, Arc<Vec<u32>>;
        polyline, polyline_opt, Polyline, Arc<Polyline>;
        curve, curve_opt, Curve, Arc<BSpline>;
        trajectory, trajectory_opt, Trajectory, Arc<Trajectory>;
        transform, transform_opt, Transform, Isometry3<f64>;
        surfaces, surfaces_opt, Surfaces, Arc<Surfaces>;
        metrics, metrics_opt, Metrics, Arc<Metrics>;
    }

    /// The plugin-defined value of type `name` on `port`, as its concrete type `T`.
    pub fn custom<T: CustomValue>(&self, port: &str, name: &'static str) -> Result<&T, StageError> {
        let v = self.get(port)?;
        let wrong = || self.wrong(port, PortType::Custom(name), v);
        match v {
            Value::Custom(c) if c.type_name() == name => {
                c.as_any().downcast_ref::<T>().ok_or_else(wrong)
            }
            _ => Err(wrong()),
        }
    }

    fn wrong(&self, port: &str, want: PortType, got: &Value) -> StageError {
        StageError::Input {
            port: port.to_string(),
            msg: format!("expected {want}, got {}", got.port_type()),
        }
    }
}

/// The values a stage produced, by output port name.
#[derive(Debug, Clone, Default)]
pub struct Outputs {
    pub ports: BTreeMap<String, Value>,
}

impl Outputs {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn with(mut self, port: &str, value: Value) -> Self {
        self.ports.insert(port.to_string(), value);
        self
    }

    /// A single `cloud` output (the common case for filters).
    pub fn cloud(cloud: PointCloud) -> Self {
        Self::new().with("cloud", Value::Cloud(Arc::new(cloud)))
    }

    pub fn get(&self, port: &str) -> Option<&Value> {
        self.ports.get(port)
    }
}

/// What a stage logged while running: warnings, metrics, facts, counters, files.
#[derive(Debug, Clone, Default, Serialize)]
pub struct StageLog {
    pub warnings: Vec<String>,
    pub metrics: Metrics,
    /// What the stage decided, in words (`joint` = `pipe_on_plate`): for a user to read, in
    /// report.json and on the terminal, where a number would hide the choice.
    pub facts: BTreeMap<String, String>,
    pub counts: BTreeMap<String, u64>,
    /// Final paths of the files this stage wrote (they appear only when the run succeeds).
    pub files: Vec<PathBuf>,
}

/// A stage's view of the run: where to write files, where to log.
#[derive(Debug)]
pub struct StageContext {
    node: String,
    out_dir: Option<PathBuf>,
    pub(crate) log: StageLog,
    pub(crate) staged: Vec<(PathBuf, PathBuf)>,
}

impl StageContext {
    /// A context for node `node`, writing relative output paths into `out_dir`.
    pub fn new(node: &str, out_dir: Option<PathBuf>) -> Self {
        Self {
            node: node.to_string(),
            out_dir,
            log: StageLog::default(),
            staged: Vec::new(),
        }
    }

    pub fn node(&self) -> &str {
        &self.node
    }

    pub fn out_dir(&self) -> Option<&Path> {
        self.out_dir.as_deref()
    }

    pub fn warn(&mut self, msg: impl Into<String>) {
        let msg = msg.into();
        tracing::warn!(node = %self.node, "{msg}");
        self.log.warnings.push(msg);
    }

    pub fn metric(&mut self, name: &str, value: f64, unit: &str) {
        self.log.metrics.insert(name, value, unit);
    }

    /// Record a decision in words ([`StageLog::facts`]), logged at info level as well.
    pub fn fact(&mut self, name: &str, value: impl Into<String>) {
        let value = value.into();
        tracing::info!(node = %self.node, "{name} = {value}");
        self.log.facts.insert(name.to_string(), value);
    }

    pub fn count(&mut self, name: &str, n: u64) {
        *self.log.counts.entry(name.to_string()).or_default() += n;
    }

    pub fn log(&self) -> &StageLog {
        &self.log
    }

    /// Where to write the output file `path` (relative paths resolve in the output folder).
    ///
    /// The returned path is a temporary beside the final one; the runner renames it into place
    /// only when the whole run succeeds, and deletes it otherwise, so a failed run never leaves
    /// a half-written output behind.
    pub fn output_path(&mut self, path: &str) -> Result<PathBuf, StageError> {
        let p = Path::new(path);
        let target = if p.is_absolute() {
            p.to_path_buf()
        } else {
            match &self.out_dir {
                Some(d) => d.join(p),
                None => {
                    return Err(StageError::failed(format!(
                        "cannot write `{path}`: the run has no output folder (pass --out DIR)"
                    )));
                }
            }
        };
        if let Some(parent) = target.parent() {
            std::fs::create_dir_all(parent).map_err(|e| StageError::file(parent, e))?;
        }
        let tmp = crate::fsutil::temp_beside(&target);
        self.staged.push((tmp.clone(), target.clone()));
        self.log.files.push(target);
        Ok(tmp)
    }

    /// Move staged files into place (called by the runner on success; by tests directly).
    pub fn commit_files(&mut self) -> Result<(), StageError> {
        for (tmp, target) in self.staged.drain(..) {
            if tmp.exists() {
                crate::fsutil::rename_durable(&tmp, &target)
                    .map_err(|e| StageError::file(&target, e))?;
            } else {
                crate::fsutil::forget(&tmp);
            }
        }
        Ok(())
    }

    /// Delete staged files (called by the runner on failure).
    pub fn discard_files(&mut self) {
        for (tmp, _) in self.staged.drain(..) {
            let _ = std::fs::remove_file(&tmp);
            crate::fsutil::forget(&tmp);
        }
        self.log.files.clear();
    }
}
