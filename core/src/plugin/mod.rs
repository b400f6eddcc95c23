//! Out-of-tree stages from shared libraries, across a C ABI.
//!
//! - [`abi`]: the `#[repr(C)]` boundary (mirrored by `core/include/seamflow_plugin.h`), with
//!   its versioning, memory, threading and stage-contract rules.
//! - [`loader`]: the host side: [`load_plugin`] opens a library, checks its declaration and
//!   registers each of its stages in a [`crate::registry::Registry`].
//! - [`sdk`]: the plugin author's side in Rust: the [`sdk::CloudPlugin`] trait and the
//!   [`crate::declare_plugin!`] macro that writes the exported symbol and every shim.

pub mod abi;
pub mod loader;
pub mod sdk;

pub use loader::{PluginError, PluginInfo, load_plugin};
