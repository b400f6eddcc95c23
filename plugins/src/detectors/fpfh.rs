//! Fast Point Feature Histograms (Rusu, Blodow, Beetz, "Fast Point Feature Histograms (FPFH)
//! for 3D registration", ICRA 2009), computed exactly as Open3D's
//! `pipelines.registration.compute_fpfh_feature` (Open3D 0.19/0.20, `Feature.cpp`), so that
//! features and thresholds carry over between the two. What that means, point by point:
//!
//! - **Neighbourhood.** Every point with squared distance d² < r² (strict, computed in f64),
//!   or with `max_nn`: the `max_nn` nearest points, the query included, and of those the ones
//!   with d² < r² (Open3D's `KDTreeSearchParamHybrid`). The query itself is excluded ("skip
//!   k = 0"); a duplicate point stays in.
//! - **Pair feature** of (p_s, n_s) = (p_i, n_i) and (p_t, n_t) = (p_j, n_j), d = p_t − p_s:
//!   a₁ = n_s·d/|d|, a₂ = n_t·d/|d|. If |a₁| < |a₂| the roles swap (source j, target i,
//!   d → −d) and f₂ = −a₂, else f₂ = a₁. With u = n_s, v = (d × u)/|d × u|, w = u × v:
//!   f₁ = v·n_t ∈ [−1, 1] and f₀ = atan2(w·n_t, u·n_t) ∈ [−π, π]. A coincident pair (|d| = 0)
//!   or d ∥ n_s gives f = (0, 0, 0) — which still counts, in the middle bins.
//! - **SPFH(p)**: 11 bins each: f₀ over [−π, π] (bin ⌊11 (f₀ + π) / 2π⌋), f₁ and f₂ over
//!   [−1, 1] (bin ⌊11 (f + 1) / 2⌋), clamped to 0..=10; each pair adds 100 / m to its three bins
//!   (m neighbours), so each 11-bin block sums to 100. Layout: f₀ in 0..11, f₁ in 11..22,
//!   f₂ in 22..33.
//! - **FPFH(p)** = SPFH(p) + N(Σ_k SPFH(p_k) / ω_k), ω_k = |p − p_k|² — the *squared*
//!   distance (as PCL's `weightPointSPFHSignature` too; the paper's ω_k is the distance), and
//!   N scales each 11-bin block of the weighted sum to 100 (Open3D; the paper's 1/k is
//!   absorbed by it). Neighbours at distance 0 are skipped here. So each block of an FPFH sums
//!   to 200. A point with no neighbour has FPFH = 0.
//!
//! Beyond Open3D: a point whose normal is not finite is treated as absent (it is no one's
//! neighbour and its histogram is 0) instead of spreading NaN.

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;
use seamflow_core::PointCloud;
use seamflow_core::spatial::KdIndex;

/// Values per histogram: 11 bins each of f₀, f₁, f₂.
pub const FPFH_LEN: usize = 33;
/// Bins per feature.
pub const FPFH_BINS: usize = 11;

/// One 33-value histogram.
pub type Histogram = [f64; FPFH_LEN];

/// The neighbourhood of [`fpfh`]: Open3D's `KDTreeSearchParamRadius(radius)`, or with
/// `max_nn` its `KDTreeSearchParamHybrid(radius, max_nn)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FpfhSearch {
    /// mm.
    pub radius: f64,
    /// At most this many points, the query included.
    pub max_nn: Option<usize>,
}

/// Why [`fpfh`] cannot run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FpfhError {
    #[error("FPFH needs normals: run PcaNormals (or another normal estimator) first")]
    NoNormals,
    #[error("the cloud has a non-finite coordinate (drop such points first)")]
    NonFinite,
    #[error("the FPFH radius must be a finite length > 0 mm, got {0}")]
    Radius(f64),
    #[error("`max_nn` must be at least 2 (the query and one neighbour), got {0}")]
    MaxNn(usize),
    #[error("{normals} normals for {points} points")]
    Length { points: usize, normals: usize },
}

/// FPFH of every point of `cloud` with its own normals and kd-tree (see the module doc).
pub fn fpfh(cloud: &PointCloud, search: &FpfhSearch) -> Result<Vec<Histogram>, FpfhError> {
    let normals = cloud.normals().ok_or(FpfhError::NoNormals)?;
    if cloud.check_finite().is_err() {
        return Err(FpfhError::NonFinite);
    }
    fpfh_with(cloud.points(), normals, &cloud.kdtree(), search)
}

/// As [`fpfh`], with `normals` other than the cloud's (e.g. re-oriented ones) and the kd-tree
/// of `points`.
pub fn fpfh_with(
    points: &[Point3<f32>],
    normals: &[Vector3<f32>],
    index: &KdIndex,
    search: &FpfhSearch,
) -> Result<Vec<Histogram>, FpfhError> {
    fpfh_counts(points, normals, index, search, false).map(|(h, _)| h)
}

