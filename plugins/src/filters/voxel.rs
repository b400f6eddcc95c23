//! `VoxelGrid`: one point per occupied voxel, at the centroid of the points inside it.
//!
//! The definition is PCL's `pcl::VoxelGrid` (`filters/impl/voxel_grid.hpp`): voxel
//! boundaries lie at integer multiples of `leaf` (the grid is anchored at the origin, not at
//! the cloud), a point on a boundary belongs to the upper voxel (`floor`), voxels with fewer
//! than `min_points_per_voxel` points are dropped, and the output is ordered by voxel with x
//! varying fastest, then y, then z — PCL's order, so outputs can be compared point by point.
//! Attributes follow PCL's `CentroidPoint`: normals are summed and renormalised, colours and
//! scalars averaged.
//!
//! Where we differ from PCL, on purpose:
//! - PCL refuses (returns the input unchanged) when the grid has more than 2³¹ cells. Here cell
//!   keys are `i64` per axis, computed in f64 relative to the cloud's lowest voxel, and packed
//!   into a `u64`, a `u128` or an (z, y, x) triple, whichever holds the grid: any leaf works
//!   as long as each axis has fewer than 2⁶² cells (otherwise a clear error). Memory does not
//!   grow with the grid, only with the number of points (the cells are sorted, never allocated).
//! - A voxel whose normals cancel out (sum of length zero) keeps its first point's normal;
//!   PCL writes a zero normal there, which is not a direction.
//! - Coordinates are divided by `leaf` in f64 (PCL multiplies by 1/leaf in f32), so boundary
//!   cases are decided more exactly.
//!
//! Speed: keys are computed in parallel, (key, index) pairs sorted — by a stable LSD radix
//! sort for `u64` keys, rayon's parallel unstable sort otherwise (the index makes every pair
//! distinct, so the order — and every float sum — is the same on any number of threads) —
//! then each run of equal keys is reduced in parallel. On 1M points this beats a
//! `HashMap<u64, accumulator>` (see the ignored test `sort_vs_hashmap_timing`).

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;
use seamflow_core::stage::{Inputs, Outputs, PortSpec, Stage, StageContext, StageError};
use seamflow_core::{PointCloud, stage_params};

use super::{FilterError, finite_input, positive};

stage_params! {
    /// Voxel-grid down-sampling (PCL `VoxelGrid`): one point per occupied voxel, at the
    /// centroid of its points; normals averaged and renormalised, colours and scalars averaged.
    /// Voxel boundaries at integer multiples of `leaf`; output in PCL's voxel order.
    pub struct VoxelGrid {
        /// Edge length of a cubic voxel.
        leaf: f64 = 1.0, unit "mm",
        /// Voxels with fewer points than this are dropped (PCL `setMinimumPointsNumberPerVoxel`).
        min_points_per_voxel: usize = 1, unit "",
    }
}

#[typetag::deserialize]
impl Stage for VoxelGrid {
    fn inputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::cloud("cloud", "cloud to down-sample")]
    }
    fn outputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::cloud(
            "cloud",
            "one point per occupied voxel (centroid), in voxel order",
        )]
    }
    fn validate(&self) -> Result<(), String> {
        check_params(self.leaf, self.min_points_per_voxel).map_err(|e| e.to_string())
    }
    fn run(&self, inputs: &Inputs, ctx: &mut StageContext) -> Result<Outputs, StageError> {
        let cloud = finite_input(inputs, "cloud", ctx)?;
        let out = voxel_downsample(&cloud, self.leaf, self.min_points_per_voxel)?;
        ctx.count("input_points", cloud.len() as u64);
        ctx.count("voxels", out.len() as u64);
        Ok(Outputs::cloud(out))
    }
}

fn check_params(leaf: f64, min_points: usize) -> Result<(), FilterError> {
    positive("leaf", leaf, "mm")?;
    if min_points == 0 {
        return Err(FilterError::param(
            "min_points_per_voxel",
            "must be at least 1",
        ));
    }
    Ok(())
}

