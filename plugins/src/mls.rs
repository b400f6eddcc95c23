//! `MlsSmooth`: moving-least-squares smoothing, as PCL's `MovingLeastSquares` with the
//! default `SIMPLE` projection and no upsampling.
//!
//! For each point p with neighbours N (within `radius`, p included) — PCL's
//! `MLSResult::computeMLSSurface` and `projectQueryPoint`:
//! 1. the local plane: centroid and covariance of N, unweighted; normal n = the eigenvector
//!    of the smallest eigenvalue; the origin o = p projected onto that plane;
//! 2. in the frame (u, v, n) at o, a weighted least-squares fit of the height field
//!    f(u, v) = c0 + c1 u + c2 v + c3 u² + c4 uv + c5 v² (order 2; order 1 keeps c0..c2) to
//!    the heights of N, neighbour x weighted by exp(−|x − o|² / h²), h² = `sqr_gauss_param`;
//! 3. p moves to o + c0 n (along the plane normal onto the polynomial) and its normal becomes
//!    n − c1 u − c2 v, normalised (the polynomial's normal at the origin).
//!
//! Where the fit is not possible (fewer neighbours than coefficients, or a singular system)
//! the point is projected onto the plane (PCL does the same); points with fewer than 3
//! neighbours are dropped (as PCL drops them). Both are counted.
//!
//! Differences from PCL: the fit is solved in coordinates scaled by 1/radius (better
//! conditioned, same polynomial); moments are taken relative to the query point, their terms
//! formed in f32 vector lanes and summed per block of 32 in f32, then in f64 (agreeing with an
//! all-f64 version to ~1e-9 mm here); the weight uses a vectorised exponential (relative error
//! < 3e-7); and PCL treats order 1 as "plane only" while here order 1 fits a weighted plane.
//!
//! Speed: neighbourhoods come from the one neighbour grid, as for `PcaNormals`
//! ([`RadiusGrid`]); on 1M points with ~710 neighbours each this takes about 10 CPU-seconds
//! (`examples/bench_normals.rs`); PCL takes 63.5 s wall.

use nalgebra::{Matrix6, Point3, Vector3, Vector6};
use seamflow_core::PointCloud;
use seamflow_core::stage::{Inputs, Outputs, PortSpec, Stage, StageContext, StageError};
use seamflow_core::stage_params;

use crate::normals::orient;
use seamflow_core::radius::{self, Candidates, Neighbours, RadiusGrid};

/// Settings of [`smooth`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MlsSettings {
    /// Neighbourhood radius (mm).
    pub radius: f64,
    /// Polynomial order 0 (plane projection), 1 or 2.
    pub order: usize,
    /// h² of the Gaussian weight exp(−d²/h²) (mm²).
    pub sqr_gauss: f64,
}

/// How the fit of one point went.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MlsFit {
    /// Projected onto the fitted polynomial.
    Polynomial,
    /// Projected onto the local PCA plane (order 0, too few neighbours or a singular fit).
    Plane,
    /// Fewer than 3 neighbours: no surface, the point is dropped.
    #[default]
    Dropped,
}

/// The MLS projection of one point.
#[derive(Debug, Clone, Copy, Default)]
pub struct MlsPoint {
    pub point: Point3<f32>,
    pub normal: Vector3<f32>,
    /// λ0 / (λ0 + λ1 + λ2) of the local plane fit (PCL's MLS "curvature").
    pub surface_variation: f32,
    pub fit: MlsFit,
}

/// Smooth every point of `points` (finite). Results are in input order; points with
/// `fit == Dropped` keep their input position.
///
/// Neighbourhoods come from a [`RadiusGrid`] (all points are queries with one radius).
pub fn smooth(points: &[Point3<f32>], s: &MlsSettings) -> Vec<MlsPoint> {
    let grid = RadiusGrid::new(points, s.radius as f32);
    grid.map(Neighbours::default, |nbrs, cands, q| {
        smooth_one(*q, cands, s, nbrs)
    })
}

