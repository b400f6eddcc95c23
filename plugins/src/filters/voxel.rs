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
//! Speed: one parallel pass finds the bounds and counts the non-finite points; a second
//! computes each point's cell key and packs it with the point's index into one `u64`; a
//! stable LSD radix sort over the key bits (3 passes for a 1 mm grid over half a metre)
//! groups the points by voxel in index order; each run of equal keys is then reduced in
//! parallel straight from the sorted words. The order — and every float sum — is the same on
//! any number of threads. On 1M points this beats a `HashMap<u64, accumulator>` (see the
//! ignored test `sort_vs_hashmap_timing`). Grids of more than 2³² cells sort (key, index)
//! pairs with rayon's parallel sort instead.

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;
use seamflow_core::params::Range;
use seamflow_core::stage::{Inputs, Outputs, PortSpec, Stage, StageContext, StageError};
use seamflow_core::{PointCloud, stage_params};

use super::{FilterError, in_range, report_non_finite};

stage_params! {
    /// Voxel-grid down-sampling (PCL `VoxelGrid`): one point per occupied voxel, at the
    /// centroid of its points; normals averaged and renormalised, colours and scalars averaged.
    /// Voxel boundaries at integer multiples of `leaf`; output in PCL's voxel order.
    pub struct VoxelGrid {
        /// Edge length of a cubic voxel.
        leaf: f64 = 1.0, unit "mm" range > 0.0,
        /// Voxels with fewer points than this are dropped (PCL `setMinimumPointsNumberPerVoxel`).
        min_points_per_voxel: usize = 1, unit "" range >= 1,
    }
}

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
    fn run(&self, inputs: &Inputs, ctx: &mut StageContext) -> Result<Outputs, StageError> {
        let cloud = inputs.nonempty_cloud("cloud")?;
        // The bounds pass counts the non-finite points; the key pass skips them (no filtered
        // copy of the cloud).
        let scan = Scan::of(cloud.points());
        report_non_finite("cloud", scan.non_finite, cloud.len(), ctx)?;
        let out = downsample_scanned(cloud, &scan, self.leaf, self.min_points_per_voxel)?;
        ctx.count("input_points", (cloud.len() - scan.non_finite) as u64);
        ctx.count("voxels", out.cloud.len() as u64);
        Ok(Outputs::cloud(out.cloud))
    }
}

