//! Exact k nearest neighbours of every point of a cloud at once, on a uniform cell grid.
//!
//! Statistical outlier removal, k-NN normals and the like ask for the k nearest neighbours of
//! *every* point with one k: a batch problem. One kd-tree query per point (kiddo's
//! `nearest_n`, ~8 µs for k = 21 on a 1M-point scan) spends its time walking the tree and
//! keeping a heap. Here the points are sorted into the cells of the [`crate::grid`], whose
//! edge is about the k-NN radius (chosen from the cloud's density, see [`KnnGrid::new`]); for
//! each occupied cell the points of the 3 × 3 × 3 cells around it are copied once into
//! structure-of-arrays buffers, and every query point of the cell computes its squared
//! distances to all of them in a vectorised loop, keeping the k best by sorted insertion into
//! a fixed array (k ≤ 64 is typical: a few dozen insertions per query). No allocation per
//! query.
//!
//! Exactness: the k found in the 27-cell block are the true k nearest when the k-th distance
//! does not exceed the distance from the query to the block's faces (faces beyond the data's
//! bounds do not count). Queries that fail this test (isolated points, scan borders) take an
//! exact slow path: coarser cells (2ʲ × the edge; the cells are in Morton order, so an aligned
//! coarse cell is a contiguous run of points) until a block holds k points, then every point
//! within that candidate's k-th distance. Distances are computed as the kd-tree computes them
//! — `dx·dx + dy·dy + dz·dz` in f32 on absolute coordinates, no fused multiply-add — so the
//! neighbour distances equal a brute-force f32 reference bit for bit, and the test against
//! the faces keeps a relative margin for f32 rounding.
//!
//! Cells are visited in Morton order and queries of one cell share their candidates, so the
//! memory traffic is one pass over the sorted copy plus the 27-cell gathers.

use nalgebra::Point3;
use rayon::prelude::*;

use crate::grid::{AXIS_BITS, Cell, CellGrid, LANES, MAX_CELLS, bounds, finite, morton};

/// One neighbour: its index in the input and its squared distance (f32, as computed).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Neighbour {
    pub index: u32,
    pub d2: f32,
}

/// Points per occupied cell the cell size aims at, per neighbour asked for.
const TARGET_FILL: f64 = 0.5;
/// Relative margin on the f32 squared distances in the exactness test (a few ulps).
const REL: f64 = 2e-6;

/// The points of a cloud sorted into cells, ready for [`KnnGrid::map`].
pub struct KnnGrid {
    k: usize,
    grid: CellGrid,
    /// Absolute slack for the f64 cell geometry.
    eps: f64,
}

impl KnnGrid {
    /// Sort `points` into cells for queries of the `k` nearest neighbours (the query point
    /// itself counts as one of them, at distance 0). The cell edge is chosen so that an
    /// occupied cell holds about k / 2 points (the edge is then a little above the k-NN radius on a
    /// scanned surface): found by counting occupied cells at two or three trial sizes.
    pub fn new(points: &[Point3<f32>], k: usize) -> Self {
        let k = k.max(1);
        let (lo, hi) = bounds(points);
        // Only finite points enter the bounds: no NaN here.
        let empty = lo[0] > hi[0];
        let (lo, hi) = if empty {
            ([0.0; 3], [0.0; 3])
        } else {
            (lo, hi)
        };
        let extent = (0..3).map(|a| hi[a] - lo[a]).fold(0.0, f64::max);
        let scale = (0..3)
            .map(|a| lo[a].abs().max(hi[a].abs()))
            .fold(0.0, f64::max);
        // At most 2²¹ − 1 cells per axis, and a positive edge for a single location.
        let min_h = (extent / (MAX_CELLS - 2) as f64).max(1e-30);
        let h = if empty {
            1.0
        } else {
            choose_cell(points, lo, extent, k, min_h)
        };
        let dims: [u64; 3] =
            std::array::from_fn(|a| (((hi[a] - lo[a]) / h) as u64 + 1).min(MAX_CELLS));
        Self {
            k,
            grid: CellGrid::build(points, lo, h, dims),
            eps: 1e-9 * (scale + extent + h),
        }
    }

    /// Neighbours per query, the query itself included.
    pub fn k(&self) -> usize {
        self.k
    }

    /// The cell edge chosen (mm).
    pub fn cell_size(&self) -> f64 {
        self.grid.h
    }

