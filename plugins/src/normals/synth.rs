//! Synthetic surfaces with analytic normals, for tests (seeded, deterministic).

use nalgebra::{Point3, Vector3};
use seamflow_core::PointCloud;
use seamflow_core::rng::{Random, SplitMix64};

/// A sampled surface: points and their analytic outward unit normals.
pub struct Sampled {
    pub points: Vec<Point3<f32>>,
    pub normals: Vec<Vector3<f64>>,
}

/// Cylinder of radius `r` around the x axis, x in [0, length), angles in [θ0, θ1),
/// sampled on a grid of about `step` mm (arc length) with isotropic Gaussian noise `sigma`.
pub fn cylinder(
    r: f64,
    length: f64,
    theta: (f64, f64),
    step: f64,
    sigma: f64,
    seed: u64,
) -> Sampled {
    let mut rng = SplitMix64::new(seed);
    let na = ((theta.1 - theta.0) * r / step).round().max(1.0) as usize;
    let nx = (length / step).round().max(1.0) as usize;
    let mut s = Sampled {
        points: Vec::with_capacity(na * nx),
        normals: Vec::with_capacity(na * nx),
    };
    for ix in 0..nx {
        for ia in 0..na {
            let t = theta.0 + (theta.1 - theta.0) * ia as f64 / na as f64;
            let n = Vector3::new(0.0, t.cos(), t.sin());
            let p = Point3::new(ix as f64 * step, 0.0, 0.0) + n * r + rng.gaussian3(sigma);
            s.points.push(p.cast::<f32>());
            s.normals.push(n);
        }
    }
    s
}

/// Sphere of radius `r` centred at `c`, about one point per `step`² (Fibonacci lattice).
pub fn sphere(c: Point3<f64>, r: f64, step: f64, sigma: f64, seed: u64) -> Sampled {
    let mut rng = SplitMix64::new(seed);
    let n = (4.0 * std::f64::consts::PI * r * r / (step * step)).round() as usize;
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let mut s = Sampled {
        points: Vec::with_capacity(n),
        normals: Vec::with_capacity(n),
    };
    for i in 0..n {
        let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
        let rho = (1.0 - z * z).sqrt();
        let a = golden * i as f64;
        let nrm = Vector3::new(rho * a.cos(), rho * a.sin(), z);
        s.points
            .push((c + nrm * r + rng.gaussian3(sigma)).cast::<f32>());
        s.normals.push(nrm);
    }
    s
}

/// The plane z = `z0`, a `size` × `size` grid of spacing `step`, noise `sigma` along z only.
pub fn plane(size: f64, step: f64, z0: f64, sigma: f64, seed: u64) -> Vec<Point3<f32>> {
    let mut rng = SplitMix64::new(seed);
    let m = (size / step).round() as usize;
    let mut v = Vec::with_capacity(m * m);
    for i in 0..m {
        for j in 0..m {
            v.push(
                Point3::new(
                    i as f64 * step,
                    j as f64 * step,
                    z0 + sigma * rng.gaussian(),
                )
                .cast(),
            );
        }
    }
    v
}

/// Mean angle in degrees between estimated and analytic normals, ignoring sign.
pub fn mean_angle_deg(est: &[Vector3<f32>], truth: &[Vector3<f64>]) -> f64 {
    let sum: f64 = est
        .iter()
        .zip(truth)
        .map(|(e, t)| {
            let e = e.cast::<f64>();
            e.cross(t).norm().atan2(e.dot(t).abs()).to_degrees()
        })
        .sum();
    sum / est.len() as f64
}

/// Points on the cylinder of radius `rho` around z, `h` apart along z and along the arc, with
/// exact (radial) normals and no noise: the detectors' closed-form curvature fixture.
pub fn grid_cylinder_z(rho: f64, len: f64, h: f64) -> PointCloud {
    let n_arc = (std::f64::consts::TAU * rho / h).round() as usize;
    let n_z = (len / h).round() as usize;
    let mut pts = Vec::new();
    let mut nrm = Vec::new();
    for i in 0..n_arc {
        let a = std::f64::consts::TAU * i as f64 / n_arc as f64;
        for k in 0..=n_z {
            pts.push(Point3::new(rho * a.cos(), rho * a.sin(), k as f64 * h).cast::<f32>());
            nrm.push(Vector3::new(a.cos(), a.sin(), 0.0).cast::<f32>());
        }
    }
    PointCloud::from_points(pts).with_normals(nrm).unwrap()
}
