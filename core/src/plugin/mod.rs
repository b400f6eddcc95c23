//! Out-of-tree stages from shared libraries, across a C ABI.
//!
//! - [`abi`]: the `#[repr(C)]` boundary (mirrored by `core/include/seamflow_plugin.h`), with
//!   its versioning, memory, threading and stage-contract rules.
//! - [`loader`]: the host side: [`load_plugin`] opens a library, checks its declaration and
//!   registers each of its stages in a [`crate::registry::Registry`].
//!   Its stages are [`DynStage`]s; the host's callbacks (where results land, with the stage
//!   contract checked) live in a private `host` module.
//! - [`sdk`]: the plugin author's side in Rust: the [`sdk::CloudPlugin`] trait and the
//!   [`crate::declare_plugin!`] macro that writes the exported symbol and every shim.
//!
//! A loaded stage is an ordinary registry entry: `Registry::instantiate("KnnDensity", ..)`
//! makes it, unknown parameters are refused against its spec, `StageInfo::origin` names the
//! library, and `seamflow stages` lists it with the built-ins. Its ports are always
//! `cloud` → `cloud`.
//!
//! # Wiring
//! `seamflow run --plugin LIB` and a graph file's `plugins: ["LIB", ...]` both come down to
//! calling [`load_plugin`] on the run's registry before the graph is planned (resolve a graph's
//! relative paths against the graph file's folder). Loading the same file twice into one
//! registry is a no-op (its [`PluginInfo::notes`] say so), so both may name it; another file
//! declaring an already-registered stage name is refused.
//!
//! Rust plugins: `plugins/example-plugin` (a `cdylib` with two real stages). C/C++ plugins:
//! `core/include/seamflow_plugin.h` and the test plugin `core/tests/c_plugin/plugin.c`.

pub mod abi;
mod dyn_stage;
mod host;
pub mod loader;
pub mod sdk;

pub use dyn_stage::DynStage;
pub use loader::{PluginError, PluginInfo, load_plugin};
