//! The saddle joint as a model: two fitted cylinders, their analytic intersection, and the
//! data-driven refinement of that intersection (METHOD.md §0, §5, §11; issue 4's
//! `graphs/saddle.ron`).
//!
//! - [`cylinder_fit`]: `CylinderFit`, RANSAC on points + normals and robust Gauss–Newton
//!   refinement of the main and the branch pipe, radii unknown.
//! - [`intersection`]: `CylinderIntersection`, the seam of two exact cylinders, closed form
//!   per angle around the branch axis.
//! - [`plate_fit`]: `PipeOnPlateFit`, a set-on tube and the plate it stands on (the saddle
//!   with R → ∞): planes by RANSAC, the tube as one cylinder on the rest.
//! - [`plate_pair`]: `PlatePairFit`, the two plates of a fillet, corner or lap joint (the
//!   concave pairs of oriented planes) and the line where they meet.
//! - [`joint_fit`]: `JointFit`, which of those joints is in view: each model fitted, the one
//!   the data along its seam supports best kept (`graphs/auto.ron`).
//! - [`refine`]: `SeamRefine`, the hybrid: the model as prior, local surface offsets measured
//!   on both sides of the seam as the refinement, with a consistency check along the loop.
//! - [`support`]: whether the scan supports the fit: stations without data told from stations
//!   whose data the refinement rejected (`SeamRefine.max_off_model`).
//! - [`bevel`]: `BevelGroove`, a bevelled branch end's groove root (the seam) and the groove's
//!   outer edges, measured on the data along a refined outer-surface seam.
//!
//! Shared pieces: [`pipes`] (the two cylinders in the roles `main` / `branch` over core's
//! generic `Surfaces`), [`geometry`] (f64 cylinder helpers, the two-surface Newton solve); random
//! draws come from [`crate::rng`], so that a `seed` reproduces a run on every platform.

pub mod bevel;
pub mod cylinder_fit;
pub mod geometry;
pub mod intersection;
pub mod joint_fit;
pub mod pipes;
pub mod planes;
pub mod plate_fit;
pub mod plate_pair;
pub mod refine;
pub mod support;

#[cfg(test)]
pub(crate) mod testutil;

pub use bevel::{BevelGroove, BevelOptions, BevelResult, bevel_groove};
pub use cylinder_fit::{CylinderFit, FitOptions, PipeFit, fit_pipes};
pub use intersection::{CylinderIntersection, intersect_pipes};
pub use joint_fit::JointFit;
pub use pipes::{JointModel, PipeModel, SurfacePair};
pub use plate_fit::{PipeOnPlateFit, PlateFit, PlateFitOptions, fit_pipe_on_plate};
pub use plate_pair::{PlatePairFit, PlateSeam, fit_plate_pair, plate_seam_line};
pub use refine::{RefineOptions, RefineResult, SeamRefine, refine_seam};
