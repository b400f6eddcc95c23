//! Where stage names are looked up: built-in stages (collected at link time) and stages from
//! shared libraries loaded at run time, through one path.
//!
//! Each built-in stage is registered once, by [`crate::stage_params!`]: its [`BuiltinStage`]
//! entry carries both its metadata and the function that makes it from JSON parameters. A
//! link-time registry cannot see types from a dynamically loaded library, so the host owns
//! this table and plugins fill it when they are loaded.

use std::collections::BTreeMap;
use std::sync::Arc;

use serde::de::DeserializeOwned;

use crate::stage::{Stage, StageInfo, StageParams};

/// Makes a built-in stage from its JSON parameters.
type CreateFn = fn(&serde_json::Map<String, serde_json::Value>) -> Result<Box<dyn Stage>, String>;

/// A built-in stage's registry entry, submitted by [`crate::stage_params!`].
pub struct BuiltinStage {
    pub name: &'static str,
    info: fn() -> StageInfo,
    create: CreateFn,
}

inventory::collect!(BuiltinStage);

impl BuiltinStage {
    pub const fn of<T: StageParams + Stage + DeserializeOwned>() -> Self {
        Self {
            name: T::NAME,
            info: builtin_info::<T>,
            create: builtin_create::<T>,
        }
    }
}

/// The parameters as the stage's own struct (serde fills defaults, refuses unknown fields).
/// Then the declared ranges, before [`Registry::instantiate`] calls the stage's own `validate`.
fn builtin_create<T: StageParams + Stage + DeserializeOwned>(
    params: &serde_json::Map<String, serde_json::Value>,
) -> Result<Box<dyn Stage>, String> {
    let stage = serde_json::from_value::<T>(serde_json::Value::Object(params.clone()))
        .map_err(|e| e.to_string())?;
    stage.check_ranges()?;
    Ok(Box::new(stage))
}

fn builtin_info<T: StageParams + Stage>() -> StageInfo {
    let d = T::default();
    StageInfo {
        name: T::NAME.to_string(),
        doc: T::doc(),
        inputs: d.inputs(),
        outputs: d.outputs(),
        params: T::param_specs(),
        origin: "built-in".to_string(),
    }
}

/// Something that can make stages of one kind from JSON parameters.
pub trait StageFactory: Send + Sync {
    fn info(&self) -> &StageInfo;
    /// Build the stage; parameter names have already been checked against [`Self::info`].
    fn create(
        &self,
        params: &serde_json::Map<String, serde_json::Value>,
    ) -> Result<Box<dyn Stage>, String>;
}

struct Builtin {
    info: StageInfo,
    create: CreateFn,
}

impl StageFactory for Builtin {
    fn info(&self) -> &StageInfo {
        &self.info
    }
    fn create(
        &self,
        params: &serde_json::Map<String, serde_json::Value>,
    ) -> Result<Box<dyn Stage>, String> {
        (self.create)(params).map_err(|e| name_the_param(|p| (self.create)(p).err(), params, e))
    }
}

/// Why a stage could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RegistryError {
    #[error("unknown stage `{name}`{}", hint(suggestions))]
    UnknownStage {
        name: String,
        suggestions: Vec<String>,
    },
    #[error("stage `{stage}` has no parameter `{param}`{}; its parameters are: {}", hint(suggestions), known.join(", "))]
    UnknownParam {
        stage: String,
        param: String,
        suggestions: Vec<String>,
        known: Vec<String>,
    },
    #[error("stage `{stage}`: {msg}")]
    BadParams { stage: String, msg: String },
    #[error("stage `{stage}` was registered twice (by {first} and by {second})")]
    Duplicate {
        stage: String,
        first: String,
        second: String,
    },
}

fn hint(s: &[String]) -> String {
    if s.is_empty() {
        String::new()
    } else {
        format!(
            " (did you mean {}?)",
            s.iter()
                .map(|n| format!("`{n}`"))
                .collect::<Vec<_>>()
                .join(" or ")
        )
    }
}

/// The stage table.
#[derive(Clone)]
pub struct Registry {
    stages: BTreeMap<String, Arc<dyn StageFactory>>,
}

impl Default for Registry {
    fn default() -> Self {
        Self::builtin()
    }
}

impl Registry {
    /// Every built-in stage linked into this program.
    pub fn builtin() -> Self {
        let stages = inventory::iter::<BuiltinStage>
            .into_iter()
            .map(|b| {
                let f: Arc<dyn StageFactory> = Arc::new(Builtin {
                    info: (b.info)(),
                    create: b.create,
                });
                (b.name.to_string(), f)
            })
            .collect();
        Self { stages }
    }

