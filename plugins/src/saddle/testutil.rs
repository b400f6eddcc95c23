//! Synthetic saddle joints for this module's tests: two pipe surfaces (each outside the other)
//! sampled uniformly, Gaussian noise along the surface normal, uniform outliers, a random rigid
//! pose, PCA normals over 2 mm, and the exact seam (the main pipe may be elliptical).

use crate::saddle::PipeModel;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rayon::prelude::*;
use seamflow_core::PointCloud;
use seamflow_core::geom::{Covariance, Pca};
use seamflow_core::value::Cylinder;

use seamflow_core::rng::{Random, SplitMix64};

/// Part geometry. Part frame: main axis = x through the origin; the main cross-section is an
/// ellipse with semi-axes R(1 + ovality) along y and R(1 − ovality) along z; the branch axis
/// lies in a plane parallel to x–z, at `angle_deg` to x, through (0, offset, 0), pointing +z.
#[derive(Debug, Clone)]
pub struct Joint {
    pub big_r: f64,
    pub r: f64,
    pub angle_deg: f64,
    pub offset: f64,
    pub ovality: f64,
    pub main_half_len: f64,
    pub branch_len: f64,
    /// Visible arc of the main pipe around +z (360: all round).
    pub main_arc_deg: f64,
    /// Fit-up gap: no branch points within this distance of the main surface (mm).
    pub gap: f64,
    /// Per-view misregistration: each point is seen by one of five views (chosen among those
    /// facing it), each view shifted by N(0, misreg²) per axis and rotated by misreg/100 rad.
    pub misreg: f64,
    /// A strip of leftover table plane under the main pipe.
    pub table: bool,
}

impl Joint {
    pub fn tee(big_r: f64, r: f64) -> Self {
        Self {
            big_r,
            r,
            angle_deg: 90.0,
            offset: 0.0,
            ovality: 0.0,
            main_half_len: 2.0 * r + 25.0,
            branch_len: 40.0,
            main_arc_deg: 360.0,
            gap: 0.0,
            misreg: 0.0,
            table: false,
        }
    }

    fn dir(&self) -> Vector3<f64> {
        let a = self.angle_deg.to_radians();
        Vector3::new(a.cos(), 0.0, a.sin())
    }

    /// Branch basis (u, v): u = main axis made perpendicular to the branch axis.
    fn basis(&self) -> (Vector3<f64>, Vector3<f64>) {
        let d = self.dir();
        let u = (Vector3::x() - d * d.x).normalize();
        (u, d.cross(&u))
    }

    fn semi(&self) -> (f64, f64) {
        (
            self.big_r * (1.0 + self.ovality),
            self.big_r * (1.0 - self.ovality),
        )
    }

    fn inside_main(&self, p: &Point3<f64>) -> bool {
        let (a, b) = self.semi();
        (p.y / a).powi(2) + (p.z / b).powi(2) < 1.0
    }

    fn branch_origin(&self) -> Point3<f64> {
        Point3::new(0.0, self.offset, 0.0)
    }

    /// The seam point at angle φ around the branch axis (part frame), outer root.
    pub fn seam_point(&self, phi: f64) -> Option<Point3<f64>> {
        let (a, b) = self.semi();
        let d = self.dir();
        let (u, v) = self.basis();
        let q = self.branch_origin() + (u * phi.cos() + v * phi.sin()) * self.r;
        let qa = d.y * d.y / (a * a) + d.z * d.z / (b * b);
        let qb = 2.0 * (q.y * d.y / (a * a) + q.z * d.z / (b * b));
        let qc = q.y * q.y / (a * a) + q.z * q.z / (b * b) - 1.0;
        let disc = qb * qb - 4.0 * qa * qc;
        if disc < 0.0 {
            return None;
        }
        let t = (-qb + disc.sqrt()) / (2.0 * qa);
        Some(q + d * t)
    }
}

/// A synthetic scan in the world frame.
pub struct Scan {
    pub cloud: PointCloud,
    pub pose: Isometry3<f64>,
    /// The exact seam, dense (closed), world frame.
    pub truth: Vec<Point3<f64>>,
    /// The exact cylinders (world frame; the main one is the mean-radius circle if oval).
    pub exact: PipeModel,
}

pub fn random_pose(rng: &mut SplitMix64) -> Isometry3<f64> {
    let q = nalgebra::Quaternion::new(
        rng.gaussian(),
        rng.gaussian(),
        rng.gaussian(),
        rng.gaussian(),
    );
    let rot = UnitQuaternion::from_quaternion(q);
    let t = Translation3::new(
        rng.uniform() * 1000.0 - 500.0,
        rng.uniform() * 1000.0 - 500.0,
        rng.uniform() * 600.0 + 200.0,
    );
    Isometry3::from_parts(t, rot)
}

