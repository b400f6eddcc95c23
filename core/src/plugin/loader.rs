//! The host side of the plugin ABI: open a library, check its declaration, and register its
//! stages as ordinary [`crate::registry::StageFactory`]s, so graph files name plugin stages exactly like
//! built-in ones.
//!
//! Loading a library runs its code in this process: only load libraries you trust. Everything a
//! library *declares* is checked (versions, NULL pointers, UTF-8, names, parameter specs) and
//! refused with a message naming the library; what its functions *do* cannot be checked.

use std::collections::BTreeSet;
use std::ffi::{CStr, c_char};
use std::fmt;
use std::mem::ManuallyDrop;
use std::path::{Path, PathBuf};
use std::ptr;
use std::sync::Arc;

use serde_json::Value as Json;

use seamflow_plugin_api::spec::{ParamDecl, PortDecl, PortsDecl};
use seamflow_plugin_api::{CORE_VERSION, RUSTC_VERSION};

use super::abi::{SF_ABI_VERSION, SF_ENTRY_SYMBOL, SF_STAGE_THREAD_SAFE, SfEntryFn, SfPluginDecl};
use super::dyn_stage::{DynFactory, Shared};
use super::marshal;
use crate::registry::{Registry, RegistryError};
use crate::stage::{ParamSpec, PortSpec, StageInfo};

/// A plugin library that was loaded and registered.
#[derive(Debug, Clone, PartialEq)]
pub struct PluginInfo {
    pub name: String,
    pub version: String,
    pub path: PathBuf,
    pub abi_version: u32,
    /// The seamflow-core version the plugin was built against.
    pub core_version: String,
    /// The compiler that built the plugin, as it says.
    pub compiler: String,
    /// The stage names it registered.
    pub stages: Vec<String>,
    /// Things worth telling the user (a different compiler than the host's, ...).
    pub notes: Vec<String>,
}

impl fmt::Display for PluginInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "plugin `{}` {} from {} (ABI {}, seamflow-core {}, {}): stages {}",
            self.name,
            self.version,
            self.path.display(),
            self.abi_version,
            self.core_version,
            self.compiler,
            self.stages.join(", ")
        )
    }
}

/// Why a plugin library was refused.
#[derive(Debug, thiserror::Error)]
pub enum PluginError {
    #[error("plugin library `{}` does not exist", path.display())]
    Missing { path: PathBuf },
    #[error("cannot load plugin library `{}`: {msg}", path.display())]
    Open { path: PathBuf, msg: String },
    #[error(
        "`{}` is not a seamflow plugin: it does not export the symbol `{SF_ENTRY_SYMBOL}` \
         (Rust: use seamflow_core::declare_plugin!; C/C++: see seamflow_plugin.h)",
        path.display()
    )]
    NoEntry { path: PathBuf },
    #[error(
        "plugin `{}`: `{SF_ENTRY_SYMBOL}()` returned NULL (the plugin failed to initialise)",
        path.display()
    )]
    NullDecl { path: PathBuf },
    #[error(
        "plugin `{}` uses seamflow plugin ABI version {found}, but this seamflow expects version \
         {expected}; rebuild the plugin against seamflow-plugin-api {host_core} (C/C++: the \
         seamflow_plugin.h of that version)",
        path.display()
    )]
    AbiMismatch {
        path: PathBuf,
        expected: u32,
        found: u32,
        host_core: String,
    },
    #[error(
        "plugin `{}` was built against seamflow-core {found}, which is not compatible with this \
         seamflow's core {expected} (a plugin needs the same major version, and before 1.0 the \
         same minor version); rebuild the plugin",
        path.display()
    )]
    CoreMismatch {
        path: PathBuf,
        expected: String,
        found: String,
    },
    #[error("plugin `{}` has an invalid declaration: {msg}", path.display())]
    BadDecl { path: PathBuf, msg: String },
    #[error("plugin `{}`: {source}", path.display())]
    Registry {
        path: PathBuf,
        source: RegistryError,
    },
}

/// A loaded library. Never unloaded (see the [`super::abi`] docs, "Lifetime"): the plugin's
/// own threads and thread-local destructors may run its code after its last stage is gone.
/// The `Arc`s held by factories and stages still say who needs it.
pub(crate) struct LibHandle {
    _lib: ManuallyDrop<libloading::Library>,
}