    /// `f(scratch, i, neighbours)` for every input point `i` (results in input order), where
    /// `neighbours` are its min(k, finite points) nearest, nearest first, the point itself (or
    /// a duplicate of it) first at distance 0. Non-finite points get an empty slice. Runs in
    /// parallel over cells; `init` makes one scratch value per rayon task.
    pub fn map<R, S, I, F>(&self, init: I, f: F) -> Vec<R>
    where
        R: Send + Default + Clone,
        S: Send,
        I: Fn() -> S + Sync + Send,
        F: Fn(&mut S, usize, &[Neighbour]) -> R + Sync + Send,
    {
        let g = &self.grid;
        let n = g.sorted_len();
        let kk = self.k.min(n);
        let mut by_sorted = vec![R::default(); n];
        let slices = g.split_by_cell(&mut by_sorted);
        // Queries the 27-cell block could not settle: (sorted position, k-th d² found or ∞).
        let slow: Vec<(u32, f32)> = g
            .cells
            .par_iter()
            .zip(slices.into_par_iter())
            .fold(
                || (Scratch::new(kk), init(), Vec::new()),
                |(mut sc, mut user, mut slow), (cell, out)| {
                    self.gather_block(cell, &mut sc.cand);
                    for (t, slot) in out.iter_mut().enumerate() {
                        let pos = cell.start as usize + t;
                        let q = [g.xs[pos], g.ys[pos], g.zs[pos]];
                        sc.select(q, kk, None);
                        let cert = self.certified(q, cell.coord, 0);
                        let kth = sc.best.last().map_or(f32::INFINITY, |b| b.d2);
                        if sc.best.len() == kk && settled(kth, cert) {
                            *slot = f(&mut user, g.order[pos] as usize, &sc.best);
                        } else {
                            let d = if sc.best.len() == kk {
                                kth
                            } else {
                                f32::INFINITY
                            };
                            slow.push((pos as u32, d));
                        }
                    }
                    (sc, user, slow)
                },
            )
            .map(|(_, _, s)| s)
            .reduce(Vec::new, |mut a, mut b| {
                a.append(&mut b);
                a
            });
        tracing::debug!(
            points = n,
            cells = g.cells.len(),
            cell_size = g.h,
            slow = slow.len(),
            "knn grid"
        );
        let fixed: Vec<(u32, R)> = slow
            .par_iter()
            .map_init(
                || (Scratch::new(kk), init()),
                |(sc, user), &(pos, kth)| {
                    self.exact(pos as usize, kth, kk, sc);
                    let r = f(user, g.order[pos as usize] as usize, &sc.best);
                    (pos, r)
                },
            )
            .collect();
        for (pos, r) in fixed {
            by_sorted[pos as usize] = r;
        }
        let mut result = g.to_input_order(by_sorted);
        if !g.non_finite.is_empty() {
            let mut user = init();
            for &(i, _) in &g.non_finite {
                result[i as usize] = f(&mut user, i as usize, &[]);
            }
        }
        result
    }

    /// The points of the 3 × 3 × 3 cells around `cell`. Cells are in Morton order, so many
    /// of the 27 runs of the sorted arrays touch: they are merged and copied in one go each.
    fn gather_block(&self, cell: &Cell, c: &mut Candidates) {
        c.clear();
        let mut runs = [(0u32, 0u32); 27];
        let mut n = 0;
        let [x, y, z] = cell.coord.map(i64::from);
        for dz in -1..=1i64 {
            for dy in -1..=1i64 {
                self.grid.row(y + dy, z + dz, x - 1, x + 1, |o| {
                    runs[n] = (o.start, o.end);
                    n += 1;
                });
            }
        }
        let runs = &mut runs[..n];
        runs.sort_unstable();
        let mut i = 0;
        while i < n {
            let (s, mut e) = runs[i];
            i += 1;
            while i < n && runs[i].0 == e {
                e = runs[i].1;
                i += 1;
            }
            c.extend(&self.grid, s as usize, e as usize);
        }
    }

