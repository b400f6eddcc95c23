//! `Icp`: refine the alignment of a source cloud onto a target cloud (iterative closest
//! point, METHOD.md §1).
//!
//! Each iteration pairs every source point with its nearest target point (the target's cached
//! kd-tree, queried in parallel), rejects pairs farther than `max_correspondence_distance`,
//! optionally trims the worst share (trimmed ICP, Chetverikov et al. 2002, for partial
//! overlap), and solves for the rigid update:
//! - point-to-point: the closed-form least-squares rotation of the cross-covariance (Kabsch /
//!   Umeyama 1991, SVD in f64);
//! - point-to-plane: minimise Σ ((R s + t − d)·n)² linearised for small angles, a 6×6 normal
//!   system (Chen & Medioni 1992; Rusinkiewicz & Levoy 2001; Low 2004), solved by Cholesky.
//!
//! Fitness, inlier RMSE and the stopping rule are Open3D's (`RegistrationICP`,
//! `ICPConvergenceCriteria`): stop when both the fitness and the inlier RMSE change by less
//! than their thresholds between two iterations. Running out of iterations is reported as
//! `converged = 0` and a warning, never hidden.

use std::sync::Arc;

use nalgebra::{Isometry3, Matrix3, Matrix6, Point3, Rotation3, Translation3, UnitQuaternion};
use nalgebra::{SymmetricEigen, Vector3, Vector6};
use rayon::prelude::*;
use seamflow_core::spatial::KdIndex;
use seamflow_core::stage::{Inputs, Outputs, PortSpec, Stage, StageContext, StageError};
use seamflow_core::value::Metrics;
use seamflow_core::{PointCloud, PortType, Value, stage_params};

use super::transform::transform_cloud;

/// Correspondences are accumulated in fixed chunks, summed in order: results do not depend on
/// the thread count or on work stealing.
const CHUNK: usize = 4096;
/// Eigenvalues of the (scaled) point-to-plane system below this fraction of the largest are
/// directions the geometry does not constrain (a plane, a bare cylinder).
const DEGENERATE_EIGEN_RATIO: f64 = 1e-10;
/// Below this fitness the stage warns that the result rests on few points.
const LOW_FITNESS: f64 = 0.1;

stage_params! {
    /// Iterative closest point: align `source` onto `target` (point-to-plane or point-to-point,
    /// Rusinkiewicz & Levoy 2001). Reports Open3D's fitness and inlier RMSE.
    pub struct Icp {
        /// "point_to_plane" (needs target normals; converges in few iterations) or
        /// "point_to_point".
        method: String = "point_to_plane", unit "",
        /// Pairs farther apart than this are not correspondences.
        max_correspondence_distance: f64 = 2.0, unit "mm" range > 0.0,
        /// Upper bound on iterations; reaching it without meeting the criteria is reported as
        /// not converged.
        max_iterations: usize = 30, unit "" range >= 1,
        /// Stop when the fitness changes by less than this between iterations (Open3D's
        /// `relative_fitness`, an absolute change of a share in [0, 1]).
        relative_fitness: f64 = 1e-6, unit "" range >= 0.0,
        /// ... and the inlier RMSE changes by less than this (Open3D's `relative_rmse`, an
        /// absolute change in the cloud's units).
        relative_rmse: f64 = 1e-6, unit "mm" range >= 0.0,
        /// Trimmed ICP: discard this share of the correspondences, the farthest ones, before
        /// each update, in [0, 1). Point-to-point on partially overlapping clouds needs it
        /// (0.2–0.3); point-to-plane rarely does. Omit for none.
        trim_ratio: Option<f64> = None, unit "" range in 0.0..1.0,
    }
}

/// How an iteration measures misalignment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IcpMethod {
    PointToPoint,
    PointToPlane,
}

impl IcpMethod {
    pub fn parse(s: &str) -> Result<Self, String> {
        match s {
            "point_to_point" => Ok(IcpMethod::PointToPoint),
            "point_to_plane" => Ok(IcpMethod::PointToPlane),
            other => Err(format!(
                "`method` must be \"point_to_plane\" or \"point_to_point\", got \"{other}\""
            )),
        }
    }

    /// Fewest correspondences that determine a rigid update.
    fn min_pairs(self) -> usize {
        match self {
            IcpMethod::PointToPoint => 3,
            IcpMethod::PointToPlane => 6,
        }
    }
}

/// ICP settings (the stage's parameters, checked).
#[derive(Debug, Clone, PartialEq)]
pub struct IcpOptions {
    pub method: IcpMethod,
    pub max_correspondence_distance: f64,
    pub max_iterations: usize,
    pub relative_fitness: f64,
    pub relative_rmse: f64,
    /// Share of correspondences discarded (farthest first), in [0, 1).
    pub trim_ratio: f64,
}

