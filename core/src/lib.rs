//! seamflow-core: the framework every stage plugs into.
//!
//! - [`stage`]: the [`stage::Stage`] trait, ports, parameters, the run context.
//! - [`value`]: the typed values on graph edges and their [`value::PortType`]s.
//! - [`params`]: the [`stage_params!`] macro that declares a built-in stage.
//! - [`registry`]: stage lookup, built-in and loaded alike.
//! - [`graph`]: RON graph files, variants, validation, the typed DAG ([`graph::Plan`]).
//! - [`run`]: execution, per-stage timing, all-or-nothing outputs, `report.json`.
//! - [`batch`]: several graphs over many cases, common nodes run once (A/B runs, sweeps).
//! - [`plugin`]: stages from shared libraries across a C ABI, version 2 (loader, marshalling;
//!   the Rust SDK is the `seamflow-plugin-api` crate, the C header `core/include`).
//! - [`cpu`]: CPU seconds of this process, beside wall time in benchmarks.
//!
//! The point-cloud kit underneath (clouds, neighbour search, geometry, B-splines, files) is
//! its own crate, `seamflow-kit` (`core/kit`), re-exported here under the same paths:
//! [`cloud`], [`spatial`], [`grid`], [`knn`], [`radius`], [`spacing`], [`geom`], [`curve`],
//! [`io`], [`fsutil`], [`budget`], [`message`], [`rng`], [`sort`].

pub mod batch;
pub mod cpu;
pub mod graph;
pub mod params;
pub mod plugin;
pub mod registry;
pub mod run;
pub mod stage;
pub mod value;

pub use seamflow_kit::{
    budget, cloud, curve, fsutil, geom, grid, io, knn, message, noise, radius, rng, sort, spacing,
    spatial,
};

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
