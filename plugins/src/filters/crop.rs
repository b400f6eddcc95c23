//! `CropBox`: keep the points inside (or outside) an axis-aligned box.
//!
//! Membership is PCL's `CropBox` (without its transform): a point is inside when
//! `min[a] <= p[a] <= max[a]` on every axis — both faces inclusive — and `negative` keeps the
//! complement (points strictly outside). Comparisons are made in f64, exactly for f32 points.
//!
//! A pass-through filter (PCL `PassThrough` on one field, the paper's "pass-through filter")
//! is this box with the other axes left wide open: keeping 0 ≤ z ≤ 100 mm is
//! `CropBox(min: [-1e9, -1e9, 0], max: [1e9, 1e9, 100])`; `negative: true` gives PCL's
//! `setNegative(true)`. Infinite bounds are accepted where the graph format can write them.

use rayon::prelude::*;
use seamflow_core::stage::{Inputs, Outputs, PortSpec, Stage, StageContext, StageError};
use seamflow_core::{PointCloud, stage_params};

use super::{FilterError, finite_input};

stage_params! {
    /// Keep the points inside an axis-aligned box, faces inclusive (PCL `CropBox`), or with
    /// `negative` the points outside. A pass-through filter on one axis is this box with the
    /// other two axes set wide (e.g. min: [-1e9, -1e9, 0], max: [1e9, 1e9, 100]).
    pub struct CropBox {
        /// Lower corner [x, y, z].
        min: Vec<f64> = Vec::new(), unit "mm",
        /// Upper corner [x, y, z]; each coordinate ≥ the same one of `min`.
        max: Vec<f64> = Vec::new(), unit "mm",
        /// Keep the points outside the box instead (PCL `setNegative`).
        negative: bool = false, unit "",
    }
}

impl Stage for CropBox {
    fn inputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::cloud("cloud", "cloud to crop")]
    }
    fn outputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::cloud(
            "cloud",
            "points inside the box (outside with `negative`), in input order",
        )]
    }
    /// Across parameters: `min` below `max` on every axis (and three finite numbers each).
    fn validate(&self) -> Result<(), String> {
        Aabb::new(&self.min, &self.max)
            .map(|_| ())
            .map_err(|e| e.to_string())
    }
    fn run(&self, inputs: &Inputs, ctx: &mut StageContext) -> Result<Outputs, StageError> {
        let cloud = finite_input(inputs, "cloud", ctx)?;
        let bx = Aabb::new(&self.min, &self.max)?;
        let out = crop_box(&cloud, &bx, self.negative)?;
        ctx.count("kept", out.len() as u64);
        ctx.count("removed", (cloud.len() - out.len()) as u64);
        Ok(Outputs::cloud(out))
    }
}

/// An axis-aligned box in mm, `min <= max` on every axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    pub min: [f64; 3],
    pub max: [f64; 3],
}

impl Aabb {
    /// A box from parameter vectors, checking lengths, NaN and `min <= max`.
    pub fn new(min: &[f64], max: &[f64]) -> Result<Self, FilterError> {
        let three = |name: &'static str, v: &[f64]| -> Result<[f64; 3], FilterError> {
            let a: [f64; 3] = v.try_into().map_err(|_| {
                FilterError::param(
                    name,
                    format!(
                        "must be [x, y, z] in mm (3 numbers), got {} numbers",
                        v.len()
                    ),
                )
            })?;
            if a.iter().any(|x| x.is_nan()) {
                return Err(FilterError::param(name, format!("has a NaN: {a:?}")));
            }
            Ok(a)
        };
        let (min, max) = (three("min", min)?, three("max", max)?);
        for a in 0..3 {
            if min[a] > max[a] {
                return Err(FilterError::param(
                    "max",
                    format!(
                        "{} = {} is below min {} = {}",
                        ["x", "y", "z"][a],
                        max[a],
                        ["x", "y", "z"][a],
                        min[a]
                    ),
                ));
            }
        }
        Ok(Self { min, max })
    }

    /// Whether `p` is inside, faces included (false for a non-finite point... unless the box
    /// is infinite, so callers drop non-finite points first).
    #[inline]
    pub fn contains(&self, p: &nalgebra::Point3<f32>) -> bool {
        let v = [f64::from(p.x), f64::from(p.y), f64::from(p.z)];
        (0..3).all(|a| self.min[a] <= v[a] && v[a] <= self.max[a])
    }
}

/// The points of `cloud` inside `bx` (outside with `negative`), attributes carried along.
///
/// Non-finite points are never kept. Errors when nothing would be kept.
pub fn crop_box(cloud: &PointCloud, bx: &Aabb, negative: bool) -> Result<PointCloud, FilterError> {
    let keep: Vec<u32> = cloud
        .points()
        .par_iter()
        .enumerate()
        .filter(|(_, p)| {
            p.x.is_finite() && p.y.is_finite() && p.z.is_finite() && bx.contains(p) != negative
        })
        .map(|(i, _)| i as u32)
        .collect();
    if keep.is_empty() {
        let bounds = cloud
            .bounds()
            .map(|(lo, hi)| {
                format!(
                    "[{}, {}, {}]..[{}, {}, {}]",
                    lo.x, lo.y, lo.z, hi.x, hi.y, hi.z
                )
            })
            .unwrap_or_else(|| "(empty)".into());
        return Err(FilterError::data(format!(
            "no point is {} the box {:?}..{:?} mm (the cloud spans {bounds} mm)",
            if negative { "outside" } else { "inside" },
            bx.min,
            bx.max
        )));
    }
    if keep.len() == cloud.len() {
        return Ok(cloud.clone());
    }
    Ok(cloud.select(&keep))
}