impl Default for IcpOptions {
    fn default() -> Self {
        Self {
            method: IcpMethod::PointToPlane,
            max_correspondence_distance: 2.0,
            max_iterations: 30,
            relative_fitness: 1e-6,
            relative_rmse: 1e-6,
            trim_ratio: 0.0,
        }
    }
}

/// What ICP found.
#[derive(Debug, Clone, PartialEq)]
pub struct IcpResult {
    /// target_T_source: maps source coordinates into the target frame.
    pub transform: Isometry3<f64>,
    /// Share of finite source points with a target point within the correspondence distance.
    pub fitness: f64,
    /// RMS distance of those pairs (mm).
    pub inlier_rmse: f64,
    /// RMS point-to-plane distance of those pairs (mm); point-to-plane only.
    pub plane_rmse: Option<f64>,
    /// Number of pairs within the correspondence distance at the end.
    pub correspondences: usize,
    pub iterations: usize,
    /// The stopping criteria were met within `max_iterations`.
    pub converged: bool,
    /// Iterations whose update left some direction unconstrained (solved in the others only).
    pub degenerate_iterations: usize,
    /// Changes of fitness and inlier RMSE over the last iteration.
    pub last_fitness_change: f64,
    pub last_rmse_change: f64,
}

/// Why ICP could not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IcpError {
    #[error(
        "point_to_plane needs normals on the target cloud: add a PcaNormals stage before the \
         `target` input, or use method \"point_to_point\""
    )]
    TargetNormalsMissing,
    #[error("the {0} cloud has no finite points")]
    NoFinitePoints(&'static str),
    #[error(
        "no source point has a target point within max_correspondence_distance = {max} mm \
         (the closest pair is {closest:.3} mm apart): improve the initial alignment or raise \
         max_correspondence_distance"
    )]
    NoCorrespondences { max: f64, closest: f64 },
    #[error(
        "only {found} correspondences within {max} mm at iteration {iteration} ({need} needed \
         for a rigid update): the clouds barely overlap"
    )]
    TooFewCorrespondences {
        found: usize,
        need: usize,
        max: f64,
        iteration: usize,
    },
}

impl Icp {
    /// The checked options.
    pub fn options(&self) -> Result<IcpOptions, String> {
        // The numbers' ranges are declared (checked before `validate`); left: the method.
        let method = IcpMethod::parse(&self.method)?;
        let trim_ratio = self.trim_ratio.unwrap_or(0.0);
        Ok(IcpOptions {
            method,
            max_correspondence_distance: self.max_correspondence_distance,
            max_iterations: self.max_iterations,
            relative_fitness: self.relative_fitness,
            relative_rmse: self.relative_rmse,
            trim_ratio,
        })
    }
}

impl Stage for Icp {
    fn inputs(&self) -> Vec<PortSpec> {
        vec![
            PortSpec::cloud("source", "the cloud to move"),
            PortSpec::cloud(
                "target",
                "the reference cloud (with normals for point_to_plane)",
            ),
            PortSpec::new(
                "init",
                PortType::Transform,
                "initial target_T_source guess (identity if unconnected)",
            )
            .optional(),
        ]
    }
    fn outputs(&self) -> Vec<PortSpec> {
        vec![
            PortSpec::cloud("cloud", "the source cloud, aligned onto the target"),
            PortSpec::new(
                "transform",
                PortType::Transform,
                "target_T_source found (including `init`)",
            ),
            PortSpec::new(
                "metrics",
                PortType::Metrics,
                "fitness, inlier_rmse (mm), iterations, converged (0/1), correspondences",
            ),
        ]
    }
    fn validate(&self) -> Result<(), String> {
        self.options().map(|_| ())
    }
    fn run(&self, inputs: &Inputs, ctx: &mut StageContext) -> Result<Outputs, StageError> {
        let opts = self.options().map_err(StageError::Failed)?;
        let source = inputs.nonempty_cloud("source")?;
        let target_in = inputs.nonempty_cloud("target")?;
        let init = inputs
            .transform_opt("init")?
            .copied()
            .unwrap_or_else(Isometry3::identity);
        let cleaned;
        let target: &PointCloud = if target_in.check_finite().is_ok() {
            target_in
        } else {
            let (c, dropped) = target_in.drop_non_finite();
            ctx.count("target_non_finite_dropped", dropped as u64);
            ctx.warn(format!(
                "target: {dropped} points with non-finite coordinates ignored"
            ));
            cleaned = c;
            &cleaned
        };
        let res = icp(source, target, &init, &opts).map_err(|e| StageError::Input {
            port: match e {
                IcpError::TargetNormalsMissing => "target".into(),
                _ => "source".into(),
            },
            msg: e.to_string(),
        })?;

        let correction = res.transform * init.inverse();
        let mut m = Metrics::default();
        m.insert("fitness", res.fitness, "");
        m.insert("inlier_rmse", res.inlier_rmse, "mm");
        if let Some(p) = res.plane_rmse {
            m.insert("plane_rmse", p, "mm");
        }
        m.insert("correspondences", res.correspondences as f64, "");
        m.insert("iterations", res.iterations as f64, "");
        m.insert("converged", f64::from(u8::from(res.converged)), "");
        m.insert(
            "correction_rotation",
            correction.rotation.angle().to_degrees(),
            "deg",
        );
        m.insert(
            "correction_translation",
            correction.translation.vector.norm(),
            "mm",
        );
        for (name, v) in &m.values {
            ctx.metric(name, v.value, &v.unit);
        }
        if !res.converged {
            ctx.warn(format!(
                "ICP did not converge in {} iterations (last change: fitness {:.3e}, inlier \
                 RMSE {:.3e} mm; thresholds {:.1e} and {:.1e} mm): the alignment may be \
                 incomplete; raise max_iterations or start closer",
                res.iterations,
                res.last_fitness_change,
                res.last_rmse_change,
                opts.relative_fitness,
                opts.relative_rmse
            ));
        }
        if res.fitness < LOW_FITNESS {
            ctx.warn(format!(
                "only {:.1}% of the source points have a target point within {} mm: the clouds \
                 barely overlap at this alignment, so the result rests on few points",
                100.0 * res.fitness,
                opts.max_correspondence_distance
            ));
        }
        if res.degenerate_iterations > 0 {
            ctx.warn(format!(
                "in {} of {} iterations the target geometry left some motion unconstrained \
                 (a plane or a bare cylinder); the result is determined only in the constrained \
                 directions",
                res.degenerate_iterations, res.iterations
            ));
        }
        let moved = transform_cloud(source, &res.transform)?;
        Ok(Outputs::cloud(moved)
            .with("transform", Value::Transform(res.transform))
            .with("metrics", Value::Metrics(Arc::new(m))))
    }
}

