//! `Merge`: concatenate any number of clouds (the fan-in after stitching).

use seamflow_core::stage::{Inputs, Outputs, PortSpec, Stage, StageContext, StageError};
use seamflow_core::{PointCloud, stage_params};

stage_params! {
    /// Concatenate clouds. Normals, colours and scalars survive where every input has them.
    pub struct Merge {}
}

impl Stage for Merge {
    fn inputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::cloud("clouds", "clouds to merge, any number").many()]
    }
    fn outputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::cloud("cloud", "all points of all inputs")]
    }
    fn run(&self, inputs: &Inputs, ctx: &mut StageContext) -> Result<Outputs, StageError> {
        let clouds = inputs.clouds("clouds")?;
        if clouds.is_empty() {
            return Err(StageError::Input {
                port: "clouds".into(),
                msg: "no clouds connected".into(),
            });
        }
        let refs: Vec<&PointCloud> = clouds.iter().map(|c| c.as_ref()).collect();
        // Checked before concatenating: the output is as big as all inputs together.
        let need: u128 = refs.iter().map(|c| bytes_of(c)).sum();
        seamflow_core::budget::check(need, || {
            format!(
                "merging {} clouds ({} points)",
                refs.len(),
                refs.iter().map(|c| c.len()).sum::<usize>()
            )
        })
        .map_err(|e| StageError::failed(e.to_string()))?;
        let merged = PointCloud::concat(&refs);
        ctx.count("merged_clouds", refs.len() as u64);
        Ok(Outputs::cloud(merged))
    }
}

/// The bytes a cloud's arrays take (positions, normals, colours, scalars).
fn bytes_of(c: &PointCloud) -> u128 {
    let per_point = 12
        + if c.normals().is_some() { 12 } else { 0 }
        + if c.colors().is_some() { 3 } else { 0 }
        + 4 * c.scalars().len();
    c.len() as u128 * per_point as u128
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use nalgebra::Point3;
    use seamflow_core::Value;
    use seamflow_core::registry::Registry;

    use super::*;

    #[test]
    fn merges_all_inputs_and_is_registered() {
        let reg = Registry::builtin();
        let stage = reg.instantiate("Merge", &Default::default()).unwrap();
        let a = PointCloud::from_points(vec![Point3::origin()]);
        let b =
            PointCloud::from_points(vec![Point3::new(1.0, 0.0, 0.0), Point3::new(2.0, 0.0, 0.0)]);
        let inputs = Inputs::new()
            .with("clouds", Value::Cloud(Arc::new(a)))
            .with("clouds", Value::Cloud(Arc::new(b)));
        let mut ctx = StageContext::new("m", None);
        let out = stage.run(&inputs, &mut ctx).unwrap();
        assert_eq!(out.get("cloud").unwrap().size(), 3);
    }
}
