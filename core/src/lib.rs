//! seamflow-core: the framework every stage plugs into.
//!
//! - [`cloud`]: the point cloud (f32 storage, shared arrays, cached kd-tree).
//! - [`spatial`]: kd-tree neighbour queries (kiddo).
//! - [`value`]: the typed values on graph edges and their [`value::PortType`]s.
//! - [`curve`]: B-spline curves.
//! - [`geom`]: covariance and PCA (f64).
//! - [`stage`]: the [`stage::Stage`] trait, ports, parameters, the run context.
//! - [`params`]: the [`stage_params!`] macro that declares a built-in stage.
//! - [`registry`]: stage lookup, built-in and loaded alike.
//! - [`plugin`]: stages from shared libraries across a C ABI (loader, Rust SDK, C header).

pub mod cloud;
pub mod curve;
pub mod geom;
pub mod params;
pub mod plugin;
pub mod registry;
pub mod spatial;
pub mod stage;
pub mod value;

pub use cloud::PointCloud;
pub use stage::{Inputs, Outputs, PortSpec, Stage, StageContext, StageError};
pub use value::{PortType, Value};

#[doc(hidden)]
pub mod __private {
    pub use inventory;
    pub use serde_json;
}
