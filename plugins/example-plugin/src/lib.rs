//! An out-of-tree seamflow plugin: a `cdylib` that `seamflow` loads at run time
//! (`seamflow run --plugin target/release/libseamflow_example_plugin.so`, or
//! `plugins: [...]` in a graph file), across the C ABI of `seamflow_core::plugin`.
//!
//! - [`KnnDensity`]: local point density from the k-th nearest neighbour's distance.
//! - [`KnnSurfaceVariation`]: PCA surface variation of the k nearest neighbours (and,
//!   optionally, their normals).
//!
//! The unit tests register the stages in-process through the same ABI path
//! (`seamflow_core::plugin::register_local`); `core/tests/plugin_load.rs` and
//! `cli/tests/plugins.rs` load it for real, as `examples/example_plugin_for_tests.rs` (this
//! source once more, as an example target that `cargo test` builds).

mod density;
mod variation;

pub use density::KnnDensity;
pub use variation::KnnSurfaceVariation;

seamflow_plugin_api::declare_plugin! {
    name: "seamflow-example-plugin",
    version: env!("CARGO_PKG_VERSION"),
    stages: [KnnDensity, KnnSurfaceVariation],
}

/// The one port, `cloud`, of a cloud → cloud stage.
pub(crate) fn cloud_port(doc: &str) -> Vec<seamflow_plugin_api::PortDecl> {
    vec![seamflow_plugin_api::PortDecl::new("cloud", "Cloud", doc)]
}

/// The cloud's positions as the core's kd-tree wants them, refusing non-finite ones (the
/// kd-tree cannot index them).
pub(crate) fn points(
    cloud: &seamflow_plugin_api::Cloud<'_>,
) -> Result<Vec<nalgebra::Point3<f32>>, String> {
    let pts = cloud.points();
    if let Some(i) = pts.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
        let [x, y, z] = pts[i];
        return Err(format!(
            "point {i} is not finite ({x}, {y}, {z}); drop non-finite points first"
        ));
    }
    Ok(pts.iter().map(|&p| p.into()).collect())
}

#[cfg(test)]
pub(crate) mod testutil {
    use nalgebra::Point3;
    use seamflow_core::plugin::register_local;
    use seamflow_core::registry::Registry;
    use seamflow_core::stage::{Inputs, StageContext};
    use seamflow_core::{PointCloud, Value};
    use std::sync::Arc;

    /// A registry with this plugin's stages registered through the ABI path.
    pub fn registry() -> Registry {
        let decl = seamflow_plugin_api::plugin_decl!(
            "seamflow-example-plugin",
            env!("CARGO_PKG_VERSION"),
            [super::KnnDensity, super::KnnSurfaceVariation]
        );
        let mut r = Registry::builtin();
        register_local(&decl, &mut r).unwrap();
        r
    }

    /// Run `stage` with `params` (JSON object text) on `cloud`.
    pub fn run(
        stage: &str,
        params: &str,
        cloud: PointCloud,
    ) -> Result<(PointCloud, StageContext), String> {
        let params: serde_json::Map<String, serde_json::Value> =
            serde_json::from_str(params).unwrap();
        let s = registry()
            .instantiate(stage, &params)
            .map_err(|e| e.to_string())?;
        let mut ctx = StageContext::new("t", None);
        let out = s
            .run(
                &Inputs::new().with("cloud", Value::Cloud(Arc::new(cloud))),
                &mut ctx,
            )
            .map_err(|e| e.to_string())?;
        match out.get("cloud") {
            Some(Value::Cloud(c)) => Ok(((**c).clone(), ctx)),
            other => panic!("no cloud output: {other:?}"),
        }
    }

    /// Deterministic pseudo-random points in a 10 mm box.
    pub fn random_points(n: usize, seed: u64) -> Vec<Point3<f32>> {
        use seamflow_core::rng::{Random, SplitMix64};
        let mut g = SplitMix64(seed);
        let mut next = move || g.range(0.0, 10.0) as f32;
        (0..n)
            .map(|_| Point3::new(next(), next(), next()))
            .collect()
    }
}
