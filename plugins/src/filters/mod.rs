//! Cloud filters (METHOD.md §2): down-sampling, cropping, outlier removal, table removal.
//!
//! - [`voxel`]: `VoxelGrid`, one centroid per occupied voxel (PCL `VoxelGrid`).
//! - [`crop`]: `CropBox`, an axis-aligned box (and the pass-through filter as a special case).
//! - [`sor`]: `StatisticalOutlierRemoval` (PCL `StatisticalOutlierRemoval`).
//! - [`ror`]: `RadiusOutlierRemoval` (PCL `RadiusOutlierRemoval`).
//! - [`ransac_plane`]: `RansacPlane`, the dominant plane (the work table) by seeded RANSAC.
//!
//! Every stage is also a plain library function over a [`PointCloud`] so that the CLI and other
//! crates can call it without a graph.
//!
//! Bad input, the same in every stage: an empty input cloud is an error naming the port;
//! points with a NaN or infinite coordinate are dropped before any geometry (they cannot be
//! placed in a voxel or a kd-tree), counted as `non_finite_dropped` and warned about; an
//! output that would be empty (nothing inside the box, a radius with no neighbours, ...) is a
//! runtime error that says why, never a silent empty cloud.

pub mod crop;
pub mod ransac_plane;
pub mod ror;
pub mod sor;
pub mod voxel;

use std::sync::Arc;

use seamflow_core::PointCloud;
use seamflow_core::Value;
use seamflow_core::params::Range;
use seamflow_core::stage::{Inputs, Outputs, PortSpec, StageContext, StageError};

/// Why a filter could not produce its output.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FilterError {
    /// A parameter is out of range (also reported by the stages' `validate()`).
    #[error("parameter `{param}`: {msg}")]
    Param { param: &'static str, msg: String },
    /// The data cannot give what the filter promises.
    #[error("{0}")]
    Data(String),
}

impl FilterError {
    pub(crate) fn param(param: &'static str, msg: impl Into<String>) -> Self {
        FilterError::Param {
            param,
            msg: msg.into(),
        }
    }

    pub(crate) fn data(msg: impl Into<String>) -> Self {
        FilterError::Data(msg.into())
    }
}

impl From<FilterError> for StageError {
    fn from(e: FilterError) -> Self {
        StageError::Failed(e.to_string())
    }
}

/// The non-empty cloud on `port` with non-finite points removed (counted and warned about).
///
/// Returns the input `Arc` itself when every point is finite, so the cached kd-tree is reused.
pub(crate) fn finite_input(
    inputs: &Inputs,
    port: &str,
    ctx: &mut StageContext,
) -> Result<Arc<PointCloud>, StageError> {
    let cloud = inputs.nonempty_cloud(port)?;
    let (clean, dropped) = cloud.drop_non_finite();
    if dropped == 0 {
        return Ok(cloud.clone());
    }
    report_non_finite(port, dropped, cloud.len(), ctx)?;
    Ok(Arc::new(clean))
}

/// Count and warn about `dropped` non-finite points of the `total` on `port`; an input error
/// when that is all of them.
pub(crate) fn report_non_finite(
    port: &str,
    dropped: usize,
    total: usize,
    ctx: &mut StageContext,
) -> Result<(), StageError> {
    if dropped == 0 {
        return Ok(());
    }
    ctx.count("non_finite_dropped", dropped as u64);
    ctx.warn(format!(
        "input `{port}`: dropped {dropped} of {total} points with a NaN or infinite coordinate"
    ));
    if dropped == total {
        return Err(StageError::Input {
            port: port.to_string(),
            msg: format!("all {total} points have a NaN or infinite coordinate"),
        });
    }
    Ok(())
}

/// The two output ports of an outlier filter.
pub(crate) fn outlier_ports() -> Vec<PortSpec> {
    vec![
        PortSpec::cloud("cloud", "inliers, in input order"),
        PortSpec::cloud("outliers", "removed points, in input order (may be empty)"),
    ]
}