/// One correspondence: the moved source point (f64), its nearest target point, their squared
/// distance.
#[derive(Debug, Clone, Copy)]
struct Pair {
    s: Point3<f64>,
    t: u32,
    d2: f64,
}

/// Run ICP from `init` (target_T_source). The target must hold finite points only.
pub fn icp(
    source: &PointCloud,
    target: &PointCloud,
    init: &Isometry3<f64>,
    opts: &IcpOptions,
) -> Result<IcpResult, IcpError> {
    let normals = match opts.method {
        IcpMethod::PointToPlane => Some(target.normals().ok_or(IcpError::TargetNormalsMissing)?),
        IcpMethod::PointToPoint => None,
    };
    if target.is_empty() {
        return Err(IcpError::NoFinitePoints("target"));
    }
    let valid_source = source
        .points()
        .par_iter()
        .filter(|p| p.x.is_finite() && p.y.is_finite() && p.z.is_finite())
        .count();
    if valid_source == 0 {
        return Err(IcpError::NoFinitePoints("source"));
    }
    let tree = target.kdtree();
    let tp = target.points();
    let max = opts.max_correspondence_distance;
    let max_d2 = max * max;
    let need = opts.method.min_pairs();

    let mut t = *init;
    let mut pairs = Vec::with_capacity(source.len());
    correspond(source.points(), &tree, tp, &t, max_d2, &mut pairs);
    if pairs.is_empty() {
        let closest = closest_distance(source.points(), &tree, &t);
        return Err(IcpError::NoCorrespondences { max, closest });
    }
    let (mut fitness, mut rmse) = score(&pairs, valid_source);
    let mut iterations = 0;
    let mut converged = false;
    let mut degenerate_iterations = 0;
    let (mut dfit, mut drmse) = (f64::INFINITY, f64::INFINITY);
    while iterations < opts.max_iterations {
        trim(&mut pairs, opts.trim_ratio);
        if pairs.len() < need {
            return Err(IcpError::TooFewCorrespondences {
                found: pairs.len(),
                need,
                max,
                iteration: iterations,
            });
        }
        let (update, degenerate) = match normals {
            Some(n) => point_to_plane_update(&pairs, tp, n),
            None => point_to_point_update(&pairs, tp),
        };
        degenerate_iterations += usize::from(degenerate);
        t = update * t;
        iterations += 1;
        correspond(source.points(), &tree, tp, &t, max_d2, &mut pairs);
        if pairs.is_empty() {
            let closest = closest_distance(source.points(), &tree, &t);
            return Err(IcpError::NoCorrespondences { max, closest });
        }
        let (f, r) = score(&pairs, valid_source);
        dfit = (f - fitness).abs();
        drmse = (r - rmse).abs();
        fitness = f;
        rmse = r;
        if dfit < opts.relative_fitness && drmse < opts.relative_rmse {
            converged = true;
            break;
        }
    }
    let plane_rmse = normals.map(|n| plane_rmse(&pairs, tp, n));
    Ok(IcpResult {
        transform: t,
        fitness,
        inlier_rmse: rmse,
        plane_rmse,
        correspondences: pairs.len(),
        iterations,
        converged,
        degenerate_iterations,
        last_fitness_change: dfit,
        last_rmse_change: drmse,
    })
}

