//! The joint in its part frame: the two outer surfaces, the exact seam, and a ray caster.
//!
//! Main pipe: the elliptic cylinder `F(p) = (p·m)²/a² + (p·k)²/b² − 1 = 0` around the x axis
//! (m, k span the y–z plane; a = b = R without ovality). Branch: the circular cylinder of radius
//! r around the line `c + t d`. A branch generator `c + r(cos φ u + sin φ v) + t d` meets the
//! main pipe where `F` vanishes, a quadratic in t (`F` is quadratic and the generator is a
//! line); the seam is the larger root (the crossing on the branch's side), for every φ.
//!
//! The scene is a union of closed solids: the main pipe (capped at its ends), the branch for
//! t ≥ t_seam(φ) + gap (capped at its free end), tack-weld ellipsoids, and optionally the
//! table. A ray's first hit on the union's boundary is the nearest valid hit over all of them.

use nalgebra::{Point3, Vector3};

use super::config::{SynthConfig, SynthError};
use super::warp::{Bevel, Dent, Tracer, Warp, gradient_normal, sphere_span};

/// Roots of `a t² + b t + c = 0` in ascending order (numerically stable form), if real.
/// A discriminant within rounding of zero counts as a double root (tangency).
pub(crate) fn quadratic_roots(a: f64, b: f64, c: f64) -> Option<(f64, f64)> {
    if a <= 0.0 || !a.is_finite() {
        return None;
    }
    let mut disc = b * b - 4.0 * a * c;
    if disc < 0.0 {
        if disc > -1e-12 * (b * b + (4.0 * a * c).abs()) {
            disc = 0.0;
        } else {
            return None;
        }
    }
    let q = -0.5 * (b + b.signum() * disc.sqrt());
    if q == 0.0 {
        let t = -b / (2.0 * a);
        return Some((t, t));
    }
    let (r1, r2) = (q / a, c / q);
    Some(if r1 <= r2 { (r1, r2) } else { (r2, r1) })
}

/// What a ray hit first.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Label {
    Main = 0,
    Branch = 1,
    Table = 2,
    Tack = 3,
    Outlier = 4,
}

/// A tack weld: an ellipsoid centred on the seam.
#[derive(Debug, Clone)]
pub(crate) struct Tack {
    pub centre: Point3<f64>,
    /// Unit axes: along the seam, along the normals' bisector, across.
    pub axes: [Vector3<f64>; 3],
    /// Semi-axes along `axes`.
    pub semi: [f64; 3],
    pub phi: f64,
}

impl Tack {
    /// Entry distance of the ray into the ellipsoid and the outward normal there.
    fn hit(&self, o: &Point3<f64>, dir: &Vector3<f64>) -> Option<(f64, Vector3<f64>)> {
        let w = o - self.centre;
        let reach = self.semi[0].max(self.semi[1]).max(self.semi[2]);
        // Bounding-sphere reject: the ray's closest approach to the centre.
        let along = w.dot(dir);
        if (w - dir * along).norm_squared() > reach * reach {
            return None;
        }
        let (mut qa, mut qb, mut qc) = (0.0, 0.0, -1.0);
        for i in 0..3 {
            let (wo, wd) = (
                w.dot(&self.axes[i]) / self.semi[i],
                dir.dot(&self.axes[i]) / self.semi[i],
            );
            qa += wd * wd;
            qb += 2.0 * wo * wd;
            qc += wo * wo;
        }
        let (s, _) = quadratic_roots(qa, qb, qc)?;
        if s <= EPS {
            return None;
        }
        let p = o + dir * s;
        Some((s, self.normal(&p)))
    }

    fn normal(&self, p: &Point3<f64>) -> Vector3<f64> {
        let w = p - self.centre;
        let mut g = Vector3::zeros();
        for i in 0..3 {
            g += self.axes[i] * (w.dot(&self.axes[i]) / (self.semi[i] * self.semi[i]));
        }
        g.normalize()
    }

    /// Whether `p` is inside (or on) the ellipsoid.
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        let w = p - self.centre;
        (0..3)
            .map(|i| (w.dot(&self.axes[i]) / self.semi[i]).powi(2))
            .sum::<f64>()
            <= 1.0
    }
}

