//! seamflow-plugins: the built-in stages. Each module is one family; each stage registers
//! itself (see `seamflow_core::stage_params!`), so linking this crate makes them available.
//!
//! - [`beta`]: the paper's seam detector (`BetaDetector`, eqs. 1–4) and sector key points
//!   (`SliceKeypoints`, §3.3).
//! - [`calib`]: hand-eye calibration (Tsai–Lenz, Park–Martin) and pose files.
//! - [`compare`]: A/B runs, parameter sweeps and the benchmark suite over a case set.
//! - [`curves`]: B-spline interpolation / approximation and arc-length resampling.
//! - [`detectors`]: alternate seam detectors (`EntropyDetector`, `FpfhDetector` with an
//!   Open3D-exact `fpfh()`, `SurfaceVariationDetector`), drop-in for `BetaDetector`.
//! - [`eval`]: evaluation against ground truth (Table 1, coverage, Hausdorff), curve CSV.
//! - [`filters`]: voxel grid, crop box, statistical / radius outlier removal, RANSAC plane.
//! - [`io`]: reading and writing point-cloud files.
//! - [`merge`]: fan-in of clouds.
//! - [`mls`]: `MlsSmooth`, moving-least-squares smoothing (PCL `MovingLeastSquares`).
//! - [`normals`]: `PcaNormals`, covariance normals, surface variation and orientation.
//! - [`ransac`]: the one RANSAC skeleton (hypothesis loop, sequential extraction) the plane,
//!   cylinder and line fits plug into.
//! - [`stats`]: shared order statistics (medians).
//! - [`saddle`]: the saddle joint as a model: `CylinderFit`, `PipeOnPlateFit`, `PlatePairFit`, `JointFit` (which of them is in view), `CylinderIntersection`, `SeamRefine`.
//! - [`stitch`]: `Transform` (robot pose × hand-eye) and `Icp` (point-to-plane / point-to-point).
//! - [`synth`]: synthetic scans with analytic ground truth (`seamflow synth`, `SynthScan`).
//! - [`torch`]: `TorchPoses`, pose checks, and the writers (seam / key-point / trajectory CSV,
//!   trajectory JSON, debug PLY).

pub mod beta;
pub mod calib;
pub mod compare;
pub mod curves;
pub mod detectors;
pub mod eval;
pub mod filters;
pub mod io;
pub mod merge;
pub mod mls;
pub mod normals;
pub mod ransac;
pub mod saddle;
pub mod stats;
pub mod stitch;
pub mod synth;
pub mod torch;

/// Call from a binary to make sure the linker keeps this crate's stage registrations.
pub fn link() {}