/// Load the plugin library at `path` and register its stages in `registry`.
///
/// The library's declaration is checked (ABI version first, then the core version, then every
/// pointer, string and parameter spec) before anything is registered; either every stage it
/// declares is registered or none is (a name that is already taken refuses the whole plugin).
pub fn load_plugin(
    path: impl AsRef<Path>,
    registry: &mut Registry,
) -> Result<PluginInfo, PluginError> {
    let path = path.as_ref();
    if !path.exists() {
        return Err(PluginError::Missing {
            path: path.to_path_buf(),
        });
    }
    // An absolute path, so the dynamic linker does not search its library path instead.
    let abs = std::fs::canonicalize(path).map_err(|e| PluginError::Open {
        path: path.to_path_buf(),
        msg: e.to_string(),
    })?;
    // SAFETY: loading runs the library's initialisers; the user asked for this library (see the
    // module docs). Nothing else is assumed about it yet.
    let lib = unsafe { libloading::Library::new(&abs) }.map_err(|e| PluginError::Open {
        path: path.to_path_buf(),
        msg: e.to_string(),
    })?;
    // SAFETY: the symbol's type is fixed by the ABI (frozen across versions).
    let entry: SfEntryFn = match unsafe { lib.get::<SfEntryFn>(SF_ENTRY_SYMBOL.as_bytes()) } {
        Ok(sym) => *sym,
        Err(_) => {
            return Err(PluginError::NoEntry {
                path: path.to_path_buf(),
            });
        }
    };
    let keep = Arc::new(LibHandle {
        _lib: ManuallyDrop::new(lib),
    });
    // SAFETY: calling the entry point as the ABI defines it; it must not unwind.
    let decl = unsafe { entry() };
    let origin = abs.display().to_string();
    // SAFETY: `decl` comes from the library's entry point, which promises a declaration valid
    // while the library is loaded (forever, here).
    unsafe { register_decl(decl, path, &origin, Some(keep), registry) }
}