    /// Add a stage kind (from a plugin). A name already taken is refused.
    pub fn register(&mut self, factory: Arc<dyn StageFactory>) -> Result<(), RegistryError> {
        let name = factory.info().name.clone();
        if let Some(prev) = self.stages.get(&name) {
            return Err(RegistryError::Duplicate {
                stage: name,
                first: prev.info().origin.clone(),
                second: factory.info().origin.clone(),
            });
        }
        self.stages.insert(name, factory);
        Ok(())
    }

    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.stages.keys().map(String::as_str)
    }

    pub fn info(&self, name: &str) -> Option<&StageInfo> {
        self.stages.get(name).map(|f| f.info())
    }

    pub fn infos(&self) -> impl Iterator<Item = &StageInfo> {
        self.stages.values().map(|f| f.info())
    }

    /// Make a stage from its name and parameters: checks the name, every parameter name,
    /// the values' types, and the stage's own range checks.
    pub fn instantiate(
        &self,
        name: &str,
        params: &serde_json::Map<String, serde_json::Value>,
    ) -> Result<Box<dyn Stage>, RegistryError> {
        let factory = self
            .stages
            .get(name)
            .ok_or_else(|| RegistryError::UnknownStage {
                name: name.to_string(),
                suggestions: nearest(name, self.names()),
            })?;
        let info = factory.info();
        for key in params.keys() {
            if !info.params.iter().any(|p| &p.name == key) {
                let known: Vec<String> = info.params.iter().map(|p| p.name.clone()).collect();
                return Err(RegistryError::UnknownParam {
                    stage: name.to_string(),
                    param: key.clone(),
                    suggestions: nearest(key, known.iter().map(String::as_str)),
                    known,
                });
            }
        }
        let bad = |msg: String| RegistryError::BadParams {
            stage: name.to_string(),
            msg,
        };
        let stage = factory.create(params).map_err(bad)?;
        stage.validate().map_err(bad)?;
        Ok(stage)
    }
}

/// A built-in stage's deserialisation error names the value's type but not its parameter
/// (serde reports `invalid type: string "x", expected f64`): find the parameter whose removal
/// changes the error (`error_of`), and prefix the message with it (`parameter `leaf`: ...`),
/// as range checks do. Plugin stages' messages are their own.
fn name_the_param(
    error_of: impl Fn(&serde_json::Map<String, serde_json::Value>) -> Option<String>,
    params: &serde_json::Map<String, serde_json::Value>,
    msg: String,
) -> String {
    if msg.starts_with("parameter `") || params.len() > 64 {
        return msg;
    }
    let culprits: Vec<&String> = params
        .keys()
        .filter(|k| {
            let mut without = params.clone();
            without.remove(*k);
            error_of(&without).as_ref() != Some(&msg)
        })
        .collect();
    match culprits[..] {
        [k] => format!("parameter `{k}`: {msg}"),
        _ => msg,
    }
}

impl RegistryError {
    /// The parameter the error is about, where it names one (an unknown parameter, or a
    /// message `parameter `NAME`: ...`): graph errors point at its line.
    pub fn param(&self) -> Option<&str> {
        match self {
            RegistryError::UnknownParam { param, .. } => Some(param),
            RegistryError::BadParams { msg, .. } => msg
                .strip_prefix("parameter `")
                .and_then(|m| m.split_once('`'))
                .map(|(p, _)| p),
            _ => None,
        }
    }
}

/// The candidates closest to `name` by edit distance (case-insensitive), at most three.
pub fn nearest<'a>(name: &str, candidates: impl Iterator<Item = &'a str>) -> Vec<String> {
    let lower = name.to_lowercase();
    let limit = (name.len() / 3).max(1);
    let mut scored: Vec<(usize, String)> = candidates
        .map(|c| (edit_distance(&lower, &c.to_lowercase()), c.to_string()))
        .filter(|(d, c)| {
            *d <= limit || c.to_lowercase().contains(&lower) || lower.contains(&c.to_lowercase())
        })
        .collect();
    scored.sort();
    scored.into_iter().take(3).map(|(_, c)| c).collect()
}

/// Optimal-string-alignment distance: insertions, deletions, substitutions and adjacent
/// transpositions (`extar` → `extra`) each cost one.
fn edit_distance(a: &str, b: &str) -> usize {
    let a: Vec<char> = a.chars().collect();
    let b: Vec<char> = b.chars().collect();
    let w = b.len() + 1;
    let mut d = vec![0usize; (a.len() + 1) * w];
    for i in 0..=a.len() {
        d[i * w] = i;
    }
    for (j, v) in d.iter_mut().enumerate().take(w) {
        *v = j;
    }
    for i in 1..=a.len() {
        for j in 1..=b.len() {
            let cost = usize::from(a[i - 1] != b[j - 1]);
            let mut v = (d[(i - 1) * w + j] + 1)
                .min(d[i * w + j - 1] + 1)
                .min(d[(i - 1) * w + j - 1] + cost);
            if i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1] {
                v = v.min(d[(i - 2) * w + j - 2] + 1);
            }
            d[i * w + j] = v;
        }
    }
    d[a.len() * w + b.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_names_by_edit_distance() {
        let names = ["VoxelGrid", "PcaNormals", "RansacPlane", "Merge"];
        assert_eq!(nearest("VoxelGird", names.into_iter()), vec!["VoxelGrid"]);
        assert_eq!(nearest("voxelgrid", names.into_iter()), vec!["VoxelGrid"]);
        assert!(nearest("Zzzzzzzz", names.into_iter()).is_empty());
    }

    #[test]
    fn edit_distance_basics() {
        assert_eq!(edit_distance("kitten", "sitting"), 3);
        assert_eq!(edit_distance("", "abc"), 3);
        assert_eq!(edit_distance("abc", "abc"), 0);
        assert_eq!(edit_distance("extar", "extra"), 1);
    }
}
