//! seamflow-plugins: the built-in stages. Each module is one family; each stage registers
//! itself (see `seamflow_core::stage_params!`), so linking this crate makes them available.
//!
//! - [`io`]: reading and writing point-cloud files.
//! - [`merge`]: fan-in of clouds.

pub mod io;
pub mod merge;

/// Call from a binary to make sure the linker keeps this crate's stage registrations.
pub fn link() {}
