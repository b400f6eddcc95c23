//! seamflow-plugins: the built-in stages. Each module is one family; each stage registers
//! itself (see `seamflow_core::stage_params!`), so linking this crate makes them available.
//!
//! - [`merge`]: fan-in of clouds.
//! - [`saddle`]: the saddle joint as a model: `CylinderFit`, `CylinderIntersection`, `SeamRefine`.

pub mod merge;
pub mod saddle;

/// Call from a binary to make sure the linker keeps this crate's stage registrations.
pub fn link() {}
