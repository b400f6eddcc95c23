//! `StatisticalOutlierRemoval`: drop points whose neighbourhood is unusually sparse.
//!
//! Definition, matching PCL's `pcl::StatisticalOutlierRemoval` (`applyFilterIndices`, PCL ≥
//! 1.11) exactly:
//! - for every point, d̄ᵢ = the mean Euclidean distance to its `mean_k` nearest neighbours,
//!   the point itself excluded (PCL searches `mean_k + 1` and skips the first result; a
//!   duplicate at distance 0 may stand in for the point — the sum is the same);
//! - μ = mean of all d̄ᵢ, σ = their *sample* standard deviation (divisor n − 1);
//! - keep point i iff d̄ᵢ ≤ μ + `std_ratio`·σ (PCL removes `d̄ᵢ > threshold`).
//!
//! Open3D's `remove_statistical_outlier(nb_neighbors, std_ratio)` differs in two ways:
//! its k-NN search *includes* the point itself (distance 0) and divides by `nb_neighbors`, so
//! its d̄ᵢ is ours for `mean_k = nb_neighbors − 1` times the constant (k−1)/k — a constant
//! that scales μ and σ alike and so selects the same points; and it keeps strictly below the
//! threshold (`<`) and drops points with d̄ᵢ = 0 (all neighbours coincident). Both also use
//! the sample standard deviation. So Open3D's `nb_neighbors = 21` equals our `mean_k = 20`,
//! up to exact ties and fully duplicated points (tested below).

use seamflow_core::params::Range;
use seamflow_core::stage::{Inputs, Outputs, PortSpec, Stage, StageContext, StageError};
use seamflow_core::{PointCloud, stage_params};

use seamflow_core::knn::KnnGrid;

use super::{FilterError, finite_input, in_range, outlier_outputs, outlier_ports};

stage_params! {
    /// Statistical outlier removal as PCL's `StatisticalOutlierRemoval`: mean distance to the
    /// `mean_k` nearest neighbours (point itself excluded); drop a point when that exceeds
    /// the global mean + `std_ratio` × sample standard deviation. Open3D's `nb_neighbors` is
    /// our `mean_k` + 1.
    pub struct StatisticalOutlierRemoval {
        /// Number of nearest neighbours (excluding the point itself) averaged per point.
        mean_k: usize = 20, unit "" range >= 1,
        /// Standard-deviation multiplier of the distance threshold.
        std_ratio: f64 = 2.0, unit "" range >= 0.0,
    }
}

impl Stage for StatisticalOutlierRemoval {
    fn inputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::cloud("cloud", "cloud to clean")]
    }
    fn outputs(&self) -> Vec<PortSpec> {
        outlier_ports()
    }
    fn run(&self, inputs: &Inputs, ctx: &mut StageContext) -> Result<Outputs, StageError> {
        let cloud = finite_input(inputs, "cloud", ctx)?;
        let r = statistical_outliers(&cloud, self.mean_k, self.std_ratio)?;
        ctx.metric("mean_knn_distance", r.mean, "mm");
        ctx.metric("std_knn_distance", r.std, "mm");
        ctx.metric("distance_threshold", r.threshold, "mm");
        Ok(outlier_outputs(&cloud, &r.inliers, &r.outliers, ctx))
    }
}

fn check_params(mean_k: usize, std_ratio: f64) -> Result<(), FilterError> {
    in_range("mean_k", mean_k as f64, "", Range::ge(1.0))?;
    in_range("std_ratio", std_ratio, "", Range::ge(0.0))
}

/// The outcome of [`statistical_outliers`].
#[derive(Debug, Clone, PartialEq)]
pub struct SorResult {
    /// Kept point indices, ascending.
    pub inliers: Vec<u32>,
    /// Removed point indices, ascending.
    pub outliers: Vec<u32>,
    /// μ, the mean of the per-point mean neighbour distances (mm).
    pub mean: f64,
    /// σ, their sample standard deviation (mm).
    pub std: f64,
    /// μ + std_ratio·σ (mm).
    pub threshold: f64,
}