fn check_params(leaf: f64, min_points: usize) -> Result<(), FilterError> {
    in_range("leaf", leaf, "mm", Range::gt(0.0))?;
    in_range(
        "min_points_per_voxel",
        min_points as f64,
        "",
        Range::ge(1.0),
    )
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

/// Bounds of the finite points and the number of the others: one parallel pass that also
/// serves as the stage's NaN scan.
#[derive(Debug, Clone, Copy)]
struct Scan {
    lo: [f32; 3],
    hi: [f32; 3],
    non_finite: usize,
}

impl Scan {
    const EMPTY: Scan = Scan {
        lo: [f32::INFINITY; 3],
        hi: [f32::NEG_INFINITY; 3],
        non_finite: 0,
    };

    fn of(pts: &[Point3<f32>]) -> Scan {
        pts.par_chunks(1 << 16)
            .map(|c| {
                let mut s = Scan::EMPTY;
                for p in c {
                    if finite(p) {
                        for a in 0..3 {
                            s.lo[a] = s.lo[a].min(p[a]);
                            s.hi[a] = s.hi[a].max(p[a]);
                        }
                    } else {
                        s.non_finite += 1;
                    }
                }
                s
            })
            .reduce(
                || Scan::EMPTY,
                |a, b| Scan {
                    lo: [0, 1, 2].map(|k| a.lo[k].min(b.lo[k])),
                    hi: [0, 1, 2].map(|k| a.hi[k].max(b.hi[k])),
                    non_finite: a.non_finite + b.non_finite,
                },
            )
    }
}

#[inline]
fn finite(p: &Point3<f32>) -> bool {
    p.x.is_finite() && p.y.is_finite() && p.z.is_finite()
}

/// A down-sampled cloud and the number of input points skipped for a non-finite coordinate.
#[derive(Debug, Clone)]
pub struct Voxelised {
    pub cloud: PointCloud,
    pub non_finite: usize,
}

/// Down-sample `cloud` to the centroids of its occupied voxels (see the module doc).
///
/// Points with a non-finite coordinate are skipped. Errors when the leaf is not a positive
/// number, when it is so small that a voxel index would not fit, when no point is finite, or
/// when no voxel has `min_points` points.
pub fn voxel_downsample(
    cloud: &PointCloud,
    leaf: f64,
    min_points: usize,
) -> Result<PointCloud, FilterError> {
    voxel_grid(cloud, leaf, min_points).map(|v| v.cloud)
}

/// [`voxel_downsample`], also returning how many non-finite points were skipped.
pub fn voxel_grid(
    cloud: &PointCloud,
    leaf: f64,
    min_points: usize,
) -> Result<Voxelised, FilterError> {
    check_params(leaf, min_points)?;
    downsample_scanned(cloud, &Scan::of(cloud.points()), leaf, min_points)
}

fn downsample_scanned(
    cloud: &PointCloud,
    scan: &Scan,
    leaf: f64,
    min_points: usize,
) -> Result<Voxelised, FilterError> {
    check_params(leaf, min_points)?;
    if scan.non_finite == cloud.len() {
        return Err(FilterError::data("the cloud has no finite point"));
    }
    if u32::try_from(cloud.len() - 1).is_err() {
        return Err(FilterError::data(format!(
            "{} points: VoxelGrid indexes points by u32 (at most 2^32 points)",
            cloud.len()
        )));
    }
    let grid = Grid::covering(scan.lo.map(f64::from), scan.hi.map(f64::from), leaf)?;
    let [dx, dy, dz] = grid.dims;
    let cells = dx.checked_mul(dy).and_then(|v| v.checked_mul(dz));
    let runs = match cells {
        // The common case: every cell key (and the sentinel `cells`) fits in 32 bits.
        Some(c) if c <= u64::from(u32::MAX) => packed_runs(cloud, &grid, scan, min_points),
        Some(_) => {
            let key = |[x, y, z]: [u64; 3]| (z * dy + y) * dx + x;
            sorted_runs(cloud, &grid, min_points, key)
        }
        None if (dx as u128)
            .checked_mul(dy as u128)
            .and_then(|v| v.checked_mul(dz as u128))
            .is_some() =>
        {
            let (dx, dy) = (dx as u128, dy as u128);
            let key = |[x, y, z]: [u64; 3]| (z as u128 * dy + y as u128) * dx + x as u128;
            sorted_runs(cloud, &grid, min_points, key)
        }
        None => sorted_runs(cloud, &grid, min_points, |[x, y, z]| (z, y, x)),
    };
    if runs.is_empty() {
        return Err(FilterError::data(format!(
            "no voxel of {leaf} mm holds {min_points} points or more (lower \
             `min_points_per_voxel` or raise `leaf`)"
        )));
    }
    Ok(Voxelised {
        cloud: reduce_runs(cloud, &runs),
        non_finite: scan.non_finite,
    })
}

/// Points grouped by voxel. Points are taken in *streaks*: streak `r` is the index range
/// `starts[r] .. starts[r + 1]`, consecutive points in one voxel (scans are raster-ordered, so
/// a 1 mm voxel of a 0.6 mm-spaced scan holds streaks of about two points; the wide-key paths
/// use one-point streaks, streak `r` = point `r`). `order` holds streak numbers (the low 32
/// bits of each word; the high bits may hold the key) sorted by voxel, the streaks of a voxel
/// in ascending order, so its points come in index order; `spans` are the [start, end)
/// ranges of `order` of the kept voxels.
struct Runs {
    order: Vec<u64>,
    /// `None`: streak `r` is point `r`.
    starts: Option<Vec<u32>>,
    spans: Vec<(u32, u32)>,
}

impl Runs {
    fn is_empty(&self) -> bool {
        self.spans.is_empty()
    }
    /// The point indices of streak `r`.
    #[inline]
    fn streak(&self, word: u64) -> std::ops::Range<usize> {
        let r = word as u32 as usize;
        match &self.starts {
            Some(s) => s[r] as usize..s[r + 1] as usize,
            None => r..r + 1,
        }
    }
    /// The point indices of the voxel of span `s`, ascending.
    fn members(&self, s: (u32, u32)) -> impl Iterator<Item = usize> + '_ {
        self.order[s.0 as usize..s.1 as usize]
            .iter()
            .flat_map(|&w| self.streak(w))
    }
    fn first(&self, s: (u32, u32)) -> usize {
        self.streak(self.order[s.0 as usize]).start
    }
}

