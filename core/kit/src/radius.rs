//! Fixed-radius neighbourhoods of every point of a cloud at once, on the [`crate::grid`].
//!
//! A kd-tree answers one query at a time; here all points share one radius and all of them
//! are queries, so the work is organised by cell instead. The cells have edge `radius / 2`;
//! for each occupied cell, the points of the 5 × 5 × 5 cells around it are copied once into a
//! small structure-of-arrays buffer, relative to the cell's corner (cells in z, y, x order,
//! the points of a cell in input order: sums over the candidates do not depend on how the
//! grid stores its cells), and every query point of the cell scans that buffer with
//! branch-free, vectorised arithmetic (AVX2/FMA where the CPU has it, chosen at run time). On
//! a dense scan (1M points, 710 neighbours within 3 mm) PCA normals take about 2 CPU-seconds
//! this way against 35 with per-point kd-tree queries and an accumulating visitor
//! (`plugins/examples/bench_normals.rs`, part `kdtree`).
//!
//! Exactness: a candidate is a neighbour iff its squared distance (f32, computed from
//! coordinates relative to the anchor) is ≤ radius²; this matches the kd-tree's inclusive
//! test up to f32 rounding of points lying exactly on the sphere.

use nalgebra::{Matrix3, Point3, Vector3};
use rayon::prelude::*;

use crate::geom::Pca;
pub use crate::grid::LANES;
use crate::grid::{Cell, CellGrid, MAX_CELLS, bounds};

/// Points sorted into cells of edge `radius / SPAN`.
pub struct RadiusGrid {
    radius: f32,
    grid: CellGrid,
}

/// The candidate neighbours of the query points of one cell: coordinates relative to the
/// cell's anchor, padded with far-away points to a multiple of [`LANES`].
pub struct Candidates {
    pub x: Vec<f32>,
    pub y: Vec<f32>,
    pub z: Vec<f32>,
    anchor: Point3<f64>,
}

/// Cells per radius: a query cell's candidates are the (2 SPAN + 1)³ cells around it, a cube
/// of edge (2 + 1/SPAN) radius. 2 gives a quarter fewer candidates than 1, for more cells.
const SPAN: usize = 2;

/// Padding coordinate: far outside any radius, yet its square stays finite in f32.
const FAR: f32 = 1.0e9;

impl Candidates {
    fn new() -> Self {
        Self {
            x: Vec::new(),
            y: Vec::new(),
            z: Vec::new(),
            anchor: Point3::origin(),
        }
    }

    /// `p` relative to the anchor (f32; the anchor is within a few cells of `p`, so no
    /// digits are lost).
    #[inline]
    pub fn relative(&self, p: &Point3<f32>) -> [f32; 3] {
        [
            (p.x as f64 - self.anchor.x) as f32,
            (p.y as f64 - self.anchor.y) as f32,
            (p.z as f64 - self.anchor.z) as f32,
        ]
    }

    pub fn anchor(&self) -> &Point3<f64> {
        &self.anchor
    }

    /// The sorted points `run.0..run.1` of `g`, relative to the anchor.
    fn push_run(&mut self, g: &CellGrid, run: (u32, u32)) {
        let (s, e) = (run.0 as usize, run.1 as usize);
        let [ax, ay, az] = [self.anchor.x, self.anchor.y, self.anchor.z];
        self.x
            .extend(g.xs[s..e].iter().map(|&v| (v as f64 - ax) as f32));
        self.y
            .extend(g.ys[s..e].iter().map(|&v| (v as f64 - ay) as f32));
        self.z
            .extend(g.zs[s..e].iter().map(|&v| (v as f64 - az) as f32));
    }
}

/// Per-thread scratch of [`RadiusGrid::map`].
pub struct Scratch<S> {
    pub candidates: Candidates,
    pub user: S,
}