    /// Distance from `q` to the faces of the 3 × 3 × 3 block of level-`level` cells (edge
    /// h·2^level) around the cell `coord` (level-0 coordinates), less the slack; faces beyond
    /// the data's bounds do not count (no point lies there).
    fn certified(&self, q: [f32; 3], coord: [u32; 3], level: u32) -> f64 {
        let edge = self.grid.h * (1u64 << level) as f64;
        let mut best = f64::INFINITY;
        for a in 0..3 {
            let c = u64::from(coord[a]) >> level;
            let last = (self.grid.dims[a] - 1) >> level;
            let v = f64::from(q[a]);
            if c >= 2 {
                best = best.min(v - (self.grid.origin[a] + (c - 1) as f64 * edge));
            }
            if c + 1 < last {
                best = best.min(self.grid.origin[a] + (c + 2) as f64 * edge - v);
            }
        }
        (best - self.eps).max(0.0)
    }

    /// Point range [start, end) of the level-`level` cell with coordinates `c` (at that level).
    fn coarse_range(&self, c: [u64; 3], level: u32) -> (usize, usize) {
        let shift = 3 * level;
        let lo = u128::from(morton(c)) << shift;
        let hi = (u128::from(morton(c)) + 1) << shift;
        let a = self.grid.cells.partition_point(|x| u128::from(x.key) < lo);
        let b = self.grid.cells.partition_point(|x| u128::from(x.key) < hi);
        if a == b {
            (0, 0)
        } else {
            (
                self.grid.cells[a].start as usize,
                self.grid.cells[b - 1].end as usize,
            )
        }
    }

    /// The exact k nearest of the point at sorted position `pos`, into `sc.best`, given an
    /// upper bound `kth` on its k-th squared distance (∞ if none is known yet).
    fn exact(&self, pos: usize, mut kth: f32, kk: usize, sc: &mut Scratch) {
        let q = [self.grid.xs[pos], self.grid.ys[pos], self.grid.zs[pos]];
        let inv = 1.0 / self.grid.h;
        let coord: [u32; 3] = std::array::from_fn(|a| {
            (((f64::from(q[a]) - self.grid.origin[a]) * inv) as u64).min(self.grid.dims[a] - 1)
                as u32
        });
        if !kth.is_finite() {
            // Coarser and coarser blocks until one holds k points.
            let mut level = 1;
            loop {
                sc.cand.clear();
                let last: [u64; 3] = std::array::from_fn(|a| (self.grid.dims[a] - 1) >> level);
                let c: [u64; 3] = std::array::from_fn(|a| u64::from(coord[a]) >> level);
                for z in c[2].saturating_sub(1)..=(c[2] + 1).min(last[2]) {
                    for y in c[1].saturating_sub(1)..=(c[1] + 1).min(last[1]) {
                        for x in c[0].saturating_sub(1)..=(c[0] + 1).min(last[0]) {
                            let (s, e) = self.coarse_range([x, y, z], level);
                            sc.cand.extend(&self.grid, s, e);
                        }
                    }
                }
                if sc.cand.len() >= kk || level >= AXIS_BITS {
                    sc.select(q, kk, Some(f32::INFINITY));
                    kth = sc.best.last().map_or(f32::INFINITY, |b| b.d2);
                    if settled(kth, self.certified(q, coord, level)) {
                        return;
                    }
                    break;
                }
                level += 1;
            }
        }
        // Every point within sqrt(kth) of q: the cells (of edge ≥ that radius) meeting the
        // ball's bounding box, less those whose box lies farther than the radius.
        let r = f64::from(kth).sqrt() * (1.0 + REL) + self.eps;
        let mut level = 0;
        while level < AXIS_BITS && self.grid.h * ((1u64 << level) as f64) < r {
            level += 1;
        }
        let edge = self.grid.h * (1u64 << level) as f64;
        let last: [u64; 3] = std::array::from_fn(|a| (self.grid.dims[a] - 1) >> level);
        let range: [(u64, u64); 3] = std::array::from_fn(|a| {
            let v = f64::from(q[a]) - self.grid.origin[a];
            let lo = ((v - r) / edge).floor().max(0.0) as u64;
            let hi = (((v + r) / edge).floor().max(0.0) as u64).min(last[a]);
            (lo.min(last[a]), hi)
        });
        sc.cand.clear();
        for z in range[2].0..=range[2].1 {
            for y in range[1].0..=range[1].1 {
                for x in range[0].0..=range[0].1 {
                    let c = [x, y, z];
                    let gap2: f64 = (0..3)
                        .map(|a| {
                            let v = f64::from(q[a]) - self.grid.origin[a];
                            let (b0, b1) = (c[a] as f64 * edge, (c[a] + 1) as f64 * edge);
                            let g = (b0 - v).max(v - b1).max(0.0);
                            g * g
                        })
                        .sum();
                    if gap2 > r * r {
                        continue;
                    }
                    let (s, e) = self.coarse_range(c, level);
                    sc.cand.extend(&self.grid, s, e);
                }
            }
        }
        // The k found before are within the bound: at least k candidates pass it.
        sc.select(q, kk, Some(kth));
    }
}

