//! seamflow-plugins: the built-in stages. Each module is one family; each stage registers
//! itself (see `seamflow_core::stage_params!`), so linking this crate makes them available.
//!
//! - [`merge`]: fan-in of clouds.
//! - [`stitch`]: `Transform` (robot pose × hand-eye) and `Icp` (point-to-plane / point-to-point).
//! - [`calib`]: hand-eye calibration (Tsai–Lenz, Park–Martin) and pose files.

pub mod calib;
pub mod merge;
pub mod stitch;

/// Call from a binary to make sure the linker keeps this crate's stage registrations.
pub fn link() {}