/// Nearest target point of every finite moved source point, kept when within `max_d2`.
fn correspond(
    src: &[Point3<f32>],
    tree: &KdIndex,
    tgt: &[Point3<f32>],
    t: &Isometry3<f64>,
    max_d2: f64,
    out: &mut Vec<Pair>,
) {
    out.clear();
    out.par_extend(src.par_iter().filter_map(|p| {
        let s = t * p.cast::<f64>();
        if !(s.x.is_finite() && s.y.is_finite() && s.z.is_finite()) {
            return None;
        }
        let (j, _) = tree.nearest(&s.cast::<f32>())?;
        let d2 = (tgt[j as usize].cast::<f64>() - s).norm_squared();
        (d2 <= max_d2).then_some(Pair { s, t: j, d2 })
    }));
}

/// Smallest source–target distance at transform `t` (for the error message).
fn closest_distance(src: &[Point3<f32>], tree: &KdIndex, t: &Isometry3<f64>) -> f64 {
    src.par_iter()
        .filter_map(|p| {
            let s = (t * p.cast::<f64>()).cast::<f32>();
            if !(s.x.is_finite() && s.y.is_finite() && s.z.is_finite()) {
                return None;
            }
            tree.nearest(&s).map(|(_, d)| f64::from(d))
        })
        .reduce(|| f64::INFINITY, f64::min)
}

/// Open3D's fitness (pairs / source points) and inlier RMSE.
fn score(pairs: &[Pair], n_source: usize) -> (f64, f64) {
    let sum: f64 = pairs
        .par_chunks(CHUNK)
        .map(|c| c.iter().map(|p| p.d2).sum::<f64>())
        .collect::<Vec<_>>()
        .iter()
        .sum();
    (
        pairs.len() as f64 / n_source as f64,
        (sum / pairs.len() as f64).sqrt(),
    )
}

/// Keep the `1 − ratio` share of pairs with the smallest distances.
fn trim(pairs: &mut Vec<Pair>, ratio: f64) {
    if ratio <= 0.0 || pairs.len() < 2 {
        return;
    }
    let keep = (((1.0 - ratio) * pairs.len() as f64).ceil() as usize).clamp(1, pairs.len());
    if keep < pairs.len() {
        pairs.select_nth_unstable_by(keep - 1, |a, b| a.d2.total_cmp(&b.d2));
        pairs.truncate(keep);
    }
}

/// Sum of `f` over chunks of pairs, in a fixed order.
fn chunked_sum<T, F>(pairs: &[Pair], zero: T, f: F) -> T
where
    T: Send + Sync + Copy + std::ops::Add<Output = T>,
    F: Fn(T, &Pair) -> T + Sync,
{
    pairs
        .par_chunks(CHUNK)
        .map(|c| c.iter().fold(zero, &f))
        .collect::<Vec<_>>()
        .into_iter()
        .fold(zero, |a, b| a + b)
}

/// Kabsch / Umeyama: the rotation and translation minimising Σ |R s + t − d|².
/// Returns the update and whether the pairs were (nearly) collinear.
fn point_to_point_update(pairs: &[Pair], tgt: &[Point3<f32>]) -> (Isometry3<f64>, bool) {
    let n = pairs.len() as f64;
    let sums = chunked_sum(pairs, Sum2::default(), |a, p| {
        Sum2(
            a.0 + p.s.coords,
            a.1 + tgt[p.t as usize].cast::<f64>().coords,
        )
    });
    let (sc, dc) = (sums.0 / n, sums.1 / n);
    let h = chunked_sum(pairs, Matrix3::zeros(), |h, p| {
        let d = tgt[p.t as usize].cast::<f64>().coords - dc;
        h + (p.s.coords - sc) * d.transpose()
    });
    let svd = h.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return (Isometry3::identity(), true);
    };
    let sv = svd.singular_values;
    let degenerate = sv[1] <= 1e-12 * sv[0];
    let v = v_t.transpose();
    let mut d = Matrix3::identity();
    if (v * u.transpose()).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let r = Rotation3::from_matrix_unchecked(v * d * u.transpose());
    let t = dc - r * sc;
    (
        Isometry3::from_parts(
            Translation3::from(t),
            UnitQuaternion::from_rotation_matrix(&r),
        ),
        degenerate,
    )
}

