//! Torch poses along the seam and the files the pipeline hands to a robot (METHOD.md §7,
//! paper eqs. 9–10), plus pose checks against ground truth.
//!
//! - [`frame`]: the pose construction as a library function ([`torch_poses`]).
//! - [`poses`]: the `TorchPoses` stage.
//! - [`check`]: [`check_trajectory`], poses against the analytic normals of a truth curve.
//! - [`writers`]: `WriteSeamCsv`, `WriteKeypointsCsv`, `WriteTrajectory` (CSV + JSON) and
//!   [`read_trajectory_csv`].
//! - [`ply`]: `WriteDebugPly`, one coloured binary PLY for CloudCompare / MeshLab.
//!
//! # Frames (all poses map the torch frame into the base frame; mm)
//! At path point `p` with outward surface normals `n1` (main pipe) and `n2` (branch pipe):
//! - seam frame: `Z_s = (n1 + n2)/|n1 + n2|`, the bisector, pointing from the seam into the
//!   open corner where the torch is; `X_s` = the path tangent with its `Z_s` component removed
//!   (Gram–Schmidt); `Y_s = Z_s × X_s`.
//! - torch frame: `X_g = X_s` (travel direction), `Z_g = −Z_s` (the torch axis, pointing into
//!   the joint), `Y_g = Z_g × X_g`. The paper's `Y_g = X_g × Z_g` would be left-handed
//!   (det = −1); this one is a rotation.
//! - then the welding angles: `R = [X_g Y_g Z_g] · Rx(∓work) · Ry(travel)` (see
//!   [`frame::PoseOptions`] for the signs), and the origin (the TCP) at `p − standoff · Z`.

pub mod check;
pub mod frame;
pub mod ply;
pub mod poses;
pub mod writers;

#[cfg(test)]
mod tests;
#[cfg(test)]
pub(crate) mod testutil;

pub use check::{PoseReport, check_trajectory};
pub use frame::{Direction, PoseOptions, PoseResult, PoseStats, torch_poses};
pub use ply::WriteDebugPly;
pub use poses::TorchPoses;
pub use writers::{
    WriteKeypointsCsv, WriteSeamCsv, WriteTrajectory, read_trajectory_csv, trajectory_csv,
    trajectory_json,
};

use std::path::PathBuf;

/// Why poses could not be built, checked or read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TorchError {
    /// The path is unusable (too short, missing normals, non-finite values...).
    #[error("{0}")]
    Path(String),
    /// The geometry does not define a pose (cusp, tangent along the bisector...).
    #[error("{0}")]
    Geometry(String),
    /// A parameter out of range.
    #[error("{0}")]
    Param(String),
    #[error("{path}: {msg}")]
    File { path: PathBuf, msg: String },
    #[error("{path}:{line}: {msg}")]
    Parse {
        path: PathBuf,
        line: usize,
        msg: String,
    },
}
