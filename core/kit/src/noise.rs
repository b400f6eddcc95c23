//! The scan's noise, measured on the cloud itself (issue 11, item 6).
//!
//! Real scanners deliver 0.05–1 mm of range noise; an inlier band or a flatness limit tuned
//! for one is wrong for another. [`surface_noise`] is the median RMS thickness √λ₀ of small
//! neighbourhoods: on a surface whose curvature is small over a neighbourhood, the smallest
//! covariance eigenvalue λ₀ is the noise's variance (a slight underestimate: the plane is
//! fitted to the same points). A median, so edges, corners and outliers move it little.

use nalgebra::Point3;

use crate::cloud::PointCloud;
use crate::geom::Pca;

/// Points in each neighbourhood of [`surface_noise`].
pub const NOISE_NEIGHBOURS: usize = 20;
/// Neighbourhoods sampled (evenly strided over the cloud).
pub const NOISE_SAMPLES: usize = 2000;

/// The median √λ₀ (in the cloud's unit) of the [`NOISE_NEIGHBOURS`]-point neighbourhoods of up
/// to [`NOISE_SAMPLES`] points spread over `cloud`; `None` with too few points.
pub fn surface_noise(cloud: &PointCloud) -> Option<f64> {
    let pts = cloud.points();
    if pts.len() <= NOISE_NEIGHBOURS {
        return None;
    }
    let tree = cloud.kdtree();
    let stride = pts.len().div_ceil(NOISE_SAMPLES).max(1);
    let mut nn = Vec::new();
    let mut sig: Vec<f64> = pts
        .iter()
        .step_by(stride)
        .filter_map(|p| {
            tree.knn(p, NOISE_NEIGHBOURS, &mut nn);
            let local: Vec<Point3<f64>> = nn
                .iter()
                .map(|&(i, _)| pts[i as usize].cast::<f64>())
                .collect();
            Pca::of_points(&local).map(|pca| pca.values[0].sqrt())
        })
        .collect();
    if sig.is_empty() {
        return None;
    }
    let mid = sig.len() / 2;
    let (_, m, _) = sig.select_nth_unstable_by(mid, f64::total_cmp);
    Some(*m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{Random, SplitMix64};

    fn plane(n: usize, sigma: f64, seed: u64) -> PointCloud {
        let mut rng = SplitMix64::new(seed);
        let side = (n as f64).sqrt() as usize;
        let pts = (0..side * side)
            .map(|i| {
                let (x, y) = ((i % side) as f64, (i / side) as f64);
                Point3::new(x as f32, y as f32, (sigma * rng.gaussian()) as f32)
            })
            .collect();
        PointCloud::from_points(pts)
    }

    #[test]
    fn the_noise_of_a_noisy_plane_is_near_its_sigma() {
        for sigma in [0.05, 0.3, 1.0] {
            let got = surface_noise(&plane(10_000, sigma, 7)).expect("enough points");
            // λ₀ of a fitted plane underestimates σ² (3 of 20 degrees of freedom, and the
            // smallest of three eigenvalues): 0.7–1.0 σ.
            assert!(
                got > 0.7 * sigma && got < 1.0 * sigma,
                "σ {sigma}: got {got}"
            );
        }
    }

    #[test]
    fn too_few_points_have_no_noise() {
        assert_eq!(surface_noise(&plane(16, 0.1, 1)), None);
        assert_eq!(surface_noise(&PointCloud::from_points(vec![])), None);
    }
}