impl RadiusGrid {
    /// Sort `points` into cells for neighbourhoods of `radius` (> 0). A non-finite point is
    /// never anyone's neighbour, and its own neighbourhood is empty.
    pub fn new(points: &[Point3<f32>], radius: f32) -> Self {
        let (lo, hi) = bounds(points);
        let (lo, hi) = if lo[0] > hi[0] {
            ([0.0; 3], [0.0; 3])
        } else {
            (lo, hi)
        };
        let h = radius as f64 / SPAN as f64;
        let inv = 1.0 / h;
        // Enough cells for the farthest point, at most 2²¹ per axis (3 km at r = 3 mm): a far
        // outlier beyond only shares the last cell, the cell map stays monotone, which is all
        // the search needs.
        let dims = std::array::from_fn(|a| (((hi[a] - lo[a]) * inv) as u64).min(MAX_CELLS - 1) + 1);
        Self {
            radius,
            grid: CellGrid::build(points, lo, h, dims),
        }
    }

    pub fn radius(&self) -> f32 {
        self.radius
    }

    /// Compute `f(scratch, candidates, query)` for every point (in input order), in
    /// parallel over cells. `query` is the point itself; use [`Candidates::relative`]. A
    /// non-finite point is given no candidates.
    pub fn map<R, S, I, F>(&self, init: I, f: F) -> Vec<R>
    where
        R: Send + Default + Clone,
        S: Send,
        I: Fn() -> S + Sync + Send,
        F: Fn(&mut S, &Candidates, &Point3<f32>) -> R + Sync + Send,
    {
        let g = &self.grid;
        let mut by_sorted = vec![R::default(); g.sorted_len()];
        let slices = g.split_by_cell(&mut by_sorted);
        g.cells
            .par_iter()
            .zip(slices.into_par_iter())
            .for_each_init(
                || Scratch {
                    candidates: Candidates::new(),
                    user: init(),
                },
                |scratch, (cell, out)| {
                    self.gather(cell, &mut scratch.candidates);
                    for (t, slot) in out.iter_mut().enumerate() {
                        let pos = cell.start as usize + t;
                        let q = Point3::new(g.xs[pos], g.ys[pos], g.zs[pos]);
                        *slot = f(&mut scratch.user, &scratch.candidates, &q);
                    }
                },
            );
        let mut result = g.to_input_order(by_sorted);
        if !g.non_finite.is_empty() {
            let (mut user, none) = (init(), Candidates::new());
            for (i, p) in &g.non_finite {
                result[*i as usize] = f(&mut user, &none, p);
            }
        }
        result
    }

    /// Copy the points of the (2 SPAN + 1)³ cells around `cell` into `c`, relative to the
    /// cell's corner: cells in z, y, x order, runs of the sorted points that touch copied in
    /// one go.
    fn gather(&self, cell: &Cell, c: &mut Candidates) {
        c.x.clear();
        c.y.clear();
        c.z.clear();
        let g = &self.grid;
        let [kx, ky, kz] = cell.coord.map(i64::from);
        c.anchor = Point3::new(
            g.origin[0] + kx as f64 * g.h,
            g.origin[1] + ky as f64 * g.h,
            g.origin[2] + kz as f64 * g.h,
        );
        const S: i64 = SPAN as i64;
        for z in kz - S..=kz + S {
            for y in ky - S..=ky + S {
                let mut run = (0u32, 0u32);
                g.row(y, z, kx - S, kx + S, |o| {
                    if o.start != run.1 {
                        c.push_run(g, run);
                        run.0 = o.start;
                    }
                    run.1 = o.end;
                });
                c.push_run(g, run);
            }
        }
        let padded = c.x.len().div_ceil(LANES) * LANES;
        c.x.resize(padded, FAR);
        c.y.resize(padded, FAR);
        c.z.resize(padded, FAR);
    }
}

