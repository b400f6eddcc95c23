//! Normal clustering of one neighbourhood (paper eq. 4): how many distinct surface
//! orientations meet around a point.
//!
//! Normals are unoriented (PCA), so two normals are "the same" when `|n_a · n_b|` is close to
//! 1: clustering happens on the sphere modulo sign. The method is leader clustering seeded
//! with the query point's own normal, followed by one reassignment pass (a single k-means
//! step with the leaders as centres):
//!
//! 1. The seed cluster's direction is the query's normal. Every neighbour normal, in turn,
//!    joins the cluster whose running mean direction is nearest (by `|cos|`) if that is within
//!    `tolerance`; otherwise it founds a new cluster. Means are updated sign-aligned.
//! 2. Every normal is reassigned to its nearest final mean; cluster sizes are counted.
//! 3. Clusters with fewer than `min_size` members are ignored (noise, blended normals at the
//!    corner itself, a stray outlier's normal).
//!
//! Seeding with the query's own normal makes the result on a smooth surface independent of the
//! neighbour order: the query sits at the centre of its neighbourhood, so its normal is the
//! centre of the neighbours' spread (±R_s/ρ on a cylinder of radius ρ), and one cluster holds
//! them all as long as that half-spread is below `tolerance`. On a seam the other surface's
//! normals lie a whole dihedral angle away and found their own cluster.

use nalgebra::Vector3;

/// Most clusters tracked per neighbourhood; further normals join the nearest one. Real
/// neighbourhoods have 1–3; a cap keeps the per-point cost bounded on pure noise.
pub const MAX_CLUSTERS: usize = 8;

/// Reusable scratch space for [`count_clusters`] (one per rayon task).
#[derive(Debug, Default, Clone)]
pub struct ClusterScratch {
    sums: Vec<Vector3<f32>>,
    dirs: Vec<Vector3<f32>>,
    sizes: Vec<u32>,
}

/// Number of clusters with at least `min_size` members among `normals` (unit, unoriented),
/// seeded with `seed` (the query point's normal). `cos_tol` = cos(tolerance).
pub fn count_clusters(
    normals: &[Vector3<f32>],
    seed: &Vector3<f32>,
    cos_tol: f32,
    min_size: u32,
    s: &mut ClusterScratch,
) -> u32 {
    s.sums.clear();
    s.dirs.clear();
    s.sizes.clear();
    s.sums.push(Vector3::zeros());
    s.dirs.push(*seed);
    for n in normals {
        let (best, dot) = nearest(&s.dirs, n);
        if dot.abs() >= cos_tol || s.dirs.len() >= MAX_CLUSTERS {
            let signed = if dot < 0.0 { -n } else { *n };
            s.sums[best] += signed;
            let len = s.sums[best].norm();
            if len > 1e-12 {
                s.dirs[best] = s.sums[best] / len;
            }
        } else {
            s.sums.push(*n);
            s.dirs.push(*n);
        }
    }
    s.sizes.resize(s.dirs.len(), 0);
    for n in normals {
        s.sizes[nearest(&s.dirs, n).0] += 1;
    }
    s.sizes.iter().filter(|&&c| c >= min_size.max(1)).count() as u32
}

/// Index of the direction nearest to `n` modulo sign, and the signed cosine to it.
#[inline]
fn nearest(dirs: &[Vector3<f32>], n: &Vector3<f32>) -> (usize, f32) {
    let mut best = (0, 0.0f32);
    for (i, d) in dirs.iter().enumerate() {
        let c = d.dot(n);
        if c.abs() > best.1.abs() || i == 0 {
            best = (i, c);
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit(x: f32, y: f32, z: f32) -> Vector3<f32> {
        Vector3::new(x, y, z).normalize()
    }

    /// Normals spread over ±`half` degrees around `axis` in the x–z plane.
    fn fan(center_deg: f32, half_deg: f32, n: usize) -> Vec<Vector3<f32>> {
        (0..n)
            .map(|i| {
                let a = (center_deg - half_deg + 2.0 * half_deg * i as f32 / (n - 1) as f32)
                    .to_radians();
                unit(a.sin(), 0.0, a.cos())
            })
            .collect()
    }

    #[test]
    fn one_smooth_surface_is_one_cluster_whatever_the_signs() {
        let mut normals = fan(0.0, 8.0, 30);
        for n in normals.iter_mut().step_by(3) {
            *n = -*n; // unoriented: flipped normals are the same orientation
        }
        let tol = 15f32.to_radians().cos();
        let mut s = ClusterScratch::default();
        assert_eq!(
            count_clusters(&normals, &unit(0.0, 0.0, 1.0), tol, 3, &mut s),
            1
        );
    }

    #[test]
    fn two_faces_at_a_dihedral_are_two_clusters_and_small_ones_are_ignored() {
        let tol = 15f32.to_radians().cos();
        let mut s = ClusterScratch::default();
        let mut normals = fan(0.0, 3.0, 20);
        normals.extend(fan(58.0, 3.0, 15));
        // seeded on either side, or with a blended normal between them
        for seed in [0.0f32, 58.0, 29.0] {
            let a = seed.to_radians();
            let got = count_clusters(&normals, &unit(a.sin(), 0.0, a.cos()), tol, 4, &mut s);
            assert_eq!(got, 2, "seed {seed}°");
        }
        // three blended normals half-way found a cluster below min_size: still 2
        normals.extend(fan(29.0, 1.0, 3));
        assert_eq!(
            count_clusters(&normals, &unit(0.0, 0.0, 1.0), tol, 4, &mut s),
            2
        );
        // a dihedral below the tolerance merges into one
        let shallow: Vec<_> = fan(0.0, 1.0, 10)
            .into_iter()
            .chain(fan(10.0, 1.0, 10))
            .collect();
        assert_eq!(
            count_clusters(&shallow, &unit(0.0, 0.0, 1.0), tol, 4, &mut s),
            1
        );
    }
}