/// Sample `j` at `density` points/mm² with normal noise `sigma` (mm) and a share `outliers`
/// of uniform outliers in the bounding box, in a random pose from `seed`.
pub fn scan(j: &Joint, density: f64, sigma: f64, outliers: f64, seed: u64) -> Scan {
    let mut rng = SplitMix64::new(seed);
    let pose = random_pose(&mut rng);
    let mut pts: Vec<Point3<f64>> = Vec::new();
    let mut nrm: Vec<Vector3<f64>> = Vec::new();
    let (a, b) = j.semi();
    let d = j.dir();
    let (u, v) = j.basis();
    let c_b = j.branch_origin();
    // main pipe
    let arc = j.main_arc_deg.to_radians();
    let n_main = (density * 2.0 * j.main_half_len * j.big_r * arc) as usize;
    for _ in 0..n_main {
        let x = (rng.uniform() * 2.0 - 1.0) * j.main_half_len;
        let th = std::f64::consts::FRAC_PI_2 + (rng.uniform() - 0.5) * arc;
        let p = Point3::new(x, a * th.cos(), b * th.sin());
        let w = p - c_b;
        let t = w.dot(&d);
        if t > 0.0 && (w - d * t).norm() < j.r {
            continue; // under the branch
        }
        let n = Vector3::new(0.0, p.y / (a * a), p.z / (b * b)).normalize();
        pts.push(p + n * (sigma * rng.gaussian()));
        nrm.push(n);
    }
    // branch pipe
    let t_max = j.big_r * 1.05 / (j.angle_deg.to_radians().sin()) + j.r + j.branch_len;
    let n_br = (density * std::f64::consts::TAU * j.r * t_max) as usize;
    for _ in 0..n_br {
        let phi = rng.uniform() * std::f64::consts::TAU;
        let t = rng.uniform() * t_max;
        let radial = u * phi.cos() + v * phi.sin();
        let p = c_b + radial * j.r + d * t;
        if j.inside_main(&p) || p.z < 0.0 {
            continue;
        }
        if j.gap > 0.0 && ((p.y / a).powi(2) + (p.z / b).powi(2)).sqrt() * j.big_r < j.big_r + j.gap
        {
            continue;
        }
        if let Some(s) = j.seam_point(phi)
            && (p - s).dot(&d) > j.branch_len + j.r
        {
            continue;
        }
        pts.push(p + radial * (sigma * rng.gaussian()));
        nrm.push(radial);
    }
    if j.table {
        let z = -b - 3.0;
        let n_t = (0.3 * density * 2.0 * j.main_half_len * 3.0 * j.big_r) as usize;
        for _ in 0..n_t {
            let x = (rng.uniform() * 2.0 - 1.0) * j.main_half_len;
            let y = (rng.uniform() * 2.0 - 1.0) * 1.5 * j.big_r;
            pts.push(Point3::new(x, y, z + sigma * rng.gaussian()));
            nrm.push(Vector3::z());
        }
    }
    if j.misreg > 0.0 {
        let views: Vec<(Vector3<f64>, Isometry3<f64>)> = [
            Vector3::new(0.0, 0.0, 1.0),
            Vector3::new(0.7, 0.0, 0.7),
            Vector3::new(-0.7, 0.0, 0.7),
            Vector3::new(0.0, 0.7, 0.7),
            Vector3::new(0.0, -0.7, 0.7),
        ]
        .into_iter()
        .map(|v| {
            let t = Vector3::new(rng.gaussian(), rng.gaussian(), rng.gaussian()) * j.misreg;
            let w =
                Vector3::new(rng.gaussian(), rng.gaussian(), rng.gaussian()) * (j.misreg / 100.0);
            (v.normalize(), Isometry3::new(t, w))
        })
        .collect();
        for (p, n) in pts.iter_mut().zip(&nrm) {
            let facing: Vec<usize> = (0..views.len())
                .filter(|&k| views[k].0.dot(n).abs() > 0.2)
                .collect();
            if facing.is_empty() {
                continue;
            }
            *p = views[facing[rng.below(facing.len())]].1 * *p;
        }
    }
    // outliers in the bounding box
    let (lo, hi) = pts.iter().fold(
        (
            Point3::new(f64::MAX, f64::MAX, f64::MAX),
            Point3::new(f64::MIN, f64::MIN, f64::MIN),
        ),
        |(lo, hi), p| (lo.inf(p), hi.sup(p)),
    );
    let n_out = (outliers * pts.len() as f64) as usize;
    for _ in 0..n_out {
        pts.push(Point3::new(
            lo.x + rng.uniform() * (hi.x - lo.x),
            lo.y + rng.uniform() * (hi.y - lo.y),
            lo.z + rng.uniform() * (hi.z - lo.z),
        ));
    }
    let world: Vec<Point3<f32>> = pts.iter().map(|p| (pose * p).cast::<f32>()).collect();
    let cloud = with_pca_normals(PointCloud::from_points(world), 2.0);
    let truth = (0..4096)
        .filter_map(|k| j.seam_point(k as f64 / 4096.0 * std::f64::consts::TAU))
        .map(|p| pose * p)
        .collect();
    let cyl = |point: Point3<f64>, axis: Vector3<f64>, radius: f64| {
        Cylinder::exact(pose * point, pose.rotation * axis, radius)
    };
    let exact = PipeModel {
        main: cyl(Point3::origin(), Vector3::x(), j.big_r),
        branch: cyl(c_b, d, j.r),
    };
    Scan {
        cloud,
        pose,
        truth,
        exact,
    }
}

