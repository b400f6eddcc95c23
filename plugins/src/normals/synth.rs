//! Synthetic surfaces with analytic normals, for tests (seeded, deterministic).

use nalgebra::{Point3, Vector3};

/// SplitMix64: a tiny seeded generator, enough for test noise.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Standard normal (Box–Muller).
    pub fn gauss(&mut self) -> f64 {
        let u = 1.0 - self.uniform();
        let v = self.uniform();
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }

    pub fn gauss3(&mut self, sigma: f64) -> Vector3<f64> {
        Vector3::new(self.gauss(), self.gauss(), self.gauss()) * sigma
    }
}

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
    let mut rng = Rng::new(seed);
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
            let p = Point3::new(ix as f64 * step, 0.0, 0.0) + n * r + rng.gauss3(sigma);
            s.points.push(p.cast::<f32>());
            s.normals.push(n);
        }
    }
    s
}

/// Sphere of radius `r` centred at `c`, about one point per `step`² (Fibonacci lattice).
pub fn sphere(c: Point3<f64>, r: f64, step: f64, sigma: f64, seed: u64) -> Sampled {
    let mut rng = Rng::new(seed);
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
            .push((c + nrm * r + rng.gauss3(sigma)).cast::<f32>());
        s.normals.push(nrm);
    }
    s
}

/// The plane z = `z0`, a `size` × `size` grid of spacing `step`, noise `sigma` along z only.
pub fn plane(size: f64, step: f64, z0: f64, sigma: f64, seed: u64) -> Vec<Point3<f32>> {
    let mut rng = Rng::new(seed);
    let m = (size / step).round() as usize;
    let mut v = Vec::with_capacity(m * m);
    for i in 0..m {
        for j in 0..m {
            v.push(Point3::new(i as f64 * step, j as f64 * step, z0 + sigma * rng.gauss()).cast());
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
