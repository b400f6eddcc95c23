//! Out-of-shape parts for the saddle synth (issue 11, item 5): a **bent** main pipe (a torus
//! section), a **local dent** in it, and an **oval branch**.
//!
//! These surfaces are not quadrics, so the closed forms of [`super::geometry`] do not apply.
//! Each surface is instead an implicit function `f` that is a scaled signed distance
//! (`|f|/L ≤ distance ≤ |f|` with the Lipschitz bound `L` of [`Warp::lipschitz`]; negative
//! inside), and every seam point, ray hit and trim test is solved numerically on the *actual*
//! surfaces:
//!
//! - **Main pipe.** In the local frame of its axis — the x axis, or with `main_bend_radius`
//!   `Rb` > 0 the arc of radius `Rb` in the x–y plane through the origin with its centre at
//!   `(0, Rb, 0)` (the pipe's ends curve towards +y; the table under it stays tangent along
//!   the whole underside) — a point has the axial arc length σ and the cross-section vector
//!   `q = (y_loc, z_loc)`. The surface is `|q| = ρ_e(ψ) − δ(σ, ψ)`: `ρ_e` the polar radius of
//!   the (possibly oval) cross-section ellipse, ψ the angle of `q` from +z towards +y, and δ
//!   the dent, `depth · cos²(π·s/(2w))` for `s < w` (0 beyond), where `s` is the distance from
//!   the dent centre in the (σ, R·ψ) surface coordinates and `w` the dent's radius
//!   (`dent_width` / 2). The dent centre is the undented seam point at branch angle
//!   `dent_phi_deg`, so the dent always reaches under the seam.
//! - **Branch.** `|radial| = ρ_b(β)`, `ρ_b` the polar radius of an ellipse with semi-axes
//!   `r(1 ± o_b/2)` (o_b = `branch_ovality`) whose major axis is at `branch_ovality_angle_deg`
//!   from u towards v (the branch cross-section frame of [`super::geometry::Joint`]).
//!
//! - **Bevel** (`bevel_angle_deg` θ > 0, slant width w): the branch end is chamfered. On the
//!   generator at angle φ the root R(φ) is where the generator of radius ρ_b(φ) − w·sin θ
//!   meets the main pipe (at axial t_R(φ)); the bevel face is the cone-like ruled surface
//!   `(ρ − ρ_b + w sin θ)·cos θ = (t − t_R(φ))·sin θ` from R up to the top edge at ρ = ρ_b,
//!   t = t_R + w cos θ. The branch solid is the cylinder cut by it (`max` of both functions).
//!   t_R is tabulated at 7,200 angles and interpolated linearly (error ~1e-6 mm for the
//!   default tee; the truth root points are solved exactly).
//!
//! **Method and tolerance.** A seam point is the top crossing of a branch generator (the line
//! at polar angle φ along the branch axis) with the main pipe: the generator is sphere-traced
//! downwards from the branch's free end (steps `f/L`, so no crossing is jumped), and the sign
//! change is then closed by bisection to an interval of 1e-12 mm. So each truth point lies
//! exactly on the branch surface (it is on a generator) and within 1e-9 mm of the main surface
//! (|f| ≤ 1e-9 is asserted by the tests). Rays are traced the same way against each shell,
//! crossing by crossing, so the first *valid* crossing (in the pipe's length, not in the bore,
//! above the seam on the branch) is the hit, as in the closed-form caster. Normals are the
//! normalised central-difference gradient of `f` (h = 1e-6 mm: error ≈ 1e-8 rad).

use nalgebra::{Point3, Vector3};

/// Smallest step of the tracer (mm): a crossing pair thinner than this may be missed.
const MIN_STEP: f64 = 1e-3;
/// Bisection closes a root to this interval (mm).
const ROOT_TOL: f64 = 1e-12;
/// Most tracer steps per call (a grazing ray creeps at `MIN_STEP`).
const MAX_STEPS: usize = 200_000;

