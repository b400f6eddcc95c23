//! seamflow-kit: the point-cloud kit the framework (`seamflow-core`) and its stages build on.
//! Nothing here knows about stages or graphs; `seamflow-core` re-exports every module under
//! its old path (`seamflow_core::io`, `seamflow_core::knn`, ...).
//!
//! - [`cloud`]: the point cloud (f32 storage, shared arrays, cached kd-tree).
//! - [`spatial`]: kd-tree neighbour queries (kiddo).
//! - [`grid`]: the one neighbour grid (points sorted into cubic cells) the batch queries share.
//! - [`knn`]: exact k nearest neighbours of every point at once (cell grid, SIMD scans).
//! - [`radius`]: fixed-radius neighbourhoods of every point at once (cell grid, SIMD scans).
//! - [`spacing`]: measured point spacing; lengths given as a multiple of it.
//! - [`noise`]: the scan's noise, measured on the cloud (median local thickness).
//! - [`geom`]: covariance and PCA (f64).
//! - [`curve`]: B-spline curves.
//! - [`io`]: point-cloud files (PLY, PCD, XYZ/CSV), read and written.
//! - [`fsutil`]: atomic, durable file writes; reads bounded by the memory budget.
//! - [`budget`]: the memory budget (`--max-memory`) that file headers are checked against.
//! - [`message`]: quoting user input in messages without echoing megabytes.
//! - [`rng`]: the seeded generators (SplitMix64, xoshiro256++) behind every random draw.
//! - [`sort`]: radix sort of (key, index) pairs for the grid builders.

pub mod budget;
pub mod cloud;
pub mod curve;
pub mod fsutil;
pub mod geom;
pub mod grid;
pub mod io;
pub mod knn;
pub mod message;
pub mod noise;
pub mod radius;
pub mod rng;
pub mod sort;
pub mod spacing;
pub mod spatial;

pub use cloud::PointCloud;