fn smooth_one(
    q: Point3<f32>,
    cands: &Candidates,
    s: &MlsSettings,
    nbrs: &mut Neighbours,
) -> MlsPoint {
    // Pass 1: the local plane from the moments of the neighbours (relative to q).
    let r2 = (s.radius * s.radius) as f32;
    let rq = cands.relative(&q);
    let m = radius::moments(cands, rq, r2);
    if m.n < 3.0 {
        return MlsPoint {
            point: q,
            normal: Vector3::z(),
            surface_variation: 0.0,
            fit: MlsFit::Dropped,
        };
    }
    let plane = m.plane();
    let n = plane.normal;
    let sv = plane.variation as f32;
    // Origin: q projected onto the plane (coordinates relative to q).
    let o = n * plane.centroid.dot(&n);
    let q64 = q.coords.cast::<f64>();
    let plane = |fit| MlsPoint {
        point: Point3::from(q64 + o).cast(),
        normal: n.cast(),
        surface_variation: sv,
        fit,
    };
    let ncoeff = (s.order + 1) * (s.order + 2) / 2;
    if s.order == 0 || (m.n as usize) < ncoeff {
        return plane(MlsFit::Plane);
    }

    // Pass 2: weighted least squares for the height field in the Darboux frame at o, with
    // tangent coordinates scaled by 1/radius.
    radius::gather_within(cands, rq, r2, nbrs);
    let (ua, va) = tangent_frame(&n);
    let frame = Frame {
        o: o.cast(),
        n: n.cast(),
        u: (ua / s.radius).cast(),
        v: (va / s.radius).cast(),
        neg_inv_h2: (-1.0 / s.sqr_gauss) as f32,
    };
    let (mom, rhs) = poly_moments(nbrs, &frame);
    let Some(c) = solve_normal_equations(&normal_matrix(&mom), &rhs, ncoeff) else {
        return plane(MlsFit::Plane);
    };
    let inv_r = 1.0 / s.radius;
    let normal = (n - ua * (c[1] * inv_r) - va * (c[2] * inv_r)).normalize();
    if !(c[0].is_finite() && normal.iter().all(|x| x.is_finite())) {
        return plane(MlsFit::Plane);
    }
    MlsPoint {
        point: Point3::from(q64 + o + n * c[0]).cast(),
        normal: normal.cast(),
        surface_variation: sv,
        fit: MlsFit::Polynomial,
    }
}

/// The local frame of the fit, relative to the query point: origin, normal, and the tangent
/// axes pre-divided by the radius (so u, v ∈ [−1, 1] and the normal equations stay well
/// conditioned).
struct Frame {
    o: Vector3<f32>,
    n: Vector3<f32>,
    u: Vector3<f32>,
    v: Vector3<f32>,
    neg_inv_h2: f32,
}

/// Weighted moments of the fit: `mom[idx(a, b)]` = Σ w u^a v^b for a + b ≤ 4 and
/// `rhs` = Σ w f m for the monomials m = [1, u, v, u², uv, v²], f the height along n.
type PolyMoments = ([f64; 15], [f64; 6]);

/// Index of Σ w u^a v^b in [`PolyMoments`]: by total degree, then by the power of v.
const fn idx(a: usize, b: usize) -> usize {
    let d = a + b;
    d * (d + 1) / 2 + b
}

fn poly_moments(nb: &Neighbours, f: &Frame) -> PolyMoments {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512vl") {
            // SAFETY: the CPU supports AVX-512 F and VL (VL implies F), checked just above.
            return unsafe { poly_moments_avx512(nb, f) };
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2, checked just above.
            return unsafe { poly_moments_avx2(nb, f) };
        }
    }
    poly_moments_impl(nb, f)
}