/// Whether a k-th squared distance `kth` (f32) is within the certified radius `cert`, with a
/// margin for the rounding of f32 squared distances (relative, a few ulps).
#[inline]
fn settled(kth: f32, cert: f64) -> bool {
    f64::from(kth) * (1.0 + REL) <= cert * cert
}

/// Occupied cells at edge `h`, estimated by linear counting (Whang et al. 1990) of hashed cell
/// keys in a 2²² -bit map: a few ms for 1M points, within ~1 % while the count is well below
/// the map's size (a hint for the cell size only; correctness does not depend on it).
fn occupied_cells(points: &[Point3<f32>], lo: [f64; 3], h: f64) -> f64 {
    const BITS: u32 = 22;
    let inv = 1.0 / h;
    let chunk = points
        .len()
        .div_ceil(rayon::current_num_threads().max(1))
        .max(4096);
    let map = points
        .par_chunks(chunk)
        .map(|ps| {
            let mut m = vec![0u64; 1 << (BITS - 6)];
            for p in ps.iter().filter(|p| finite(p)) {
                let c: [u64; 3] = std::array::from_fn(|a| {
                    (((f64::from(p[a]) - lo[a]) * inv) as u64).min(MAX_CELLS - 1)
                });
                let hash = morton(c).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> (64 - BITS);
                m[(hash >> 6) as usize] |= 1 << (hash & 63);
            }
            m
        })
        .reduce(
            || vec![0u64; 1 << (BITS - 6)],
            |mut a, b| {
                a.iter_mut().zip(&b).for_each(|(x, y)| *x |= y);
                a
            },
        );
    let m = f64::from(1u32 << BITS);
    let ones: f64 = map.iter().map(|w| f64::from(w.count_ones())).sum();
    let empty = (m - ones).max(0.5);
    -m * (empty / m).ln()
}

/// A cell edge giving about [`TARGET_FILL`] · k points per occupied cell (see [`KnnGrid::new`]).
fn choose_cell(points: &[Point3<f32>], lo: [f64; 3], extent: f64, k: usize, min_h: f64) -> f64 {
    let n = points.iter().filter(|p| finite(p)).count().max(1) as f64;
    let target = (TARGET_FILL * k as f64).max(1.0);
    if extent <= 0.0 || n <= target {
        return extent.max(min_h) * 1.01 + min_h;
    }
    let occ = |h: f64| n / occupied_cells(points, lo, h).max(1.0);
    // First guess: the points spread over a surface filling the bounding box's largest face.
    let mut h = (extent * extent * target / n).sqrt().max(min_h);
    let mut o = occ(h);
    let mut dim = 2.0;
    for _ in 0..3 {
        if (o / target - 1.0).abs() < 0.3 {
            break;
        }
        let next = (h * (target / o).powf(1.0 / dim)).clamp(min_h, extent.max(min_h));
        if next == h {
            break;
        }
        let o2 = occ(next);
        let d = (o2 / o).ln() / (next / h).ln();
        if d.is_finite() {
            dim = d.clamp(1.0, 3.0);
        }
        h = next;
        o = o2;
    }
    h
}

/// Per-task buffers: the candidates of a block and the k best of a query.
struct Scratch {
    cand: Candidates,
    d2: Vec<f32>,
    /// (d² bits << 32 | candidate position) of the candidates under a threshold.
    keys: Vec<u64>,
    best: Vec<Neighbour>,
    /// The previous query's k-th d²: its neighbour, nearby in space, has a similar one.
    last_kth: f32,
}

impl Scratch {
    fn new(k: usize) -> Self {
        Self {
            cand: Candidates::default(),
            d2: Vec::new(),
            keys: Vec::new(),
            best: Vec::with_capacity(k),
            last_kth: f32::INFINITY,
        }
    }