#[cfg(test)]
mod tests {
    use nalgebra::Point3;
    use serde_json::json;

    use super::*;
    use crate::filters::testutil::{Random, SplitMix64, cloud, out_cloud, param_error, run_stage};

    #[test]
    fn membership_is_exact_with_inclusive_faces() {
        let pts = vec![
            Point3::new(0.0, 0.0, 0.0),    // on the min corner: in
            Point3::new(1.0, 2.0, 3.0),    // on the max corner: in
            Point3::new(0.5, 1.0, 1.5),    // in
            Point3::new(1.0001, 1.0, 1.0), // just past max x: out
            Point3::new(0.5, -1e-6, 1.0),  // just below min y: out
            Point3::new(0.5, 1.0, 3.5),    // past max z: out
        ];
        let params = json!({"min": [0.0, 0.0, 0.0], "max": [1.0, 2.0, 3.0]});
        let c = cloud(pts.clone())
            .with_scalar("id", (0..6).map(|i| i as f32).collect())
            .unwrap();
        let (out, ctx) = run_stage("CropBox", params.clone(), c.clone()).unwrap();
        assert_eq!(
            out_cloud(&out, "cloud").scalar("id").unwrap(),
            &[0.0, 1.0, 2.0]
        );
        assert_eq!(ctx.log().counts["removed"], 3);

        let mut neg = params;
        neg["negative"] = json!(true);
        let (out, _) = run_stage("CropBox", neg, c).unwrap();
        assert_eq!(
            out_cloud(&out, "cloud").scalar("id").unwrap(),
            &[3.0, 4.0, 5.0]
        );
    }

    #[test]
    fn random_points_match_the_definition() {
        let mut rng = SplitMix64(1);
        let pts: Vec<Point3<f32>> = (0..10_000)
            .map(|_| {
                Point3::new(
                    rng.range(-10.0, 10.0) as f32,
                    rng.range(-10.0, 10.0) as f32,
                    rng.range(-10.0, 10.0) as f32,
                )
            })
            .collect();
        let bx = Aabb::new(&[-3.0, -1e9, 0.0], &[4.0, 1e9, 2.5]).unwrap();
        let got = crop_box(&cloud(pts.clone()), &bx, false).unwrap();
        let want: Vec<Point3<f32>> = pts
            .iter()
            .copied()
            .filter(|p| (-3.0..=4.0).contains(&p.x) && (0.0..=2.5).contains(&p.z))
            .collect();
        assert_eq!(got.points(), &want[..]);
    }

    #[test]
    fn non_finite_points_are_dropped_in_both_modes() {
        let pts = vec![
            Point3::new(0.5, 0.5, 0.5),
            Point3::new(f32::NAN, 0.5, 0.5),
            Point3::new(5.0, 0.5, f32::INFINITY),
            Point3::new(5.0, 5.0, 5.0),
        ];
        let bx = Aabb::new(&[0.0; 3], &[1.0; 3]).unwrap();
        assert_eq!(crop_box(&cloud(pts.clone()), &bx, false).unwrap().len(), 1);
        assert_eq!(crop_box(&cloud(pts.clone()), &bx, true).unwrap().len(), 1);
        let params = json!({"min": [0.0, 0.0, 0.0], "max": [1.0, 1.0, 1.0]});
        let (_, ctx) = run_stage("CropBox", params, cloud(pts)).unwrap();
        assert_eq!(ctx.log().counts["non_finite_dropped"], 2);
    }

    #[test]
    fn an_empty_result_is_an_error_not_an_empty_cloud() {
        let params = json!({"min": [10.0, 10.0, 10.0], "max": [11.0, 11.0, 11.0]});
        let err = run_stage("CropBox", params, cloud(vec![Point3::origin()])).unwrap_err();
        assert!(err.to_string().contains("no point is inside"), "{err}");
    }

    #[test]
    fn bad_boxes_are_refused_before_the_run() {
        let e = param_error("CropBox", json!({}));
        assert!(e.contains("`min`"), "{e}");
        let e = param_error(
            "CropBox",
            json!({"min": [0.0, 0.0], "max": [1.0, 1.0, 1.0]}),
        );
        assert!(e.contains("`min`") && e.contains("2 numbers"), "{e}");
        let e = param_error(
            "CropBox",
            json!({"min": [0.0, 0.0, 2.0], "max": [1.0, 1.0, 1.0]}),
        );
        assert!(e.contains("`max`") && e.contains("z"), "{e}");
        let err = run_stage(
            "CropBox",
            json!({"min": [0.0, 0.0, 0.0], "max": [1.0, 1.0, 1.0]}),
            cloud(vec![]),
        )
        .unwrap_err();
        assert!(err.to_string().contains("input `cloud`"), "{err}");
    }
}