/// First and second moments of the candidates within `r2` (squared radius) of `q`, relative
/// to `q`: count, Σd, and Σ d dᵀ as (xx, xy, xz, yy, yz, zz). Accumulated in f32 lanes over
/// blocks of 256 candidates (32 per lane, exact to ~1e-7 relative), then in f64.
#[derive(Debug, Clone, Copy, Default)]
pub struct Moments {
    pub n: f64,
    pub s: [f64; 3],
    pub ss: [f64; 6],
}

pub fn moments(c: &Candidates, q: [f32; 3], r2: f32) -> Moments {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            // SAFETY: the CPU supports AVX2 and FMA, checked just above.
            return unsafe { moments_avx2(c, q, r2) };
        }
    }
    moments_impl::<Plain>(c, q, r2)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn moments_avx2(c: &Candidates, q: [f32; 3], r2: f32) -> Moments {
    moments_impl::<Fused>(c, q, r2)
}

/// a·b + c, fused where the kernel is compiled for FMA, plain otherwise (without hardware
/// FMA, `mul_add` would be a slow library call).
pub trait MulAdd {
    fn mul_add(a: f32, b: f32, c: f32) -> f32;
}

/// One rounding: `f32::mul_add`.
pub struct Fused;
/// Two roundings: `a * b + c`.
pub struct Plain;

impl MulAdd for Fused {
    #[inline(always)]
    fn mul_add(a: f32, b: f32, c: f32) -> f32 {
        a.mul_add(b, c)
    }
}

impl MulAdd for Plain {
    #[inline(always)]
    fn mul_add(a: f32, b: f32, c: f32) -> f32 {
        a * b + c
    }
}

const BLOCK: usize = 256;

#[inline(always)]
fn moments_impl<M: MulAdd>(c: &Candidates, q: [f32; 3], r2: f32) -> Moments {
    let mut m = Moments::default();
    let (xc, _) = c.x.as_chunks::<LANES>();
    let (yc, _) = c.y.as_chunks::<LANES>();
    let (zc, _) = c.z.as_chunks::<LANES>();
    let nchunks = xc.len().min(yc.len()).min(zc.len());
    let sum = |a: &[f32; LANES]| a.iter().map(|&v| v as f64).sum::<f64>();
    let mut b = 0;
    while b < nchunks {
        let e = (b + BLOCK / LANES).min(nchunks);
        // Ten separate lane accumulators: the loop below maps onto vector registers.
        let mut an = [0.0f32; LANES];
        let (mut ax, mut ay, mut az) = ([0.0f32; LANES], [0.0f32; LANES], [0.0f32; LANES]);
        let (mut axx, mut axy, mut axz) = ([0.0f32; LANES], [0.0f32; LANES], [0.0f32; LANES]);
        let (mut ayy, mut ayz, mut azz) = ([0.0f32; LANES], [0.0f32; LANES], [0.0f32; LANES]);
        for i in b..e {
            let (x8, y8, z8) = (&xc[i], &yc[i], &zc[i]);
            for l in 0..LANES {
                let dx = x8[l] - q[0];
                let dy = y8[l] - q[1];
                let dz = z8[l] - q[2];
                let d2 = M::mul_add(dx, dx, M::mul_add(dy, dy, dz * dz));
                // Select rather than multiply: a NaN candidate is dropped, not spread.
                let hit = d2 <= r2;
                let w = if hit { 1.0f32 } else { 0.0 };
                let wx = if hit { dx } else { 0.0 };
                let wy = if hit { dy } else { 0.0 };
                let wz = if hit { dz } else { 0.0 };
                an[l] += w;
                ax[l] += wx;
                ay[l] += wy;
                az[l] += wz;
                axx[l] = M::mul_add(wx, wx, axx[l]);
                axy[l] = M::mul_add(wx, wy, axy[l]);
                axz[l] = M::mul_add(wx, wz, axz[l]);
                ayy[l] = M::mul_add(wy, wy, ayy[l]);
                ayz[l] = M::mul_add(wy, wz, ayz[l]);
                azz[l] = M::mul_add(wz, wz, azz[l]);
            }
        }
        m.n += sum(&an);
        m.s[0] += sum(&ax);
        m.s[1] += sum(&ay);
        m.s[2] += sum(&az);
        m.ss[0] += sum(&axx);
        m.ss[1] += sum(&axy);
        m.ss[2] += sum(&axz);
        m.ss[3] += sum(&ayy);
        m.ss[4] += sum(&ayz);
        m.ss[5] += sum(&azz);
        b = e;
    }
    m
}

