//! seamflow-plugins: the built-in stages. Each module is one family; each stage registers
//! itself (see `seamflow_core::stage_params!`), so linking this crate makes them available.
//!
//! - [`merge`]: fan-in of clouds.
//! - [`filters`]: voxel grid, crop box, statistical / radius outlier removal, RANSAC plane.

pub mod filters;
pub mod merge;

/// Call from a binary to make sure the linker keeps this crate's stage registrations.
pub fn link() {}
