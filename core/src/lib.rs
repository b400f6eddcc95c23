//! seamflow-core: the framework every stage plugs into.
//!
//! - [`cloud`]: the point cloud (f32 storage, shared arrays, cached kd-tree).
//! - [`spatial`]: kd-tree neighbour queries (kiddo).
//! - [`knn`]: exact k nearest neighbours of every point at once (cell grid, SIMD scans).
//! - [`value`]: the typed values on graph edges and their [`value::PortType`]s.
//! - [`curve`]: B-spline curves.
//! - [`geom`]: covariance and PCA (f64).
//! - [`io`]: point-cloud files (PLY, PCD, XYZ/CSV), read and written.
//! - [`stage`]: the [`stage::Stage`] trait, ports, parameters, the run context.
//! - [`params`]: the [`stage_params!`] macro that declares a built-in stage.
//! - [`registry`]: stage lookup, built-in and loaded alike.
//! - [`graph`]: RON graph files, variants, validation, the typed DAG ([`graph::Plan`]).
//! - [`run`]: execution, per-stage timing, all-or-nothing outputs, `report.json`.
//! - [`batch`]: several graphs over many cases, common nodes run once (A/B runs, sweeps).
//! - [`fsutil`]: atomic, durable file writes; reads bounded by the memory budget.
//! - [`budget`]: the memory budget (`--max-memory`) that file headers are checked against.
//! - [`cpu`]: CPU seconds of this process, beside wall time in benchmarks.
//! - [`message`]: quoting user input in messages without echoing megabytes.
//! - [`rng`]: the seeded generators (SplitMix64, xoshiro256++) behind every random draw.
//! - [`sort`]: radix sort of (key, index) pairs for the grid builders.
//! - [`spacing`]: measured point spacing; lengths given as a multiple of it.
//! - [`plugin`]: stages from shared libraries across a C ABI, version 2 (loader, marshalling;
//!   the Rust SDK is the `seamflow-plugin-api` crate, the C header `core/include`).

pub mod batch;
pub mod budget;
pub mod cloud;
pub mod cpu;
pub mod curve;
pub mod fsutil;
pub mod geom;
pub mod graph;
pub mod grid;
pub mod io;
pub mod knn;
pub mod message;
pub mod params;
pub mod plugin;
pub mod radius;
pub mod registry;
pub mod rng;
pub mod run;
pub mod sort;
pub mod spacing;
pub mod spatial;
pub mod stage;
pub mod value;

#[cfg(test)]
mod testing;

pub use cloud::PointCloud;
pub use stage::{Inputs, Outputs, PortSpec, Stage, StageContext, StageError};
pub use value::{PortType, Value};

#[doc(hidden)]
pub mod __private {
    pub use inventory;
    pub use serde_json;
}
