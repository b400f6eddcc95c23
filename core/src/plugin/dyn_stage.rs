//! A plugin's stage kinds as registry factories, and their instances ([`DynStage`]).

use std::ffi::{CString, c_void};
use std::fmt;
use std::ptr;
use std::sync::{Arc, Mutex, PoisonError};

use serde_json::{Map, Value as Json};

use seamflow_plugin_api as api;
use seamflow_plugin_api::value::Scratch;
use seamflow_plugin_api::wire::{ValueBuf, c_string};

use super::abi::{SF_OK, SfCreateFn, SfDestroyFn, SfInputs, SfPortValues, SfRunFn, SfValue};
use super::host::{MessageSlot, RunSink};
use super::loader::{LibHandle, check_param_type};
use super::marshal;
use crate::Value;
use crate::registry::StageFactory;
use crate::stage::{
    Inputs, Outputs, PortSpec, Stage, StageContext, StageError, StageInfo, StageMeta,
};

/// What every stage of one kind shares: its metadata and the plugin's functions.
pub(super) struct Shared {
    pub(super) info: StageInfo,
    /// The plugin's name, for messages.
    pub(super) plugin: String,
    pub(super) create: SfCreateFn,
    pub(super) destroy: Option<SfDestroyFn>,
    pub(super) run: SfRunFn,
    pub(super) thread_safe: bool,
    /// Keeps the library loaded (None for in-process declarations).
    pub(super) _lib: Option<Arc<LibHandle>>,
}

// SAFETY: `Shared` holds plain data and function pointers; the ABI requires `create` and
// `destroy` to be callable from any thread.
unsafe impl Send for Shared {}
unsafe impl Sync for Shared {}

pub(super) struct DynFactory {
    pub(super) shared: Arc<Shared>,
}

impl StageFactory for DynFactory {
    fn info(&self) -> &StageInfo {
        &self.shared.info
    }

    fn create(&self, params: &Map<String, Json>) -> Result<Box<dyn Stage>, String> {
        let sh = &self.shared;
        // The effective parameters: every declared one, defaults filled in, types checked.
        let mut eff = Map::new();
        for spec in &sh.info.params {
            let v = params.get(&spec.name).unwrap_or(&spec.default).clone();
            check_param_type(&spec.name, &spec.ty, &v)?;
            eff.insert(spec.name.clone(), v);
        }
        // serde_json escapes NUL inside strings, so the text has none.
        let json = CString::new(Json::Object(eff.clone()).to_string())
            .map_err(|e| format!("parameters: {e}"))?;
        let mut slot = MessageSlot::default();
        let err = slot.sf_error();
        let mut handle: *mut c_void = ptr::null_mut();
        // SAFETY: the ABI's create: a NUL-terminated JSON object, a place for the handle, and an
        // error sink that outlives the call.
        let status = unsafe { (sh.create)(json.as_ptr(), &mut handle, &err) };
        if status != SF_OK || slot.msg.is_some() {
            if let (SF_OK, Some(d)) = (status, sh.destroy) {
                // It made a handle but also reported an error: free it, report the error.
                // SAFETY: a handle from a successful create, destroyed once.
                unsafe { d(handle) };
            }
            return Err(slot.msg.unwrap_or_else(|| {
                format!(
                    "plugin `{}` refused the parameters (create returned {status} without a \
                     message)",
                    sh.plugin
                )
            }));
        }
        Ok(Box::new(DynStage {
            shared: sh.clone(),
            handle,
            params: eff,
            lock: (!sh.thread_safe).then(|| Mutex::new(())),
        }))
    }
}

/// A stage instance living in a plugin: the plugin's handle plus the host-side metadata.
///
/// Its ports are the plugin's declaration (see "Ports" in [`super::abi`]). A stage that does
/// not declare [`super::abi::SF_STAGE_THREAD_SAFE`] runs under a mutex.
pub struct DynStage {
    shared: Arc<Shared>,
    handle: *mut c_void,
    params: Map<String, Json>,
    lock: Option<Mutex<()>>,
}

// SAFETY: the ABI requires handles to be usable from any thread (not thread-affine), and `run`
// is called concurrently on one handle only when the plugin declared it thread-safe; otherwise
// `lock` serialises the calls.
unsafe impl Send for DynStage {}
unsafe impl Sync for DynStage {}

impl fmt::Debug for DynStage {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("DynStage")
            .field("stage", &self.shared.info.name)
            .field("plugin", &self.shared.plugin)
            .field("params", &self.params)
            .finish()
    }
}

