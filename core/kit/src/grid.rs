//! The one neighbour grid: the points of a cloud sorted into cubic cells, for batch queries.
//!
//! Statistical outlier removal, normals, MLS and the spacing estimate ask for the neighbours
//! of *every* point with one k or one radius: a batch problem. A kd-tree answers one query at
//! a time; here the work is organised by cell instead. The finite points are sorted into cells
//! of one edge (the k-NN queries of [`crate::knn`] choose it from the cloud's density, the
//! radius queries of [`crate::radius`] take radius / 2); the cells are in Morton order, the
//! points of a cell in input order, and the coordinates are kept as structure-of-arrays
//! columns so that a query scans its candidates with vectorised arithmetic. An occupied cell
//! is found from its coordinates by an open-addressing hash table, behind an occupancy
//! bitmap of the box when it has at most 2²⁸ cells (a query's many empty cells then cost a bit
//! test each, not a scattered probe); an aligned block of 2ʲ
//! cells per axis is a contiguous run of the sorted points (Morton order), which the exact
//! slow path of the k-NN queries uses.
//!
//! Non-finite points belong to no cell: they are nobody's neighbour, and the queries give
//! them an empty neighbourhood.

use nalgebra::Point3;
use rayon::prelude::*;

/// Bits per axis of a Morton key: at most 2²¹ cells per axis (63-bit keys).
pub(crate) const AXIS_BITS: u32 = 21;
pub(crate) const MAX_CELLS: u64 = 1 << AXIS_BITS;
/// Vector width of the distance scans (8 × f32: one AVX register).
pub const LANES: usize = 8;

/// One occupied cell: its Morton key, its run `start..end` of the sorted points, its
/// coordinates.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Cell {
    pub key: u64,
    pub start: u32,
    pub end: u32,
    pub coord: [u32; 3],
}

/// The finite points of a cloud sorted into cells of edge `h`.
pub(crate) struct CellGrid {
    /// Cell edge (mm).
    pub h: f64,
    /// Corner of cell (0, 0, 0): the lower bounds of the finite points.
    pub origin: [f64; 3],
    /// Cells per axis; coordinates beyond are clamped into the last cell.
    pub dims: [u64; 3],
    pub xs: Vec<f32>,
    pub ys: Vec<f32>,
    pub zs: Vec<f32>,
    /// Sorted position → input index.
    pub order: Vec<u32>,
    /// The occupied cells, in Morton order.
    pub cells: Vec<Cell>,
    table: CellTable,
    /// One bit per cell of the box, x fastest, when the box has at most [`MAX_BITMAP_CELLS`]
    /// cells: most of the cells a query visits on a scanned surface are empty, and one bit
    /// (cache-resident, a row's bits adjacent) rejects them before a scattered hash probe.
    occupied: Option<Vec<u64>>,
    /// Input index and position of every non-finite point.
    pub non_finite: Vec<(u32, Point3<f32>)>,
    /// Points in the input, non-finite ones included.
    pub len: usize,
}

/// Largest box (cells) given an occupancy bitmap: 2²⁸ cells, 32 MiB of bits at most.
const MAX_BITMAP_CELLS: u64 = 1 << 28;

pub(crate) fn finite(p: &Point3<f32>) -> bool {
    p.x.is_finite() && p.y.is_finite() && p.z.is_finite()
}

/// Insert two zero bits between each of the low 21 bits of `v`.
fn spread(v: u64) -> u64 {
    let mut x = v & (MAX_CELLS - 1);
    x = (x | (x << 32)) & 0x001f_0000_0000_ffff;
    x = (x | (x << 16)) & 0x001f_0000_ff00_00ff;
    x = (x | (x << 8)) & 0x100f_00f0_0f00_f00f;
    x = (x | (x << 4)) & 0x10c3_0c30_c30c_30c3;
    (x | (x << 2)) & 0x1249_2492_4924_9249
}

/// The Morton (Z-curve) key of cell coordinates of at most 21 bits, x fastest.
pub(crate) fn morton(c: [u64; 3]) -> u64 {
    spread(c[0]) | (spread(c[1]) << 1) | (spread(c[2]) << 2)
}