/// Check a declaration and register its stages as coming from `origin`. `keep` keeps the
/// library loaded; for a real library (`keep` set), a second load of the same file (same
/// `origin`) into the same registry changes nothing and says so in the notes.
///
/// # Safety
/// `decl` is NULL or points to a declaration whose first field is a `u32`, and which, if that
/// field equals [`SF_ABI_VERSION`], is a valid [`SfPluginDecl`] whose pointers and function
/// pointers stay valid while `keep` lives.
pub(crate) unsafe fn register_decl(
    decl: *const SfPluginDecl,
    path: &Path,
    origin: &str,
    keep: Option<Arc<LibHandle>>,
    registry: &mut Registry,
) -> Result<PluginInfo, PluginError> {
    let bad = |msg: String| PluginError::BadDecl {
        path: path.to_path_buf(),
        msg,
    };
    if decl.is_null() {
        return Err(PluginError::NullDecl {
            path: path.to_path_buf(),
        });
    }
    // Read only the version field until we know the layout.
    // SAFETY: the caller guarantees a leading u32.
    let found = unsafe { ptr::addr_of!((*decl).abi_version).read() };
    if found != SF_ABI_VERSION {
        return Err(PluginError::AbiMismatch {
            path: path.to_path_buf(),
            expected: SF_ABI_VERSION,
            found,
            host_core: CORE_VERSION.to_string(),
        });
    }
    // SAFETY: same version, so the layout is ours.
    let d = unsafe { &*decl };
    // SAFETY (all `c_str` calls below): declaration strings are NULL or NUL-terminated.
    let core_version = unsafe { c_str(d.core_version, "core_version") }.map_err(bad)?;
    if !semver_compatible(&core_version, CORE_VERSION).map_err(bad)? {
        return Err(PluginError::CoreMismatch {
            path: path.to_path_buf(),
            expected: CORE_VERSION.to_string(),
            found: core_version,
        });
    }
    let compiler = unsafe { c_str(d.compiler, "compiler") }.map_err(bad)?;
    let name = unsafe { c_str(d.name, "name") }.map_err(bad)?;
    let version = unsafe { c_str(d.version, "version") }.map_err(bad)?;
    if d.stage_count > 100_000 {
        return Err(bad(format!("stage_count is {} (garbage?)", d.stage_count)));
    }
    if d.stage_count > 0 && d.stages.is_null() {
        return Err(bad(format!(
            "stage_count is {} but stages is NULL",
            d.stage_count
        )));
    }
    let decls = if d.stage_count == 0 {
        &[][..]
    } else {
        // SAFETY: non-NULL, `stage_count` entries promised by the declaration.
        unsafe { std::slice::from_raw_parts(d.stages, d.stage_count) }
    };

    let mut factories = Vec::with_capacity(decls.len());
    let mut seen = BTreeSet::new();
    let mut names = Vec::new();
    let mut already: Vec<String> = Vec::new();
    for (i, s) in decls.iter().enumerate() {
        let where_ = |msg: String| bad(format!("stage #{i}: {msg}"));
        let stage_name = unsafe { c_str(s.name, "name") }.map_err(where_)?;
        let in_stage = |msg: String| bad(format!("stage `{stage_name}`: {msg}"));
        if !is_identifier(&stage_name) {
            return Err(in_stage(
                "the name must match [A-Za-z_][A-Za-z0-9_]* (graph files name it)".into(),
            ));
        }
        if !seen.insert(stage_name.clone()) {
            return Err(in_stage("declared twice".into()));
        }
        names.push(stage_name.clone());
        let doc = unsafe { c_str(s.doc, "doc") }.map_err(in_stage)?;
        let params_json = unsafe { c_str(s.params_json, "params_json") }.map_err(in_stage)?;
        let params = parse_param_specs(&params_json).map_err(in_stage)?;
        let ports_json = unsafe { c_str(s.ports_json, "ports_json") }.map_err(in_stage)?;
        let (inputs, outputs) = parse_port_specs(&ports_json).map_err(in_stage)?;
        if s.flags & !SF_STAGE_THREAD_SAFE != 0 {
            return Err(in_stage(format!(
                "unknown flags {:#x} (ABI version {SF_ABI_VERSION} knows only \
                 SF_STAGE_THREAD_SAFE = {SF_STAGE_THREAD_SAFE:#x})",
                s.flags & !SF_STAGE_THREAD_SAFE
            )));
        }
        let (Some(create), Some(run)) = (s.create, s.run) else {
            return Err(in_stage("create and run must not be NULL".into()));
        };
        if let Some(f) = registry.info(&stage_name) {
            if keep.is_some() && f.origin == origin {
                already.push(stage_name);
                continue;
            }
            return Err(PluginError::Registry {
                path: path.to_path_buf(),
                source: RegistryError::Duplicate {
                    stage: stage_name,
                    first: f.origin.clone(),
                    second: origin.to_string(),
                },
            });
        }
        let info = StageInfo {
            name: stage_name.clone(),
            doc,
            inputs,
            outputs,
            params,
            origin: origin.to_string(),
        };
        factories.push(Arc::new(DynFactory {
            shared: Arc::new(Shared {
                info,
                plugin: name.clone(),
                create,
                destroy: s.destroy,
                run,
                thread_safe: s.flags & SF_STAGE_THREAD_SAFE != 0,
                _lib: keep.clone(),
            }),
        }));
    }

    let mut notes = Vec::new();
    if let Some(stage) = already.first() {
        if !factories.is_empty() {
            // Some of this file's stages are registered and some are not (a different build
            // at the same path?): refuse rather than mix.
            return Err(PluginError::Registry {
                path: path.to_path_buf(),
                source: RegistryError::Duplicate {
                    stage: stage.clone(),
                    first: origin.to_string(),
                    second: origin.to_string(),
                },
            });
        }
        notes.push(format!(
            "already loaded from {origin}; nothing new registered"
        ));
    }
    for f in factories {
        registry
            .register(f)
            .map_err(|source| PluginError::Registry {
                path: path.to_path_buf(),
                source,
            })?;
    }
    if compiler != RUSTC_VERSION {
        notes.push(format!(
            "built with {compiler}; this seamflow was built with {RUSTC_VERSION} \
             (fine: the boundary is a C ABI)"
        ));
    }
    let info = PluginInfo {
        name,
        version,
        path: path.to_path_buf(),
        abi_version: found,
        core_version,
        compiler,
        stages: names,
        notes,
    };
    tracing::info!("loaded {info}");
    for n in &info.notes {
        tracing::info!(plugin = %info.name, "{n}");
    }
    Ok(info)
}

/// Read a declaration string.
///
/// # Safety
/// `p` is NULL or a NUL-terminated string.
unsafe fn c_str(p: *const c_char, what: &str) -> Result<String, String> {
    if p.is_null() {
        return Err(format!("`{what}` is NULL"));
    }
    // SAFETY: by the caller.
    let s = unsafe { CStr::from_ptr(p) };
    s.to_str()
        .map(str::to_string)
        .map_err(|e| format!("`{what}` is not UTF-8 ({e})"))
}