/// The least-squares plane of a neighbourhood.
#[derive(Debug, Clone, Copy)]
pub struct LocalPlane {
    /// Centroid, relative to the query point.
    pub centroid: Vector3<f64>,
    /// Unit eigenvector of the smallest eigenvalue of the covariance.
    pub normal: Vector3<f64>,
    /// λ0 / (λ0 + λ1 + λ2).
    pub variation: f64,
}

impl Moments {
    /// Mean and (biased, 1/n) covariance, relative to the query point.
    pub fn mean_and_covariance(&self) -> (Vector3<f64>, Matrix3<f64>) {
        let n = self.n.max(1.0);
        let mean = Vector3::new(self.s[0], self.s[1], self.s[2]) / n;
        let [xx, xy, xz, yy, yz, zz] = self.ss.map(|v| v / n);
        let cov = Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz) - mean * mean.transpose();
        (mean, cov)
    }

    /// PCA of the neighbourhood (centroid relative to the query point).
    pub fn pca(&self) -> Pca {
        let (mean, cov) = self.mean_and_covariance();
        Pca::from_covariance(Point3::from(mean), &cov)
    }

    /// The plane: closed-form smallest eigenpair where it is well conditioned (the usual
    /// case: a surface patch), [`Pca`] (iterative) otherwise.
    pub fn plane(&self) -> LocalPlane {
        let (centroid, cov) = self.mean_and_covariance();
        if let Some((normal, l0)) = smallest_eigenpair(&cov) {
            let trace = cov.trace();
            let variation = if trace > 0.0 {
                (l0.max(0.0) / trace).min(1.0 / 3.0)
            } else {
                0.0
            };
            return LocalPlane {
                centroid,
                normal,
                variation,
            };
        }
        let pca = Pca::from_covariance(Point3::from(centroid), &cov);
        LocalPlane {
            centroid,
            normal: pca.normal().into_inner(),
            variation: pca.surface_variation(),
        }
    }
}

/// The smallest eigenvalue of a symmetric 3×3 matrix and its unit eigenvector, in closed form:
/// eigenvalues by the trigonometric solution of the characteristic cubic (Smith, "Eigenvalues
/// of a symmetric 3 × 3 matrix", CACM 1961), the eigenvector as the largest cross product of
/// two rows of A − λ0 I (as PCL's `eigen33`). `None` when λ0 is not separated from λ1 by at
/// least 1e-5 of the spread (a line or a ball), where the caller falls back to the iterative
/// solver.
pub fn smallest_eigenpair(a: &Matrix3<f64>) -> Option<(Vector3<f64>, f64)> {
    let q = a.trace() / 3.0;
    let p1 = a[(0, 1)].powi(2) + a[(0, 2)].powi(2) + a[(1, 2)].powi(2);
    let p2 = (a[(0, 0)] - q).powi(2) + (a[(1, 1)] - q).powi(2) + (a[(2, 2)] - q).powi(2) + 2.0 * p1;
    let p = (p2 / 6.0).sqrt();
    // (is_finite also rejects NaN.)
    if !p.is_finite() || p <= 0.0 {
        return None;
    }
    let b = (a - Matrix3::identity() * q) / p;
    let r = (b.determinant() / 2.0).clamp(-1.0, 1.0);
    let phi = r.acos() / 3.0;
    // Eigenvalues q + 2p cos(φ + 2πk/3); k = 1 gives the smallest.
    let l0 = q + 2.0 * p * (phi + 2.0 * std::f64::consts::FRAC_PI_3).cos();
    let m = a - Matrix3::identity() * l0;
    let (r0, r1, r2) = (
        m.row(0).transpose(),
        m.row(1).transpose(),
        m.row(2).transpose(),
    );
    let c = [r0.cross(&r1), r0.cross(&r2), r1.cross(&r2)];
    let best = c
        .iter()
        .max_by(|x, y| x.norm_squared().total_cmp(&y.norm_squared()))?;
    // |best| ≈ (λ1 − λ0)(λ2 − λ0) with λ2 − λ0 ≈ 3p at most.
    let norm = best.norm();
    if norm.is_nan() || norm <= 1e-5 * p * p {
        return None;
    }
    Some((best / norm, l0))
}