/// The 21 accumulators need more than AVX2's 16 vector registers; AVX-512VL gives 32 (still
/// with 8-lane vectors, which measured faster than 16 lanes here).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,avx512f,avx512vl")]
fn poly_moments_avx512(nb: &Neighbours, f: &Frame) -> PolyMoments {
    poly_moments_impl(nb, f)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn poly_moments_avx2(nb: &Neighbours, f: &Frame) -> PolyMoments {
    poly_moments_impl(nb, f)
}

/// The products are formed in f32 lanes and summed per block of 256 neighbours, then in f64
/// (as [`radius::moments`]); u, v ≤ 1 after scaling, so the f32 terms carry ~1e-7 relative
/// error, far below the noise of any scan.
#[inline(always)]
fn poly_moments_impl(nb: &Neighbours, fr: &Frame) -> PolyMoments {
    const L: usize = radius::LANES;
    const BLOCK: usize = 256 / L;
    let mut mom = [0.0f64; 15];
    let mut rhs = [0.0f64; 6];
    let (xc, xt) = nb.x.as_chunks::<L>();
    let (yc, yt) = nb.y.as_chunks::<L>();
    let (zc, zt) = nb.z.as_chunks::<L>();
    let chunks = xc.len().min(yc.len()).min(zc.len());
    let mut b = 0;
    while b < chunks {
        let e = (b + BLOCK).min(chunks);
        let mut acc = [[0.0f32; L]; 21];
        for i in b..e {
            let (x8, y8, z8) = (&xc[i], &yc[i], &zc[i]);
            let mut t = [[0.0f32; L]; 21];
            for l in 0..L {
                let terms = poly_terms(x8[l], y8[l], z8[l], fr);
                for k in 0..21 {
                    t[k][l] = terms[k];
                }
            }
            for k in 0..21 {
                for l in 0..L {
                    acc[k][l] += t[k][l];
                }
            }
        }
        for k in 0..21 {
            let s: f64 = acc[k].iter().map(|&v| v as f64).sum();
            if k < 15 {
                mom[k] += s;
            } else {
                rhs[k - 15] += s;
            }
        }
        b = e;
    }
    for ((x, y), z) in xt.iter().zip(yt).zip(zt) {
        let terms = poly_terms(*x, *y, *z, fr);
        for k in 0..21 {
            if k < 15 {
                mom[k] += terms[k] as f64;
            } else {
                rhs[k - 15] += terms[k] as f64;
            }
        }
    }
    (mom, rhs)
}

/// The 15 moment terms w u^a v^b (order of [`idx`]) and the 6 right-hand-side terms w f m of
/// one neighbour at (x, y, z) relative to the query point.
#[inline(always)]
fn poly_terms(x: f32, y: f32, z: f32, fr: &Frame) -> [f32; 21] {
    let (dx, dy, dz) = (x - fr.o.x, y - fr.o.y, z - fr.o.z);
    let w = exp_neg(fr.neg_inv_h2 * (dx * dx + dy * dy + dz * dz));
    let u = dx * fr.u.x + dy * fr.u.y + dz * fr.u.z;
    let v = dx * fr.v.x + dy * fr.v.y + dz * fr.v.z;
    let f = dx * fr.n.x + dy * fr.n.y + dz * fr.n.z;
    let (wu, wv) = (w * u, w * v);
    let (wuu, wuv, wvv) = (wu * u, wu * v, wv * v);
    let (wuuu, wuuv, wuvv, wvvv) = (wuu * u, wuu * v, wuv * v, wvv * v);
    [
        w,
        wu,
        wv,
        wuu,
        wuv,
        wvv,
        wuuu,
        wuuv,
        wuvv,
        wvvv,
        wuuu * u,
        wuuu * v,
        wuuv * v,
        wuvv * v,
        wvvv * v,
        w * f,
        wu * f,
        wv * f,
        wuu * f,
        wuv * f,
        wvv * f,
    ]
}

/// e^x for x ≤ 0 in f32, branch-free so that it vectorises: x = k ln2 + r with |r| ≤ ln2/2,
/// e^r by its degree-6 Taylor polynomial (relative error < 2e-7), times 2^k built from the
/// exponent bits. Inputs below −87 count as −87 (a weight of 2e-38: nothing).
#[inline(always)]
fn exp_neg(x: f32) -> f32 {
    const LN2_HI: f32 = 0.693_145_75;
    const LN2_LO: f32 = 1.428_606_8e-6;
    let x = x.clamp(-87.0, 0.0);
    // k = x / ln2 rounded (x ≤ 0, so truncation of the positive −x/ln2 + ½ is a floor).
    let k = -(((-x * std::f32::consts::LOG2_E + 0.5) as i32) as f32);
    let r = x - k * LN2_HI - k * LN2_LO;
    let p = 1.0
        + r * (1.0
            + r * (0.5
                + r * (1.0 / 6.0 + r * (1.0 / 24.0 + r * (1.0 / 120.0 + r * (1.0 / 720.0))))));
    let scale = f32::from_bits(((k as i32 + 127) as u32) << 23);
    p * scale
}

/// The normal matrix A_ij = Σ w m_i m_j (packed lower triangle, row by row) from the moments.
fn normal_matrix(mom: &[f64; 15]) -> [f64; 21] {
    // (a, b) powers of u, v of the monomials [1, u, v, u², uv, v²].
    const POW: [(usize, usize); 6] = [(0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2)];
    let mut a = [0.0; 21];
    let mut t = 0;
    for i in 0..6 {
        for j in 0..=i {
            a[t] = mom[idx(POW[i].0 + POW[j].0, POW[i].1 + POW[j].1)];
            t += 1;
        }
    }
    a
}

/// Solve the leading `m`×`m` block (m = 3 or 6) of the packed lower-triangular normal
/// equations by Cholesky; `None` if not positive definite.
fn solve_normal_equations(ata: &[f64; 21], atb: &[f64; 6], m: usize) -> Option<Vector6<f64>> {
    let mut a = Matrix6::<f64>::identity();
    let mut t = 0;
    for i in 0..6 {
        for j in 0..=i {
            if i < m {
                a[(i, j)] = ata[t];
                a[(j, i)] = ata[t];
            }
            t += 1;
        }
    }
    let mut b = Vector6::from_column_slice(atb);
    for x in b.iter_mut().skip(m) {
        *x = 0.0;
    }
    // A relative pivot floor rejects (nearly) singular fits, e.g. neighbours on two lines,
    // where u² and u coincide. A pivot² is the share of a monomial not explained by the
    // previous ones; a well-spread disc gives ≥ 0.05, the f32 products leave ~1e-6 of noise.
    let chol = a.cholesky()?;
    let l = chol.l_dirty();
    let dmax = (0..m).map(|i| l[(i, i)]).fold(0.0, f64::max);
    if (0..m).any(|i| l[(i, i)] * l[(i, i)] <= 1e-5 * dmax * dmax) {
        return None;
    }
    Some(chol.solve(&b))
}

/// An orthonormal (u, v) completing the unit normal n to a right-handed frame.
fn tangent_frame(n: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let helper = if n.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let u = n.cross(&helper).normalize();
    (u, n.cross(&u))
}

stage_params! {
    /// Moving-least-squares smoothing (PCL `MovingLeastSquares`, SIMPLE projection): each
    /// point moves along its local plane normal onto a Gaussian-weighted quadratic height
    /// field fitted to its neighbours; normals come from the polynomial.
    pub struct MlsSmooth {
        /// Neighbourhood radius (PCL `setSearchRadius`).
        radius: f64 = 3.0, unit "mm" range > 0.0,
        /// Polynomial order: 0 = project onto the local plane, 1 = weighted plane fit,
        /// 2 = quadratic (PCL `setPolynomialOrder`).
        order: usize = 2, unit "" range in 0..=2,
        /// h² of the weight exp(−d²/h²) (PCL `setSqrGaussParam`); default radius², which is
        /// also what PCL ≥ 1.9 uses whatever this is set to (its fit ignores the setting).
        sqr_gauss_param: Option<f64> = None, unit "mm²" range > 0.0,
        /// Replace the normals with the polynomial's normals and add the scalar
        /// `surface_variation` (PCL `setComputeNormals`). Otherwise input normals are kept.
        compute_normals: bool = true, unit "",
        /// Orientation of the computed normals: "none" (as fitted), "viewpoint", "outward" or
        /// "mst" — the same rules as `PcaNormals`.
        orient: String = "none", unit "",
        /// Sensor position for `orient = "viewpoint"`, [x, y, z].
        viewpoint: Vec<f64> = vec![0.0, 0.0, 0.0], unit "mm",
    }
}

impl MlsSmooth {
    fn settings(&self) -> MlsSettings {
        MlsSettings {
            radius: self.radius,
            order: self.order,
            sqr_gauss: self.sqr_gauss_param.unwrap_or(self.radius * self.radius),
        }
    }

    /// Smooth `cloud` with this stage's parameters, logging counts into `ctx`.
    pub fn apply(
        &self,
        cloud: &PointCloud,
        ctx: &mut StageContext,
    ) -> Result<PointCloud, StageError> {
        let (cloud, bad) = cloud.drop_non_finite();
        if bad > 0 {
            ctx.count("non_finite_dropped", bad as u64);
            ctx.warn(format!("dropped {bad} points with non-finite coordinates"));
        }
        let res = smooth(cloud.points(), &self.settings());
        let kept: Vec<u32> = (0..res.len() as u32)
            .filter(|&i| res[i as usize].fit != MlsFit::Dropped)
            .collect();
        let dropped = res.len() - kept.len();
        let plane = res.iter().filter(|r| r.fit == MlsFit::Plane).count();
        if kept.is_empty() {
            return Err(StageError::failed(format!(
                "`radius` = {} mm is too small: no point has 3 neighbours within it",
                self.radius
            )));
        }
        if dropped > 0 {
            ctx.count("sparse_dropped", dropped as u64);
            ctx.warn(format!(
                "dropped {dropped} points with fewer than 3 neighbours within {} mm",
                self.radius
            ));
        }
        if self.order > 0 && plane > 0 {
            ctx.count("plane_fallback", plane as u64);
            ctx.warn(format!(
                "{plane} points had too few neighbours (or a degenerate neighbourhood) for the \
                 order-{} fit and were projected onto their local plane",
                self.order
            ));
        }
        let shift = kept
            .iter()
            .map(|&i| (res[i as usize].point - cloud.points()[i as usize]).norm() as f64)
            .sum::<f64>()
            / kept.len() as f64;
        ctx.metric("mean_shift", shift, "mm");

        let sub = if dropped > 0 {
            cloud.select(&kept)
        } else {
            cloud.clone()
        };
        let kept_res = || kept.iter().map(|&i| &res[i as usize]);
        let points: Vec<Point3<f32>> = kept_res().map(|r| r.point).collect();
        let mut out = PointCloud::from_points(points);
        if let Some(c) = sub.colors() {
            out = out.with_colors(c.to_vec())?;
        }
        for (name, values) in sub.scalars() {
            out = out.add_scalar(name, values.to_vec())?;
        }
        if self.compute_normals {
            let mut normals: Vec<Vector3<f32>> = kept_res().map(|r| r.normal).collect();
            let flipped = match self.orient.as_str() {
                "viewpoint" => {
                    let v = Point3::new(self.viewpoint[0], self.viewpoint[1], self.viewpoint[2]);
                    orient::toward_viewpoint(out.points(), &mut normals, &v)
                }
                "outward" => orient::outward(out.points(), &mut normals),
                "mst" => {
                    let r = orient::minimum_spanning_tree(
                        out.points(),
                        &mut normals,
                        &out.kdtree(),
                        10,
                    );
                    ctx.count("mst_components", r.components as u64);
                    r.flipped
                }
                _ => 0,
            };
            if self.orient != "none" {
                ctx.count("normals_flipped", flipped as u64);
            }
            let sv: Vec<f32> = kept_res().map(|r| r.surface_variation).collect();
            out = out
                .with_normals(normals)?
                .with_scalar("surface_variation", sv)?;
        } else if let Some(n) = sub.normals() {
            out = out.with_normals(n.to_vec())?;
        }
        Ok(out)
    }
}

const ORIENT_MODES: [&str; 4] = ["none", "viewpoint", "outward", "mst"];

impl Stage for MlsSmooth {
    fn inputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::cloud(
            "cloud",
            "points (non-finite ones are dropped and counted)",
        )]
    }
    fn outputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::cloud(
            "cloud",
            "the smoothed points (colours and scalars carried), with normals",
        )]
    }
    fn validate(&self) -> Result<(), String> {
        if !ORIENT_MODES.contains(&self.orient.as_str()) {
            return Err(format!(
                "`orient` must be one of \"none\", \"viewpoint\", \"outward\", \"mst\", got \"{}\"",
                self.orient
            ));
        }
        if self.viewpoint.len() != 3 || self.viewpoint.iter().any(|v| !v.is_finite()) {
            return Err(format!(
                "`viewpoint` must be three finite coordinates [x, y, z] in mm, got {:?}",
                self.viewpoint
            ));
        }
        if !self.compute_normals && self.orient != "none" {
            return Err(format!(
                "`orient` = \"{}\" orients the computed normals: it needs `compute_normals` = true",
                self.orient
            ));
        }
        Ok(())
    }
    fn run(&self, inputs: &Inputs, ctx: &mut StageContext) -> Result<Outputs, StageError> {
        let cloud = inputs.nonempty_cloud("cloud")?;
        Ok(Outputs::cloud(self.apply(cloud, ctx)?))
    }
}

