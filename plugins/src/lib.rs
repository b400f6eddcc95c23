//! seamflow-plugins: the built-in stages. Each module is one family; each stage registers
//! itself (see `seamflow_core::stage_params!`), so linking this crate makes them available.
//!
//! - [`curves`]: B-spline interpolation / approximation and arc-length resampling.
//! - [`eval`]: evaluation against ground truth (Table 1, coverage, Hausdorff), curve CSV.
//! - [`merge`]: fan-in of clouds.
//! - [`filters`]: voxel grid, crop box, statistical / radius outlier removal, RANSAC plane.
//! - [`normals`]: `PcaNormals`, covariance normals, surface variation and orientation.
//! - [`mls`]: `MlsSmooth`, moving-least-squares smoothing (PCL `MovingLeastSquares`).
//! - [`synth`]: synthetic scans with analytic ground truth (`seamflow synth`, `SynthScan`).
//! - [`torch`]: `TorchPoses`, pose checks, and the writers (seam / key-point / trajectory CSV,
//!   trajectory JSON, debug PLY).

pub mod filters;
pub mod curves;
pub mod eval;
pub mod merge;
pub mod mls;
pub mod normals;
pub mod synth;
pub mod torch;

/// Call from a binary to make sure the linker keeps this crate's stage registrations.
pub fn link() {}