/// The [start, end) ranges of `order` with one key (`same`) holding at least `min_points`
/// points (`size` of each entry).
fn spans_of<T>(
    order: &[T],
    min_points: usize,
    same: impl Fn(&T, &T) -> bool,
    size: impl Fn(&T) -> usize,
) -> Vec<(u32, u32)> {
    let mut spans = Vec::with_capacity(order.len() / 4);
    let (mut start, mut count) = (0usize, 0usize);
    for i in 0..=order.len() {
        if i == order.len() || !same(&order[i], &order[start]) {
            if i > start && count >= min_points {
                spans.push((start as u32, i as u32));
            }
            start = i;
            count = 0;
        }
        if let Some(e) = order.get(i) {
            count += size(e);
        }
    }
    spans
}

/// Runs for grids of at most 2³² cells. Each chunk of points gets its cell keys, and each
/// streak of consecutive points with one key becomes one `u64`: the key in the high half and
/// the streak number in the low half, so the words sorted are the point order itself (no
/// (key, index) pairs, no separate order array, about half as many words as points on a
/// scan). Non-finite points get the key `cells`, past every real cell: the sort moves them
/// to the end, where they are cut off, so the NaN test costs nothing beyond the bounds pass.
/// A stable LSD radix sort over the key bits only keeps the streaks (and so the indices)
/// ascending within a voxel: the order of a comparison sort of (key, index).
fn packed_runs(cloud: &PointCloud, grid: &Grid, scan: &Scan, min_points: usize) -> Runs {
    let [dx, dy, dz] = grid.dims;
    let sentinel = dx * dy * dz;
    let top = if scan.non_finite > 0 {
        sentinel
    } else {
        sentinel - 1
    };
    let key_bits = u64::BITS - top.leading_zeros();
    const CHUNK: usize = 1 << 14;
    let pts = cloud.points();
    // Per chunk: the streaks as (key << 32 | first index).
    let parts: Vec<Vec<u64>> = pts
        .par_chunks(CHUNK)
        .enumerate()
        .map_init(Vec::new, |keys, (c, p)| {
            keys.resize(p.len(), 0);
            pack_keys(grid, sentinel, p, c * CHUNK, keys);
            let mut streaks = Vec::with_capacity(p.len() / 2);
            let mut prev = u64::MAX;
            for &w in keys.iter() {
                if w >> 32 != prev {
                    streaks.push(w);
                    prev = w >> 32;
                }
            }
            streaks
        })
        .collect();
    let total: usize = parts.iter().map(Vec::len).sum();
    let mut order = Vec::with_capacity(total);
    let mut starts = Vec::with_capacity(total + 1);
    for part in parts {
        for w in part {
            starts.push(w as u32);
            order.push((w & !0xffff_ffff) | (starts.len() as u64 - 1));
        }
    }
    starts.push(pts.len() as u32);
    seamflow_core::sort::radix_sort_by_high_bits(&mut order, 32, key_bits);
    while order.last().is_some_and(|&w| w >> 32 == sentinel) {
        order.pop();
    }
    let size = |w: &u64| {
        let r = *w as u32 as usize;
        (starts[r + 1] - starts[r]) as usize
    };
    let spans = spans_of(&order, min_points, |a, b| a >> 32 == b >> 32, size);
    Runs {
        order,
        starts: Some(starts),
        spans,
    }
}

/// `out[i]` = (cell key of `pts[i]`, or `sentinel` if it is not finite) << 32 | `first + i`,
/// for a grid of at most 2³² cells.
fn pack_keys(grid: &Grid, sentinel: u64, pts: &[Point3<f32>], first: usize, out: &mut [u64]) {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked just above), all `pack_keys_avx2` requires.
        unsafe { pack_keys_avx2(grid, sentinel, pts, first, out) };
        return;
    }
    let [dx, dy, _] = grid.dims;
    for (i, (p, o)) in pts.iter().zip(out).enumerate() {
        let k = if finite(p) {
            let [x, y, z] = grid.cell(p);
            (z * dy + y) * dx + x
        } else {
            sentinel
        };
        *o = (k << 32) | (first + i) as u64;
    }
}