fn is_identifier(s: &str) -> bool {
    let mut c = s.chars();
    c.next()
        .is_some_and(|f| f.is_ascii_alphabetic() || f == '_')
        && c.all(|ch| ch.is_ascii_alphanumeric() || ch == '_')
}

/// Cargo's compatibility rule: same major, and for 0.x the same minor.
pub fn semver_compatible(plugin: &str, host: &str) -> Result<bool, String> {
    let mm = |v: &str| -> Result<(u64, u64), String> {
        let core = v.split(['-', '+']).next().unwrap_or(v);
        let mut it = core.split('.');
        let mut num = || -> Result<u64, String> {
            it.next().and_then(|x| x.parse().ok()).ok_or_else(|| {
                format!(
                    "core_version `{}` is not a version like 0.1.0",
                    crate::message::clip(v)
                )
            })
        };
        Ok((num()?, num()?))
    };
    let (pa, pb) = mm(plugin)?;
    let (ha, hb) = mm(host)?;
    Ok(pa == ha && (pa != 0 || pb == hb))
}

/// Parse and check a stage's `params_json`.
pub fn parse_param_specs(json: &str) -> Result<Vec<ParamSpec>, String> {
    let raw: Vec<ParamDecl> = serde_json::from_str(json).map_err(|e| {
        // serde's message may quote the offending value too: clip the whole message
        let short = crate::message::clip(json);
        let msg = format!(
            "params_json is not a JSON array of {{name, ty, default, unit, doc}}: {e} \
             (in `{short}`)"
        );
        crate::message::clip(&msg).into_owned()
    })?;
    let mut seen = BTreeSet::new();
    raw.into_iter()
        .map(|p| {
            if !is_identifier(&p.name) {
                return Err(format!(
                    "parameter name `{}` must match [A-Za-z_][A-Za-z0-9_]*",
                    crate::message::clip(&p.name)
                ));
            }
            if !seen.insert(p.name.clone()) {
                return Err(format!("parameter `{}` declared twice", p.name));
            }
            check_param_type(&p.name, &p.ty, &p.default).map_err(|e| format!("default: {e}"))?;
            Ok(ParamSpec {
                name: p.name,
                ty: p.ty,
                default: p.default,
                unit: p.unit,
                range: None,
                doc: p.doc,
            })
        })
        .collect()
}

/// Parse and check a stage's `ports_json`: `{"inputs": [..], "outputs": [..]}`, names unique
/// identifiers per side, types the ABI carries.
pub fn parse_port_specs(json: &str) -> Result<(Vec<PortSpec>, Vec<PortSpec>), String> {
    let raw: PortsDecl = serde_json::from_str(json).map_err(|e| {
        let msg = format!(
            "ports_json is not {{\"inputs\": [..], \"outputs\": [..]}} of {{name, type, optional, \
             many, doc}}: {e} (in `{}`)",
            crate::message::clip(json)
        );
        crate::message::clip(&msg).into_owned()
    })?;
    let side = |ports: Vec<PortDecl>, what: &str| -> Result<Vec<PortSpec>, String> {
        let mut seen = BTreeSet::new();
        ports
            .into_iter()
            .map(|p| {
                let name = crate::message::clip(&p.name).into_owned();
                if !is_identifier(&p.name) {
                    return Err(format!(
                        "{what} port name `{name}` must match [A-Za-z_][A-Za-z0-9_]*"
                    ));
                }
                if !seen.insert(p.name.clone()) {
                    return Err(format!("{what} port `{name}` declared twice"));
                }
                let ty = marshal::port_type(&p.ty).ok_or_else(|| {
                    format!(
                        "{what} port `{name}` has type `{}`, which the plugin ABI does not carry \
                         (it carries {}; plugin-defined value types cannot cross it)",
                        crate::message::clip(&p.ty),
                        seamflow_plugin_api::value::TYPE_NAMES.join(", ")
                    )
                })?;
                if what == "output" && p.many {
                    return Err(format!(
                        "output port `{name}` cannot be `many` (one value per output)"
                    ));
                }
                let mut spec = PortSpec::new(&p.name, ty, &p.doc);
                spec.optional = p.optional;
                spec.many = p.many;
                Ok(spec)
            })
            .collect()
    };
    let inputs = side(raw.inputs, "input")?;
    let outputs = side(raw.outputs, "output")?;
    if outputs.is_empty() {
        return Err("a stage must declare at least one output port".into());
    }
    Ok((inputs, outputs))
}