/// As [`fpfh_with`], also returning each point's neighbour count (the query excluded), which
/// the detector's edge rule needs: one tree walk fewer.
///
/// `local_signs` makes the result independent of the normals' signs up to a mirror: in the
/// SPFH of p every neighbour's normal is first flipped to p's side (n_j · n_p ≥ 0), and in the
/// FPFH of p a neighbour k whose normal faces away from p's (n_k · n_p < 0) contributes its
/// SPFH mirrored (f₀ → −f₀, f₂ → −f₂: bins b → 10 − b of those two blocks, which is what
/// flipping every normal does). On a smooth surface that is Open3D's FPFH of a consistently
/// oriented cloud (up to the mirror, if p's own normal is the flipped one) without orienting
/// it; `false` is Open3D's FPFH of the normals as given.
pub fn fpfh_counts(
    points: &[Point3<f32>],
    normals: &[Vector3<f32>],
    index: &KdIndex,
    search: &FpfhSearch,
    local_signs: bool,
) -> Result<(Vec<Histogram>, Vec<u32>), FpfhError> {
    if !(search.radius.is_finite() && search.radius > 0.0) {
        return Err(FpfhError::Radius(search.radius));
    }
    if let Some(k) = search.max_nn
        && k < 2
    {
        return Err(FpfhError::MaxNn(k));
    }
    if normals.len() != points.len() {
        return Err(FpfhError::Length {
            points: points.len(),
            normals: normals.len(),
        });
    }
    if points.iter().any(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(FpfhError::NonFinite);
    }
    let hood = Hood {
        points,
        normals,
        index,
        search: *search,
        local: local_signs,
    };
    let spfh: Vec<Histogram> = (0..points.len())
        .into_par_iter()
        .map_init(Scratch::default, |sc, i| hood.spfh(i, sc))
        .collect();
    Ok((0..points.len())
        .into_par_iter()
        .map_init(Scratch::default, |sc, i| {
            let h = hood.fpfh(i, &spfh, sc);
            (h, sc.hood.len() as u32)
        })
        .unzip())
}

/// Open3D's pair feature (f₀, f₁, f₂, |d|) of source (p1, n1) and target (p2, n2).
pub fn pair_features(
    p1: &Vector3<f64>,
    n1: &Vector3<f64>,
    p2: &Vector3<f64>,
    n2: &Vector3<f64>,
) -> [f64; 4] {
    let mut d = p2 - p1;
    let len = d.norm();
    if len == 0.0 {
        return [0.0; 4];
    }
    let a1 = n1.dot(&d) / len;
    let a2 = n2.dot(&d) / len;
    let (u, t, f2) = if a1.abs() < a2.abs() {
        d = -d;
        (n2, n1, -a2)
    } else {
        (n1, n2, a1)
    };
    let v = d.cross(u);
    let vn = v.norm();
    if vn == 0.0 {
        return [0.0; 4];
    }
    let v = v / vn;
    let w = u.cross(&v);
    [w.dot(t).atan2(u.dot(t)), v.dot(t), f2, len]
}

/// The bin of f₀ ∈ [−π, π].
#[inline]
fn bin_angle(f: f64) -> usize {
    let b = (11.0 * (f + std::f64::consts::PI) / (2.0 * std::f64::consts::PI)).floor();
    b.clamp(0.0, 10.0) as usize
}

/// The bin of f₁ or f₂ ∈ [−1, 1].
#[inline]
fn bin_unit(f: f64) -> usize {
    let b = (11.0 * (f + 1.0) * 0.5).floor();
    b.clamp(0.0, 10.0) as usize
}

#[derive(Default)]
struct Scratch {
    knn: Vec<(u32, f32)>,
    /// (neighbour, d² in f64, position), the query excluded.
    hood: Vec<(u32, f64, Vector3<f64>)>,
}

struct Hood<'a> {
    points: &'a [Point3<f32>],
    normals: &'a [Vector3<f32>],
    index: &'a KdIndex,
    search: FpfhSearch,
    local: bool,
}