/// Lower and upper bounds of the finite points; `lo > hi` when there is none.
pub(crate) fn bounds(points: &[Point3<f32>]) -> ([f64; 3], [f64; 3]) {
    points
        .par_iter()
        .filter(|p| finite(p))
        .fold(
            || ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]),
            |(lo, hi), p| {
                (
                    std::array::from_fn(|a| lo[a].min(f64::from(p[a]))),
                    std::array::from_fn(|a| hi[a].max(f64::from(p[a]))),
                )
            },
        )
        .reduce(
            || ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]),
            |a, b| {
                (
                    std::array::from_fn(|i| a.0[i].min(b.0[i])),
                    std::array::from_fn(|i| a.1[i].max(b.1[i])),
                )
            },
        )
}

impl CellGrid {
    /// Sort the finite `points` into cells of edge `h` from `origin`, `dims` cells per axis
    /// (coordinates beyond clamped into the last one).
    pub fn build(points: &[Point3<f32>], origin: [f64; 3], h: f64, dims: [u64; 3]) -> Self {
        let non_finite: Vec<(u32, Point3<f32>)> = (0..points.len() as u32)
            .filter(|&i| !finite(&points[i as usize]))
            .map(|i| (i, points[i as usize]))
            .collect();
        let inv = 1.0 / h;
        let coord = |p: &Point3<f32>| -> [u64; 3] {
            std::array::from_fn(|a| (((f64::from(p[a]) - origin[a]) * inv) as u64).min(dims[a] - 1))
        };
        let mut keyed: Vec<(u64, u32)> = points
            .par_iter()
            .enumerate()
            .filter(|(_, p)| finite(p))
            .map(|(i, p)| (morton(coord(p)), i as u32))
            .collect();
        let key_bits = 3 * (64 - (dims.iter().max().copied().unwrap_or(1) - 1).leading_zeros());
        crate::sort::sort_keyed(&mut keyed, key_bits);
        let order: Vec<u32> = keyed.par_iter().map(|&(_, i)| i).collect();
        let xs = order.par_iter().map(|&i| points[i as usize].x).collect();
        let ys = order.par_iter().map(|&i| points[i as usize].y).collect();
        let zs = order.par_iter().map(|&i| points[i as usize].z).collect();
        let mut cells = Vec::new();
        let mut start = 0usize;
        for i in 1..=keyed.len() {
            if i == keyed.len() || keyed[i].0 != keyed[start].0 {
                let c = coord(&points[keyed[start].1 as usize]);
                cells.push(Cell {
                    key: keyed[start].0,
                    start: start as u32,
                    end: i as u32,
                    coord: c.map(|v| v as u32),
                });
                start = i;
            }
        }
        let table = CellTable::new(&cells);
        let occupied = occupancy(&cells, dims);
        Self {
            h,
            origin,
            dims,
            xs,
            ys,
            zs,
            order,
            cells,
            table,
            occupied,
            non_finite,
            len: points.len(),
        }
    }

    /// Finite points in the grid.
    pub fn sorted_len(&self) -> usize {
        self.xs.len()
    }

    /// The occupied cells `x0..=x1` of the x-row (`y`, `z`), in x order (coordinates outside
    /// the grid: none). An empty cell costs one bit test when the grid has its bitmap, a hash
    /// probe otherwise.
    #[inline]
    pub fn row(&self, y: i64, z: i64, x0: i64, x1: i64, mut f: impl FnMut(&Cell)) {
        let d = self.dims.map(|v| v as i64);
        if y < 0 || z < 0 || y >= d[1] || z >= d[2] {
            return;
        }
        let (lo, hi) = (x0.max(0), x1.min(d[0] - 1));
        if lo > hi {
            return;
        }
        let (y, z) = (y as u64, z as u64);
        let base = linear([0, y, z], self.dims);
        for x in lo as u64..=hi as u64 {
            if let Some(bits) = &self.occupied {
                let i = base + x;
                if bits[(i >> 6) as usize] & (1 << (i & 63)) == 0 {
                    continue;
                }
            }
            if let Some(j) = self.table.get(morton([x, y, z])) {
                f(&self.cells[j as usize]);
            }
        }
    }