#[cfg(test)]
mod tests {
    use std::f64::consts::PI;
    use std::sync::Arc;

    use seamflow_core::registry::Registry;
    use seamflow_core::{Inputs, Value};
    use serde_json::json;

    use super::*;
    use crate::normals::synth;

    fn stage(params: serde_json::Value) -> Box<dyn Stage> {
        let map = params.as_object().cloned().unwrap_or_default();
        Registry::builtin().instantiate("MlsSmooth", &map).unwrap()
    }

    fn run(stage: &dyn Stage, cloud: PointCloud) -> (Result<PointCloud, StageError>, StageContext) {
        let inputs = Inputs::new().with("cloud", Value::Cloud(Arc::new(cloud)));
        let mut ctx = StageContext::new("mls", None);
        let out = stage.run(&inputs, &mut ctx).map(|o| match o.get("cloud") {
            Some(Value::Cloud(c)) => c.as_ref().clone(),
            _ => panic!("no cloud output"),
        });
        (out, ctx)
    }

    /// Radial errors |p − axis| − R of points of the x-axis cylinder, away from its open ends.
    fn radial_errors(c: &PointCloud, r: f64, x_range: (f64, f64)) -> Vec<f64> {
        c.points()
            .iter()
            .filter(|p| (p.x as f64) > x_range.0 && (p.x as f64) < x_range.1)
            .map(|p| (p.y as f64).hypot(p.z as f64) - r)
            .collect()
    }