impl Scan {
    /// A tack-weld-like blob in the corner at seam angle `phi_deg` of a tee `j` (part frame):
    /// the surface under a half-ellipsoid (semi-axes `size`, 1.5 `size` along the seam,
    /// `size`) is replaced by `n` points on the ellipsoid's outer surface. Normals recomputed.
    pub fn with_bump(&self, j: &Joint, phi_deg: f64, size: f64, n: usize) -> PointCloud {
        let mut rng = SplitMix64::new(99);
        let phi = phi_deg.to_radians();
        let Some(c) = j.seam_point(phi) else {
            return self.cloud.clone();
        };
        let h = 1e-6;
        let t = match (j.seam_point(phi + h), j.seam_point(phi - h)) {
            (Some(a), Some(b)) => (a - b).normalize(),
            _ => return self.cloud.clone(),
        };
        let (u, v) = j.basis();
        let nb = u * phi.cos() + v * phi.sin();
        let e3 = t.cross(&nb);
        let inside = |q: &Point3<f64>| {
            let w = q - c;
            let (x, y, z) = (
                w.dot(&nb) / size,
                w.dot(&t) / (1.5 * size),
                w.dot(&e3) / size,
            );
            x * x + y * y + z * z < 1.0
        };
        let d = j.dir();
        let c_b = j.branch_origin();
        let outside_part = |q: &Point3<f64>| {
            let w = q - c_b;
            (w - d * w.dot(&d)).norm() > j.r && !j.inside_main(q)
        };
        let inv = self.pose.inverse();
        let mut pts: Vec<Point3<f32>> = self
            .cloud
            .points()
            .iter()
            .copied()
            .filter(|p| !inside(&(inv * p.cast::<f64>())))
            .collect();
        let mut added = 0;
        let mut tries = 0;
        while added < n && tries < 100 * n {
            tries += 1;
            let g = Vector3::new(rng.gaussian(), rng.gaussian(), rng.gaussian()).normalize();
            let p = c + nb * (g.x * size) + t * (g.y * 1.5 * size) + e3 * (g.z * size);
            if outside_part(&p) {
                pts.push((self.pose * p).cast::<f32>());
                added += 1;
            }
        }
        with_pca_normals(PointCloud::from_points(pts), 2.0)
    }
}

/// Unoriented PCA normals over a `radius` ball (zero where fewer than 5 neighbours).
pub fn with_pca_normals(cloud: PointCloud, radius: f32) -> PointCloud {
    let tree = cloud.kdtree();
    let pts = cloud.points();
    let normals: Vec<Vector3<f32>> = (0..pts.len())
        .into_par_iter()
        .map_init(Vec::new, |buf, i| {
            tree.within(&pts[i], radius, buf);
            if buf.len() < 5 {
                return Vector3::zeros();
            }
            let anchor = pts[i].cast::<f64>();
            let (c, m, _) =
                Covariance::of_points(buf.iter().map(|&k| pts[k as usize].cast::<f64>()), &anchor);
            Pca::from_covariance(c, &m)
                .normal()
                .into_inner()
                .cast::<f32>()
        })
        .collect();
    cloud.with_normals(normals).expect("one normal per point")
}

/// Distance from `p` to the closed polyline `poly`.
pub fn dist_to_loop(p: &Point3<f64>, poly: &[Point3<f64>]) -> f64 {
    (nearest_on_loop(p, poly) - p).norm()
}

/// The point of the closed polyline `poly` nearest to `p`.
pub fn nearest_on_loop(p: &Point3<f64>, poly: &[Point3<f64>]) -> Point3<f64> {
    let n = poly.len();
    let mut best = (f64::INFINITY, poly[0]);
    for k in 0..n {
        let (a, b) = (poly[k], poly[(k + 1) % n]);
        let ab = b - a;
        let t = ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
        let q = a + ab * t;
        let d = (q - p).norm_squared();
        if d < best.0 {
            best = (d, q);
        }
    }
    best.1
}

/// Angle between two axes (degrees, in [0, 90]).
pub fn axis_err_deg(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    super::geometry::axis_angle_deg(a, b)
}