/// [`pack_keys`] in f64 arithmetic, which the compiler can vectorise with AVX2 (and whose
/// `floor` is one `roundpd`, not a libm call as on baseline x86-64). The same keys as
/// [`Grid::cell`], exactly: the quotient `v / leaf` is the same division; `floor` of it and
/// the grid's lowest cell `lo` are integers in f64, and their difference is below 2³² for a
/// point inside the bounds, so it is exact (both below 2⁵³ in magnitude: integers there are
/// exact; otherwise they lie within a factor 2 of each other: Sterbenz); the linear key
/// (z·dy + y)·dx + x is an integer below 2³² at every step, exact in f64; adding 2⁵² puts
/// that integer in the low mantissa bits, read off without a float-to-int conversion.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn pack_keys_avx2(grid: &Grid, sentinel: u64, pts: &[Point3<f32>], first: usize, out: &mut [u64]) {
    const TWO52: f64 = (1u64 << 52) as f64;
    let leaf = grid.leaf;
    // `lo` came from an f64 integer below 2^62, so the conversion back is exact.
    let lo = grid.lo.map(|l| l as f64);
    let top = grid.dims.map(|d| (d - 1) as f64);
    let (dx, dy) = (grid.dims[0] as f64, grid.dims[1] as f64);
    let sentinel = sentinel as f64;
    for (i, (p, o)) in pts.iter().zip(out).enumerate() {
        let c = |v: f32, a: usize| ((f64::from(v) / leaf).floor() - lo[a]).clamp(0.0, top[a]);
        let k = (c(p.z, 2) * dy + c(p.y, 1)) * dx + c(p.x, 0);
        let k = if finite(p) { k } else { sentinel };
        *o = (((k + TWO52).to_bits() - TWO52.to_bits()) << 32) | (first + i) as u64;
    }
}

/// Runs for larger grids: (key, index) pairs of the finite points, sorted by rayon's parallel
/// unstable sort (the index makes every pair distinct, so the order — and every float sum —
/// is the same on any number of threads).
fn sorted_runs<K, F>(cloud: &PointCloud, grid: &Grid, min_points: usize, key: F) -> Runs
where
    K: Ord + Copy + Send + Sync,
    F: Fn([u64; 3]) -> K + Sync,
{
    let mut entries: Vec<(K, u32)> = cloud
        .points()
        .par_iter()
        .enumerate()
        .filter(|(_, p)| finite(p))
        .map(|(i, p)| (key(grid.cell(p)), i as u32))
        .collect();
    entries.par_sort_unstable();
    let spans = spans_of(&entries, min_points, |a, b| a.0 == b.0, |_| 1);
    let order = entries.into_par_iter().map(|(_, i)| u64::from(i)).collect();
    Runs {
        order,
        starts: None,
        spans,
    }
}