/// Smallest ray parameter that counts as a hit (mm): avoids self-hits at the origin.
const EPS: f64 = 1e-9;

/// The joint's geometry in the part frame.
#[derive(Debug, Clone)]
pub struct Joint {
    /// Main-pipe semi-axes (a along `m`, b along `k`).
    pub a: f64,
    pub b: f64,
    pub m: Vector3<f64>,
    pub k: Vector3<f64>,
    /// Main pipe extent along x.
    pub x_lo: f64,
    pub x_hi: f64,
    pub r: f64,
    /// A point of the branch axis (foot of the axes' common perpendicular).
    pub c: Point3<f64>,
    /// Branch axis direction and the frame (u, v) of its cross-section: v = y, u = v × d.
    pub d: Vector3<f64>,
    pub u: Vector3<f64>,
    pub v: Vector3<f64>,
    /// The branch's free end: t = `len` along d from `c`.
    pub len: f64,
    pub gap: f64,
    /// Radius of the bore in the main pipe under the branch (r − wall).
    pub hole: f64,
    /// Table plane z (if any) and its square's centre and half-size.
    pub table: Option<(f64, [f64; 2], f64)>,
    pub(crate) tacks: Vec<Tack>,
    /// Precomputed `d·M·d` of the main-pipe quadratic form.
    dmd: f64,
    /// A bent or dented main pipe or an oval branch ([`super::warp`]): then every surface
    /// query is solved numerically on the actual surfaces; `None` keeps the closed forms.
    pub warp: Option<Warp>,
    /// Radius of a sphere about the origin holding both pipes (mm), for the ray tracer.
    bound: f64,
}

/// A seam point with the outward normals of the main (n1) and branch (n2) surfaces.
#[derive(Debug, Clone, Copy)]
pub struct SeamPoint {
    pub p: Point3<f64>,
    pub n_main: Vector3<f64>,
    pub n_branch: Vector3<f64>,
    pub phi: f64,
    /// Branch-axis parameter of the point.
    pub t: f64,
}