    /// The `kk` candidates nearest to `q` into `best`, nearest first (ties by candidate
    /// order). One vectorised pass computes every squared distance and keeps the candidates
    /// under a threshold guessed from the previous query's k-th distance (quadrupled until at
    /// least `kk` pass); those few are then sorted as packed integer keys — a squared distance
    /// ≥ 0 orders like its bits.
    fn select(&mut self, q: [f32; 3], kk: usize, bound: Option<f32>) {
        self.best.clear();
        let m = self.cand.len();
        if m == 0 || kk == 0 {
            return;
        }
        self.cand.pad();
        let mut t = match bound {
            Some(b) => b,
            None if self.last_kth.is_finite() => self.last_kth * 1.3,
            None => f32::INFINITY,
        };
        scan(&self.cand, q, t, &mut self.d2, &mut self.keys);
        while self.keys.len() < kk.min(m) {
            // (0 after a run of duplicates: take everything.)
            t = if t > 0.0 { t * 4.0 } else { f32::INFINITY };
            self.keys.clear();
            for (j, &d) in self.d2[..m].iter().enumerate() {
                if d <= t {
                    self.keys.push((u64::from(d.to_bits()) << 32) | j as u64);
                }
            }
        }
        let count = self.keys.len();
        let take = kk.min(count);
        let keys = &mut self.keys[..];
        if count > 2 * take {
            keys.select_nth_unstable(take - 1);
            keys[..take].sort_unstable();
        } else {
            keys.sort_unstable();
        }
        for &key in &keys[..take] {
            let j = (key & 0xffff_ffff) as usize;
            self.best.push(Neighbour {
                index: self.cand.id[j],
                d2: self.d2[j],
            });
        }
        if bound.is_none()
            && let Some(b) = self.best.last()
        {
            self.last_kth = b.d2;
        }
    }
}

/// Candidate points as columns (absolute coordinates) and their input indices.
#[derive(Default)]
struct Candidates {
    x: Vec<f32>,
    y: Vec<f32>,
    z: Vec<f32>,
    id: Vec<u32>,
}

impl Candidates {
    fn clear(&mut self) {
        self.x.clear();
        self.y.clear();
        self.z.clear();
        self.id.clear();
    }

    /// Real candidates (the columns may carry NaN padding past them, see [`Self::pad`]).
    fn len(&self) -> usize {
        self.id.len()
    }

    /// Pad the coordinate columns with NaN to a multiple of [`LANES`].
    fn pad(&mut self) {
        let n = self.id.len().div_ceil(LANES) * LANES;
        self.x.resize(n, f32::NAN);
        self.y.resize(n, f32::NAN);
        self.z.resize(n, f32::NAN);
    }

    fn extend(&mut self, g: &CellGrid, s: usize, e: usize) {
        self.x.extend_from_slice(&g.xs[s..e]);
        self.y.extend_from_slice(&g.ys[s..e]);
        self.z.extend_from_slice(&g.zs[s..e]);
        self.id.extend_from_slice(&g.order[s..e]);
    }
}

/// Squared distances from `q` to every candidate into `d2` (f32, `dx·dx + dy·dy + dz·dz`),
/// and `(d² bits << 32) | position` of those ≤ `t` into `keys`.
fn scan(c: &Candidates, q: [f32; 3], t: f32, d2: &mut Vec<f32>, keys: &mut Vec<u64>) {
    keys.clear();
    d2.resize(c.x.len(), 0.0);
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2, checked just above.
            unsafe { scan_avx2(c, q, t, d2, keys) };
            return;
        }
    }
    scan_impl(c, q, t, d2, keys);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn scan_avx2(c: &Candidates, q: [f32; 3], t: f32, d2: &mut [f32], keys: &mut Vec<u64>) {
    use std::arch::x86_64::*;
    let n = d2.len().min(c.x.len()).min(c.y.len()).min(c.z.len()) / LANES * LANES;
    let (qx, qy, qz, tt) = (
        _mm256_set1_ps(q[0]),
        _mm256_set1_ps(q[1]),
        _mm256_set1_ps(q[2]),
        _mm256_set1_ps(t),
    );
    let mut i = 0;
    while i < n {
        // SAFETY: i + LANES <= n, which is within every column and `d2`.
        let (x, y, z) = unsafe {
            (
                _mm256_loadu_ps(c.x.as_ptr().add(i)),
                _mm256_loadu_ps(c.y.as_ptr().add(i)),
                _mm256_loadu_ps(c.z.as_ptr().add(i)),
            )
        };
        let (dx, dy, dz) = (
            _mm256_sub_ps(x, qx),
            _mm256_sub_ps(y, qy),
            _mm256_sub_ps(z, qz),
        );
        // (dx² + dy²) + dz², as the scalar expression rounds.
        let d = _mm256_add_ps(
            _mm256_add_ps(_mm256_mul_ps(dx, dx), _mm256_mul_ps(dy, dy)),
            _mm256_mul_ps(dz, dz),
        );
        // SAFETY: as above.
        unsafe { _mm256_storeu_ps(d2.as_mut_ptr().add(i), d) };
        // Ordered compare: NaN padding never passes.
        let mut mask = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(d, tt)) as u32;
        while mask != 0 {
            let j = i + mask.trailing_zeros() as usize;
            keys.push((u64::from(d2[j].to_bits()) << 32) | j as u64);
            mask &= mask - 1;
        }
        i += LANES;
    }
}