impl Hood<'_> {
    #[inline]
    fn p(&self, i: usize) -> Vector3<f64> {
        self.points[i].coords.cast::<f64>()
    }

    #[inline]
    fn ok(&self, i: usize) -> bool {
        self.normals[i].iter().all(|v| v.is_finite())
    }

    /// Fill `sc.hood` with Open3D's neighbourhood of `i` (query excluded).
    fn gather(&self, i: usize, sc: &mut Scratch) {
        sc.hood.clear();
        if !self.ok(i) {
            return;
        }
        let r2 = self.search.radius * self.search.radius;
        // kiddo compares f32 distances inclusively: widen a little, then decide in f64
        let wide = (self.search.radius * (1.0 + 1e-5)) as f32;
        let q = self.p(i);
        let keep = |j: u32, pj: Vector3<f64>, hood: &mut Vec<(u32, f64, Vector3<f64>)>| {
            let j_us = j as usize;
            if j_us == i || !self.ok(j_us) {
                return;
            }
            let d = pj - q;
            let d2 = d.x * d.x + d.y * d.y + d.z * d.z;
            if d2 < r2 {
                hood.push((j, d2, pj));
            }
        };
        match self.search.max_nn {
            None => {
                // positions from the tree's leaves (the same f32 values, contiguous)
                let hood = &mut sc.hood;
                self.index.visit_within(&self.points[i], wide, |j, p, _| {
                    let pj = Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
                    keep(j, pj, hood);
                });
            }
            Some(k) => {
                self.index.knn_within(&self.points[i], k, wide, &mut sc.knn);
                for &(j, _) in &sc.knn {
                    keep(j, self.p(j as usize), &mut sc.hood);
                }
            }
        }
    }

    fn spfh(&self, i: usize, sc: &mut Scratch) -> Histogram {
        let mut h = [0.0; FPFH_LEN];
        self.gather(i, sc);
        if sc.hood.is_empty() {
            return h;
        }
        let incr = 100.0 / sc.hood.len() as f64;
        let (p, n) = (self.p(i), self.normals[i].cast::<f64>());
        for &(j, _, pj) in &sc.hood {
            let mut nj = self.normals[j as usize].cast::<f64>();
            if self.local && nj.dot(&n) < 0.0 {
                nj = -nj;
            }
            let f = pair_features(&p, &n, &pj, &nj);
            h[bin_angle(f[0])] += incr;
            h[FPFH_BINS + bin_unit(f[1])] += incr;
            h[2 * FPFH_BINS + bin_unit(f[2])] += incr;
        }
        h
    }

    fn fpfh(&self, i: usize, spfh: &[Histogram], sc: &mut Scratch) -> Histogram {
        let mut h = [0.0; FPFH_LEN];
        self.gather(i, sc);
        if sc.hood.is_empty() {
            return h;
        }
        let ni = self.normals[i];
        let mut sum = [0.0f64; 3];
        for &(k, d2, _) in &sc.hood {
            if d2 == 0.0 {
                continue;
            }
            let s = &spfh[k as usize];
            let mirror = self.local && self.normals[k as usize].dot(&ni) < 0.0;
            for j in 0..FPFH_LEN {
                let v = s[if mirror { mirrored(j) } else { j }] / d2;
                sum[j / FPFH_BINS] += v;
                h[j] += v;
            }
        }
        for s in &mut sum {
            if *s != 0.0 {
                *s = 100.0 / *s;
            }
        }
        let own = &spfh[i];
        for j in 0..FPFH_LEN {
            h[j] = h[j] * sum[j / FPFH_BINS] + own[j];
        }
        h
    }
}