impl Drop for DynStage {
    fn drop(&mut self) {
        if let Some(d) = self.shared.destroy {
            // SAFETY: the handle came from a successful create and is destroyed exactly once;
            // the library is still loaded (`shared` holds it).
            unsafe { d(self.handle) };
        }
    }
}

impl StageMeta for DynStage {
    fn stage_name(&self) -> &str {
        &self.shared.info.name
    }
    fn params_json(&self) -> Json {
        Json::Object(self.params.clone())
    }
}

impl Stage for DynStage {
    fn inputs(&self) -> Vec<PortSpec> {
        self.shared.info.inputs.clone()
    }

    fn outputs(&self) -> Vec<PortSpec> {
        self.shared.info.outputs.clone()
    }

    fn run(&self, inputs: &Inputs, ctx: &mut StageContext) -> Result<Outputs, StageError> {
        let specs = &self.shared.info.inputs;
        // Every declared input port, its values borrowed for the plugin.
        let mut values: Vec<Vec<api::Value<'_>>> = Vec::with_capacity(specs.len());
        for spec in specs {
            let all = inputs.all(&spec.name);
            let input = |msg: String| StageError::Input {
                port: spec.name.clone(),
                msg,
            };
            if all.is_empty() && !spec.optional {
                return Err(input("not connected".into()));
            }
            if all.len() > 1 && !spec.many {
                return Err(input(format!(
                    "{} values on a port that takes one",
                    all.len()
                )));
            }
            let mut port = Vec::with_capacity(all.len());
            for v in all {
                if v.port_type() != spec.ty {
                    return Err(input(format!(
                        "expected {}, got {}",
                        spec.ty,
                        v.port_type()
                    )));
                }
                if let Value::Cloud(c) = v
                    && c.is_empty()
                {
                    return Err(input(
                        "the cloud is empty (an upstream stage removed every point?)".into(),
                    ));
                }
                port.push(marshal::to_plugin(v).map_err(input)?);
            }
            values.push(port);
        }
        let mut scratch: Vec<Vec<Scratch>> = values
            .iter()
            .map(|p| p.iter().map(|_| Scratch::default()).collect())
            .collect();
        let bufs: Vec<Vec<ValueBuf<'_>>> = values
            .iter()
            .zip(scratch.iter_mut())
            .map(|(p, s)| {
                p.iter()
                    .zip(s.iter_mut())
                    .map(|(v, s)| v.encode(s))
                    .collect()
            })
            .collect();
        let raws: Vec<Vec<SfValue>> = bufs
            .iter()
            .map(|p| p.iter().map(ValueBuf::raw).collect())
            .collect();
        let names: Vec<CString> = specs.iter().map(|s| c_string(&s.name)).collect();
        let ports: Vec<SfPortValues> = names
            .iter()
            .zip(&raws)
            .map(|(n, r)| SfPortValues {
                port: n.as_ptr(),
                values: r.as_ptr(),
                count: r.len(),
            })
            .collect();
        let sf_inputs = SfInputs {
            ports: ports.as_ptr(),
            port_count: ports.len(),
        };

        let mut sink = RunSink::new(inputs, specs, &self.shared.info.outputs);
        let mut slot = MessageSlot::default();
        let status = {
            let out = sink.sf_output();
            let err = slot.sf_error();
            let _guard = self
                .lock
                .as_ref()
                .map(|m| m.lock().unwrap_or_else(PoisonError::into_inner));
            // SAFETY: the ABI's run: the handle from create; inputs whose buffers (`values`,
            // `bufs`, `raws`, `names`, `ports`) outlive the call; sinks that outlive the call
            // and are not touched by us until it returns.
            unsafe { (self.shared.run)(self.handle, &sf_inputs, &out, &err) }
        };

        for w in sink.warnings.drain(..) {
            ctx.warn(w);
        }
        for (name, value, unit) in sink.metrics.drain(..) {
            ctx.metric(&name, value, &unit);
        }
        let plugin = &self.shared.plugin;
        if let Some(why) = sink.refused.take() {
            return Err(StageError::failed(match slot.msg {
                Some(m) => format!("{why} (the plugin then reported: {m})"),
                None => why,
            }));
        }
        if status != SF_OK || slot.msg.is_some() {
            return Err(StageError::failed(slot.msg.unwrap_or_else(|| {
                format!("plugin `{plugin}` failed (run returned {status} without a message)")
            })));
        }
        if let Some(port) = sink.missing() {
            return Err(StageError::failed(format!(
                "plugin `{plugin}` did not emit its output `{port}`"
            )));
        }
        let mut out = Outputs::new();
        for (port, v) in sink.values.drain(..) {
            out = out.with(&port, v);
        }
        Ok(out)
    }
}
