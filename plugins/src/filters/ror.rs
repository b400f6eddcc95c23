//! `RadiusOutlierRemoval`: drop points with too few neighbours within a radius.
//!
//! Definition: keep point i iff at least `min_neighbors` *other* points lie within `radius`
//! of it (distance ≤ radius). This is PCL's `pcl::RadiusOutlierRemoval` (PCL ≥ 1.11, whose
//! radius search counts the query point and removes `k <= min_pts`), and also Open3D's
//! `remove_radius_outlier(nb_points, radius)` (its count includes the point and it keeps
//! `count > nb_points`): both mean "`min_neighbors` neighbours besides the point itself", so
//! `min_neighbors` here equals PCL's `setMinNeighborsInRadius` and Open3D's `nb_points`.
//! (PCL before 1.11 counted the point itself as one of the neighbours.)
//!
//! Speed: instead of listing every neighbour within the radius, each point asks the kd-tree
//! for at most `min_neighbors + 1` nearest points (itself included) *within* the radius and
//! checks it got them all — the same test, with work bounded both by the count (however dense
//! the cloud) and by the radius (an isolated point costs almost nothing; an unbounded k-NN
//! search for it would grow until it reached the rest of the cloud).

use rayon::prelude::*;
use seamflow_core::params::Range;
use seamflow_core::stage::{Inputs, Outputs, PortSpec, Stage, StageContext, StageError};
use seamflow_core::{PointCloud, stage_params};

use super::{
    FilterError, finite_input, in_range, outlier_outputs, outlier_ports, scatter, typical_spacing,
};

stage_params! {
    /// Radius outlier removal as PCL's `RadiusOutlierRemoval` and Open3D's
    /// `remove_radius_outlier`: keep a point when at least `min_neighbors` other points lie
    /// within `radius` of it.
    pub struct RadiusOutlierRemoval {
        /// Search radius (inclusive).
        radius: f64 = 1.0, unit "mm" range > 0.0,
        /// Neighbours required within the radius, the point itself not counted.
        min_neighbors: usize = 2, unit "" range >= 1,
    }
}

impl Stage for RadiusOutlierRemoval {
    fn inputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::cloud("cloud", "cloud to clean")]
    }
    fn outputs(&self) -> Vec<PortSpec> {
        outlier_ports()
    }
    fn run(&self, inputs: &Inputs, ctx: &mut StageContext) -> Result<Outputs, StageError> {
        let cloud = finite_input(inputs, "cloud", ctx)?;
        let (inl, outl) = radius_outliers(&cloud, self.radius, self.min_neighbors)?;
        Ok(outlier_outputs(&cloud, &inl, &outl, ctx))
    }
}

fn check_params(radius: f64, min_neighbors: usize) -> Result<(), FilterError> {
    in_range("radius", radius, "mm", Range::gt(0.0))?;
    in_range("min_neighbors", min_neighbors as f64, "", Range::ge(1.0))
}

/// Indices (ascending) of the points with at least `min_neighbors` other points within
/// `radius`, and of the others. Every point must be finite.
///
/// Errors when no point qualifies, saying whether the radius is below the point spacing.
pub fn radius_outliers(
    cloud: &PointCloud,
    radius: f64,
    min_neighbors: usize,
) -> Result<(Vec<u32>, Vec<u32>), FilterError> {
    check_params(radius, min_neighbors)?;
    let k = min_neighbors + 1;
    let tree = cloud.kdtree();
    let pts = cloud.points();
    // queries in Morton order hit the same kd-tree leaves one after another (the result
    // is scattered back, so the order changes no result)
    let order = seamflow_core::grid::morton_order(pts);
    let keep: Vec<bool> = order
        .par_iter()
        .map_init(
            || Vec::with_capacity(k),
            |buf, &i| {
                tree.knn_within(&pts[i as usize], k, radius as f32, buf);
                buf.len() == k
            },
        )
        .collect();
    let keep = scatter(&order, keep);
    let (mut inl, mut outl) = (Vec::with_capacity(keep.len()), Vec::new());
    for (i, &kp) in keep.iter().enumerate() {
        if kp {
            inl.push(i as u32);
        } else {
            outl.push(i as u32);
        }
    }
    if inl.is_empty() {
        let spacing = typical_spacing(cloud)
            .map(|s| format!("; the typical nearest-neighbour distance is {s:.4} mm"))
            .unwrap_or_default();
        let any_neighbour = min_neighbors > 1
            && cloud
                .points()
                .par_iter()
                .any(|p| tree.count_within(p, radius as f32) > 1);
        return Err(FilterError::data(if any_neighbour {
            format!(
                "no point has {min_neighbors} neighbours within {radius} mm, so every point \
                 would be removed (lower `min_neighbors` or raise `radius`{spacing})"
            )
        } else {
            format!(
                "radius {radius} mm is so small that no point has a neighbour within it, so \
                 every point would be removed (raise `radius`{spacing})"
            )
        }));
    }
    Ok((inl, outl))
}

