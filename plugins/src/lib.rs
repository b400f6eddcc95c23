//! seamflow-plugins: the built-in stages. Each module is one family; each stage registers
//! itself (see `seamflow_core::stage_params!`), so linking this crate makes them available.
//!
//! - [`curves`]: B-spline interpolation / approximation and arc-length resampling.
//! - [`eval`]: evaluation against ground truth (Table 1, coverage, Hausdorff), curve CSV.
//! - [`merge`]: fan-in of clouds.

pub mod curves;
pub mod eval;
pub mod merge;

/// Call from a binary to make sure the linker keeps this crate's stage registrations.
pub fn link() {}