/// The largest number of cells allowed along one axis (keys and their differences stay far
/// inside `i64`, and f64 represents every such integer boundary exactly enough to compare).
const MAX_CELLS_PER_AXIS: f64 = (1u64 << 62) as f64;

/// The grid that covers a cloud: the lowest occupied cell per axis and the cell counts.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Grid {
    leaf: f64,
    lo: [i64; 3],
    dims: [u64; 3],
}

impl Grid {
    fn covering(lo: [f64; 3], hi: [f64; 3], leaf: f64) -> Result<Self, FilterError> {
        let mut g = Grid {
            leaf,
            lo: [0; 3],
            dims: [0; 3],
        };
        for a in 0..3 {
            let (klo, khi) = ((lo[a] / leaf).floor(), (hi[a] / leaf).floor());
            if !(klo.abs() < MAX_CELLS_PER_AXIS && khi.abs() < MAX_CELLS_PER_AXIS) {
                return Err(FilterError::param(
                    "leaf",
                    format!(
                        "{leaf} mm is too small for coordinates up to {:.6e} mm along {}: \
                         the voxel index would exceed 2^62 (use a larger leaf)",
                        lo[a].abs().max(hi[a].abs()),
                        ["x", "y", "z"][a]
                    ),
                ));
            }
            // Both are integers with |k| < 2^62, so the casts are exact and khi - klo fits.
            g.lo[a] = klo as i64;
            g.dims[a] = (khi as i64 - klo as i64) as u64 + 1;
        }
        Ok(g)
    }

    /// The cell offsets (x, y, z) of a finite point inside the covered bounds.
    #[inline]
    fn cell(&self, p: &Point3<f32>) -> [u64; 3] {
        let c = |v: f32, a: usize| {
            let k = floor_i64(f64::from(v) / self.leaf) - self.lo[a];
            // Division by a positive leaf and floor are monotone, so k is in range for points
            // inside the bounds; the clamp only guards against misuse.
            k.clamp(0, self.dims[a] as i64 - 1) as u64
        };
        [c(p.x, 0), c(p.y, 1), c(p.z, 2)]
    }
}

/// `t.floor() as i64` for |t| < 2⁶², without the libm call `floor` compiles to on baseline
/// x86-64 (no SSE4.1 `roundsd`): truncate, then step down for negative non-integers.
#[inline]
fn floor_i64(t: f64) -> i64 {
    let k = t as i64;
    if (k as f64) > t { k - 1 } else { k }
}

/// Down-sample `cloud` to the centroids of its occupied voxels (see the module doc).
///
/// Points with a non-finite coordinate are skipped. Errors when the leaf is not a positive
/// number, when it is so small that a voxel index would not fit, or when no voxel has
/// `min_points` points.
pub fn voxel_downsample(
    cloud: &PointCloud,
    leaf: f64,
    min_points: usize,
) -> Result<PointCloud, FilterError> {
    check_params(leaf, min_points)?;
    let pts = cloud.points();
    let finite = |p: &Point3<f32>| p.x.is_finite() && p.y.is_finite() && p.z.is_finite();
    let (lo, hi) = pts
        .par_iter()
        .filter(|p| finite(p))
        .fold(
            || ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]),
            |(mut lo, mut hi), p| {
                for (a, v) in [p.x, p.y, p.z].into_iter().enumerate() {
                    lo[a] = lo[a].min(f64::from(v));
                    hi[a] = hi[a].max(f64::from(v));
                }
                (lo, hi)
            },
        )
        .reduce(
            || ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]),
            |(l1, h1), (l2, h2)| {
                (
                    [0, 1, 2].map(|a| l1[a].min(l2[a])),
                    [0, 1, 2].map(|a| h1[a].max(h2[a])),
                )
            },
        );
    if lo[0] > hi[0] {
        return Err(FilterError::data("the cloud has no finite point"));
    }
    let grid = Grid::covering(lo, hi, leaf)?;
    let [dx, dy, dz] = grid.dims;
    let runs = if dx.checked_mul(dy).and_then(|v| v.checked_mul(dz)).is_some() {
        let key = |[x, y, z]: [u64; 3]| (z * dy + y) * dx + x;
        sorted_runs(cloud, &grid, min_points, key, radix_sort)
    } else if (dx as u128)
        .checked_mul(dy as u128)
        .and_then(|v| v.checked_mul(dz as u128))
        .is_some()
    {
        let (dx, dy) = (dx as u128, dy as u128);
        let key = |[x, y, z]: [u64; 3]| (z as u128 * dy + y as u128) * dx + x as u128;
        sorted_runs(cloud, &grid, min_points, key, compare_sort)
    } else {
        let key = |[x, y, z]: [u64; 3]| (z, y, x);
        sorted_runs(cloud, &grid, min_points, key, compare_sort)
    };
    if runs.is_empty() {
        return Err(FilterError::data(format!(
            "no voxel of {leaf} mm holds {min_points} points or more (lower \
             `min_points_per_voxel` or raise `leaf`)"
        )));
    }
    Ok(reduce_runs(cloud, &runs))
}