/// Check a parameter value against its declared type (unknown types pass unchecked).
pub(crate) fn check_param_type(name: &str, ty: &str, v: &Json) -> Result<(), String> {
    let (ok, what) = match ty {
        "f64" => (v.is_number(), "a number"),
        "usize" | "u64" => (v.is_u64(), "an integer >= 0"),
        "i64" => (v.is_i64(), "an integer"),
        "bool" => (v.is_boolean(), "true or false"),
        "String" => (v.is_string(), "a string"),
        "Vec<f64>" => (
            v.as_array().is_some_and(|a| a.iter().all(Json::is_number)),
            "a list of numbers",
        ),
        "Option<f64>" => (v.is_null() || v.is_number(), "a number or None"),
        _ => (true, ""),
    };
    if ok {
        Ok(())
    } else {
        Err(format!(
            "parameter `{name}` ({ty}) must be {what}, found {v}"
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metadata_errors_do_not_echo_megabytes() {
        // Found by the fuzz harness: a 2 MB core_version came back whole in the message.
        let v = "7".repeat(2 << 20);
        let e = semver_compatible(&v, "0.1.0").unwrap_err();
        assert!(e.len() < 300, "{} bytes", e.len());
        let json = format!(
            r#"[{{"name":"{}","ty":"f64","default":1}}]"#,
            "-".repeat(1 << 20)
        );
        let e = parse_param_specs(&json).unwrap_err();
        assert!(e.len() < 300, "{} bytes", e.len());
        let e = parse_param_specs(&"[".repeat(1 << 20)).unwrap_err();
        assert!(e.len() < 1000, "{} bytes", e.len());
        // a long string of spaces quoted by serde itself (the long fuzz run's finding)
        let json = format!(r#"["{}"]"#, " ".repeat(16_000));
        let e = parse_param_specs(&json).unwrap_err();
        assert!(e.len() < 4200, "{} bytes", e.len());
    }

    #[test]
    fn semver_rule_is_cargos() {
        assert!(semver_compatible("0.1.0", "0.1.7").unwrap());
        assert!(!semver_compatible("0.2.0", "0.1.0").unwrap());
        assert!(semver_compatible("1.2.0", "1.9.3").unwrap());
        assert!(!semver_compatible("2.0.0", "1.0.0").unwrap());
        assert!(semver_compatible("0.1.0-alpha.1", "0.1.0").unwrap());
        assert!(semver_compatible("garbage", "0.1.0").is_err());
    }

    #[test]
    fn param_specs_are_parsed_and_checked() {
        let p = parse_param_specs(
            r#"[{"name":"k","ty":"usize","default":16,"doc":"neighbours"},
                {"name":"r","ty":"f64","default":2.5,"unit":"mm"}]"#,
        )
        .unwrap();
        assert_eq!(p[0].name, "k");
        assert_eq!(p[0].unit, "");
        assert_eq!(p[1].unit, "mm");
        let e = parse_param_specs(r#"[{"name":"k","ty":"usize","default":-1}]"#).unwrap_err();
        assert!(e.contains("`k`") && e.contains("-1"), "{e}");
        let e = parse_param_specs(
            r#"[{"name":"k","ty":"f64","default":1},{"name":"k","ty":"f64","default":1}]"#,
        )
        .unwrap_err();
        assert!(e.contains("twice"), "{e}");
        assert!(parse_param_specs("{").is_err());
        assert!(parse_param_specs(r#"[{"name":"a b","ty":"f64","default":1}]"#).is_err());
    }

    #[test]
    fn param_types() {
        use serde_json::json;
        assert!(check_param_type("k", "usize", &json!(3)).is_ok());
        assert!(check_param_type("k", "usize", &json!(3.5)).is_err());
        assert!(check_param_type("k", "usize", &json!(-3)).is_err());
        assert!(check_param_type("x", "f64", &json!(3)).is_ok());
        assert!(check_param_type("x", "f64", &json!("3")).is_err());
        assert!(check_param_type("v", "Vec<f64>", &json!([1, 2.5])).is_ok());
        assert!(check_param_type("v", "Vec<f64>", &json!([1, "a"])).is_err());
        assert!(check_param_type("o", "Option<f64>", &json!(null)).is_ok());
        assert!(check_param_type("s", "String", &json!(true)).is_err());
        assert!(check_param_type("z", "Whatever", &json!({"a": 1})).is_ok());
    }

    #[test]
    fn identifiers() {
        assert!(is_identifier("KnnDensity"));
        assert!(is_identifier("_x1"));
        assert!(!is_identifier("1x"));
        assert!(!is_identifier(""));
        assert!(!is_identifier("a-b"));
    }
}