    fn rms(v: &[f64]) -> f64 {
        (v.iter().map(|e| e * e).sum::<f64>() / v.len() as f64).sqrt()
    }

    fn mean(v: &[f64]) -> f64 {
        v.iter().sum::<f64>() / v.len() as f64
    }

    /// σ = 0.1 mm isotropic noise on R = 50 mm, 1 mm grid, radius 3 mm (≈ 28 neighbours).
    /// The weighted quadratic fit averages the heights of its neighbours: the RMS radial
    /// error drops about 3×, and the quadratic follows the curvature so the radius is
    /// unbiased.
    #[test]
    fn mls_shrinks_noise_on_a_cylinder_without_bias() {
        let s = synth::cylinder(50.0, 60.0, (0.0, 2.0 * PI), 1.0, 0.1, 21);
        let cloud = PointCloud::from_points(s.points);
        let before = radial_errors(&cloud, 50.0, (5.0, 55.0));
        let (out, ctx) = run(&*stage(json!({})), cloud);
        let out = out.unwrap();
        assert_eq!(out.len(), s.normals.len());
        let after = radial_errors(&out, 50.0, (5.0, 55.0));
        let gain = rms(&before) / rms(&after);
        eprintln!(
            "MLS: rms {:.4} -> {:.4} mm (x{gain:.2}), mean {:.4} -> {:.4} mm; {:?}",
            rms(&before),
            rms(&after),
            mean(&before),
            mean(&after),
            ctx.log().metrics
        );
        assert!(gain > 2.3, "noise shrank only {gain}x");
        assert!(
            mean(&after).abs() < 0.01,
            "radius biased by {}",
            mean(&after)
        );
        // Normals from the polynomial are radial within about a degree.
        let err = synth::mean_angle_deg(out.normals().unwrap(), &s.normals);
        // The gradient of a quadratic fit is noisier than a PCA normal (≈ 0.9° here).
        assert!(err < 1.5, "normal error {err} deg");
        assert!(ctx.log().counts.is_empty(), "{:?}", ctx.log().counts);
    }