/// Point indices grouped by voxel: `order` holds every finite point index sorted by voxel
/// key, `spans` the [start, end) range of each kept voxel in that order.
struct Runs {
    order: Vec<u32>,
    spans: Vec<(u32, u32)>,
}

impl Runs {
    fn is_empty(&self) -> bool {
        self.spans.is_empty()
    }
    fn members(&self, s: (u32, u32)) -> &[u32] {
        &self.order[s.0 as usize..s.1 as usize]
    }
}

fn sorted_runs<K, F>(
    cloud: &PointCloud,
    grid: &Grid,
    min_points: usize,
    key: F,
    sort: fn(&mut Vec<(K, u32)>),
) -> Runs
where
    K: Ord + Copy + Send + Sync,
    F: Fn([u64; 3]) -> K + Sync,
{
    let pts = cloud.points();
    let finite = |p: &Point3<f32>| p.x.is_finite() && p.y.is_finite() && p.z.is_finite();
    let mut entries: Vec<(K, u32)> = if pts.par_iter().all(finite) {
        // Indexed: rayon collects straight into the vector.
        pts.par_iter()
            .enumerate()
            .map(|(i, p)| (key(grid.cell(p)), i as u32))
            .collect()
    } else {
        pts.par_iter()
            .enumerate()
            .filter(|(_, p)| finite(p))
            .map(|(i, p)| (key(grid.cell(p)), i as u32))
            .collect()
    };
    sort(&mut entries);
    let mut spans = Vec::new();
    let mut start = 0usize;
    for i in 1..=entries.len() {
        if i == entries.len() || entries[i].0 != entries[start].0 {
            if i - start >= min_points {
                spans.push((start as u32, i as u32));
            }
            start = i;
        }
    }
    let order = entries.into_iter().map(|(_, i)| i).collect();
    Runs { order, spans }
}

/// Sort (key, index) pairs; they are all distinct, so the unstable sort has one result.
#[allow(clippy::ptr_arg)] // one signature with `radix_sort`, which swaps whole buffers
fn compare_sort<K: Ord + Send>(entries: &mut Vec<(K, u32)>) {
    entries.par_sort_unstable();
}