    /// Disjoint slices of `by_sorted` (one value per sorted point), one per cell.
    pub fn split_by_cell<'a, R>(&self, by_sorted: &'a mut [R]) -> Vec<&'a mut [R]> {
        let mut slices: Vec<&mut [R]> = Vec::with_capacity(self.cells.len());
        let mut rest: &mut [R] = by_sorted;
        for c in &self.cells {
            let (head, tail) = rest.split_at_mut((c.end - c.start) as usize);
            slices.push(head);
            rest = tail;
        }
        slices
    }

    /// Values per sorted point put back in input order; non-finite points get `R::default()`.
    pub fn to_input_order<R: Default + Clone>(&self, by_sorted: Vec<R>) -> Vec<R> {
        let mut result = vec![R::default(); self.len];
        for (r, &i) in by_sorted.into_iter().zip(&self.order) {
            result[i as usize] = r;
        }
        result
    }
}

/// The occupancy bitmap of `cells` in a box of `dims` cells, if the box is small enough.
fn occupancy(cells: &[Cell], dims: [u64; 3]) -> Option<Vec<u64>> {
    let n = dims[0].checked_mul(dims[1])?.checked_mul(dims[2])?;
    if n > MAX_BITMAP_CELLS {
        return None;
    }
    let mut bits = vec![0u64; n.div_ceil(64) as usize];
    for c in cells {
        let i = linear(c.coord.map(u64::from), dims);
        bits[(i >> 6) as usize] |= 1 << (i & 63);
    }
    Some(bits)
}

/// Index of cell `c` in a box of `dims` cells, x fastest.
#[inline]
fn linear(c: [u64; 3], dims: [u64; 3]) -> u64 {
    (c[2] * dims[1] + c[1]) * dims[0] + c[0]
}

/// The indices of `points` in Morton (Z-curve) order of their coordinates quantised to 21
/// bits over the bounding box: neighbours in space end up near each other, so per-point
/// kd-tree queries made in this order hit warm caches (about 2× faster on a shuffled cloud).
/// Ties (one quantised cell) are in input order.
pub fn morton_order(points: &[Point3<f32>]) -> Vec<u32> {
    let (lo, hi) = bounds_ignoring_nan(points);
    let top = (MAX_CELLS - 1) as f64;
    let scale = [0, 1, 2].map(|i| {
        let e = hi[i] - lo[i];
        if e > 0.0 && e.is_finite() {
            top / e
        } else {
            0.0
        }
    });
    let mut keyed: Vec<(u64, u32)> = points
        .par_iter()
        .enumerate()
        .map(|(i, p)| {
            let v = [p.x as f64, p.y as f64, p.z as f64];
            let c =
                [0, 1, 2].map(|a| (((v[a] - lo[a]) * scale[a]) as i64).clamp(0, top as i64) as u64);
            (morton(c), i as u32)
        })
        .collect();
    keyed.par_sort_unstable();
    keyed.into_iter().map(|k| k.1).collect()
}

/// Bounds of all coordinates but NaN (infinite ones included: [`morton_order`] then puts
/// every finite coordinate of that axis in one cell).
fn bounds_ignoring_nan(points: &[Point3<f32>]) -> ([f64; 3], [f64; 3]) {
    points
        .par_iter()
        .fold(
            || ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]),
            |(lo, hi), p| {
                let v = [p.x as f64, p.y as f64, p.z as f64];
                (
                    [0, 1, 2].map(|i| lo[i].min(v[i])),
                    [0, 1, 2].map(|i| hi[i].max(v[i])),
                )
            },
        )
        .reduce(
            || ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]),
            |a, b| {
                (
                    [0, 1, 2].map(|i| a.0[i].min(b.0[i])),
                    [0, 1, 2].map(|i| a.1[i].max(b.1[i])),
                )
            },
        )
}

/// Open-addressing map from a cell's Morton key to its index in the cell list.
struct CellTable {
    slots: Vec<(u64, u32)>,
    shift: u32,
}

impl CellTable {
    const EMPTY: u64 = u64::MAX;

    fn new(cells: &[Cell]) -> Self {
        let cap = (cells.len() * 2).next_power_of_two().max(16);
        let bits = cap.trailing_zeros();
        let mut slots = vec![(Self::EMPTY, 0u32); cap];
        let mask = cap - 1;
        for (i, c) in cells.iter().enumerate() {
            let mut s = Self::slot(c.key, 64 - bits);
            while slots[s].0 != Self::EMPTY {
                s = (s + 1) & mask;
            }
            slots[s] = (c.key, i as u32);
        }
        Self {
            slots,
            shift: 64 - bits,
        }
    }

