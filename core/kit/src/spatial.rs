//! Neighbour search: a thin layer over kiddo's immutable kd-tree.
//!
//! One tree per set of positions (see [`crate::cloud::PointCloud::kdtree`]); queries take
//! radii in the cloud's units and square them for kiddo, which compares squared distances.

use std::num::NonZeroUsize;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::Point3;

/// A kd-tree over a cloud's positions; items are point indices.
pub struct KdIndex {
    tree: Option<ImmutableKdTree<f32, 3>>,
    len: usize,
}

impl KdIndex {
    /// Build over `points`. Non-finite points must be removed first (they are not indexable).
    pub fn build(points: &[Point3<f32>]) -> Self {
        let coords: Vec<[f32; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
        let tree = if coords.is_empty() {
            None
        } else {
            ImmutableKdTree::new_from_slice(&coords).ok()
        };
        Self {
            tree,
            len: points.len(),
        }
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Indices of all points within `radius` of `q` (inclusive), unsorted, appended to `out`
    /// after clearing it.
    pub fn within(&self, q: &Point3<f32>, radius: f32, out: &mut Vec<u32>) {
        out.clear();
        if let Some(t) = &self.tree {
            t.query(&[q.x, q.y, q.z])
                .within::<SquaredEuclidean<f32>>(radius * radius)
                .unsorted()
                .visit(|r| out.push(r.item));
        }
    }

    /// Call `f(index, position, squared distance)` for every point within `radius` of `q`
    /// (inclusive), unsorted, allocating nothing. Positions come from the tree's own leaves,
    /// which are contiguous, so a hot loop (covariance, MLS) need not gather from the cloud.
    pub fn visit_within(
        &self,
        q: &Point3<f32>,
        radius: f32,
        mut f: impl FnMut(u32, [f32; 3], f32),
    ) {
        if let Some(t) = &self.tree {
            t.query(&[q.x, q.y, q.z])
                .within::<SquaredEuclidean<f32>>(radius * radius)
                .unsorted()
                .with_points()
                .visit(|r| f(r.item, r.point, r.distance));
        }
    }

    /// Number of points within `radius` of `q` (inclusive).
    pub fn count_within(&self, q: &Point3<f32>, radius: f32) -> usize {
        let mut n = 0;
        if let Some(t) = &self.tree {
            t.query(&[q.x, q.y, q.z])
                .within::<SquaredEuclidean<f32>>(radius * radius)
                .unsorted()
                .visit(|_| n += 1);
        }
        n
    }

    /// The `k` nearest points as (index, squared distance), nearest first.
    pub fn knn(&self, q: &Point3<f32>, k: usize, out: &mut Vec<(u32, f32)>) {
        out.clear();
        let (Some(t), Some(k)) = (&self.tree, NonZeroUsize::new(k)) else {
            return;
        };
        out.extend(
            t.query(&[q.x, q.y, q.z])
                .nearest_n::<SquaredEuclidean<f32>>(k)
                .execute()
                .into_iter()
                .map(|r| (r.item, r.distance)),
        );
    }

    /// At most `k` nearest points within `radius` (inclusive) as (index, squared distance),
    /// nearest first. Far cheaper than [`Self::knn`] for isolated points: the search stops at
    /// the radius instead of growing until it has found `k` points.
    pub fn knn_within(&self, q: &Point3<f32>, k: usize, radius: f32, out: &mut Vec<(u32, f32)>) {
        out.clear();
        let (Some(t), Some(k)) = (&self.tree, NonZeroUsize::new(k)) else {
            return;
        };
        out.extend(
            t.query(&[q.x, q.y, q.z])
                .nearest_n::<SquaredEuclidean<f32>>(k)
                .within(radius * radius)
                .execute()
                .into_iter()
                .map(|r| (r.item, r.distance)),
        );
    }

    /// The nearest point as (index, distance — not squared); `None` for an empty tree.
    pub fn nearest(&self, q: &Point3<f32>) -> Option<(u32, f32)> {
        let t = self.tree.as_ref()?;
        let r = t
            .query(&[q.x, q.y, q.z])
            .nearest_one::<SquaredEuclidean<f32>>()
            .execute();
        Some((r.item, r.distance.sqrt()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> Vec<Point3<f32>> {
        let mut v = Vec::new();
        for i in 0..10 {
            for j in 0..10 {
                v.push(Point3::new(i as f32, j as f32, 0.0));
            }
        }
        v
    }

    #[test]
    fn radius_query_matches_brute_force() {
        let pts = grid();
        let idx = KdIndex::build(&pts);
        let q = Point3::new(4.2, 5.1, 0.3);
        let mut got = Vec::new();
        idx.within(&q, 1.5, &mut got);
        got.sort();
        let want: Vec<u32> = (0..pts.len() as u32)
            .filter(|&i| (pts[i as usize] - q).norm() <= 1.5)
            .collect();
        assert_eq!(got, want);
        assert_eq!(idx.count_within(&q, 1.5), want.len());
        let mut visited = Vec::new();
        idx.visit_within(&q, 1.5, |i, p, d2| {
            let want_p = pts[i as usize];
            assert_eq!(p, [want_p.x, want_p.y, want_p.z]);
            assert!((d2 - (want_p - q).norm_squared()).abs() < 1e-5);
            visited.push(i);
        });
        visited.sort();
        assert_eq!(visited, want);
    }

    #[test]
    fn knn_is_sorted_and_nearest_is_exact() {
        let pts = grid();
        let idx = KdIndex::build(&pts);
        let mut out = Vec::new();
        idx.knn(&Point3::new(0.1, 0.0, 0.0), 3, &mut out);
        assert_eq!(out[0].0, 0);
        assert!(out.windows(2).all(|w| w[0].1 <= w[1].1));
        let (i, d) = idx.nearest(&Point3::new(9.0, 9.0, 2.0)).unwrap();
        assert_eq!(i, 99);
        assert!((d - 2.0).abs() < 1e-6);
    }

    #[test]
    fn knn_within_stops_at_the_radius() {
        let pts = grid();
        let idx = KdIndex::build(&pts);
        let mut out = Vec::new();
        // Around (0, 0): (0,0) at 0, (1,0) and (0,1) at 1, (1,1) at sqrt 2.
        idx.knn_within(&Point3::new(0.0, 0.0, 0.0), 10, 1.0, &mut out);
        assert_eq!(out.len(), 3);
        assert_eq!(out[0], (0, 0.0));
        assert!(out.iter().all(|&(_, d2)| d2 <= 1.0));
        idx.knn_within(&Point3::new(0.0, 0.0, 0.0), 2, 5.0, &mut out);
        assert_eq!(out.len(), 2);
        idx.knn_within(&Point3::new(50.0, 50.0, 0.0), 2, 5.0, &mut out);
        assert!(out.is_empty());
    }

    #[test]
    fn empty_index_answers_nothing() {
        let idx = KdIndex::build(&[]);
        let mut out = Vec::new();
        idx.within(&Point3::origin(), 1.0, &mut out);
        assert!(out.is_empty());
        assert!(idx.nearest(&Point3::origin()).is_none());
    }
}