/// A dent: a smooth radial depression of the main pipe.
#[derive(Debug, Clone, Copy)]
pub struct Dent {
    /// Depth at the centre (mm).
    pub depth: f64,
    /// Radius of its footprint (mm): half of `dent_width`.
    pub radius: f64,
    /// Centre: axial arc length (mm) and angle ψ (rad, from +z towards +y).
    pub sigma: f64,
    pub psi: f64,
    /// Nominal main radius R: converts ψ differences to arc length on the surface.
    pub r_nom: f64,
}

impl Dent {
    fn depth_at(&self, sigma: f64, psi: f64) -> f64 {
        let ds = sigma - self.sigma;
        let dp = (psi - self.psi + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        let s = (ds * ds + (self.r_nom * dp).powi(2)).sqrt();
        if s >= self.radius {
            return 0.0;
        }
        let c = (0.5 * std::f64::consts::PI * s / self.radius).cos();
        self.depth * c * c
    }
}

/// A bevelled branch end (module doc).
#[derive(Debug, Clone)]
pub struct Bevel {
    pub cos: f64,
    pub sin: f64,
    /// The root's depth inside the branch's outer surface, w·sin θ (mm).
    pub inset: f64,
    /// The face's axial rise from the root to the top edge, w·cos θ (mm).
    pub rise: f64,
    /// The branch frame's u and v (φ = 0 and 90°).
    pub u: Vector3<f64>,
    pub v: Vector3<f64>,
    /// t_R at φ = 2π·k/len, k = 0..len.
    pub t_root: Vec<f64>,
}

impl Bevel {
    /// t_R(φ), linear between the table's angles (cyclic).
    pub fn t_root_at(&self, phi: f64) -> f64 {
        let n = self.t_root.len();
        let x = phi.rem_euclid(std::f64::consts::TAU) / std::f64::consts::TAU * n as f64;
        let k = (x.floor() as usize).min(n - 1);
        let f = x - k as f64;
        self.t_root[k] * (1.0 - f) + self.t_root[(k + 1) % n] * f
    }
}

/// The non-quadric shape parameters of a saddle joint.
#[derive(Debug, Clone)]
pub struct Warp {
    /// Bend radius of the main axis (mm); `None` for a straight main pipe.
    pub bend: Option<f64>,
    pub dent: Option<Dent>,
    /// Main cross-section: semi-axes a (along m) and b (along k), m and k in the y–z plane.
    pub a: f64,
    pub b: f64,
    pub m: Vector3<f64>,
    pub k: Vector3<f64>,
    /// Branch cross-section semi-axes (along `bu`, `bv`, unit vectors in the u–v plane).
    pub ba: f64,
    pub bb: f64,
    pub bu: Vector3<f64>,
    pub bv: Vector3<f64>,
    pub bevel: Option<Bevel>,
    /// Lipschitz bound of both implicit functions (see the module doc).
    pub lipschitz: f64,
}

/// Polar radius of the ellipse with semi-axes `a` (along `e1`) and `b` (along `e2`) in the
/// direction `dir` (unit, in the ellipse's plane).
fn polar_radius(a: f64, b: f64, c1: f64, c2: f64) -> f64 {
    1.0 / ((c1 / a).powi(2) + (c2 / b).powi(2)).sqrt()
}

impl Warp {
    /// The main pipe's local coordinates of `p`: axial arc length σ, and q = (y_loc, z_loc).
    pub fn main_local(&self, p: &Point3<f64>) -> (f64, f64, f64) {
        match self.bend {
            None => (p.x, p.y, p.z),
            Some(rb) => {
                let (dx, dy) = (p.x, rb - p.y);
                let rho = dx.hypot(dy);
                (rb * dx.atan2(dy), rb - rho, p.z)
            }
        }
    }