    /// Order 0 (plane only) is biased on a curved surface: each point lands on its local
    /// tangent-ish plane, which lies inside the cylinder by about r²/(4R) on average.
    #[test]
    fn plane_projection_is_biased_inward_quadratic_is_not() {
        let s = synth::cylinder(50.0, 40.0, (0.0, 2.0 * PI), 1.0, 0.0, 22);
        let cloud = PointCloud::from_points(s.points);
        let (o0, _) = run(&*stage(json!({"order": 0})), cloud.clone());
        let (o2, _) = run(&*stage(json!({"order": 2})), cloud);
        let e0 = radial_errors(&o0.unwrap(), 50.0, (5.0, 35.0));
        let e2 = radial_errors(&o2.unwrap(), 50.0, (5.0, 35.0));
        eprintln!(
            "clean cylinder: order 0 mean {:.4e}, order 2 max {:.2e}",
            mean(&e0),
            e2.iter().fold(0f64, |a, e| a.max(e.abs()))
        );
        // The centroid of a disc of radius 3 on a cylinder of radius 50 sits about
        // ⟨u²⟩/(2R) = 2.25/100 ≈ 0.02 mm inside; the point moves onto the plane through it.
        assert!(mean(&e0) < -0.005, "{}", mean(&e0));
        assert!(
            e2.iter().all(|e| e.abs() < 2e-4),
            "quadratic fit off the surface"
        );
    }