/// Linearised point-to-plane step (Low 2004): rows [ (s−c)×n / L, n ] · [L ω, τ] = n·(d − s),
/// centred on the pairs' centroid c and scaled by their RMS radius L so that the 6×6 system is
/// well conditioned at any distance from the origin. Pairs whose target normal is not usable
/// are skipped. Returns the update and whether some direction was unconstrained.
fn point_to_plane_update(
    pairs: &[Pair],
    tgt: &[Point3<f32>],
    normals: &[nalgebra::Vector3<f32>],
) -> (Isometry3<f64>, bool) {
    let unit_normal = |p: &Pair| {
        let n = normals[p.t as usize].cast::<f64>();
        let len = n.norm();
        (len.is_finite() && len > 1e-6).then(|| n / len)
    };
    let (sum, sum2, count) =
        chunked_sum(pairs, Acc3::default(), |a, p| a.push(&p.s.coords)).parts();
    if count == 0 {
        return (Isometry3::identity(), true);
    }
    let c = sum / count as f64;
    let l = (sum2 / count as f64 - c.norm_squared())
        .max(0.0)
        .sqrt()
        .max(1e-9);
    let (ata, atb) = chunked_sum(pairs, Normal6::default(), |mut acc, p| {
        if let Some(n) = unit_normal(p) {
            let s = p.s.coords - c;
            let d = tgt[p.t as usize].cast::<f64>().coords;
            let rot = s.cross(&n) / l;
            let a = Vector6::new(rot.x, rot.y, rot.z, n.x, n.y, n.z);
            let b = n.dot(&(d - p.s.coords));
            acc.ata += a * a.transpose();
            acc.atb += a * b;
        }
        acc
    })
    .parts();
    let (x, degenerate) = solve6(&ata, &atb);
    let omega = Vector3::new(x[0], x[1], x[2]) / l;
    let tau = Vector3::new(x[3], x[4], x[5]);
    let r = UnitQuaternion::from_scaled_axis(omega);
    // s ↦ R (s − c) + c + τ
    let t = c + tau - r * c;
    (Isometry3::from_parts(Translation3::from(t), r), degenerate)
}

/// Solve the symmetric 6×6 system: Cholesky when every direction is constrained, otherwise
/// the eigen-decomposition restricted to the constrained directions (minimum-norm update).
fn solve6(ata: &Matrix6<f64>, atb: &Vector6<f64>) -> (Vector6<f64>, bool) {
    let eig = SymmetricEigen::new(*ata);
    let max = eig.eigenvalues.max();
    if !(max.is_finite() && max > 0.0) {
        return (Vector6::zeros(), true);
    }
    let floor = DEGENERATE_EIGEN_RATIO * max;
    if eig.eigenvalues.min() > floor
        && let Some(ch) = ata.cholesky()
    {
        return (ch.solve(atb), false);
    }
    let mut x = Vector6::zeros();
    for k in 0..6 {
        let lambda = eig.eigenvalues[k];
        if lambda > floor {
            let v = eig.eigenvectors.column(k);
            x += v * (v.dot(atb) / lambda);
        }
    }
    (x, true)
}

/// RMS of the point-to-plane distances of the pairs with usable normals.
fn plane_rmse(pairs: &[Pair], tgt: &[Point3<f32>], normals: &[nalgebra::Vector3<f32>]) -> f64 {
    let (sum, n) = chunked_sum(pairs, SumCount::default(), |acc, p| {
        let nv = normals[p.t as usize].cast::<f64>();
        let len = nv.norm();
        if !(len.is_finite() && len > 1e-6) {
            return acc;
        }
        let e = (nv / len).dot(&(tgt[p.t as usize].cast::<f64>() - p.s));
        SumCount(acc.0 + e * e, acc.1 + 1)
    })
    .parts();
    if n == 0 {
        f64::NAN
    } else {
        (sum / n as f64).sqrt()
    }
}

// Small accumulators with `Add`, for `chunked_sum`.

#[derive(Debug, Clone, Copy, Default)]
struct Sum2(Vector3<f64>, Vector3<f64>);

impl std::ops::Add for Sum2 {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        Sum2(self.0 + o.0, self.1 + o.1)
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct Acc3(Vector3<f64>, f64, usize);

impl Acc3 {
    fn push(self, v: &Vector3<f64>) -> Self {
        Acc3(self.0 + v, self.1 + v.norm_squared(), self.2 + 1)
    }
    fn parts(self) -> (Vector3<f64>, f64, usize) {
        (self.0, self.1, self.2)
    }
}

impl std::ops::Add for Acc3 {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        Acc3(self.0 + o.0, self.1 + o.1, self.2 + o.2)
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct Normal6 {
    ata: Matrix6<f64>,
    atb: Vector6<f64>,
}

impl Normal6 {
    fn parts(self) -> (Matrix6<f64>, Vector6<f64>) {
        (self.ata, self.atb)
    }
}

impl std::ops::Add for Normal6 {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        Normal6 {
            ata: self.ata + o.ata,
            atb: self.atb + o.atb,
        }
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct SumCount(f64, usize);

impl SumCount {
    fn parts(self) -> (f64, usize) {
        (self.0, self.1)
    }
}

impl std::ops::Add for SumCount {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        SumCount(self.0 + o.0, self.1 + o.1)
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{Unit, Vector3};
    use seamflow_core::registry::Registry;
    use serde_json::json;