/// For every point, the mean distance to its `k` nearest neighbours, itself excluded.
///
/// Needs every point finite and at least `k + 1` points.
pub fn mean_knn_distances(cloud: &PointCloud, k: usize) -> Result<Vec<f64>, FilterError> {
    if k == 0 {
        return Err(FilterError::param("mean_k", "must be at least 1"));
    }
    if cloud.len() < k + 1 {
        return Err(FilterError::data(format!(
            "mean_k = {k} needs at least {} points; the cloud has {}",
            k + 1,
            cloud.len()
        )));
    }
    let grid = KnnGrid::new(cloud.points(), k + 1);
    Ok(grid.map(
        || (),
        |_, _, nb| {
            // The first neighbour is the point itself (or a duplicate at distance 0).
            let sum: f64 = nb.iter().skip(1).map(|n| f64::from(n.d2).sqrt()).sum();
            sum / k as f64
        },
    ))
}

/// Split `cloud` into inliers and outliers by PCL's statistical rule (see the module doc).
pub fn statistical_outliers(
    cloud: &PointCloud,
    mean_k: usize,
    std_ratio: f64,
) -> Result<SorResult, FilterError> {
    check_params(mean_k, std_ratio)?;
    let d = mean_knn_distances(cloud, mean_k)?;
    let (mean, std) = mean_and_sample_std(&d);
    let threshold = mean + std_ratio * std;
    let (mut inliers, mut outliers) = (Vec::with_capacity(d.len()), Vec::new());
    for (i, &di) in d.iter().enumerate() {
        if di <= threshold {
            inliers.push(i as u32);
        } else {
            outliers.push(i as u32);
        }
    }
    Ok(SorResult {
        inliers,
        outliers,
        mean,
        std,
        threshold,
    })
}

/// Mean and sample (n − 1) standard deviation, two-pass; sequential, so bit-identical on
/// any number of threads. `values` has at least two elements.
fn mean_and_sample_std(values: &[f64]) -> (f64, f64) {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let ss: f64 = values.iter().map(|v| (v - mean) * (v - mean)).sum();
    (mean, (ss / (n - 1.0)).sqrt())
}

#[cfg(test)]
mod tests {
    use nalgebra::Point3;
    use serde_json::json;

    use super::*;
    use crate::filters::testutil::{Random, SplitMix64, cloud, out_cloud, param_error, run_stage};

    /// Mean distance to the k nearest other points, by brute force (squared distances in f32
    /// as the kd-tree computes them).
    fn brute_mean_dists(pts: &[Point3<f32>], k: usize, include_self: bool) -> Vec<f64> {
        pts.iter()
            .enumerate()
            .map(|(i, p)| {
                let mut d: Vec<f32> = pts
                    .iter()
                    .enumerate()
                    .filter(|&(j, _)| include_self || j != i)
                    .map(|(_, q)| (p - q).norm_squared())
                    .collect();
                d.sort_by(f32::total_cmp);
                d.iter().take(k).map(|&v| f64::from(v).sqrt()).sum::<f64>() / k as f64
            })
            .collect()
    }

    /// PCL's rule, written out from its definition.
    fn brute_pcl(pts: &[Point3<f32>], k: usize, ratio: f64) -> Vec<u32> {
        let d = brute_mean_dists(pts, k, false);
        let n = d.len() as f64;
        let mean = d.iter().sum::<f64>() / n;
        let var = d.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
        let t = mean + ratio * var.sqrt();
        (0..pts.len() as u32)
            .filter(|&i| d[i as usize] <= t)
            .collect()
    }

    /// Open3D's rule (self included in the k-NN, strict threshold, zero means dropped).
    fn brute_open3d(pts: &[Point3<f32>], nb: usize, ratio: f64) -> Vec<u32> {
        let d = brute_mean_dists(pts, nb, true);
        let valid = d.len() as f64;
        let mean = d.iter().filter(|&&v| v > 0.0).sum::<f64>() / valid;
        let sq = d
            .iter()
            .filter(|&&v| v > 0.0)
            .map(|v| (v - mean).powi(2))
            .sum::<f64>();
        let t = mean + ratio * (sq / (valid - 1.0)).sqrt();
        (0..pts.len() as u32)
            .filter(|&i| d[i as usize] > 0.0 && d[i as usize] < t)
            .collect()
    }