#[cfg(test)]
mod tests {
    use nalgebra::Point3;
    use serde_json::json;

    use super::*;
    use crate::filters::testutil::{Random, SplitMix64, cloud, out_cloud, param_error, run_stage};

    fn brute(pts: &[Point3<f32>], radius: f64, min_neighbors: usize) -> Vec<u32> {
        let r2 = (radius as f32) * (radius as f32);
        (0..pts.len())
            .filter(|&i| {
                let n = (0..pts.len())
                    .filter(|&j| j != i && (pts[i] - pts[j]).norm_squared() <= r2)
                    .count();
                n >= min_neighbors
            })
            .map(|i| i as u32)
            .collect()
    }

    fn random_cloud(n: usize, seed: u64) -> Vec<Point3<f32>> {
        let mut rng = SplitMix64(seed);
        (0..n)
            .map(|_| {
                Point3::new(
                    rng.range(0.0, 20.0) as f32,
                    rng.range(0.0, 20.0) as f32,
                    rng.range(0.0, 2.0) as f32,
                )
            })
            .collect()
    }

    #[test]
    fn matches_brute_force() {
        for (seed, r, m) in [(1, 0.8, 1), (2, 1.0, 3), (3, 1.5, 8), (4, 0.5, 2)] {
            let pts = random_cloud(1500, seed);
            let (inl, outl) = radius_outliers(&cloud(pts.clone()), r, m).unwrap();
            assert_eq!(inl, brute(&pts, r, m), "seed {seed}");
            assert_eq!(inl.len() + outl.len(), pts.len());
        }
    }

    #[test]
    fn the_point_itself_is_not_a_neighbour() {
        // Pairs 0.5 mm apart, 10 mm between pairs: each point has exactly one neighbour.
        let pts: Vec<Point3<f32>> = (0..6)
            .map(|i| Point3::new((i / 2) as f32 * 10.0 + (i % 2) as f32 * 0.5, 0.0, 0.0))
            .collect();
        let (inl, _) = radius_outliers(&cloud(pts.clone()), 0.5, 1).unwrap();
        assert_eq!(inl.len(), 6); // distance 0.5 = radius: inclusive
        let err = radius_outliers(&cloud(pts.clone()), 1.0, 2).unwrap_err();
        assert!(
            err.to_string().contains("no point has 2 neighbours"),
            "{err}"
        );
        // A lone point far from the pairs goes.
        let mut more = pts;
        more.push(Point3::new(100.0, 0.0, 0.0));
        let (out, ctx) = run_stage(
            "RadiusOutlierRemoval",
            json!({"radius": 0.6, "min_neighbors": 1}),
            cloud(more),
        )
        .unwrap();
        assert_eq!(out_cloud(&out, "cloud").len(), 6);
        assert_eq!(
            out_cloud(&out, "outliers").points(),
            &[Point3::new(100.0, 0.0, 0.0)]
        );
        assert_eq!(ctx.log().counts["outliers"], 1);
    }

    #[test]
    fn a_radius_below_the_spacing_is_a_clear_error() {
        let pts: Vec<Point3<f32>> = (0..100).map(|i| Point3::new(i as f32, 0.0, 0.0)).collect();
        let err = run_stage(
            "RadiusOutlierRemoval",
            json!({"radius": 0.1, "min_neighbors": 1}),
            cloud(pts),
        )
        .unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("no point has a neighbour"), "{msg}");
        assert!(msg.contains("1.0000 mm"), "{msg}");
    }

    #[test]
    fn bad_parameters_and_input_are_refused() {
        for r in [0.0, -2.0] {
            let e = param_error("RadiusOutlierRemoval", json!({ "radius": r }));
            assert!(e.contains("`radius`"), "{e}");
        }
        let e = param_error("RadiusOutlierRemoval", json!({"min_neighbors": 0}));
        assert!(e.contains("`min_neighbors`"), "{e}");
        let err = run_stage("RadiusOutlierRemoval", json!({}), cloud(vec![])).unwrap_err();
        assert!(err.to_string().contains("input `cloud`"), "{err}");
        let mut pts = random_cloud(200, 8);
        pts.push(Point3::new(f32::NAN, 0.0, 0.0));
        let (_, ctx) =
            run_stage("RadiusOutlierRemoval", json!({"radius": 3.0}), cloud(pts)).unwrap();
        assert_eq!(ctx.log().counts["non_finite_dropped"], 1);
    }
}