    use super::*;
    use crate::stitch::testing::{SplitMix64, noisy, tee, tee_random};

    fn cloud(samples: &[(Point3<f64>, Vector3<f64>)], moved_by: &Isometry3<f64>) -> PointCloud {
        PointCloud::from_points(samples.iter().map(|(p, _)| (moved_by * p).cast()).collect())
            .with_normals(samples.iter().map(|(_, n)| (moved_by * n).cast()).collect())
            .unwrap()
    }

    /// target_T_source: 5° about a skew axis and 3 mm.
    fn truth() -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::from(Vector3::new(1.0, -1.0, 2.0).normalize() * 3.0),
            UnitQuaternion::from_axis_angle(
                &Unit::new_normalize(Vector3::new(1.0, 2.0, 3.0)),
                5f64.to_radians(),
            ),
        )
    }

    /// (rotation error deg, translation error mm) of `got` against `want`.
    fn error(got: &Isometry3<f64>, want: &Isometry3<f64>) -> (f64, f64) {
        let d = got.inverse() * want;
        (
            d.rotation.angle().to_degrees(),
            (got.translation.vector - want.translation.vector).norm(),
        )
    }

    fn opts(method: IcpMethod, dist: f64, iters: usize, trim: f64) -> IcpOptions {
        IcpOptions {
            method,
            max_correspondence_distance: dist,
            max_iterations: iters,
            trim_ratio: trim,
            ..IcpOptions::default()
        }
    }

    #[test]
    fn recovers_a_known_motion_noise_free_both_methods() {
        let mut rng = SplitMix64(3);
        let samples = tee_random(1.0, &mut rng, |_| true);
        let target = cloud(&samples, &Isometry3::identity());
        let source = cloud(&samples, &truth().inverse());
        for (method, iters) in [
            (IcpMethod::PointToPlane, 30),
            (IcpMethod::PointToPoint, 200),
        ] {
            let r = icp(
                &source,
                &target,
                &Isometry3::identity(),
                &opts(method, 15.0, iters, 0.0),
            )
            .unwrap();
            let (dr, dt) = error(&r.transform, &truth());
            eprintln!(
                "{method:?}: {dr:.2e} deg, {dt:.2e} mm, {} iterations, rmse {:.2e}",
                r.iterations, r.inlier_rmse
            );
            assert!(r.converged, "{method:?}: {r:?}");
            assert!(dr < 0.05 && dt < 0.01, "{method:?}: {dr} deg, {dt} mm");
            assert!(r.fitness > 0.999 && r.inlier_rmse < 1e-3, "{r:?}");
        }
    }
    /// Target x ≤ 26.7 mm, source x ≥ −26.7 mm: half of each cloud's main pipe lies outside the
    /// other (the branch lies in the overlap); independent samples, σ = 0.05 mm on every
    /// coordinate of both clouds.
    fn partial_overlap() -> (PointCloud, PointCloud) {
        let mut rng = SplitMix64(11);
        let t = tee_random(1.0, &mut rng, |p| p.x <= 26.7);
        let s = tee_random(1.0, &mut rng, |p| p.x >= -26.7);
        (
            cloud(&noisy(&s, 0.05, 1.0, &mut rng), &truth().inverse()),
            cloud(&noisy(&t, 0.05, 1.0, &mut rng), &Isometry3::identity()),
        )
    }

    /// Point-to-plane, coarse (15 mm) then fine (1 mm, from the coarse result): within 0.03° and
    /// 0.01 mm (measured 0.010° and 0.002 mm); its point-to-plane RMSE is the noise of the two
    /// clouds, σ√2 = 0.071 mm. Point-to-point needs trimming here (untrimmed, the unmatched
    /// half drags it 11° off) and is limited by the sample spacing (~1 mm): within 0.25° and
    /// 0.25 mm (measured 0.09° and 0.09 mm; 0.04°/0.04 mm at twice the density).
    #[test]
    fn recovers_a_known_motion_with_partial_overlap_and_noise() {
        let (source, target) = partial_overlap();
        let id = Isometry3::identity();
        let coarse = icp(
            &source,
            &target,
            &id,
            &opts(IcpMethod::PointToPlane, 15.0, 50, 0.0),
        )
        .unwrap();
        let fine = icp(
            &source,
            &target,
            &coarse.transform,
            &opts(IcpMethod::PointToPlane, 1.0, 50, 0.0),
        )
        .unwrap();
        let (dr, dt) = error(&fine.transform, &truth());
        eprintln!("point_to_plane: {dr:.4} deg, {dt:.4} mm; {fine:?}");
        assert!(coarse.converged && fine.converged);
        assert!(dr < 0.03 && dt < 0.01, "point_to_plane: {dr} deg, {dt} mm");
        let p = fine.plane_rmse.unwrap();
        let want = 0.05 * 2f64.sqrt();
        assert!((p - want).abs() < 0.1 * want, "plane rmse {p}");
        // About half of each cloud overlaps the other.
        assert!(
            fine.fitness > 0.4 && fine.fitness < 0.75,
            "{}",
            fine.fitness
        );

        let p2p = icp(
            &source,
            &target,
            &id,
            &opts(IcpMethod::PointToPoint, 15.0, 200, 0.2),
        )
        .unwrap();
        let (dr, dt) = error(&p2p.transform, &truth());
        eprintln!("point_to_point, trim 0.2: {dr:.4} deg, {dt:.4} mm; {p2p:?}");
        assert!(p2p.converged);
        assert!(dr < 0.25 && dt < 0.25, "point_to_point: {dr} deg, {dt} mm");
    }