/// The bin that bin `j` becomes when every normal is flipped: f₀ → −f₀ and f₂ → −f₂ reverse
/// their blocks (the bins are symmetric about 0), f₁ is unchanged.
#[inline]
pub fn mirrored(j: usize) -> usize {
    match j / FPFH_BINS {
        1 => j,
        b => b * FPFH_BINS + (FPFH_BINS - 1 - j % FPFH_BINS),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_plane_puts_everything_in_the_middle_bins() {
        // flat, normals all +z: f = (0, 0, 0) for every pair, so bins 5, 16 and 27 hold 200 each
        let mut pts = Vec::new();
        for i in 0..20 {
            for j in 0..20 {
                pts.push(Point3::new(i as f32 * 0.5, j as f32 * 0.5, 0.0));
            }
        }
        let n = pts.len();
        let cloud = PointCloud::from_points(pts)
            .with_normals(vec![Vector3::z(); n])
            .unwrap();
        let f = fpfh(
            &cloud,
            &FpfhSearch {
                radius: 1.2,
                max_nn: None,
            },
        )
        .unwrap();
        for h in &f {
            for (b, &v) in h.iter().enumerate() {
                let want = if [5, 16, 27].contains(&b) { 200.0 } else { 0.0 };
                assert!((v - want).abs() < 1e-9, "bin {b}: {v}");
            }
        }
    }

    #[test]
    fn pair_features_of_a_right_angle() {
        // source at the origin facing +z, target 1 mm along +x facing +x (a 90° convex edge)
        let f = pair_features(
            &Vector3::zeros(),
            &Vector3::z(),
            &Vector3::x(),
            &Vector3::x(),
        );
        // a1 = 0, a2 = 1: roles swap, u = +x, d = −x, f2 = −1; v = d × u = 0 → all zero
        assert_eq!(f, [0.0; 4]);
        // target 1 mm along +y facing +x: no swap; u = z, d = y, v = y × z = x, w = z × x = y
        let f = pair_features(
            &Vector3::zeros(),
            &Vector3::z(),
            &Vector3::new(0.0, 1.0, 0.0),
            &Vector3::x(),
        );
        assert!((f[1] - 1.0).abs() < 1e-12, "{f:?}"); // v·n_t = x·x
        assert!(f[2].abs() < 1e-12);
        assert!((f[0] - 0.0f64.atan2(0.0)).abs() < 1e-12); // atan2(y·x, z·x)
        assert!((f[3] - 1.0).abs() < 1e-12);
    }

    #[test]
    fn local_signs_give_the_oriented_fpfh_up_to_a_mirror() {
        // a cylinder (ρ = 10) with exact outward normals: Open3D's FPFH of the oriented cloud;
        // then every third normal flipped: with `local_signs` each point gets that same FPFH,
        // mirrored where its own normal is the flipped one
        let (rho, h) = (10.0f64, 0.3);
        let mut pts = Vec::new();
        let mut nrm = Vec::new();
        for i in 0..209 {
            let a = std::f64::consts::TAU * i as f64 / 209.0;
            for k in 0..20 {
                pts.push(Point3::new(rho * a.cos(), rho * a.sin(), k as f64 * h).cast::<f32>());
                nrm.push(Vector3::new(a.cos(), a.sin(), 0.0).cast::<f32>());
            }
        }
        let cloud = PointCloud::from_points(pts.clone());
        let search = FpfhSearch {
            radius: 1.0,
            max_nn: None,
        };
        let idx = cloud.kdtree();
        let oriented = fpfh_with(&pts, &nrm, &idx, &search).unwrap();
        let flipped: Vec<Vector3<f32>> = nrm
            .iter()
            .enumerate()
            .map(|(i, n)| if i % 3 == 0 { -n } else { *n })
            .collect();
        let (local, counts) = fpfh_counts(&pts, &flipped, &idx, &search, true).unwrap();
        let (plain, _) = fpfh_counts(&pts, &flipped, &idx, &search, false).unwrap();
        let mut differs = 0;
        for i in 0..pts.len() {
            for j in 0..FPFH_LEN {
                let want = if i % 3 == 0 {
                    oriented[i][mirrored(j)]
                } else {
                    oriented[i][j]
                };
                assert!((local[i][j] - want).abs() < 1e-9, "point {i} bin {j}");
            }
            differs +=
                usize::from((0..FPFH_LEN).any(|j| (plain[i][j] - oriented[i][j]).abs() > 1.0));
            assert!(counts[i] >= 8);
        }
        // without it the flipped signs change almost every histogram
        assert!(differs > pts.len() * 9 / 10, "{differs}");
        // the mirror is an involution that keeps f₁'s block
        assert!((0..FPFH_LEN).all(|j| mirrored(mirrored(j)) == j));
        assert_eq!((mirrored(0), mirrored(16), mirrored(22)), (10, 16, 32));
    }

    #[test]
    fn bad_parameters_and_inputs_are_errors() {
        let cloud = PointCloud::from_points(vec![Point3::origin(), Point3::new(1.0, 0.0, 0.0)]);
        let s = FpfhSearch {
            radius: 1.0,
            max_nn: None,
        };
        assert_eq!(fpfh(&cloud, &s).unwrap_err(), FpfhError::NoNormals);
        let c = cloud.with_normals(vec![Vector3::z(); 2]).unwrap();
        let bad = |s: FpfhSearch| fpfh(&c, &s).unwrap_err();
        assert_eq!(
            bad(FpfhSearch {
                radius: f64::NAN,
                max_nn: None
            })
            .to_string(),
            FpfhError::Radius(f64::NAN).to_string()
        );
        assert_eq!(
            bad(FpfhSearch {
                radius: 1.0,
                max_nn: Some(1)
            }),
            FpfhError::MaxNn(1)
        );
        let nan = PointCloud::from_points(vec![Point3::new(f32::NAN, 0.0, 0.0), Point3::origin()])
            .with_normals(vec![Vector3::z(); 2])
            .unwrap();
        assert_eq!(fpfh(&nan, &s).unwrap_err(), FpfhError::NonFinite);
        // a NaN normal: that point is absent, the other has no neighbour left: all zero
        let c = cloud
            .with_normals(vec![Vector3::new(f32::NAN, 0.0, 1.0), Vector3::z()])
            .unwrap();
        let f = fpfh(
            &c,
            &FpfhSearch {
                radius: 2.0,
                max_nn: None,
            },
        )
        .unwrap();
        assert!(f.iter().all(|h| h.iter().all(|&v| v == 0.0)));
    }
}