/// Stable LSD radix sort by key, 11 bits a pass, only as many passes as the largest key
/// needs (3 for a 1 mm grid over half a metre). The pairs arrive in ascending index order,
/// so stability gives the same (key, index) order as [`compare_sort`], about twice as fast.
fn radix_sort(entries: &mut Vec<(u64, u32)>) {
    const BITS: u32 = 11;
    const MASK: u64 = (1 << BITS) - 1;
    let max = entries.par_iter().map(|e| e.0).max().unwrap_or(0);
    let bits = u64::BITS - max.leading_zeros();
    let mut buf = vec![(0u64, 0u32); entries.len()];
    let mut shift = 0;
    while shift < bits {
        let mut start = [0usize; 1 << BITS];
        for e in entries.iter() {
            start[((e.0 >> shift) & MASK) as usize] += 1;
        }
        let mut sum = 0;
        for c in start.iter_mut() {
            (*c, sum) = (sum, sum + *c);
        }
        for e in entries.iter() {
            let d = ((e.0 >> shift) & MASK) as usize;
            buf[start[d]] = *e;
            start[d] += 1;
        }
        std::mem::swap(entries, &mut buf);
        shift += BITS;
    }
}

/// Centroids (and averaged attributes) of every run.
fn reduce_runs(cloud: &PointCloud, runs: &Runs) -> PointCloud {
    let pts = cloud.points();
    let points: Vec<Point3<f32>> = runs
        .spans
        .par_iter()
        .map(|&s| {
            let m = runs.members(s);
            // Sum offsets from the voxel's first point: exact far from the origin.
            let anchor = pts[m[0] as usize].cast::<f64>();
            let sum: Vector3<f64> = m
                .iter()
                .map(|&i| pts[i as usize].cast::<f64>() - anchor)
                .sum();
            (anchor + sum / m.len() as f64).cast::<f32>()
        })
        .collect();
    let mut out = PointCloud::from_points(points);
    if let Some(normals) = cloud.normals() {
        let n: Vec<Vector3<f32>> = runs
            .spans
            .par_iter()
            .map(|&s| {
                let m = runs.members(s);
                let sum: Vector3<f64> = m.iter().map(|&i| normals[i as usize].cast()).sum();
                let len = sum.norm();
                if len > 1e-12 * m.len() as f64 && len.is_finite() {
                    (sum / len).cast()
                } else {
                    normals[m[0] as usize]
                }
            })
            .collect();
        out = out.with_normals(n).expect("one normal per voxel");
    }
    if let Some(colors) = cloud.colors() {
        let c: Vec<[u8; 3]> = runs
            .spans
            .par_iter()
            .map(|&s| {
                let m = runs.members(s);
                let mut sum = [0u64; 3];
                for &i in m {
                    for (acc, v) in sum.iter_mut().zip(colors[i as usize]) {
                        *acc += u64::from(v);
                    }
                }
                let n = m.len() as u64;
                // Round to nearest; the mean of u8 values is at most 255.
                sum.map(|v| ((2 * v + n) / (2 * n)) as u8)
            })
            .collect();
        out = out.with_colors(c).expect("one colour per voxel");
    }
    for (name, values) in cloud.scalars() {
        let v: Vec<f32> = runs
            .spans
            .par_iter()
            .map(|&s| {
                let m = runs.members(s);
                let sum: f64 = m.iter().map(|&i| f64::from(values[i as usize])).sum();
                (sum / m.len() as f64) as f32
            })
            .collect();
        out = out.with_scalar(name, v).expect("one value per voxel");
    }
    out
}

#[cfg(test)]
mod tests {
    use serde_json::json;

    use super::*;
    use crate::filters::testutil::{Rng, cloud, cpu_seconds, out_cloud, param_error, run_stage};

    /// 8×8×8 points at (i + 0.5)/4 - 10 mm: with a 1 mm leaf, 2×2×2 voxels of 64 points each.
    fn lattice() -> Vec<Point3<f32>> {
        let mut v = Vec::new();
        for k in 0..8 {
            for j in 0..8 {
                for i in 0..8 {
                    let c = |n: i32| (n as f32 + 0.5) * 0.25 - 10.0;
                    v.push(Point3::new(c(i), c(j), c(k)));
                }
            }
        }
        v
    }