/// The neighbours of one query point, relative to it (f32, structure of arrays).
#[derive(Debug, Clone, Default)]
pub struct Neighbours {
    pub x: Vec<f32>,
    pub y: Vec<f32>,
    pub z: Vec<f32>,
}

impl Neighbours {
    pub fn len(&self) -> usize {
        self.x.len()
    }

    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }
}

/// The candidates within `r2` of `q` (both relative to the anchor), relative to `q`.
pub fn gather_within(c: &Candidates, q: [f32; 3], r2: f32, out: &mut Neighbours) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2, checked just above.
            return unsafe { gather_within_avx2(c, q, r2, out) };
        }
    }
    gather_within_impl(c, q, r2, out)
}

/// Left-packing with AVX2: eight distance tests give a bit mask, a table turns the mask
/// into a permutation that moves the hits to the front, and all eight lanes are stored at
/// the cursor, which then advances by the number of hits.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn gather_within_avx2(c: &Candidates, q: [f32; 3], r2: f32, out: &mut Neighbours) {
    use std::arch::x86_64::*;
    let n = c.x.len().min(c.y.len()).min(c.z.len()) / LANES * LANES;
    for v in [&mut out.x, &mut out.y, &mut out.z] {
        v.clear();
        v.resize(n + LANES, 0.0);
    }
    let (qx, qy, qz, rr) = (
        _mm256_set1_ps(q[0]),
        _mm256_set1_ps(q[1]),
        _mm256_set1_ps(q[2]),
        _mm256_set1_ps(r2),
    );
    let mut k = 0usize;
    let mut i = 0usize;
    while i < n {
        // SAFETY: i + 8 ≤ n ≤ each input's length; k ≤ i, so k + 8 ≤ n + 8 = each output's
        // length. Unaligned loads and stores are used throughout.
        unsafe {
            let dx = _mm256_sub_ps(_mm256_loadu_ps(c.x.as_ptr().add(i)), qx);
            let dy = _mm256_sub_ps(_mm256_loadu_ps(c.y.as_ptr().add(i)), qy);
            let dz = _mm256_sub_ps(_mm256_loadu_ps(c.z.as_ptr().add(i)), qz);
            let d2 = _mm256_add_ps(
                _mm256_add_ps(_mm256_mul_ps(dx, dx), _mm256_mul_ps(dy, dy)),
                _mm256_mul_ps(dz, dz),
            );
            let bits = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(d2, rr)) as usize;
            let perm = _mm256_loadu_si256(LEFT_PACK[bits].as_ptr().cast());
            _mm256_storeu_ps(
                out.x.as_mut_ptr().add(k),
                _mm256_permutevar8x32_ps(dx, perm),
            );
            _mm256_storeu_ps(
                out.y.as_mut_ptr().add(k),
                _mm256_permutevar8x32_ps(dy, perm),
            );
            _mm256_storeu_ps(
                out.z.as_mut_ptr().add(k),
                _mm256_permutevar8x32_ps(dz, perm),
            );
            k += bits.count_ones() as usize;
        }
        i += LANES;
    }
    for v in [&mut out.x, &mut out.y, &mut out.z] {
        v.truncate(k);
    }
}