    fn run_stage(
        params: serde_json::Value,
        source: PointCloud,
        target: PointCloud,
    ) -> Result<(Outputs, StageContext), String> {
        let stage = Registry::builtin()
            .instantiate("Icp", params.as_object().unwrap())
            .map_err(|e| e.to_string())?;
        let inputs = Inputs::new()
            .with("source", Value::Cloud(Arc::new(source)))
            .with("target", Value::Cloud(Arc::new(target)));
        let mut ctx = StageContext::new("icp", None);
        let out = stage.run(&inputs, &mut ctx).map_err(|e| e.to_string())?;
        Ok((out, ctx))
    }

    fn metrics(out: &Outputs) -> Arc<Metrics> {
        match out.get("metrics") {
            Some(Value::Metrics(m)) => m.clone(),
            other => panic!("no metrics: {other:?}"),
        }
    }

    #[test]
    fn stage_aligns_the_cloud_and_reports_metrics() {
        let mut rng = SplitMix64(5);
        let samples = tee_random(1.5, &mut rng, |_| true);
        let (out, ctx) = run_stage(
            json!({"max_correspondence_distance": 15.0}),
            cloud(&samples, &truth().inverse()),
            cloud(&samples, &Isometry3::identity()),
        )
        .unwrap();
        let m = metrics(&out);
        assert_eq!(m.get("converged"), Some(1.0));
        assert!(m.get("fitness").unwrap() > 0.999);
        assert!((m.get("correction_rotation").unwrap() - 5.0).abs() < 1e-4);
        assert!((m.get("correction_translation").unwrap() - 3.0).abs() < 1e-4);
        assert!(ctx.log().warnings.is_empty(), "{:?}", ctx.log().warnings);
        let Some(Value::Cloud(aligned)) = out.get("cloud") else {
            panic!()
        };
        for (a, (p, _)) in aligned.points().iter().zip(&samples) {
            assert!((a.cast::<f64>() - p).norm() < 1e-3);
        }
        let Some(Value::Transform(t)) = out.get("transform") else {
            panic!()
        };
        let (dr, dt) = error(t, &truth());
        assert!(dr < 1e-4 && dt < 1e-4);
    }

    /// Two iterations cannot finish a 5° correction with point-to-point: the metrics and a
    /// warning say so.
    #[test]
    fn non_convergence_is_reported() {
        let mut rng = SplitMix64(5);
        let samples = tee_random(1.5, &mut rng, |_| true);
        let (out, ctx) = run_stage(
            json!({"method": "point_to_point", "max_correspondence_distance": 15.0, "max_iterations": 2}),
            cloud(&samples, &truth().inverse()),
            cloud(&samples, &Isometry3::identity()),
        )
        .unwrap();
        let m = metrics(&out);
        assert_eq!(m.get("converged"), Some(0.0));
        assert_eq!(m.get("iterations"), Some(2.0));
        assert!(
            ctx.log()
                .warnings
                .iter()
                .any(|w| w.contains("did not converge")),
            "{:?}",
            ctx.log().warnings
        );
        assert_eq!(ctx.log().metrics.get("converged"), Some(0.0));
    }