    /// The main pipe's implicit function (negative inside; see the module doc).
    pub fn main_f(&self, p: &Point3<f64>) -> f64 {
        let (sigma, y, z) = self.main_local(p);
        let n = y.hypot(z);
        if n == 0.0 {
            return -self.b;
        }
        let (cy, cz) = (y / n, z / n);
        let (c1, c2) = (cy * self.m.y + cz * self.m.z, cy * self.k.y + cz * self.k.z);
        let mut f = n - polar_radius(self.a, self.b, c1, c2);
        if let Some(d) = &self.dent {
            f += d.depth_at(sigma, y.atan2(z));
        }
        f
    }

    /// The branch's implicit function, given the branch's axis point `c`, direction `d`.
    pub fn branch_f(&self, p: &Point3<f64>, c: &Point3<f64>, d: &Vector3<f64>) -> f64 {
        let w = p - c;
        let radial = w - d * w.dot(d);
        let n = radial.norm();
        if n == 0.0 {
            return -self.bb;
        }
        let (c1, c2) = (radial.dot(&self.bu) / n, radial.dot(&self.bv) / n);
        n - polar_radius(self.ba, self.bb, c1, c2)
    }

    /// The branch *solid's* implicit function: the cylinder of [`Self::branch_f`], cut by the
    /// bevel face if there is one.
    pub fn branch_solid_f(&self, p: &Point3<f64>, c: &Point3<f64>, d: &Vector3<f64>) -> f64 {
        let f = self.branch_f(p, c, d);
        let Some(b) = &self.bevel else {
            return f;
        };
        let w = p - c;
        let t = w.dot(d);
        let radial = w - d * t;
        let n = radial.norm();
        if n == 0.0 {
            return f;
        }
        let dir = radial / n;
        let phi = dir.dot(&b.v).atan2(dir.dot(&b.u));
        let g = (n - self.branch_rho(&dir) + b.inset) * b.cos - (t - b.t_root_at(phi)) * b.sin;
        f.max(g)
    }

    /// The branch's polar radius towards the unit cross-section direction `dir`.
    pub fn branch_rho(&self, dir: &Vector3<f64>) -> f64 {
        polar_radius(self.ba, self.bb, dir.dot(&self.bu), dir.dot(&self.bv))
    }
}

/// Unit outward normal: the normalised central-difference gradient of `f` at `p`.
pub fn gradient_normal(f: impl Fn(&Point3<f64>) -> f64, p: &Point3<f64>) -> Vector3<f64> {
    let h = 1e-6;
    let mut g = Vector3::zeros();
    for i in 0..3 {
        let mut e = Vector3::zeros();
        e[i] = h;
        g[i] = (f(&(p + e)) - f(&(p - e))) / (2.0 * h);
    }
    g.normalize()
}

/// Crossings of `f = 0` along `o + s·dir` for s in `[s0, s1]`, found one at a time, in order.
pub struct Tracer<'a, F: Fn(&Point3<f64>) -> f64> {
    f: &'a F,
    o: Point3<f64>,
    dir: Vector3<f64>,
    s: f64,
    fs: f64,
    s1: f64,
    lip: f64,
}

impl<'a, F: Fn(&Point3<f64>) -> f64> Tracer<'a, F> {
    pub fn new(f: &'a F, o: Point3<f64>, dir: Vector3<f64>, s0: f64, s1: f64, lip: f64) -> Self {
        let fs = f(&(o + dir * s0));
        Tracer {
            f,
            o,
            dir,
            s: s0,
            fs,
            s1,
            lip,
        }
    }