    /// A noisy 40×40 mm plane patch (z ≈ 0) with `far` outliers 5–20 mm above or below it.
    fn plane_with_outliers(n: usize, far: usize, seed: u64) -> (Vec<Point3<f32>>, usize) {
        let mut rng = SplitMix64(seed);
        let mut v: Vec<Point3<f32>> = (0..n)
            .map(|_| {
                Point3::new(
                    rng.range(0.0, 40.0) as f32,
                    rng.range(0.0, 40.0) as f32,
                    (0.02 * rng.gaussian()) as f32,
                )
            })
            .collect();
        for _ in 0..far {
            let s = if rng.uniform() < 0.5 { -1.0 } else { 1.0 };
            v.push(Point3::new(
                rng.range(0.0, 40.0) as f32,
                rng.range(0.0, 40.0) as f32,
                (s * rng.range(5.0, 20.0)) as f32,
            ));
        }
        (v, n)
    }

    #[test]
    fn removes_planted_outliers_and_keeps_the_plane() {
        let (pts, n) = plane_with_outliers(20_000, 50, 1);
        let c = cloud(pts);
        let (out, ctx) = run_stage(
            "StatisticalOutlierRemoval",
            json!({"mean_k": 20, "std_ratio": 2.0}),
            c,
        )
        .unwrap();
        let inl = out_cloud(&out, "cloud");
        let outl = out_cloud(&out, "outliers");
        // Every planted outlier is removed ...
        assert!(outl.points().iter().filter(|p| p.z.abs() >= 5.0).count() == 50);
        assert!(inl.points().iter().all(|p| p.z.abs() < 5.0));
        // ... and all but a sliver of the plane (its sparsest corners) survives.
        assert!(inl.len() as f64 > 0.99 * n as f64, "kept {}", inl.len());
        assert_eq!(ctx.log().counts["outliers"] as usize, outl.len());
        assert_eq!(inl.len() + outl.len(), n + 50);
    }

    #[test]
    fn matches_the_brute_force_pcl_definition() {
        for (seed, k, ratio) in [(2, 8, 1.0), (3, 3, 0.5), (4, 15, 2.0)] {
            let (pts, _) = plane_with_outliers(600, 12, seed);
            let got = statistical_outliers(&cloud(pts.clone()), k, ratio).unwrap();
            assert_eq!(got.inliers, brute_pcl(&pts, k, ratio), "seed {seed} k {k}");
            let all: Vec<u32> = (0..pts.len() as u32).collect();
            let mut both = [got.inliers.clone(), got.outliers.clone()].concat();
            both.sort();
            assert_eq!(both, all);
        }
    }

    /// The previous implementation: one kiddo `nearest_n` query per point.
    fn kdtree_mean_dists(c: &PointCloud, k: usize) -> Vec<f64> {
        let tree = c.kdtree();
        let mut buf = Vec::new();
        c.points()
            .iter()
            .map(|p| {
                tree.knn(p, k + 1, &mut buf);
                buf.iter()
                    .skip(1)
                    .map(|&(_, d2)| f64::from(d2).sqrt())
                    .sum::<f64>()
                    / k as f64
            })
            .collect()
    }

    #[test]
    fn equals_the_kdtree_reference_bit_for_bit() {
        // A scan-sized patch far from the origin with planted outliers, a collinear run and a
        // stack of duplicates: every per-point mean, and so the split, is identical.
        let (mut pts, _) = plane_with_outliers(30_000, 60, 12);
        for p in &mut pts {
            *p = Point3::new(p.x + 812.5, p.y - 431.25, p.z + 97.0);
        }
        pts.extend((0..200).map(|i| Point3::new(900.0 + 0.37 * i as f32, -500.0, 50.0)));
        pts.extend(std::iter::repeat_n(Point3::new(830.0f32, -420.0, 97.0), 40));
        let c = cloud(pts);
        for k in [1, 20, 50] {
            let want = kdtree_mean_dists(&c, k);
            assert_eq!(mean_knn_distances(&c, k).unwrap(), want, "k {k}");
        }
        let r = statistical_outliers(&c, 20, 2.0).unwrap();
        let d = kdtree_mean_dists(&c, 20);
        let (m, s) = mean_and_sample_std(&d);
        let want: Vec<u32> = (0..d.len() as u32)
            .filter(|&i| d[i as usize] <= m + 2.0 * s)
            .collect();
        assert_eq!(r.inliers, want);
    }