    #[test]
    fn bad_inputs_and_parameters_are_refused() {
        let mut rng = SplitMix64(5);
        let samples = tee_random(3.0, &mut rng, |_| true);
        let with_normals = cloud(&samples, &Isometry3::identity());
        let bare = with_normals.without_normals();
        let e = run_stage(json!({}), bare.clone(), bare.clone()).unwrap_err();
        assert!(e.contains("add a PcaNormals stage"), "{e}");
        let far = cloud(&samples, &Isometry3::translation(500.0, 0.0, 0.0));
        let e = run_stage(json!({}), far, with_normals.clone()).unwrap_err();
        assert!(
            e.contains("no source point has a target point within"),
            "{e}"
        );
        let e = run_stage(json!({}), PointCloud::default(), with_normals.clone()).unwrap_err();
        assert!(e.contains("empty"), "{e}");
        for (p, want) in [
            (json!({"method": "plane"}), "`method`"),
            (
                json!({"max_correspondence_distance": 0.0}),
                "max_correspondence_distance",
            ),
            (json!({"max_iterations": 0}), "max_iterations"),
            (json!({"trim_ratio": 1.0}), "trim_ratio"),
            (json!({"relative_rmse": -1.0}), "relative_rmse"),
        ] {
            let e = run_stage(p.clone(), bare.clone(), bare.clone()).unwrap_err();
            assert!(e.contains(want), "{p}: {e}");
        }
        // Non-finite target points are skipped with a warning, not a panic.
        let mut pts = with_normals.points().to_vec();
        pts[0] = Point3::new(f32::NAN, 0.0, 0.0);
        let target = PointCloud::from_points(pts)
            .with_normals(with_normals.normals().unwrap().to_vec())
            .unwrap();
        let (_, ctx) = run_stage(json!({}), with_normals.clone(), target).unwrap();
        assert!(ctx.log().warnings.iter().any(|w| w.contains("non-finite")));
    }

    #[test]
    fn low_overlap_is_warned_about() {
        let mut rng = SplitMix64(8);
        let source = cloud(
            &tee_random(1.0, &mut rng, |p| p.x >= 50.0),
            &Isometry3::identity(),
        );
        let target = cloud(
            &tee_random(1.0, &mut rng, |p| p.x <= 50.5),
            &Isometry3::identity(),
        );
        let (out, ctx) =
            run_stage(json!({"max_correspondence_distance": 1.0}), source, target).unwrap();
        assert!(metrics(&out).get("fitness").unwrap() < 0.1);
        assert!(
            ctx.log()
                .warnings
                .iter()
                .any(|w| w.contains("barely overlap")),
            "{:?}",
            ctx.log().warnings
        );
    }

    /// A bare cylinder leaves the slide along and the turn about its axis free: point-to-plane
    /// says so instead of inventing those components.
    #[test]
    fn unconstrained_directions_are_flagged() {
        let samples = tee(2.0, |p| p.z < 30.0); // main pipe only, no branch
        let (out, ctx) = run_stage(
            json!({"max_correspondence_distance": 5.0}),
            cloud(&samples, &Isometry3::translation(0.0, 0.0, 0.5)),
            cloud(&samples, &Isometry3::identity()),
        )
        .unwrap();
        let Some(Value::Transform(t)) = out.get("transform") else {
            panic!()
        };
        assert!(
            (t.translation.vector - Vector3::new(0.0, 0.0, -0.5)).norm() < 1e-3,
            "{t:?}"
        );
        assert!(
            ctx.log()
                .warnings
                .iter()
                .any(|w| w.contains("unconstrained")),
            "{:?}",
            ctx.log().warnings
        );
    }

    /// Timing on ~100k points (not a test: run with
    /// `cargo test --release -p seamflow-plugins icp_timing -- --ignored --nocapture`).
    #[test]
    #[ignore]
    fn icp_timing_100k() {
        let mut rng = SplitMix64(9);
        let t = tee_random(0.5, &mut rng, |_| true);
        let s = tee_random(0.5, &mut rng, |_| true);
        let target = cloud(&noisy(&t, 0.05, 1.0, &mut rng), &Isometry3::identity());
        let source = cloud(&noisy(&s, 0.05, 1.0, &mut rng), &truth().inverse());
        let cpu = seamflow_core::cpu::cpu_seconds;
        let (start, c0) = (std::time::Instant::now(), cpu());
        let _ = target.kdtree();
        let (tree, tree_cpu) = (start.elapsed().as_secs_f64(), cpu() - c0);
        eprintln!(
            "{} source / {} target points; kd-tree: wall {:.1} ms, cpu {:.0} ms",
            source.len(),
            target.len(),
            tree * 1e3,
            tree_cpu * 1e3
        );
        for method in [IcpMethod::PointToPlane, IcpMethod::PointToPoint] {
            let (start, c0) = (std::time::Instant::now(), cpu());
            let r = icp(
                &source,
                &target,
                &Isometry3::identity(),
                &opts(method, 15.0, 100, 0.0),
            )
            .unwrap();
            let (wall, c) = (start.elapsed().as_secs_f64(), cpu() - c0);
            let (dr, dt) = error(&r.transform, &truth());
            eprintln!(
                "{method:?}: {} iterations, wall {:.0} ms ({:.1} ms/iteration), cpu {:.0} ms ({:.1} ms/iteration), error {dr:.4} deg {dt:.4} mm",
                r.iterations,
                wall * 1e3,
                wall * 1e3 / r.iterations as f64,
                c * 1e3,
                c * 1e3 / r.iterations as f64
            );
        }
    }
}