impl Joint {
    /// The joint of `cfg` (which must have passed [`SynthConfig::validate`]); the main pipe's
    /// x extent and the table are set from the seam, and pipe lengths are checked against it.
    pub fn new(cfg: &SynthConfig) -> Result<Self, SynthError> {
        let r_nom = cfg.main_radius;
        let (a, b) = (
            r_nom * (1.0 + 0.5 * cfg.ovality),
            r_nom * (1.0 - 0.5 * cfg.ovality),
        );
        let psi = cfg.ovality_angle_deg.to_radians();
        let m = Vector3::new(0.0, psi.sin(), psi.cos());
        let k = Vector3::new(0.0, psi.cos(), -psi.sin());
        let alpha = cfg.axis_angle_deg.to_radians();
        let d = Vector3::new(alpha.cos(), 0.0, alpha.sin());
        let v = Vector3::y();
        let u = v.cross(&d);
        let mut j = Joint {
            a,
            b,
            m,
            k,
            x_lo: f64::NEG_INFINITY,
            x_hi: f64::INFINITY,
            r: cfg.branch_radius,
            c: Point3::new(0.0, cfg.axis_offset, 0.0),
            d,
            u,
            v,
            len: cfg.branch_length,
            gap: cfg.gap,
            hole: cfg.branch_radius - cfg.branch_wall,
            table: None,
            tacks: Vec::new(),
            dmd: 0.0,
            warp: None,
            bound: f64::INFINITY,
        };
        j.dmd = j.form(&d, &d);
        j.warp = warp_of(cfg, &j)?;
        // Every generator must meet the main pipe: its projection on the y–z plane is the line
        // y = offset + r sin φ, which meets the ellipse iff |y| ≤ the ellipse's half-width.
        let half_width = j.half_width_y();
        let reach = cfg.axis_offset.abs() + cfg.branch_radius;
        if j.warp.is_none() && reach > half_width * (1.0 + 1e-12) {
            let field = if cfg.axis_offset == 0.0 {
                "branch_radius"
            } else {
                "axis_offset"
            };
            return Err(SynthError::config(
                field,
                format!(
                    "|axis_offset| + branch_radius = {reach} mm exceeds the oval main pipe's \
                     half-width {half_width:.4} mm"
                ),
            ));
        }
        // Pipe lengths against the seam's extent.
        let n = 3600;
        let (mut x_min, mut x_max, mut t_max) =
            (f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
        for i in 0..n {
            let s = j
                .seam(std::f64::consts::TAU * i as f64 / n as f64)
                .ok_or_else(|| {
                    SynthError::config("axis_offset", "a branch generator misses the main pipe")
                })?;
            let x = j.main_axial(&s.p);
            x_min = x_min.min(x);
            x_max = x_max.max(x);
            t_max = t_max.max(s.t);
        }
        let margin = 10.0;
        let extent = x_max - x_min;
        if cfg.main_length < extent + 2.0 * margin {
            return Err(SynthError::config(
                "main_length",
                format!(
                    "{} mm is too short: the seam spans {extent:.1} mm along the main axis; \
                     need ≥ {:.1} mm",
                    cfg.main_length,
                    extent + 2.0 * margin
                ),
            ));
        }
        let x_mid = 0.5 * (x_min + x_max);
        j.x_lo = x_mid - 0.5 * cfg.main_length;
        j.x_hi = x_mid + 0.5 * cfg.main_length;
        if let Some(rb) = j.warp.as_ref().and_then(|w| w.bend)
            && j.x_lo.abs().max(j.x_hi.abs()) > 0.5 * std::f64::consts::PI * rb
        {
            return Err(SynthError::config(
                "main_length",
                format!(
                    "{} mm is too long for main_bend_radius {rb} mm: the bend would pass 90° \
                     from the seam",
                    cfg.main_length
                ),
            ));
        }
        // Every point of either pipe lies within this of the origin (an arc is no longer than
        // its chord's bound: |axis point| ≤ |σ|).
        j.bound = (j.x_lo.abs().max(j.x_hi.abs()) + a.max(b))
            .max(j.c.coords.norm() + j.len + 2.0 * j.r)
            + 1.0;
        if cfg.branch_length < t_max + cfg.gap + margin {
            return Err(SynthError::config(
                "branch_length",
                format!(
                    "{} mm is too short: the seam reaches {t_max:.1} mm along the branch axis; \
                     need ≥ {:.1} mm",
                    cfg.branch_length,
                    t_max + cfg.gap + margin
                ),
            ));
        }
        if cfg.table {
            // The plane touching the ellipse's underside: z = −h(−z), h the support function.
            let z = -(a * a * m.z * m.z + b * b * k.z * k.z).sqrt();
            j.table = Some((z, [x_mid, 0.0], 0.5 * cfg.table_size));
        }
        Ok(j)
    }

    /// `pᵀ M q` of the main pipe's quadratic form.
    fn form(&self, p: &Vector3<f64>, q: &Vector3<f64>) -> f64 {
        p.dot(&self.m) * q.dot(&self.m) / (self.a * self.a)
            + p.dot(&self.k) * q.dot(&self.k) / (self.b * self.b)
    }

    /// The main pipe's implicit function (negative inside).
    pub fn main_f(&self, p: &Point3<f64>) -> f64 {
        match &self.warp {
            Some(w) => w.main_f(p),
            None => self.form(&p.coords, &p.coords) - 1.0,
        }
    }

    /// Position of `p` along the main axis (mm): x, or the arc length on a bent main.
    pub fn main_axial(&self, p: &Point3<f64>) -> f64 {
        match &self.warp {
            Some(w) => w.main_local(p).0,
            None => p.x,
        }
    }

    /// The branch cylinder's implicit function (negative inside; only with a warp).
    fn branch_f(&self, w: &Warp, p: &Point3<f64>) -> f64 {
        w.branch_f(p, &self.c, &self.d)
    }

    /// The branch solid's implicit function: the cylinder cut by the bevel, if any.
    fn branch_solid_f(&self, w: &Warp, p: &Point3<f64>) -> f64 {
        w.branch_solid_f(p, &self.c, &self.d)
    }

    /// Outward unit normal of the branch's surface at `p` (the bevel face where it is cut).
    pub fn branch_normal(&self, p: &Point3<f64>) -> Vector3<f64> {
        match &self.warp {
            Some(w) => gradient_normal(|q| self.branch_solid_f(w, q), p),
            None => self.branch_radial(p) / self.r,
        }
    }

    /// Outward unit normal of the main pipe's surface at `p` (∇F normalised).
    pub fn main_normal(&self, p: &Point3<f64>) -> Vector3<f64> {
        if let Some(w) = &self.warp {
            return gradient_normal(|q| w.main_f(q), p);
        }
        let g = self.m * (p.coords.dot(&self.m) / (self.a * self.a))
            + self.k * (p.coords.dot(&self.k) / (self.b * self.b));
        g.normalize()
    }

    /// Component of `p − c` orthogonal to the branch axis.
    pub fn branch_radial(&self, p: &Point3<f64>) -> Vector3<f64> {
        let w = p - self.c;
        w - self.d * w.dot(&self.d)
    }

    /// Branch-axis parameter of `p`.
    pub fn branch_t(&self, p: &Point3<f64>) -> f64 {
        (p - self.c).dot(&self.d)
    }

    /// The seam point at angle φ around the branch axis (φ = 0 towards u, π/2 towards +y).
    pub fn seam(&self, phi: f64) -> Option<SeamPoint> {
        let radial = self.u * phi.cos() + self.v * phi.sin();
        if let Some(w) = &self.warp {
            let inset = w.bevel.as_ref().map_or(0.0, |b| b.inset);
            let p0 = self.c + radial * (w.branch_rho(&radial) - inset);
            let t = self.generator_seam_t(w, &p0)?;
            let p = p0 + self.d * t;
            return Some(SeamPoint {
                p,
                n_main: self.main_normal(&p),
                n_branch: self.branch_normal(&p),
                phi,
                t,
            });
        }
        let p0 = self.c + radial * self.r;
        let (_, t) = quadratic_roots(
            self.dmd,
            2.0 * self.form(&p0.coords, &self.d),
            self.main_f(&p0),
        )?;
        let p = p0 + self.d * t;
        Some(SeamPoint {
            p,
            n_main: self.main_normal(&p),
            n_branch: radial,
            phi,
            t,
        })
    }

    /// The dense truth: `n` or more seam points spaced ≤ `spacing` along the curve, by
    /// arc-length reparametrisation of φ (each point solved exactly, not interpolated).
    pub fn truth(&self, spacing: f64, min_points: usize) -> Vec<SeamPoint> {
        let fine = 20_000usize;
        let tau = std::f64::consts::TAU;
        let pts: Vec<Point3<f64>> = (0..=fine)
            .map(|i| {
                self.seam(tau * i as f64 / fine as f64)
                    .map(|s| s.p)
                    .unwrap_or(self.c)
            })
            .collect();
        let mut cum = Vec::with_capacity(fine + 1);
        cum.push(0.0);
        for w in pts.windows(2) {
            let last = *cum.last().unwrap_or(&0.0);
            cum.push(last + (w[1] - w[0]).norm());
        }
        let total = cum[fine];
        let n = ((total / spacing).ceil() as usize).max(min_points);
        let mut out = Vec::with_capacity(n);
        let mut seg = 0;
        for i in 0..n {
            let s = total * i as f64 / n as f64;
            while seg + 1 < fine && cum[seg + 1] < s {
                seg += 1;
            }
            let span = cum[seg + 1] - cum[seg];
            let f = if span > 0.0 {
                (s - cum[seg]) / span
            } else {
                0.0
            };
            let phi = tau * (seg as f64 + f) / fine as f64;
            if let Some(sp) = self.seam(phi) {
                out.push(sp);
            }
        }
        // Where a generator is tangent to the main pipe (|offset| + r = its half-width, e.g.
        // r = R) the seam has a corner: keep the corner itself as a vertex, so no chord cuts it.
        for phi in self.corner_phis() {
            let at = out.partition_point(|s| s.phi < phi);
            let dup = [at.checked_sub(1), Some(at)]
                .into_iter()
                .flatten()
                .any(|i| out.get(i).is_some_and(|s| (s.phi - phi).abs() < 1e-12));
            if let (false, Some(sp)) = (dup, self.seam(phi)) {
                out.insert(at, sp);
            }
        }
        out
    }

    /// Half-width of the main pipe's cross-section along y (the support function at ±y).
    pub fn half_width_y(&self) -> f64 {
        (self.a * self.a * self.m.y * self.m.y + self.b * self.b * self.k.y * self.k.y).sqrt()
    }

    /// The groove's outer edges at the root point `root` (a [`Self::seam`] point of a bevelled
    /// branch): the bevel's top edge on the branch's outer surface, and the point of the main
    /// pipe under it along the main's normal at the root. `None` without a bevel.
    pub fn groove_edges(&self, root: &SeamPoint) -> Option<(Point3<f64>, Point3<f64>)> {
        let w = self.warp.as_ref()?;
        let b = w.bevel.as_ref()?;
        let radial = self.u * root.phi.cos() + self.v * root.phi.sin();
        let top = root.p + self.d * b.rise + radial * b.inset;
        let f = |q: &Point3<f64>| w.main_f(q);
        let reach = 2.0 * (b.rise + b.inset) + 1.0;
        let s = Tracer::new(&f, top, -root.n_main, 0.0, reach, w.lipschitz).next_root()?;
        Some((top, top - root.n_main * s))
    }

    /// The angles φ in [0, 2π) at which a branch generator only touches the main pipe: its
    /// y–z projection `y = offset + r sin φ` reaches the ellipse's half-width.
    fn corner_phis(&self) -> Vec<f64> {
        if self.warp.is_some() {
            // The warped shapes are checked to be solved all round instead (no tangency).
            return Vec::new();
        }
        let w = self.half_width_y();
        let e = self.c.y;
        [w, -w]
            .into_iter()
            .map(|y| (y - e) / self.r)
            .filter(|s| s.abs() >= 1.0 - 1e-9 && s.abs() <= 1.0 + 1e-9)
            .map(|s| s.clamp(-1.0, 1.0).asin().rem_euclid(std::f64::consts::TAU))
            .collect()
    }

    /// Whether a point of the main pipe's surface lies in the bore under the branch: inside
    /// radius `hole` of the branch axis, on the branch's side (the crossing where the main
    /// pipe's normal has a positive component along d — the upper root of a generator).
    fn in_hole(&self, p: &Point3<f64>) -> bool {
        if let Some(w) = &self.warp {
            return self.branch_f(w, p) < -(self.r - self.hole)
                && self.main_normal(p).dot(&self.d) > 0.0;
        }
        self.branch_radial(p).norm_squared() < self.hole * self.hole
            && self.form(&p.coords, &self.d) > 0.0
    }

    /// Whether a point of the branch cylinder is part of the branch (t_seam + gap ≤ t ≤ len).
    fn on_branch(&self, p: &Point3<f64>) -> bool {
        let t = self.branch_t(p);
        if t > self.len {
            return false;
        }
        if let Some(w) = &self.warp {
            let foot = p - self.d * t;
            return match self.generator_seam_t(w, &foot) {
                Some(t_seam) => t >= t_seam + self.gap,
                None => t >= 0.0,
            };
        }
        // Main-pipe crossings of the generator through p, as offsets s along d from p.
        match quadratic_roots(
            self.dmd,
            2.0 * self.form(&p.coords, &self.d),
            self.main_f(p),
        ) {
            Some((_, s_up)) => s_up + self.gap <= 0.0,
            None => t >= 0.0,
        }
    }

    /// Whether `p` is inside the solid part (main pipe or branch; tacks and table excluded).
    pub fn inside_pipes(&self, p: &Point3<f64>) -> bool {
        let x = self.main_axial(p);
        let in_main = x >= self.x_lo && x <= self.x_hi && self.main_f(p) < 0.0;
        let in_radius = match &self.warp {
            Some(w) => self.branch_solid_f(w, p) < 0.0,
            None => self.branch_radial(p).norm_squared() < self.r * self.r,
        };
        let in_branch = in_radius && {
            let t = self.branch_t(p);
            t <= self.len && self.main_f(p) > 0.0 && self.on_branch(p)
        };
        in_main || in_branch
    }

    /// The first surface hit by the ray `o + s·dir` (dir unit): distance, label, outward normal.
    /// `None` if the ray escapes, or first meets something that returns no data (a pipe's end
    /// cap, the inside of a shell through a gap, the table from below).
    pub fn raycast(
        &self,
        o: &Point3<f64>,
        dir: &Vector3<f64>,
    ) -> Option<(f64, Label, Vector3<f64>)> {
        // (distance, Some(label, normal)) or (distance, None) for a blocking, data-less hit.
        let mut best: (f64, Option<(Label, Vector3<f64>)>) = (f64::INFINITY, None);
        if let Some(w) = &self.warp {
            if let Some(span) = sphere_span(o, dir, &Point3::origin(), self.bound) {
                self.trace_pipes(w, o, dir, span, &mut best);
            }
            return self.finish_hit(o, dir, best);
        }
        let mut offer = |s: f64, what: Option<(Label, Vector3<f64>)>| {
            if s > EPS && s < best.0 {
                best = (s, what);
            }
        };
        // Main pipe shell.
        if let Some((s1, s2)) = quadratic_roots(
            self.form(dir, dir),
            2.0 * self.form(&o.coords, dir),
            self.main_f(o),
        ) {
            for s in [s1, s2] {
                if s <= EPS {
                    continue;
                }
                let p = o + dir * s;
                if p.x < self.x_lo || p.x > self.x_hi || self.in_hole(&p) {
                    continue;
                }
                offer(s, Some((Label::Main, self.main_normal(&p))));
                break;
            }
        }
        // Main pipe end caps (x = x_lo, x_hi inside the ellipse): opaque, no data.
        if dir.x != 0.0 {
            for x in [self.x_lo, self.x_hi] {
                let s = (x - o.x) / dir.x;
                if s > EPS && self.main_f(&(o + dir * s)) <= 0.0 {
                    offer(s, None);
                }
            }
        }
        // Branch shell.
        let w = o - self.c;
        let (wr, dr) = (w - self.d * w.dot(&self.d), dir - self.d * dir.dot(&self.d));
        if let Some((s1, s2)) = quadratic_roots(
            dr.norm_squared(),
            2.0 * wr.dot(&dr),
            wr.norm_squared() - self.r * self.r,
        ) {
            for s in [s1, s2] {
                if s <= EPS {
                    continue;
                }
                let p = o + dir * s;
                if !self.on_branch(&p) {
                    continue;
                }
                offer(s, Some((Label::Branch, self.branch_radial(&p) / self.r)));
                break;
            }
        }
        // Branch end cap (t = len, within radius r): opaque, no data.
        let dd = dir.dot(&self.d);
        if dd != 0.0 {
            let s = (self.len - w.dot(&self.d)) / dd;
            if s > EPS && self.branch_radial(&(o + dir * s)).norm_squared() <= self.r * self.r {
                offer(s, None);
            }
        }
        self.finish_hit(o, dir, best)
    }

    /// The table and the tacks offered against `best`, then the hit if it returns data.
    fn finish_hit(
        &self,
        o: &Point3<f64>,
        dir: &Vector3<f64>,
        mut best: (f64, Option<(Label, Vector3<f64>)>),
    ) -> Option<(f64, Label, Vector3<f64>)> {
        let mut offer = |s: f64, what: Option<(Label, Vector3<f64>)>| {
            if s > EPS && s < best.0 {
                best = (s, what);
            }
        };
        // Table.
        if let Some((z, centre, half)) = self.table
            && dir.z != 0.0
        {
            let s = (z - o.z) / dir.z;
            let p = o + dir * s;
            if (p.x - centre[0]).abs() <= half && (p.y - centre[1]).abs() <= half {
                offer(s, Some((Label::Table, Vector3::z())));
            }
        }
        for tack in &self.tacks {
            if let Some((s, n)) = tack.hit(o, dir) {
                offer(s, Some((Label::Tack, n)));
            }
        }
        let (s, what) = best;
        let (label, n) = what?;
        // A shell seen from inside (through a gap, into the bore) returns no data.
        (n.dot(dir) < 0.0).then_some((s, label, n))
    }
}

/// The warp of `cfg`'s out-of-shape fields, if any is set (the dent is centred on the undented
/// seam point at `dent_phi_deg`).
fn warp_of(cfg: &SynthConfig, j: &Joint) -> Result<Option<Warp>, SynthError> {
    let bent = cfg.main_bend_radius > 0.0;
    if !bent && cfg.dent_depth == 0.0 && cfg.branch_ovality == 0.0 && cfg.bevel_angle_deg == 0.0 {
        return Ok(None);
    }
    let chi = cfg.branch_ovality_angle_deg.to_radians();
    let (bu, bv) = (
        j.u * chi.cos() + j.v * chi.sin(),
        j.v * chi.cos() - j.u * chi.sin(),
    );
    let r = cfg.branch_radius;
    let rb = bent.then_some(cfg.main_bend_radius);
    // Lipschitz bound: the ellipses' polar-radius slopes (≈ ovality), the dent's slope
    // (π·depth/(2·radius)) scaled by the bend's metric, with a 25 % margin; at least 1.5 so
    // a step from deep inside an oval section cannot cross the wall.
    let dent_radius = 0.5 * cfg.dent_width;
    let bend_scale = rb.map_or(1.0, |rb| rb / (rb - j.a.max(j.b)));
    let slope = if cfg.dent_depth > 0.0 {
        0.5 * std::f64::consts::PI * cfg.dent_depth / dent_radius * bend_scale
    } else {
        0.0
    };
    let lipschitz = (1.25
        * (1.0 + cfg.ovality.powi(2) + cfg.branch_ovality.powi(2) + slope * slope).sqrt())
    .max(1.5);
    let mut w = Warp {
        bend: rb,
        dent: None,
        a: j.a,
        b: j.b,
        m: j.m,
        k: j.k,
        ba: r * (1.0 + 0.5 * cfg.branch_ovality),
        bb: r * (1.0 - 0.5 * cfg.branch_ovality),
        bu,
        bv,
        bevel: None,
        lipschitz,
    };
    if cfg.dent_depth > 0.0 {
        let mut undented = j.clone();
        undented.warp = Some(w.clone());
        let s = undented
            .seam(cfg.dent_phi_deg.to_radians())
            .ok_or_else(|| SynthError::config("dent_phi_deg", "no seam point there to dent"))?;
        let (sigma, y, z) = w.main_local(&s.p);
        w.dent = Some(Dent {
            depth: cfg.dent_depth,
            radius: dent_radius,
            sigma,
            psi: y.atan2(z),
            r_nom: cfg.main_radius,
        });
    }
    if cfg.bevel_angle_deg > 0.0 {
        w.bevel = Some(bevel_of(cfg, j, &w)?);
        // The face's slope: its t_R(φ) varies along the loop, which adds to the gradient.
        let b = w.bevel.as_ref().expect("just set");
        let n = b.t_root.len();
        let dphi = std::f64::consts::TAU / n as f64;
        let slope = (0..n)
            .map(|k| (b.t_root[(k + 1) % n] - b.t_root[k]).abs() / dphi)
            .fold(0.0, f64::max)
            / (w.ba.min(w.bb) - b.inset);
        let oval = w.ba / w.bb - 1.0;
        w.lipschitz = w
            .lipschitz
            .max(1.25 * (1.0 + (b.sin * slope).powi(2) + (b.cos * oval).powi(2)).sqrt());
    }
    Ok(Some(w))
}

/// The bevel of `cfg` on the joint whose (dented, bent) main pipe and branch are `w`: its
/// root heights t_R(φ) tabulated (module doc of [`super::warp`]).
fn bevel_of(cfg: &SynthConfig, j: &Joint, w: &Warp) -> Result<Bevel, SynthError> {
    let th = cfg.bevel_angle_deg.to_radians();
    let (sin, cos) = th.sin_cos();
    let inset = cfg.bevel_width * sin;
    let n = 7200;
    let t_root = (0..n)
        .map(|k| {
            let phi = std::f64::consts::TAU * k as f64 / n as f64;
            let radial = j.u * phi.cos() + j.v * phi.sin();
            let foot = j.c + radial * (w.branch_rho(&radial) - inset);
            j.generator_seam_t(w, &foot).ok_or_else(|| {
                SynthError::config(
                    "bevel_width",
                    format!(
                        "the bevel's root misses the main pipe at φ = {:.1}°",
                        phi.to_degrees()
                    ),
                )
            })
        })
        .collect::<Result<Vec<f64>, SynthError>>()?;
    Ok(Bevel {
        cos,
        sin,
        inset,
        rise: cfg.bevel_width * cos,
        u: j.u,
        v: j.v,
        t_root,
    })
}

impl Joint {
    /// Branch-axis parameter of the seam on the generator through `foot` (a point of the
    /// generator at t = 0): its top crossing with the main pipe, traced down from the free end.
    fn generator_seam_t(&self, w: &Warp, foot: &Point3<f64>) -> Option<f64> {
        let top = foot + self.d * self.len;
        let f = |p: &Point3<f64>| w.main_f(p);
        if f(&top) <= 0.0 {
            return None;
        }
        // Below the seam by more than any generator's chord through the main pipe.
        let reach = 2.0 * self.len + 10.0 * self.a.max(self.b) + self.c.coords.norm();
        let s = Tracer::new(&f, top, -self.d, 0.0, reach, w.lipschitz).next_root()?;
        Some(self.len - s)
    }