/// Eight lanes at a time (the candidates are padded with NaN, which never passes); no FMA
/// (AVX2 does not enable it), so the roundings are those of a scalar reference.
#[inline(always)]
fn scan_impl(c: &Candidates, q: [f32; 3], t: f32, d2: &mut [f32], keys: &mut Vec<u64>) {
    let (xc, _) = c.x.as_chunks::<LANES>();
    let (yc, _) = c.y.as_chunks::<LANES>();
    let (zc, _) = c.z.as_chunks::<LANES>();
    let (dc, _) = d2.as_chunks_mut::<LANES>();
    for (ci, (((x8, y8), z8), out)) in xc.iter().zip(yc).zip(zc).zip(dc).enumerate() {
        let mut mask = 0u32;
        for l in 0..LANES {
            let (dx, dy, dz) = (x8[l] - q[0], y8[l] - q[1], z8[l] - q[2]);
            let d = dx * dx + dy * dy + dz * dz;
            out[l] = d;
            mask |= u32::from(d <= t) << l;
        }
        while mask != 0 {
            let l = mask.trailing_zeros() as usize;
            keys.push((u64::from(out[l].to_bits()) << 32) | (ci * LANES + l) as u64);
            mask &= mask - 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::rng::{Random, SplitMix64};

    /// The k smallest squared distances (f32, as the grid computes them), by brute force.
    fn brute(points: &[Point3<f32>], i: usize, k: usize) -> Vec<f32> {
        let q = points[i];
        let mut d: Vec<f32> = points
            .iter()
            .filter(|p| finite(p))
            .map(|p| {
                let (dx, dy, dz) = (p.x - q.x, p.y - q.y, p.z - q.z);
                dx * dx + dy * dy + dz * dz
            })
            .collect();
        d.sort_by(f32::total_cmp);
        d.truncate(k);
        d
    }

    fn check(points: &[Point3<f32>], k: usize, what: &str) {
        let grid = KnnGrid::new(points, k);
        let got = grid.map(
            || (),
            |_, i, nb| {
                // Neighbours are sorted, distinct, and their distances are the true ones.
                let q = points[i];
                for w in nb.windows(2) {
                    assert!(w[0].d2 <= w[1].d2);
                    assert_ne!(w[0].index, w[1].index);
                }
                for n in nb {
                    let p = points[n.index as usize];
                    let (dx, dy, dz) = (p.x - q.x, p.y - q.y, p.z - q.z);
                    assert_eq!(n.d2, dx * dx + dy * dy + dz * dz);
                }
                nb.iter().map(|n| n.d2).collect::<Vec<f32>>()
            },
        );
        for (i, d) in got.iter().enumerate() {
            if finite(&points[i]) {
                assert_eq!(d, &brute(points, i, k), "{what}: point {i}, k {k}");
            } else {
                assert!(d.is_empty(), "{what}: non-finite point {i}");
            }
        }
    }

    /// A noisy curved sheet far from the origin, with clustered and far outliers.
    fn scan_like(n: usize, seed: u64) -> Vec<Point3<f32>> {
        let mut r = SplitMix64(seed);
        let mut v: Vec<Point3<f32>> = (0..n)
            .map(|_| {
                let (u, w) = (r.uniform() * 30.0, r.uniform() * 30.0);
                let h = 0.03 * (u - 15.0) * (u - 15.0) + 0.05 * (r.uniform() - 0.5);
                Point3::new((700.0 + u) as f32, (-250.0 + w) as f32, (90.0 + h) as f32)
            })
            .collect();
        for j in 0..20 {
            let s = 5.0 + 40.0 * r.uniform();
            v.push(Point3::new(
                (700.0 + 30.0 * r.uniform()) as f32,
                (-250.0 + 30.0 * r.uniform()) as f32,
                (90.0 + if j % 2 == 0 { s } else { -s }) as f32,
            ));
        }
        v.push(Point3::new(2000.0, -3000.0, 400.0));
        v
    }

    #[test]
    fn matches_brute_force_on_a_scan_like_cloud() {
        let pts = scan_like(2500, 1);
        for k in [1, 7, 21, 64] {
            check(&pts, k, "scan");
        }
    }

    #[test]
    fn matches_brute_force_on_uniform_volume_and_shuffled_order() {
        let mut r = SplitMix64(7);
        let pts: Vec<Point3<f32>> = (0..2000)
            .map(|_| {
                Point3::new(
                    (r.uniform() * 10.0) as f32,
                    (r.uniform() * 10.0) as f32,
                    (r.uniform() * 10.0) as f32,
                )
            })
            .collect();
        check(&pts, 21, "volume");
        check(&pts, 5, "volume");
    }

    #[test]
    fn duplicates_collinear_and_single_location() {
        // Many exact duplicates: distances 0 fill the list; ties do not change the distances.
        let mut pts = vec![Point3::new(1.0f32, 2.0, 3.0); 30];
        pts.extend((0..30).map(|i| Point3::new(1.0 + i as f32 * 0.5, 2.0, 3.0)));
        check(&pts, 21, "duplicates");
        check(&pts, 40, "duplicates");
        // Collinear, unevenly spaced.
        let line: Vec<Point3<f32>> = (0..500)
            .map(|i| {
                let t = (i as f32).powf(1.3) * 0.01;
                Point3::new(t, 2.0 * t, -t)
            })
            .collect();
        check(&line, 21, "line");
        // Every point at one location.
        let same = vec![Point3::new(-5.0f32, 0.25, 8.0); 50];
        check(&same, 21, "same");
        // An exact plane (one cell layer), a regular grid with many equal distances.
        let plane: Vec<Point3<f32>> = (0..900)
            .map(|i| Point3::new((i % 30) as f32 * 0.5, (i / 30) as f32 * 0.5, 12.5))
            .collect();
        check(&plane, 9, "plane");
        check(&plane, 21, "plane");
    }

    #[test]
    fn tiny_clouds_give_every_point() {
        let pts = vec![
            Point3::new(0.0f32, 0.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(0.0, 3.0, 0.0),
        ];
        check(&pts, 21, "tiny");
        let grid = KnnGrid::new(&pts, 21);
        let n = grid.map(|| (), |_, _, nb| nb.len());
        assert_eq!(n, vec![3, 3, 3]);
        assert!(
            KnnGrid::new(&[], 5)
                .map(|| (), |_, _, nb| nb.len())
                .is_empty()
        );
        let one = KnnGrid::new(&[Point3::new(1.0, 1.0, 1.0)], 5);
        assert_eq!(one.map(|| (), |_, _, nb| nb.len()), vec![1]);
    }

    #[test]
    fn non_finite_points_are_nobodys_neighbours() {
        let mut pts = scan_like(500, 3);
        pts.insert(10, Point3::new(f32::NAN, 0.0, 0.0));
        pts.push(Point3::new(0.0, f32::INFINITY, 0.0));
        check(&pts, 10, "nan");
        let g = KnnGrid::new(&pts, 10);
        let bad = g.map(|| (), |_, _, nb| nb.iter().any(|n| n.index == 10));
        assert!(bad.iter().all(|&b| !b));
    }

    #[test]
    fn two_distant_clusters_need_the_slow_path() {
        // 40 points at one end, 5 at the other: with k = 21 the small cluster's neighbours are
        // mostly in the far one, many cells away.
        let mut r = SplitMix64(11);
        let mut pts: Vec<Point3<f32>> = (0..40)
            .map(|_| Point3::new(r.uniform() as f32, r.uniform() as f32, 0.0))
            .collect();
        pts.extend(
            (0..5).map(|_| Point3::new(100.0 + r.uniform() as f32, 50.0, r.uniform() as f32)),
        );
        check(&pts, 21, "clusters");
    }
}