    #[inline]
    fn slot(key: u64, shift: u32) -> usize {
        (key.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> shift) as usize
    }

    #[inline]
    fn get(&self, key: u64) -> Option<u32> {
        let mask = self.slots.len() - 1;
        let mut s = Self::slot(key, self.shift);
        loop {
            let (k, v) = self.slots[s];
            if k == key {
                return Some(v);
            }
            if k == Self::EMPTY {
                return None;
            }
            s = (s + 1) & mask;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The start of the occupied cell at `c` (outside the grid: none), through [`CellGrid::row`].
    fn start_at(g: &CellGrid, [x, y, z]: [i64; 3]) -> Option<u32> {
        let mut found = None;
        g.row(y, z, x, x, |c| found = Some(c.start));
        found
    }

    #[test]
    fn morton_order_is_a_permutation_along_the_z_curve() {
        let pts: Vec<Point3<f32>> = (0..64)
            .map(|i| Point3::new((i % 4) as f32, ((i / 4) % 4) as f32, (i / 16) as f32))
            .collect();
        let order = morton_order(&pts);
        let mut seen = order.clone();
        seen.sort();
        assert_eq!(seen, (0..64).collect::<Vec<u32>>());
        // The first eight are the 2×2×2 corner block, x fastest.
        let first: Vec<[f32; 3]> = order[..8]
            .iter()
            .map(|&i| {
                let p = pts[i as usize];
                [p.x, p.y, p.z]
            })
            .collect();
        assert_eq!(
            first[..4],
            [
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [1.0, 1.0, 0.0]
            ]
        );
        assert!(first.iter().all(|p| p.iter().all(|&c| c <= 1.0)));
    }

    #[test]
    fn cells_hold_their_points_in_input_order() {
        let pts: Vec<Point3<f32>> = (0..200)
            .map(|i| Point3::new((i % 7) as f32 * 0.3, (i % 5) as f32 * 0.7, (i % 3) as f32))
            .chain([Point3::new(f32::NAN, 0.0, 0.0)])
            .collect();
        let g = CellGrid::build(&pts, [0.0; 3], 0.5, [4, 6, 5]);
        assert_eq!(g.sorted_len(), 200);
        assert_eq!(g.non_finite.len(), 1);
        assert_eq!(g.non_finite[0].0, 200);
        for c in &g.cells {
            let ids = &g.order[c.start as usize..c.end as usize];
            assert!(ids.windows(2).all(|w| w[0] < w[1]));
            let found = start_at(&g, c.coord.map(i64::from)).expect("occupied");
            assert_eq!(found, c.start);
            for &i in ids {
                let p = pts[i as usize];
                let want = [p.x, p.y, p.z].map(|v| (f64::from(v) / 0.5) as u32);
                assert_eq!(c.coord, want, "point {i}");
            }
        }
        assert!(start_at(&g, [-1, 0, 0]).is_none());
        assert!(start_at(&g, [4, 0, 0]).is_none());
    }

    #[test]
    fn the_occupancy_bitmap_and_the_hash_table_agree_on_every_cell() {
        let pts: Vec<Point3<f32>> = (0..300)
            .map(|i| {
                Point3::new(
                    (i % 11) as f32 * 0.9,
                    (i % 7) as f32 * 1.3,
                    (i % 4) as f32 * 2.1,
                )
            })
            .collect();
        let dims = [20, 20, 20];
        let small = CellGrid::build(&pts, [0.0; 3], 0.5, dims);
        assert!(small.occupied.is_some());
        let mut without = CellGrid::build(&pts, [0.0; 3], 0.5, dims);
        without.occupied = None;
        let mut occupied = 0;
        for z in -1..=20i64 {
            for y in -1..=20i64 {
                for x in -1..=20i64 {
                    let a = start_at(&small, [x, y, z]);
                    assert_eq!(a, start_at(&without, [x, y, z]), "{x} {y} {z}");
                    occupied += usize::from(a.is_some());
                }
            }
        }
        assert_eq!(occupied, small.cells.len());
        // a box too large for a bitmap falls back to the hash table alone
        let far = CellGrid::build(&pts, [0.0; 3], 0.5, [1 << 20, 1 << 20, 4]);
        assert!(far.occupied.is_none());
        assert!(start_at(&far, [0, 0, 0]).is_some());
    }
}
