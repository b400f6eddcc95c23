//! The paper's own seam stages (Fang et al. 2024, §3.2–3.3; METHOD.md §4–5, §11): the β /
//! normal-clustering feature detector and the sector key points.
//!
//! - [`detector`]: `BetaDetector`, eqs. (1)–(4): β per point, candidates PE, band PW.
//! - [`keypoints`]: `SliceKeypoints`, two RANSAC lines per sector around the branch axis, their
//!   intersection, the D_T outlier loop, a leave-one-out check along the loop, and the
//!   cylinder model across the gaps where the scan has no key point.
//! - [`cluster`]: normal clustering modulo sign (eq. 4).
//! - [`threshold`]: Otsu / quantile thresholds on β.
//! - [`lines`]: 2-D RANSAC lines with an in-sector angle term, 3-D line intersection.
//! - [`consistency`]: the leave-one-out check of key points along the loop.
//! - [`frame`]: the branch-axis frame and the cylinder model's seam in it.
//! - [`bridge`]: gaps without key points bridged with the cylinder model.
//!
//! Both stages are library functions first ([`detect`], [`slice_keypoints`]).

pub mod bridge;
pub mod cluster;
pub mod consistency;
pub mod detector;
pub mod frame;
pub mod keypoints;
pub mod lines;
pub mod threshold;

#[cfg(test)]
mod e2e;
#[cfg(test)]
mod tests;

pub use detector::{BetaDetector, BetaResult, BetaSettings, Kernel, Threshold, detect};
pub use keypoints::{
    KeypointError, KeypointSettings, KeypointStats, Keypoints, SliceKeypoints, slice_keypoints,
};