    #[test]
    fn sparse_points_are_dropped_or_projected_onto_the_plane() {
        let mut pts = synth::plane(10.0, 1.0, 0.0, 0.0, 23);
        pts.push(Point3::new(50.0, 50.0, 0.0)); // alone: dropped
        pts.extend(
            [[80.0, 0.0], [80.5, 0.0], [80.0, 0.5], [80.5, 0.5]]
                .map(|[x, y]| Point3::new(x, y, 1.0)),
        ); // 4: plane only
        pts.push(Point3::new(f32::NAN, 0.0, 0.0));
        let n = pts.len();
        let cloud = PointCloud::from_points(pts)
            .with_scalar("id", (0..n).map(|i| i as f32).collect())
            .unwrap();
        let (out, ctx) = run(&*stage(json!({"radius": 1.5})), cloud);
        let out = out.unwrap();
        assert_eq!(out.len(), n - 2);
        let c = &ctx.log().counts;
        // Plane fallback: the 4 grid corners (4 neighbours < 6), the 32 other border points
        // (6 neighbours on two lines, where u² = u: a singular quadratic fit) and the square.
        assert_eq!(
            (
                c["sparse_dropped"],
                c["plane_fallback"],
                c["non_finite_dropped"]
            ),
            (1, 40, 1)
        );
        // Scalars follow their points; the small square stays on its plane z = 1.
        let id = out.scalar("id").unwrap();
        assert_eq!(id[100], 101.0);
        assert!((out.points()[100].z - 1.0).abs() < 1e-6);
    }

    #[test]
    fn too_small_radius_and_empty_cloud_are_errors() {
        let cloud = PointCloud::from_points(synth::plane(5.0, 1.0, 0.0, 0.0, 24));
        let (out, _) = run(&*stage(json!({"radius": 0.3})), cloud);
        let msg = out.unwrap_err().to_string();
        assert!(msg.contains("too small"), "{msg}");
        let (out, _) = run(&*stage(json!({})), PointCloud::default());
        assert!(matches!(out, Err(StageError::Input { .. })));
    }

