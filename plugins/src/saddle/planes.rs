//! The planes of a scene, largest first: sequential RANSAC ([`ransac::sequential`] over
//! [`ransac_plane`]) on what earlier planes left, each plane keeping only the inliers whose
//! own normal agrees with it — so that a flat-looking strip along a tube's side, or the
//! rounded edge between two plates, is not taken for part of a plane. Shared by
//! `PipeOnPlateFit` (plate, table, fixtures) and `PlatePairFit` (the plates of a fillet,
//! corner or lap joint).

use nalgebra::{Point3, Vector3};
use seamflow_core::PointCloud;

use crate::filters::ransac_plane::{RansacParams, ransac_plane};
use crate::ransac::{self, Round};

/// A plane found by [`find_planes`]: n·p + offset = 0 and its (normal-consistent) inliers.
#[derive(Debug, Clone)]
pub struct PlaneCandidate {
    pub normal: Vector3<f64>,
    pub offset: f64,
    pub rmse: f64,
    /// Indices into the input cloud.
    pub inliers: Vec<u32>,
}

impl PlaneCandidate {
    /// Signed distance of `p` (mm).
    pub fn distance(&self, p: &Point3<f64>) -> f64 {
        self.normal.dot(&p.coords) + self.offset
    }
}

/// How [`find_planes`] looks.
#[derive(Debug, Clone, PartialEq)]
pub struct PlaneSearch {
    /// RANSAC inlier band (mm).
    pub distance: f64,
    /// Largest angle between a point's normal and the plane's (deg).
    pub normal_tolerance_deg: f64,
    /// Most planes.
    pub max_planes: usize,
    /// Fewest inliers a plane must keep.
    pub min_inliers: usize,
    pub seed: u64,
    /// RANSAC draws that may fall short of `min_inliers` (their band is set aside and the
    /// search goes on) before the search stops; 0 = stop at the first.
    pub misses: usize,
    /// An accepted plane also takes the points within `absorb` × `distance` whose normals
    /// agree (a plate's bowed margin, which would come back as a second, parallel plane);
    /// 1 = its band only.
    pub absorb: f64,
}

/// The planes (largest first) and the finite points none of them took.
pub fn find_planes(
    cloud: &PointCloud,
    normals: &[Vector3<f32>],
    opts: &PlaneSearch,
) -> (Vec<PlaneCandidate>, Vec<u32>) {
    let pts = cloud.points();
    let cos_tol = opts.normal_tolerance_deg.to_radians().cos();
    let need = opts.min_inliers.max(3);
    let remaining: Vec<u32> = (0..cloud.len() as u32)
        .filter(|&i| {
            pts[i as usize].iter().all(|c| c.is_finite())
                && normals[i as usize].iter().all(|c| c.is_finite())
        })
        .collect();
    let round = |left: &[u32], k: usize| {
        let params = RansacParams {
            distance: opts.distance,
            max_iterations: 1000,
            probability: 0.999,
            seed: opts.seed.wrapping_add(k as u64),
            hint: None,
        };
        let Ok(fit) = ransac_plane(&cloud.select(left), &params) else {
            return Round::Stop;
        };
        let band: Vec<u32> = fit.inliers.iter().map(|&j| left[j as usize]).collect();
        let normal = fit.normal.into_inner();
        let agrees = |i: u32| {
            let nv = normals[i as usize].cast::<f64>();
            nv.dot(&normal).abs() >= cos_tol * nv.norm()
        };
        let agree: Vec<u32> = band.iter().copied().filter(|&i| agrees(i)).collect();
        if agree.len() < need {
            return Round::Miss { set_aside: band };
        }
        let mut taken = agree.clone();
        if opts.absorb > 1.0 {
            let wide = opts.absorb * opts.distance;
            taken.extend(left.iter().copied().filter(|&i| {
                let d = normal.dot(&pts[i as usize].cast::<f64>().coords) + fit.offset;
                d.abs() <= wide && agrees(i)
            }));
        }
        Round::Found {
            model: PlaneCandidate {
                normal,
                offset: fit.offset,
                rmse: fit.rmse,
                inliers: agree,
            },
            taken,
        }
    };
    ransac::sequential(remaining, opts.max_planes, need, opts.misses, round)
}