/// An outlier filter's outputs (see [`outlier_ports`]), counted into `ctx`; when nothing was
/// removed the input cloud is passed on without a copy of its index.
pub(crate) fn outlier_outputs(
    cloud: &Arc<PointCloud>,
    inliers: &[u32],
    outliers: &[u32],
    ctx: &mut StageContext,
) -> Outputs {
    ctx.count("inliers", inliers.len() as u64);
    ctx.count("outliers", outliers.len() as u64);
    let kept = if outliers.is_empty() {
        cloud.as_ref().clone()
    } else {
        cloud.select(inliers)
    };
    Outputs::cloud(kept).with("outliers", Value::Cloud(Arc::new(cloud.select(outliers))))
}

/// A parameter of a library function against the range its stage declares (the stages are
/// checked by the registry; direct callers of the functions here by this).
pub(crate) fn in_range(
    param: &'static str,
    v: f64,
    unit: &str,
    range: Range,
) -> Result<(), FilterError> {
    match range.violation(v, unit) {
        Some(msg) => Err(FilterError::param(param, msg)),
        None => Ok(()),
    }
}

/// Put `values[j]`, computed for point `order[j]`, back at index `order[j]`.
pub(crate) fn scatter<T: Copy + Default>(order: &[u32], values: Vec<T>) -> Vec<T> {
    let mut out = vec![T::default(); values.len()];
    for (&i, v) in order.iter().zip(values) {
        out[i as usize] = v;
    }
    out
}

/// Median distance from a point to its nearest other point, over an evenly spaced sample of
/// at most 1000 points: a scale hint for error messages ("the point spacing is about X mm").
pub(crate) fn typical_spacing(cloud: &PointCloud) -> Option<f64> {
    seamflow_core::spacing::sampled_spacing(cloud, 1000)
}

#[cfg(test)]
pub(crate) mod testutil {
    //! Small deterministic generators for the filter tests.

    use std::sync::Arc;

    use nalgebra::Point3;
    use seamflow_core::stage::{Inputs, Outputs, StageContext, StageError};
    use seamflow_core::{PointCloud, Value};

    pub use seamflow_core::rng::{Random, SplitMix64};

    pub use seamflow_core::cpu::cpu_seconds;

    pub fn cloud(points: Vec<Point3<f32>>) -> PointCloud {
        PointCloud::from_points(points)
    }

    /// Run a registered stage with JSON parameters on one input cloud.
    pub fn run_stage(
        name: &str,
        params: serde_json::Value,
        input: PointCloud,
    ) -> Result<(Outputs, StageContext), StageError> {
        let reg = seamflow_core::registry::Registry::builtin();
        let map = params.as_object().cloned().unwrap_or_default();
        let stage = reg
            .instantiate(name, &map)
            .map_err(|e| StageError::failed(e.to_string()))?;
        let inputs = Inputs::new().with("cloud", Value::Cloud(Arc::new(input)));
        let mut ctx = StageContext::new("test", None);
        let out = stage.run(&inputs, &mut ctx)?;
        Ok((out, ctx))
    }

    /// The cloud on output `port`.
    pub fn out_cloud(out: &Outputs, port: &str) -> Arc<PointCloud> {
        match out.get(port) {
            Some(Value::Cloud(c)) => c.clone(),
            other => panic!("output `{port}` is not a cloud: {other:?}"),
        }
    }

    /// The parameter error the registry gives for `params`, as text.
    pub fn param_error(name: &str, params: serde_json::Value) -> String {
        let reg = seamflow_core::registry::Registry::builtin();
        let map = params.as_object().cloned().unwrap_or_default();
        match reg.instantiate(name, &map) {
            Ok(_) => panic!("{name} accepted {params}"),
            Err(e) => e.to_string(),
        }
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::Point3;

    use super::*;

    #[test]
    fn morton_order_is_a_permutation_and_scatter_inverts_it() {
        let pts: Vec<Point3<f32>> = (0..1000)
            .map(|i| Point3::new((i * 7919 % 1000) as f32, (i % 10) as f32, 0.0))
            .collect();
        let c = PointCloud::from_points(pts);
        let order = seamflow_core::grid::morton_order(c.points());
        let mut sorted = order.clone();
        sorted.sort();
        assert_eq!(sorted, (0..1000).collect::<Vec<u32>>());
        let vals: Vec<u32> = order.iter().map(|&i| i * 2).collect();
        assert_eq!(
            scatter(&order, vals),
            (0..1000).map(|i| i * 2).collect::<Vec<u32>>()
        );
    }
}