    /// Both pipes' shells and end caps along the ray, within `span`, offered to `best`.
    fn trace_pipes(
        &self,
        w: &Warp,
        o: &Point3<f64>,
        dir: &Vector3<f64>,
        (s0, s1): (f64, f64),
        best: &mut (f64, Option<(Label, Vector3<f64>)>),
    ) {
        let mut offer = |s: f64, what: Option<(Label, Vector3<f64>)>| {
            if s > EPS && s < best.0 {
                *best = (s, what);
            }
        };
        let fm = |p: &Point3<f64>| w.main_f(p);
        let mut tr = Tracer::new(&fm, *o, *dir, s0, s1, w.lipschitz);
        while let Some(s) = tr.next_root() {
            let p = o + dir * s;
            let x = w.main_local(&p).0;
            if x < self.x_lo || x > self.x_hi || self.in_hole(&p) {
                continue;
            }
            offer(s, Some((Label::Main, self.main_normal(&p))));
            break;
        }
        // End caps: the axis's normal planes at x_lo, x_hi, inside the pipe: no data.
        for x in [self.x_lo, self.x_hi] {
            let (point, normal) = match w.bend {
                None => (Point3::new(x, 0.0, 0.0), Vector3::x()),
                Some(rb) => {
                    let th = x / rb;
                    (
                        Point3::new(rb * th.sin(), rb * (1.0 - th.cos()), 0.0),
                        Vector3::new(th.cos(), th.sin(), 0.0),
                    )
                }
            };
            let dn = dir.dot(&normal);
            if dn != 0.0 {
                let s = (point - o).dot(&normal) / dn;
                let p = o + dir * s;
                if s > EPS && w.main_f(&p) <= 0.0 && (w.main_local(&p).0 - x).abs() < 1.0 {
                    offer(s, None);
                }
            }
        }
        let fb = |p: &Point3<f64>| self.branch_solid_f(w, p);
        let mut tr = Tracer::new(&fb, *o, *dir, s0, s1, w.lipschitz);
        while let Some(s) = tr.next_root() {
            let p = o + dir * s;
            if !self.on_branch(&p) {
                continue;
            }
            offer(s, Some((Label::Branch, self.branch_normal(&p))));
            break;
        }
        let dd = dir.dot(&self.d);
        if dd != 0.0 {
            let s = (self.len - (o - self.c).dot(&self.d)) / dd;
            if s > EPS && self.branch_solid_f(w, &(o + dir * s)) <= 0.0 {
                offer(s, None);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quadratic_roots_are_accurate_and_ordered() {
        let (a, b) = quadratic_roots(1.0, -3.0, 2.0).unwrap();
        assert_eq!((a, b), (1.0, 2.0));
        // Cancellation-prone: roots 1e-8 and 1e8.
        let (a, b) = quadratic_roots(1.0, -(1e8 + 1e-8), 1.0).unwrap();
        assert!((a - 1e-8).abs() < 1e-22 && (b - 1e8).abs() < 1e-6);
        assert_eq!(quadratic_roots(1.0, 0.0, 1.0), None);
        assert_eq!(quadratic_roots(1.0, -2.0, 1.0), Some((1.0, 1.0)));
        assert_eq!(quadratic_roots(0.0, 1.0, 1.0), None);
    }
}