/// For each 8-bit mask, the lane indices of its set bits, in order, then zeros.
#[cfg(target_arch = "x86_64")]
static LEFT_PACK: [[u32; 8]; 256] = {
    let mut t = [[0u32; 8]; 256];
    let mut m = 0;
    while m < 256 {
        let (mut l, mut k) = (0, 0);
        while l < 8 {
            if m & (1 << l) != 0 {
                t[m][k] = l as u32;
                k += 1;
            }
            l += 1;
        }
        m += 1;
    }
    t
};

/// Portable fallback: branch-free compaction, one candidate at a time.
fn gather_within_impl(c: &Candidates, q: [f32; 3], r2: f32, out: &mut Neighbours) {
    let len = c.x.len().min(c.y.len()).min(c.z.len());
    for v in [&mut out.x, &mut out.y, &mut out.z] {
        v.clear();
        v.resize(len + 1, 0.0);
    }
    let mut k = 0usize;
    for j in 0..len {
        let dx = c.x[j] - q[0];
        let dy = c.y[j] - q[1];
        let dz = c.z[j] - q[2];
        out.x[k] = dx;
        out.y[k] = dy;
        out.z[k] = dz;
        k += usize::from(dx * dx + dy * dy + dz * dz <= r2);
    }
    for v in [&mut out.x, &mut out.y, &mut out.z] {
        v.truncate(k);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{Random, SplitMix64};

    #[test]
    fn closed_form_eigenpair_matches_the_iterative_solver() {
        let mut rng = SplitMix64::new(5);
        for t in 0..2000 {
            // Random rotations of diagonal matrices, from planar (λ0 ≪ λ1) to nearly round.
            let axis = Vector3::new(rng.gaussian(), rng.gaussian(), rng.gaussian()).normalize();
            let rot = nalgebra::Rotation3::from_axis_angle(
                &nalgebra::Unit::new_normalize(axis),
                rng.uniform() * 6.0,
            );
            let l0 = 10f64.powf(-6.0 + 5.0 * rng.uniform());
            let d =
                Matrix3::from_diagonal(&Vector3::new(l0, 1.0 + rng.uniform(), 2.0 + rng.uniform()));
            let a = rot.matrix() * d * rot.matrix().transpose() * (0.01 + rng.uniform() * 100.0);
            let pca = Pca::from_covariance(Point3::origin(), &a);
            let (n, got) = smallest_eigenpair(&a).expect("well separated");
            let want = pca.values[0];
            assert!(
                (got - want).abs() <= 1e-9 * pca.values[2],
                "case {t}: {got} vs {want}"
            );
            let cos = n.dot(&pca.normal()).abs();
            assert!(cos > 1.0 - 1e-10, "case {t}: cos {cos}");
        }
        // Degenerate: a line (λ0 = λ1) and a ball give None.
        assert!(
            smallest_eigenpair(&Matrix3::from_diagonal(&Vector3::new(0.0, 0.0, 1.0))).is_none()
        );
        assert!(smallest_eigenpair(&Matrix3::identity()).is_none());
    }

    /// The neighbourhoods the grid promises, by brute force over all points: every finite
    /// point whose cell (edge r/2 from the finite points' lower corner) is within 2 cells of
    /// the query's on every axis and whose f32 squared distance, from coordinates relative to
    /// the query cell's corner, is ≤ r²; in the order of the deleted plugin grid, cells by
    /// (z, y, x) and points of a cell in input order. Returned relative to the query, as
    /// [`gather_within`] gives them, and empty for a non-finite query.
    fn brute_within(pts: &[Point3<f32>], r: f32) -> Vec<Vec<[f32; 3]>> {
        let fin = |p: &Point3<f32>| p.x.is_finite() && p.y.is_finite() && p.z.is_finite();
        let lo: [f64; 3] = std::array::from_fn(|a| {
            pts.iter()
                .filter(|p| fin(p))
                .map(|p| f64::from(p[a]))
                .fold(f64::INFINITY, f64::min)
        });
        // As the plugin grid computed them: edge r/2, coordinates times its reciprocal.
        let h = f64::from(r) / 2.0;
        let inv = 1.0 / h;
        let cell = |p: &Point3<f32>| -> [i64; 3] {
            std::array::from_fn(|a| ((f64::from(p[a]) - lo[a]) * inv).floor() as i64)
        };
        let r2 = r * r;
        pts.iter()
            .map(|q| {
                if !fin(q) {
                    return Vec::new();
                }
                let cq = cell(q);
                let anchor: [f64; 3] = std::array::from_fn(|a| lo[a] + cq[a] as f64 * h);
                let rel = |p: &Point3<f32>| -> [f32; 3] {
                    std::array::from_fn(|a| (f64::from(p[a]) - anchor[a]) as f32)
                };
                let rq = rel(q);
                let mut hits: Vec<([i64; 3], usize, [f32; 3])> = pts
                    .iter()
                    .enumerate()
                    .filter(|(_, p)| fin(p))
                    .filter_map(|(i, p)| {
                        let c = cell(p);
                        if (0..3).any(|a| (c[a] - cq[a]).abs() > 2) {
                            return None;
                        }
                        let rp = rel(p);
                        let d = [rp[0] - rq[0], rp[1] - rq[1], rp[2] - rq[2]];
                        (d[0] * d[0] + d[1] * d[1] + d[2] * d[2] <= r2).then_some((
                            [c[2], c[1], c[0]],
                            i,
                            d,
                        ))
                    })
                    .collect();
                hits.sort_by_key(|&(c, i, _)| (c, i));
                hits.into_iter().map(|(_, _, d)| d).collect()
            })
            .collect()
    }

    /// The grid's neighbourhoods, bit for bit and in order, against [`brute_within`]; both
    /// scans (vector and portable) and the moments' counts.
    fn check_within(pts: &[Point3<f32>], r: f32, what: &str) {
        let grid = RadiusGrid::new(pts, r);
        let r2 = r * r;
        let got = grid.map(Neighbours::default, |buf, c, q| {
            let rq = c.relative(q);
            gather_within(c, rq, r2, buf);
            let fast: Vec<[u32; 3]> = (0..buf.len())
                .map(|j| [buf.x[j], buf.y[j], buf.z[j]].map(f32::to_bits))
                .collect();
            gather_within_impl(c, rq, r2, buf);
            let plain: Vec<[u32; 3]> = (0..buf.len())
                .map(|j| [buf.x[j], buf.y[j], buf.z[j]].map(f32::to_bits))
                .collect();
            assert_eq!(fast, plain, "{what}: vector and portable scans differ");
            let m = moments(c, rq, r2);
            assert_eq!(m.n, fast.len() as f64, "{what}: moments count");
            fast
        });
        let want = brute_within(pts, r);
        assert_eq!(got.len(), pts.len());
        for (i, (g, w)) in got.iter().zip(&want).enumerate() {
            let w: Vec<[u32; 3]> = w.iter().map(|d| d.map(f32::to_bits)).collect();
            assert_eq!(g, &w, "{what}: point {i}");
        }
    }

    #[test]
    fn neighbourhoods_match_brute_force_bit_for_bit_and_in_order() {
        let mut rng = SplitMix64::new(17);
        // A noisy curved sheet far from the origin, with a few outliers.
        let mut sheet: Vec<Point3<f32>> = (0..2500)
            .map(|_| {
                let (u, w) = (rng.uniform() * 30.0, rng.uniform() * 30.0);
                let h = 0.03 * (u - 15.0) * (u - 15.0) + 0.05 * (rng.uniform() - 0.5);
                Point3::new((700.0 + u) as f32, (-250.0 + w) as f32, (90.0 + h) as f32)
            })
            .collect();
        sheet.push(Point3::new(760.0, -250.0, 95.0));
        sheet.push(Point3::new(2000.0, -3000.0, 400.0));
        check_within(&sheet, 1.5, "sheet");
        check_within(&sheet, 0.4, "sheet, small radius");
        // An exact plane (one cell layer in z), a line, duplicates, one location.
        let plane: Vec<Point3<f32>> = (0..900)
            .map(|i| Point3::new((i % 30) as f32 * 0.37, (i / 30) as f32 * 0.41, 12.5))
            .collect();
        check_within(&plane, 1.0, "plane");
        let line: Vec<Point3<f32>> = (0..400)
            .map(|i| {
                let t = (i as f32).powf(1.3) * 0.01;
                Point3::new(t, 2.0 * t, -t)
            })
            .collect();
        check_within(&line, 0.3, "line");
        let mut dup = vec![Point3::new(1.0f32, 2.0, 3.0); 40];
        dup.extend((0..40).map(|i| Point3::new(1.0 + i as f32 * 0.05, 2.0, 3.0)));
        check_within(&dup, 0.5, "duplicates");
        check_within(
            &vec![Point3::new(-5.0f32, 0.25, 8.0); 30],
            1.0,
            "one location",
        );
        check_within(&[Point3::new(1.0f32, 1.0, 1.0)], 1.0, "one point");
        check_within(&[], 1.0, "empty");
        // Non-finite points anywhere: nobody's neighbours, no neighbourhood of their own.
        let mut bad = sheet[..600].to_vec();
        bad.insert(0, Point3::new(f32::NAN, -250.0, 90.0));
        bad.insert(300, Point3::new(710.0, f32::INFINITY, 90.0));
        bad.push(Point3::new(f32::NAN, f32::NAN, f32::NAN));
        check_within(&bad, 1.5, "non-finite");
    }

    #[test]
    fn nan_points_are_nobodys_neighbours() {
        let mut pts: Vec<Point3<f32>> = (0..50)
            .map(|i| Point3::new(i as f32 * 0.1, 0.0, 0.0))
            .collect();
        pts.push(Point3::new(f32::NAN, 0.0, 0.0));
        let grid = RadiusGrid::new(&pts, 0.25);
        let got = grid.map(|| (), |_, c, q| moments(c, c.relative(q), 0.0625));
        assert!(
            got[..50]
                .iter()
                .all(|m| m.n >= 3.0 && m.ss.iter().all(|v| v.is_finite()))
        );
        assert_eq!(got[20].n, 5.0);
        assert_eq!(got[50].n, 0.0);
    }

    #[test]
    fn grid_neighbourhoods_match_brute_force() {
        let mut rng = SplitMix64::new(3);
        let pts: Vec<Point3<f32>> = (0..3000)
            .map(|_| {
                Point3::new(
                    (rng.uniform() * 20.0 - 10.0) as f32,
                    (rng.uniform() * 20.0 + 100.0) as f32,
                    (rng.uniform() * 2.0) as f32,
                )
            })
            .collect();
        let r = 1.3f32;
        let grid = RadiusGrid::new(&pts, r);
        let got = grid.map(Neighbours::default, |buf, c, q| {
            let rq = c.relative(q);
            gather_within(c, rq, r * r, buf);
            let fast: Vec<f32> = buf.x.clone();
            gather_within_impl(c, rq, r * r, buf);
            assert_eq!(fast, buf.x);
            let m = moments(c, rq, r * r);
            assert_eq!(m.n, moments_impl::<Plain>(c, rq, r * r).n);
            (buf.len(), m.n, m.s[0])
        });
        for (i, q) in pts.iter().enumerate() {
            let want: Vec<&Point3<f32>> = pts
                .iter()
                .filter(|p| (*p - q).norm_squared() <= r * r)
                .collect();
            assert_eq!(got[i].0, want.len(), "point {i}");
            assert_eq!(got[i].1, want.len() as f64);
            let sx: f64 = want.iter().map(|p| (p.x - q.x) as f64).sum();
            assert!((got[i].2 - sx).abs() < 1e-4, "{} vs {sx}", got[i].2);
        }
    }
}