    /// PCL's algorithm written out directly in f64 (brute-force neighbours, nalgebra's
    /// eigen-solver, the 6 × n weighted least-squares system solved by SVD), against the
    /// vectorised implementation.
    #[test]
    fn matches_a_direct_f64_implementation_of_pcl_mls() {
        use nalgebra::{DMatrix, DVector, SymmetricEigen};
        let s = synth::cylinder(50.0, 20.0, (0.3, 1.3), 0.7, 0.1, 26);
        let pts = s.points;
        let r = 3.0f64;
        let got = smooth(
            &pts,
            &MlsSettings {
                radius: r,
                order: 2,
                sqr_gauss: r * r,
            },
        );
        for i in (0..pts.len()).step_by(97) {
            let p = pts[i].cast::<f64>();
            let nb: Vec<Point3<f64>> = pts
                .iter()
                .map(|x| x.cast::<f64>())
                .filter(|x| (x - p).norm() <= r)
                .collect();
            let c = nb.iter().fold(Vector3::zeros(), |a, x| a + x.coords) / nb.len() as f64;
            let cov = nb.iter().fold(nalgebra::Matrix3::zeros(), |a, x| {
                a + (x.coords - c) * (x.coords - c).transpose()
            }) / nb.len() as f64;
            let e = SymmetricEigen::new(cov);
            let k = (0..3)
                .min_by(|&a, &b| e.eigenvalues[a].total_cmp(&e.eigenvalues[b]))
                .unwrap();
            let n: Vector3<f64> = e.eigenvectors.column(k).into_owned();
            let o = p.coords - n * (p.coords - c).dot(&n);
            let (u, v) = tangent_frame(&n);
            let mut a = DMatrix::zeros(nb.len(), 6);
            let mut b = DVector::zeros(nb.len());
            for (row, x) in nb.iter().enumerate() {
                let d = x.coords - o;
                let w = (-d.norm_squared() / (r * r)).exp().sqrt();
                let (du, dv) = (d.dot(&u), d.dot(&v));
                for (col, m) in [1.0, du, dv, du * du, du * dv, dv * dv].iter().enumerate() {
                    a[(row, col)] = w * m;
                }
                b[row] = w * d.dot(&n);
            }
            let coef = a.svd(true, true).solve(&b, 1e-14).unwrap();
            let want = o + n * coef[0];
            let err = (got[i].point.cast::<f64>().coords - want).norm();
            assert!(err < 2e-5, "point {i}: off by {err} mm");
            let want_n = (n - u * coef[1] - v * coef[2]).normalize();
            let g = got[i].normal.cast::<f64>();
            let angle = g.cross(&want_n).norm().atan2(g.dot(&want_n).abs());
            assert!(angle < 1e-5, "point {i}: normal off by {angle} rad");
        }
    }

    #[test]
    fn fast_exponential_is_accurate() {
        for i in 0..=17400 {
            let x = -(i as f32) * 0.005;
            let (got, want) = (exp_neg(x) as f64, (x as f64).exp());
            assert!(
                (got / want - 1.0).abs() < 3e-7,
                "exp({x}) = {got}, want {want}"
            );
        }
        assert_eq!(exp_neg(-1e30), exp_neg(-87.0));
        assert_eq!(exp_neg(0.0), 1.0);
    }

    #[test]
    fn bad_parameters_are_refused_with_their_name() {
        let reg = Registry::builtin();
        for (p, name) in [
            (json!({"radius": 0.0}), "radius"),
            (json!({"order": 3}), "order"),
            (json!({"sqr_gauss_param": -1.0}), "sqr_gauss_param"),
            (json!({"orient": "sideways"}), "orient"),
            (
                json!({"orient": "outward", "compute_normals": false}),
                "orient",
            ),
        ] {
            let err = reg
                .instantiate("MlsSmooth", p.as_object().unwrap())
                .unwrap_err()
                .to_string();
            assert!(err.contains(&format!("`{name}`")), "{err}");
        }
    }

    #[test]
    fn orientation_options_apply_to_mls_normals() {
        let s = synth::sphere(Point3::new(0.0, 0.0, 0.0), 20.0, 1.0, 0.05, 25);
        let (out, _) = run(
            &*stage(json!({"orient": "outward"})),
            PointCloud::from_points(s.points),
        );
        let out = out.unwrap();
        for (n, t) in out.normals().unwrap().iter().zip(&s.normals) {
            assert!(n.cast::<f64>().dot(t) > 0.9);
        }
    }
}