    #[test]
    fn lattice_centroids_are_exact_and_in_pcl_order() {
        let (out, ctx) = run_stage("VoxelGrid", json!({"leaf": 1.0}), cloud(lattice())).unwrap();
        let c = out_cloud(&out, "cloud");
        // Voxels [-10,-9) and [-9,-8) per axis; centroids at -9.5 and -8.5, x fastest.
        let want: Vec<Point3<f32>> = (0..8)
            .map(|n| {
                let v = |b: i32| if b == 0 { -9.5 } else { -8.5 };
                Point3::new(v(n & 1), v((n >> 1) & 1), v((n >> 2) & 1))
            })
            .collect();
        assert_eq!(c.points(), &want[..]);
        assert_eq!(ctx.log().counts["voxels"], 8);
    }

    #[test]
    fn min_points_per_voxel_drops_sparse_voxels() {
        let mut pts = lattice();
        pts.push(Point3::new(5.5, 5.5, 5.5));
        let c = voxel_downsample(&cloud(pts.clone()), 1.0, 1).unwrap();
        assert_eq!(c.len(), 9);
        let c = voxel_downsample(&cloud(pts.clone()), 1.0, 2).unwrap();
        assert_eq!(c.len(), 8);
        assert!(c.points().iter().all(|p| p.x < 0.0));
        let err = voxel_downsample(&cloud(pts), 1.0, 65).unwrap_err();
        assert!(err.to_string().contains("min_points_per_voxel"), "{err}");
    }

    #[test]
    fn fast_floor_matches_floor() {
        for t in [
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            2.999_999,
            -2.000_001,
            1e15 + 0.5,
            -1e15 - 0.5,
            4.6e18,
            -4.6e18,
        ] {
            assert_eq!(floor_i64(t), t.floor() as i64, "{t}");
        }
    }

    #[test]
    fn points_on_a_boundary_go_to_the_upper_voxel() {
        let pts = vec![Point3::new(1.0, 0.0, 0.0), Point3::new(0.5, 0.0, 0.0)];
        let c = voxel_downsample(&cloud(pts), 1.0, 1).unwrap();
        assert_eq!(c.len(), 2);
        assert_eq!(c.points()[0], Point3::new(0.5, 0.0, 0.0));
        assert_eq!(c.points()[1], Point3::new(1.0, 0.0, 0.0));
    }

    #[test]
    fn random_points_in_one_voxel_give_their_mean() {
        let mut rng = Rng(7);
        let pts: Vec<Point3<f32>> = (0..1000)
            .map(|_| {
                Point3::new(
                    rng.range(3.0, 4.0) as f32,
                    rng.range(-2.0, -1.0) as f32,
                    rng.range(100.0, 101.0) as f32,
                )
            })
            .collect();
        let mean = pts
            .iter()
            .map(|p| p.coords.cast::<f64>())
            .sum::<Vector3<f64>>()
            / 1000.0;
        let c = voxel_downsample(&cloud(pts), 1.0, 1).unwrap();
        assert_eq!(c.len(), 1);
        assert!((c.points()[0].coords.cast::<f64>() - mean).norm() < 1e-5);
    }

    #[test]
    fn attributes_are_averaged_and_normals_renormalised() {
        let pts = vec![
            Point3::new(0.1, 0.1, 0.1),
            Point3::new(0.2, 0.2, 0.2),
            Point3::new(5.5, 0.0, 0.0),
            Point3::new(5.6, 0.0, 0.0),
        ];
        let normals = vec![
            Vector3::x(),
            Vector3::y(),
            Vector3::z(),
            -Vector3::z(), // cancels: keeps the first normal
        ];
        let c = cloud(pts)
            .with_normals(normals)
            .unwrap()
            .with_colors(vec![[0, 10, 255], [255, 11, 255], [1, 2, 3], [3, 2, 1]])
            .unwrap()
            .with_scalar("s", vec![1.0, 2.0, 10.0, 20.0])
            .unwrap();
        let v = voxel_downsample(&c, 1.0, 1).unwrap();
        assert_eq!(v.len(), 2);
        let h = std::f32::consts::FRAC_1_SQRT_2;
        let n = v.normals().unwrap();
        assert!((n[0] - Vector3::new(h, h, 0.0)).norm() < 1e-6);
        assert_eq!(n[1], Vector3::z());
        // (0+255)/2 = 127.5 rounds to 128; (10+11)/2 = 10.5 rounds to 11.
        assert_eq!(v.colors().unwrap(), &[[128, 11, 255], [2, 2, 2]]);
        assert_eq!(v.scalar("s").unwrap(), &[1.5, 15.0]);
    }