/// Centroids (and averaged attributes) of every run.
fn reduce_runs(cloud: &PointCloud, runs: &Runs) -> PointCloud {
    let pts = cloud.points();
    let points: Vec<Point3<f32>> = runs
        .spans
        .par_iter()
        .map(|&s| {
            // Sum offsets from the voxel's first point: exact far from the origin.
            let anchor = pts[runs.first(s)].cast::<f64>();
            let (mut sum, mut n) = (Vector3::<f64>::zeros(), 0usize);
            for i in runs.members(s) {
                sum += pts[i].cast::<f64>() - anchor;
                n += 1;
            }
            (anchor + sum / n as f64).cast::<f32>()
        })
        .collect();
    let mut out = PointCloud::from_points(points);
    if let Some(normals) = cloud.normals() {
        let n: Vec<Vector3<f32>> = runs
            .spans
            .par_iter()
            .map(|&s| {
                let (mut sum, mut n) = (Vector3::<f64>::zeros(), 0usize);
                for i in runs.members(s) {
                    sum += normals[i].cast::<f64>();
                    n += 1;
                }
                let len = sum.norm();
                if len > 1e-12 * n as f64 && len.is_finite() {
                    (sum / len).cast()
                } else {
                    normals[runs.first(s)]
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
                let (mut sum, mut n) = ([0u64; 3], 0u64);
                for i in runs.members(s) {
                    n += 1;
                    for (acc, v) in sum.iter_mut().zip(colors[i]) {
                        *acc += u64::from(v);
                    }
                }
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
                let (mut sum, mut n) = (0.0f64, 0usize);
                for i in runs.members(s) {
                    sum += f64::from(values[i]);
                    n += 1;
                }
                (sum / n as f64) as f32
            })
            .collect();
        out = out.add_scalar(name, v).expect("one value per voxel");
    }
    out
}

#[cfg(test)]
mod tests {
    use serde_json::json;

    use super::*;
    use crate::filters::testutil::{
        Random, SplitMix64, cloud, cpu_seconds, out_cloud, param_error, run_stage,
    };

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
        let mut rng = SplitMix64(7);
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
        let mut rng = SplitMix64(3);
        let pts: Vec<Point3<f32>> = (0..2000)
            .map(|_| {
                let v = |rng: &mut SplitMix64| (1e7 + rng.range(0.0, 1000.0).floor()) as f32;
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
        let mut rng = SplitMix64(11);
        let mut pts: Vec<Point3<f32>> = (0..5000)
            .map(|_| {
                Point3::new(
                    rng.range(-50.0, 50.0) as f32,
                    rng.range(-50.0, 50.0) as f32,
                    rng.range(-50.0, 50.0) as f32,
                )
            })
            .collect();
        pts[17].y = f32::NAN;
        pts[4000].z = f32::NEG_INFINITY;
        let c = cloud(pts);
        let scan = Scan::of(c.points());
        assert_eq!(scan.non_finite, 2);
        let grid = Grid::covering([-50.0; 3], [50.0; 3], 3.0).unwrap();
        let [dx, dy, _] = grid.dims;
        let packed = packed_runs(&c, &grid, &scan, 1);
        let lin = sorted_runs(&c, &grid, 1, |[x, y, z]| (z * dy + y) * dx + x);
        let wide = sorted_runs(&c, &grid, 1, |[x, y, z]| {
            (z as u128 * dy as u128 + y as u128) * dx as u128 + x as u128
        });
        let t = sorted_runs(&c, &grid, 1, |[x, y, z]| (z, y, x));
        let voxels = |r: &Runs| {
            r.spans
                .iter()
                .map(|&s| r.members(s).collect::<Vec<_>>())
                .collect::<Vec<_>>()
        };
        let v = voxels(&packed);
        let all: Vec<usize> = v.concat();
        assert_eq!(all.len(), 4998);
        assert!(!all.contains(&17) && !all.contains(&4000));
        for r in [&lin, &wide, &t] {
            assert_eq!(v, voxels(r));
        }
        // Within a voxel the indices ascend (the sums run in input order).
        assert!(v.iter().all(|m| m.windows(2).all(|w| w[0] < w[1])));
    }

    #[test]
    fn non_finite_points_give_the_voxels_of_the_cloud_without_them() {
        // The same voxels, attributes included, as the cloud with the bad points left out.
        let mut rng = SplitMix64(21);
        let n = 3000;
        let good: Vec<Point3<f32>> = (0..n)
            .map(|_| {
                Point3::new(
                    rng.range(0.0, 6.0) as f32,
                    rng.range(0.0, 6.0) as f32,
                    rng.range(-3.0, 0.0) as f32,
                )
            })
            .collect();
        let s: Vec<f32> = (0..n).map(|i| i as f32).collect();
        let bad = [
            Point3::new(f32::NAN, 1.0, 1.0),
            Point3::new(1.0, f32::INFINITY, 1.0),
            Point3::new(1.0, 1.0, f32::NEG_INFINITY),
            Point3::new(f32::NAN, f32::NAN, f32::NAN),
        ];
        let (mut pts, mut sc) = (Vec::new(), Vec::new());
        for (i, (p, v)) in good.iter().zip(&s).enumerate() {
            if i % 700 == 3 {
                pts.push(bad[(i / 700) % bad.len()]);
                sc.push(-1e9);
            }
            pts.push(*p);
            sc.push(*v);
        }
        let dropped = pts.len() - n;
        assert_eq!(dropped, 5);
        let clean = cloud(good).with_scalar("s", s).unwrap();
        let dirty = cloud(pts).with_scalar("s", sc).unwrap();
        let want = voxel_downsample(&clean, 1.0, 1).unwrap();
        let (out, ctx) = run_stage("VoxelGrid", json!({"leaf": 1.0}), dirty.clone()).unwrap();
        let got = out_cloud(&out, "cloud");
        assert_eq!(got.points(), want.points());
        assert_eq!(got.scalar("s"), want.scalar("s"));
        assert_eq!(ctx.log().counts["non_finite_dropped"], dropped as u64);
        assert_eq!(ctx.log().counts["input_points"], n as u64);
        let v = voxel_grid(&dirty, 1.0, 2).unwrap();
        assert_eq!(v.non_finite, dropped);
        let want2 = voxel_downsample(&clean, 1.0, 2).unwrap();
        assert_eq!(v.cloud.points(), want2.points());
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
        let mut rng = SplitMix64(5);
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