    /// The next crossing's ray parameter, or `None` past `s1`.
    pub fn next_root(&mut self) -> Option<f64> {
        let f = self.f;
        for _ in 0..MAX_STEPS {
            if self.s >= self.s1 {
                return None;
            }
            let step = (self.fs.abs() / self.lip).max(MIN_STEP);
            let s_next = (self.s + step).min(self.s1);
            let f_next = f(&(self.o + self.dir * s_next));
            if (f_next > 0.0) != (self.fs > 0.0) {
                let (mut lo, mut hi, f_lo) = (self.s, s_next, self.fs);
                while hi - lo > ROOT_TOL {
                    let mid = 0.5 * (lo + hi);
                    if mid <= lo || mid >= hi {
                        break;
                    }
                    let fm = f(&(self.o + self.dir * mid));
                    if (fm > 0.0) == (f_lo > 0.0) {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                // Resume just past the crossing, on its far side.
                self.s = hi;
                self.fs = f(&(self.o + self.dir * hi));
                if self.fs == 0.0 {
                    self.fs = -f_lo.signum() * f64::MIN_POSITIVE;
                }
                return Some(0.5 * (lo + hi));
            }
            self.s = s_next;
            self.fs = f_next;
        }
        None
    }
}

/// The ray parameter interval where `o + s·dir` (dir unit) is inside the sphere (centre,
/// radius), if it meets it.
pub fn sphere_span(
    o: &Point3<f64>,
    dir: &Vector3<f64>,
    centre: &Point3<f64>,
    radius: f64,
) -> Option<(f64, f64)> {
    let w = o - centre;
    let b = w.dot(dir);
    let c = w.norm_squared() - radius * radius;
    let disc = b * b - c;
    if disc < 0.0 {
        return None;
    }
    let q = disc.sqrt();
    Some(((-b - q).max(0.0), -b + q))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plain(bend: Option<f64>) -> Warp {
        Warp {
            bend,
            dent: None,
            a: 50.0,
            b: 50.0,
            m: Vector3::z(),
            k: Vector3::y(),
            ba: 20.0,
            bb: 20.0,
            bu: Vector3::x(),
            bv: Vector3::y(),
            bevel: None,
            lipschitz: 1.2,
        }
    }

    #[test]
    fn the_bent_main_is_a_torus_and_the_tracer_finds_its_crossings() {
        let w = plain(Some(400.0));
        // A point on the torus: axis point at θ, then R along the local z.
        let th: f64 = 0.3;
        let axis = Point3::new(400.0 * th.sin(), 400.0 - 400.0 * th.cos(), 0.0);
        assert!(w.main_f(&(axis + Vector3::z() * 50.0)).abs() < 1e-12);
        let (sigma, y, z) = w.main_local(&(axis + Vector3::z() * 50.0));
        assert!((sigma - 400.0 * th).abs() < 1e-9 && y.abs() < 1e-9 && (z - 50.0).abs() < 1e-12);
        // A vertical ray through the axis point: crossings at z = ±50.
        let f = |p: &Point3<f64>| w.main_f(p);
        let o = axis + Vector3::z() * 200.0;
        let mut t = Tracer::new(&f, o, -Vector3::z(), 0.0, 400.0, w.lipschitz);
        let r1 = t.next_root().unwrap();
        let r2 = t.next_root().unwrap();
        assert!(
            (r1 - 150.0).abs() < 1e-9 && (r2 - 250.0).abs() < 1e-9,
            "{r1} {r2}"
        );
        assert_eq!(t.next_root(), None);
    }

    #[test]
    fn a_dent_is_smooth_and_as_deep_as_asked() {
        let mut w = plain(None);
        w.dent = Some(Dent {
            depth: 2.0,
            radius: 10.0,
            sigma: 5.0,
            psi: 0.0,
            r_nom: 50.0,
        });
        // At the centre the surface is 2 mm in; at the rim and beyond, untouched.
        assert!((w.main_f(&Point3::new(5.0, 0.0, 48.0))).abs() < 1e-12);
        assert!((w.main_f(&Point3::new(15.0, 0.0, 50.0))).abs() < 1e-12);
        assert!((w.main_f(&Point3::new(-30.0, 0.0, 50.0))).abs() < 1e-12);
        let n = gradient_normal(|p| w.main_f(p), &Point3::new(5.0, 0.0, 48.0));
        assert!((n - Vector3::z()).norm() < 1e-6);
    }
}