    #[test]
    fn collinear_points_and_exactly_k_plus_one_points() {
        // k + 1 points on a line: each point's neighbours are all the others.
        let pts: Vec<Point3<f32>> = (0..6).map(|i| Point3::new(i as f32, 0.0, 0.0)).collect();
        let d = mean_knn_distances(&cloud(pts), 5).unwrap();
        let want = [15.0, 11.0, 9.0, 9.0, 11.0, 15.0].map(|v: f64| v / 5.0);
        for (a, b) in d.iter().zip(want) {
            assert!((a - b).abs() < 1e-12, "{d:?}");
        }
    }

    #[test]
    fn open3d_nb_neighbors_is_mean_k_plus_one() {
        let (pts, _) = plane_with_outliers(600, 12, 5);
        for k in [4, 10] {
            let ours = statistical_outliers(&cloud(pts.clone()), k, 1.5).unwrap();
            assert_eq!(ours.inliers, brute_open3d(&pts, k + 1, 1.5), "k {k}");
        }
    }

    #[test]
    fn the_standard_deviation_is_the_sample_one() {
        // k = 1 on a line 0, 1, 2, 3, 4, 10: d = [1, 1, 1, 1, 1, 6], μ = 11/6,
        // Σ(d − μ)² = 125/6; σ = 2.0412 (n − 1) or 1.8634 (n). The far point is kept iff
        // 6 ≤ μ + r·σ: r ≥ 2.0412 with the sample σ, r ≥ 2.2361 with the population one.
        let pts: Vec<Point3<f32>> = [0.0, 1.0, 2.0, 3.0, 4.0, 10.0]
            .iter()
            .map(|&x| Point3::new(x, 0.0, 0.0))
            .collect();
        let r = statistical_outliers(&cloud(pts.clone()), 1, 2.1).unwrap();
        assert!((r.mean - 11.0 / 6.0).abs() < 1e-12);
        assert!((r.std - (125.0f64 / 30.0).sqrt()).abs() < 1e-12);
        assert!(r.outliers.is_empty(), "sample σ keeps x = 10 at r = 2.1");
        let r = statistical_outliers(&cloud(pts), 1, 2.0).unwrap();
        assert_eq!(r.outliers, vec![5]);
    }

    #[test]
    fn duplicates_count_as_neighbours_at_distance_zero() {
        // Five copies of one point and one point 1 mm away: k = 4 for a copy sees 4 zeros.
        let mut pts = vec![Point3::new(0.0f32, 0.0, 0.0); 5];
        pts.push(Point3::new(1.0, 0.0, 0.0));
        let d = mean_knn_distances(&cloud(pts), 4).unwrap();
        assert_eq!(&d[..5], &[0.0; 5]);
        assert!((d[5] - 1.0).abs() < 1e-12);
    }

    #[test]
    fn too_few_points_and_bad_parameters_are_errors() {
        let c = cloud(vec![Point3::origin(), Point3::new(1.0, 0.0, 0.0)]);
        let err = statistical_outliers(&c, 2, 1.0).unwrap_err();
        assert!(err.to_string().contains("at least 3 points"), "{err}");
        let e = param_error("StatisticalOutlierRemoval", json!({"mean_k": 0}));
        assert!(e.contains("`mean_k`"), "{e}");
        let e = param_error("StatisticalOutlierRemoval", json!({"std_ratio": -1.0}));
        assert!(e.contains("`std_ratio`"), "{e}");
        let err = run_stage("StatisticalOutlierRemoval", json!({}), cloud(vec![])).unwrap_err();
        assert!(err.to_string().contains("input `cloud`"), "{err}");
    }

    #[test]
    fn nan_points_are_dropped_before_the_tree() {
        let (mut pts, _) = plane_with_outliers(500, 5, 9);
        pts.insert(17, Point3::new(f32::NAN, 1.0, 1.0));
        pts.push(Point3::new(1.0, f32::NEG_INFINITY, 1.0));
        let (out, ctx) = run_stage(
            "StatisticalOutlierRemoval",
            json!({"mean_k": 8}),
            cloud(pts),
        )
        .unwrap();
        assert_eq!(ctx.log().counts["non_finite_dropped"], 2);
        let total = out_cloud(&out, "cloud").len() + out_cloud(&out, "outliers").len();
        assert_eq!(total, 505);
    }
}