    #[test]
    fn huge_coordinates_with_a_tiny_leaf_do_not_overflow() {
        // f32 at 1e7 mm has a 1 mm step; a 0.01 mm leaf puts every distinct point in its own
        // voxel. The grid spans 1000^3 cells here (u64 keys).
        let mut rng = Rng(3);
        let pts: Vec<Point3<f32>> = (0..2000)
            .map(|_| {
                let v = |rng: &mut Rng| (1e7 + rng.range(0.0, 1000.0).floor()) as f32;
                Point3::new(v(&mut rng), v(&mut rng), v(&mut rng))
            })
            .collect();
        let mut distinct: Vec<[u32; 3]> = pts
            .iter()
            .map(|p| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()])
            .collect();
        distinct.sort();
        distinct.dedup();
        let c = voxel_downsample(&cloud(pts), 0.01, 1).unwrap();
        assert_eq!(c.len(), distinct.len());

        // ±1e7 with 1e-3 mm: 2e10 cells per axis, 8e30 cells in all (u128 keys).
        let span = vec![
            Point3::new(-1e7, -1e7, -1e7),
            Point3::new(1e7, 1e7, 1e7),
            Point3::new(1e7, 1e7, 1e7),
        ];
        let c = voxel_downsample(&cloud(span.clone()), 1e-3, 1).unwrap();
        assert_eq!(c.points(), &[span[0], span[1]]);
        // 1e-6 mm: 2e13 per axis, 8e39 in all, beyond u128 (triple keys).
        let c = voxel_downsample(&cloud(span.clone()), 1e-6, 1).unwrap();
        assert_eq!(c.points(), &[span[0], span[1]]);
        // 1e-12 mm: 1e19 per axis is past 2^62: a clear error, not a wrap-around.
        let err = voxel_downsample(&cloud(span), 1e-12, 1).unwrap_err();
        assert!(err.to_string().contains("too small"), "{err}");
    }

    #[test]
    fn key_encodings_agree() {
        let mut rng = Rng(11);
        let pts: Vec<Point3<f32>> = (0..5000)
            .map(|_| {
                Point3::new(
                    rng.range(-50.0, 50.0) as f32,
                    rng.range(-50.0, 50.0) as f32,
                    rng.range(-50.0, 50.0) as f32,
                )
            })
            .collect();
        let c = cloud(pts);
        let grid = Grid::covering([-50.0; 3], [50.0; 3], 3.0).unwrap();
        let [dx, dy, _] = grid.dims;
        let lin = |[x, y, z]: [u64; 3]| (z * dy + y) * dx + x;
        let a = sorted_runs(&c, &grid, 1, lin, radix_sort);
        let a2 = sorted_runs(&c, &grid, 1, lin, compare_sort);
        let b = sorted_runs(
            &c,
            &grid,
            1,
            |[x, y, z]| (z as u128 * dy as u128 + y as u128) * dx as u128 + x as u128,
            compare_sort,
        );
        let t = sorted_runs(&c, &grid, 1, |[x, y, z]| (z, y, x), compare_sort);
        assert_eq!(a.order, a2.order);
        assert_eq!(a.spans, a2.spans);
        assert_eq!(a.order, b.order);
        assert_eq!(a.order, t.order);
        assert_eq!(a.spans, t.spans);
    }

    #[test]
    fn non_finite_points_are_skipped_and_counted() {
        let mut pts = lattice();
        pts.push(Point3::new(f32::NAN, 0.0, 0.0));
        pts.push(Point3::new(0.0, f32::INFINITY, 0.0));
        let (out, ctx) = run_stage("VoxelGrid", json!({"leaf": 1.0}), cloud(pts)).unwrap();
        assert_eq!(out_cloud(&out, "cloud").len(), 8);
        assert_eq!(ctx.log().counts["non_finite_dropped"], 2);
        let all_nan = cloud(vec![Point3::new(f32::NAN, 0.0, 0.0)]);
        let err = run_stage("VoxelGrid", json!({}), all_nan).unwrap_err();
        assert!(err.to_string().contains("input `cloud`"), "{err}");
    }

    #[test]
    fn bad_parameters_and_empty_input_are_refused() {
        for leaf in [0.0, -1.0] {
            let e = param_error("VoxelGrid", json!({ "leaf": leaf }));
            assert!(e.contains("`leaf`"), "{e}");
        }
        let e = param_error("VoxelGrid", json!({"min_points_per_voxel": 0}));
        assert!(e.contains("`min_points_per_voxel`"), "{e}");
        assert!(voxel_downsample(&cloud(lattice()), f64::NAN, 1).is_err());
        let err = run_stage("VoxelGrid", json!({}), cloud(vec![])).unwrap_err();
        assert!(err.to_string().contains("input `cloud`"), "{err}");
    }

    /// Sort-and-reduce against a `HashMap` on 1M points (prints seconds; no assertion on time).
    /// `cargo test -p seamflow-plugins --release sort_vs_hashmap -- --ignored --nocapture`
    #[test]
    #[ignore]
    fn sort_vs_hashmap_timing() {
        use std::collections::HashMap;
        use std::time::Instant;
        let mut rng = Rng(5);
        let pts: Vec<Point3<f32>> = (0..1_000_000)
            .map(|_| {
                Point3::new(
                    rng.range(0.0, 200.0) as f32,
                    rng.range(0.0, 200.0) as f32,
                    rng.range(0.0, 20.0) as f32,
                )
            })
            .collect();
        let c = cloud(pts);
        for _ in 0..3 {
            let (t, cpu) = (Instant::now(), cpu_seconds());
            let v = voxel_downsample(&c, 1.0, 1).unwrap();
            let (sort_s, sort_cpu) = (t.elapsed().as_secs_f64(), cpu_seconds() - cpu);

            let (t, cpu) = (Instant::now(), cpu_seconds());
            let grid = Grid::covering([0.0; 3], [200.0, 200.0, 20.0], 1.0).unwrap();
            let [dx, dy, _] = grid.dims;
            let mut map: HashMap<u64, (Vector3<f64>, u32)> = HashMap::new();
            for p in c.points() {
                let [x, y, z] = grid.cell(p);
                let e = map
                    .entry((z * dy + y) * dx + x)
                    .or_insert((Vector3::zeros(), 0));
                e.0 += p.coords.cast::<f64>();
                e.1 += 1;
            }
            let mut cells: Vec<_> = map.into_iter().collect();
            cells.sort_unstable_by_key(|c| c.0);
            let hv: Vec<Point3<f32>> = cells
                .iter()
                .map(|(_, (s, n))| Point3::from((s / *n as f64).cast::<f32>()))
                .collect();
            let (hash_s, hash_cpu) = (t.elapsed().as_secs_f64(), cpu_seconds() - cpu);
            assert_eq!(hv.len(), v.len());
            println!(
                "voxel 1 mm, 1M points -> {} voxels: sort+reduce wall {sort_s:.3} s cpu \
                 {sort_cpu:.2} s; HashMap wall {hash_s:.3} s cpu {hash_cpu:.2} s",
                v.len()
            );
        }
    }
}
