//! Orienting unoriented (±) normals: toward a viewpoint, away from the centroid, or by
//! propagation over a minimum spanning tree of the neighbour graph (Hoppe et al. 1992).
//!
//! Each function flips normals in place and returns how many it flipped.

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;
use seamflow_core::spatial::KdIndex;

/// Flip every normal so that it faces `viewpoint`: `n · (v − p) ≥ 0`, exactly PCL's
/// `flipNormalTowardsViewpoint`. Right for single scans (the viewpoint is the sensor).
pub fn toward_viewpoint(
    points: &[Point3<f32>],
    normals: &mut [Vector3<f32>],
    viewpoint: &Point3<f64>,
) -> usize {
    normals
        .par_iter_mut()
        .zip(points.par_iter())
        .map(|(n, p)| {
            let to_view = viewpoint - p.cast::<f64>();
            usize::from(flip_if(n, n.cast::<f64>().dot(&to_view) < 0.0))
        })
        .sum()
}

/// Flip every normal to the side of `given` (the same points' normals from elsewhere, e.g.
/// the scanner's): `n · g ≥ 0`. A zero or non-finite `g` leaves `n` as it is.
pub fn like(normals: &mut [Vector3<f32>], given: &[Vector3<f32>]) -> usize {
    normals
        .par_iter_mut()
        .zip(given.par_iter())
        .map(|(n, g)| usize::from(flip_if(n, n.dot(g) < 0.0)))
        .sum()
}

/// Flip every normal so that it points away from the cloud's centroid: `n · (p − c) ≥ 0`.
///
/// Correct for convex closed parts (a sphere, a capped pipe seen whole). On non-convex parts it
/// is wrong wherever the surface faces the centroid — e.g. the inside of a saddle, or a branch
/// pipe's wall near the main pipe, where "away from the centroid" is "into the material".
pub fn outward(points: &[Point3<f32>], normals: &mut [Vector3<f32>]) -> usize {
    let c = centroid(points);
    normals
        .par_iter_mut()
        .zip(points.par_iter())
        .map(|(n, p)| {
            let out = p.cast::<f64>() - c;
            usize::from(flip_if(n, n.cast::<f64>().dot(&out) < 0.0))
        })
        .sum()
}

/// What [`minimum_spanning_tree`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MstReport {
    /// Normals flipped.
    pub flipped: usize,
    /// Connected components of the neighbour graph (one seed each).
    pub components: usize,
}

/// Consistent orientation by propagation along a minimum spanning tree (Hoppe, DeRose, Duchamp,
/// McDonald, Stuetzle, "Surface reconstruction from unorganized points", SIGGRAPH 1992, §3.3).
///
/// The graph joins every point to its `k` nearest neighbours (either direction); the edge
/// weight `1 − |n_i · n_j|` is small between nearly parallel normals, so the tree prefers to
/// travel along smooth surface and crosses creases last. The minimum spanning forest is built
/// with Kruskal's algorithm (edges sorted in parallel, union–find) — the same tree Prim's
/// algorithm grows, up to ties, at a fraction of the cost of a heap — and then walked
/// breadth-first from one root per component, each point flipped to agree with its parent
/// (`n_child · n_parent ≥ 0`).
///
/// That makes each component consistent up to one sign, chosen afterwards by the divergence
/// theorem: for outward normals of a closed surface `Σ (p_i − c) · n_i` (c = the component's
/// centroid) approximates 3 × the enclosed volume, positive whether or not the part is convex;
/// for open, curved scans (a half pipe, a tee seen from above) it is positive too. Only where
/// it is negligible (|Σ| < 2 % of `Σ |p_i − c|`: a flat patch) does Hoppe's own rule decide:
/// the normals face +z on average.
///
/// Memory: about `12 k` bytes per point for the edge list. Time: O(n k log(n k)), the k-NN
/// queries and the sort in parallel.
pub fn minimum_spanning_tree(
    points: &[Point3<f32>],
    normals: &mut [Vector3<f32>],
    index: &KdIndex,
    k: usize,
) -> MstReport {
    let n = points.len();
    let mut report = MstReport {
        flipped: 0,
        components: 0,
    };
    if n == 0 {
        return report;
    }
    let tree = spanning_forest(points, normals, index, k);

    // Walk each tree breadth-first from its first point, orienting children by parents.
    const UNSEEN: u32 = u32::MAX;
    let mut component = vec![UNSEEN; n];
    let mut flipped = vec![false; n];
    let mut queue: Vec<u32> = Vec::with_capacity(n);
    for root in 0..n {
        if component[root] != UNSEEN {
            continue;
        }
        let id = report.components as u32;
        report.components += 1;
        component[root] = id;
        queue.clear();
        queue.push(root as u32);
        let mut head = 0;
        while head < queue.len() {
            let i = queue[head] as usize;
            head += 1;
            for &j in tree.neighbours(i) {
                let j = j as usize;
                if component[j] != UNSEEN {
                    continue;
                }
                component[j] = id;
                if normals[j].dot(&normals[i]) < 0.0 {
                    normals[j] = -normals[j];
                    flipped[j] = true;
                }
                queue.push(j as u32);
            }
        }
    }

    // One sign per component.
    let m = report.components;
    let mut sum = vec![Vector3::<f64>::zeros(); m];
    let mut count = vec![0usize; m];
    for (p, &c) in points.iter().zip(&component) {
        sum[c as usize] += p.coords.cast::<f64>();
        count[c as usize] += 1;
    }
    let centre: Vec<Vector3<f64>> = sum.iter().zip(&count).map(|(s, &c)| s / c as f64).collect();
    let mut flux = vec![0.0f64; m];
    let mut scale = vec![0.0f64; m];
    let mut up = vec![0.0f64; m];
    for ((p, nrm), &c) in points.iter().zip(normals.iter()).zip(&component) {
        let c = c as usize;
        let d = p.coords.cast::<f64>() - centre[c];
        flux[c] += d.dot(&nrm.cast::<f64>());
        scale[c] += d.norm();
        up[c] += nrm.z as f64;
    }
    let flip_component: Vec<bool> = (0..m)
        .map(|c| {
            if flux[c].abs() >= 0.02 * scale[c] {
                flux[c] < 0.0
            } else {
                up[c] < 0.0
            }
        })
        .collect();
    for ((nrm, f), &c) in normals.iter_mut().zip(flipped.iter_mut()).zip(&component) {
        if flip_component[c as usize] {
            *nrm = -*nrm;
            *f = !*f;
        }
    }
    report.flipped = flipped.iter().filter(|&&f| f).count();
    report
}

