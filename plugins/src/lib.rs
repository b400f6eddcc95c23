//! seamflow-plugins: the built-in stages. Each module is one family; each stage registers
//! itself (see `seamflow_core::stage_params!`), so linking this crate makes them available.
//!
//! - [`merge`]: fan-in of clouds.
//! - [`synth`]: synthetic scans with analytic ground truth (`seamflow synth`, `SynthScan`).

pub mod merge;
pub mod synth;

/// Call from a binary to make sure the linker keeps this crate's stage registrations.
pub fn link() {}