/// The minimum spanning forest of the k-NN graph under `1 − |n_i · n_j|`, as adjacency lists.
fn spanning_forest(
    points: &[Point3<f32>],
    normals: &[Vector3<f32>],
    index: &KdIndex,
    k: usize,
) -> Adjacency {
    let n = points.len();
    let k = k.min(n.saturating_sub(1)).max(1);
    // Every point's k nearest others (u32::MAX where fewer exist), with the edge weights.
    // Rows are filled in Morton order of their points (warm caches); Kruskal ignores order.
    let order = seamflow_core::grid::morton_order(points);
    let mut edges = vec![(f32::INFINITY, u32::MAX, u32::MAX); n * k];
    edges
        .par_chunks_mut(k)
        .zip(order.par_iter())
        .for_each_init(Vec::new, |buf, (row, &i)| {
            let i = i as usize;
            // k + 1: the query point is its own nearest neighbour.
            index.knn(&points[i], k + 1, buf);
            let others = buf.iter().map(|&(j, _)| j).filter(|&j| j as usize != i);
            for (slot, j) in row.iter_mut().zip(others) {
                let w = 1.0 - normals[i].dot(&normals[j as usize]).abs();
                *slot = (w.max(0.0), i as u32, j);
            }
        });
    edges.retain(|e| e.1 != u32::MAX);
    edges.par_sort_unstable_by(|a, b| a.0.total_cmp(&b.0));

    let mut sets = UnionFind::new(n);
    let tree: Vec<(u32, u32)> = edges
        .iter()
        .filter(|&&(_, i, j)| sets.union(i, j))
        .map(|&(_, i, j)| (i, j))
        .collect();
    drop(edges);
    Adjacency::undirected(n, &tree)
}

/// Disjoint sets with union by size and path halving.
struct UnionFind {
    parent: Vec<u32>,
    size: Vec<u32>,
}

impl UnionFind {
    fn new(n: usize) -> Self {
        Self {
            parent: (0..n as u32).collect(),
            size: vec![1; n],
        }
    }

    fn find(&mut self, mut x: u32) -> u32 {
        while self.parent[x as usize] != x {
            let g = self.parent[self.parent[x as usize] as usize];
            self.parent[x as usize] = g;
            x = g;
        }
        x
    }

    /// Join the sets of a and b; false if they were already one.
    fn union(&mut self, a: u32, b: u32) -> bool {
        let (mut a, mut b) = (self.find(a), self.find(b));
        if a == b {
            return false;
        }
        if self.size[a as usize] < self.size[b as usize] {
            std::mem::swap(&mut a, &mut b);
        }
        self.parent[b as usize] = a;
        self.size[a as usize] += self.size[b as usize];
        true
    }
}

/// Compressed adjacency lists.
struct Adjacency {
    offsets: Vec<u32>,
    targets: Vec<u32>,
}

impl Adjacency {
    fn undirected(n: usize, edges: &[(u32, u32)]) -> Self {
        let mut offsets = vec![0u32; n + 1];
        for &(i, j) in edges {
            offsets[i as usize + 1] += 1;
            offsets[j as usize + 1] += 1;
        }
        for i in 0..n {
            offsets[i + 1] += offsets[i];
        }
        let mut fill: Vec<u32> = offsets[..n].to_vec();
        let mut targets = vec![0u32; offsets[n] as usize];
        for &(i, j) in edges {
            targets[fill[i as usize] as usize] = j;
            fill[i as usize] += 1;
            targets[fill[j as usize] as usize] = i;
            fill[j as usize] += 1;
        }
        Self { offsets, targets }
    }

    fn neighbours(&self, i: usize) -> &[u32] {
        &self.targets[self.offsets[i] as usize..self.offsets[i + 1] as usize]
    }
}

fn centroid(points: &[Point3<f32>]) -> Point3<f64> {
    let sum = points
        .par_iter()
        .map(|p| p.coords.cast::<f64>())
        .reduce(Vector3::zeros, |a, b| a + b);
    Point3::from(sum / points.len().max(1) as f64)
}

fn flip_if(n: &mut Vector3<f32>, flip: bool) -> bool {
    if flip {
        *n = -*n;
    }
    flip
}
