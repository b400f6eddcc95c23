//! The simulated sensor: pinhole cameras on a regular pixel grid, one ray per pixel, the first
//! hit of each ray (so visibility and self-occlusion are exact), range noise along the ray,
//! per-view misregistration, outliers.
//!
//! Casting rays rather than sampling surfaces and testing visibility gives a scanner's density
//! pattern for free: points thin out with distance and at grazing incidence, overlapping views
//! add up, and each view sees only what faces it and is not hidden.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rayon::prelude::*;

use super::geometry::{Joint, Label};
use seamflow_core::rng::{Random, Xoshiro256pp, gaussian_from, hash3};

/// One camera view in the part frame.
#[derive(Debug, Clone)]
pub struct View {
    pub camera: Point3<f64>,
    /// The point it aims at.
    pub target: Point3<f64>,
    fwd: Vector3<f64>,
    right: Vector3<f64>,
    up: Vector3<f64>,
    /// The view's registration error, applied to its points (part frame).
    pub misreg: Isometry3<f64>,
    pub misreg_angle_deg: f64,
    pub misreg_shift: f64,
}

/// One measured point (part frame) before the pose.
#[derive(Debug, Clone, Copy)]
pub struct Sample {
    pub p: Point3<f64>,
    pub n: Vector3<f64>,
    pub label: Label,
    /// Index of the view, or `u32::MAX` for a box outlier.
    pub view: u32,
}

/// How the camera set is laid out.
#[derive(Debug, Clone)]
pub struct Rig {
    pub views: usize,
    pub distance: f64,
    pub elevation_deg: f64,
    pub span_deg: f64,
    pub jitter_deg: f64,
    pub fov_deg: f64,
    pub misreg_rot_deg: f64,
    pub misreg_trans: f64,
}

/// The image axes (right, up) of a camera looking along `fwd`, up towards +z (+x when looking
/// straight up or down).
pub(crate) fn image_axes(fwd: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let hint = if fwd.cross(&Vector3::z()).norm() > 1e-6 {
        Vector3::z()
    } else {
        Vector3::x()
    };
    let right = fwd.cross(&hint).normalize();
    let up = right.cross(fwd);
    (right, up)
}

impl View {
    fn new(camera: Point3<f64>, target: Point3<f64>) -> Self {
        let fwd = (target - camera).normalize();
        let (right, up) = image_axes(&fwd);
        Self {
            camera,
            target,
            fwd,
            right,
            up,
            misreg: Isometry3::identity(),
            misreg_angle_deg: 0.0,
            misreg_shift: 0.0,
        }
    }
}

/// Place the cameras around `target` (up = +z, the table normal) and draw each view's
/// misregistration. `cams` and `misreg` are independent streams.
pub fn place_views(
    rig: &Rig,
    target: Point3<f64>,
    cams: &mut Xoshiro256pp,
    misreg: &mut Xoshiro256pp,
) -> Vec<View> {
    let n = rig.views;
    let a0 = cams.range(0.0, 360.0);
    (0..n)
        .map(|i| {
            let step = if rig.span_deg >= 360.0 {
                360.0 / n as f64
            } else if n > 1 {
                rig.span_deg / (n - 1) as f64
            } else {
                0.0
            };
            let az = (a0 + step * i as f64 + rig.jitter_deg * cams.gaussian()).to_radians();
            let el = (rig.elevation_deg + rig.jitter_deg * cams.gaussian())
                .clamp(5.0, 90.0)
                .to_radians();
            let dir = Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
            let mut view = View::new(target + dir * rig.distance, target);
            let angle = rig.misreg_rot_deg * misreg.range(0.5, 1.0);
            let axis = misreg.unit_vector();
            let shift = rig.misreg_trans * misreg.range(0.5, 1.0);
            let t = misreg.unit_vector() * shift;
            let rot = UnitQuaternion::from_scaled_axis(axis * angle.to_radians());
            // Rotate about the target, then shift: p ↦ target + R(p − target) + t.
            let about = Translation3::from(target.coords);
            view.misreg = Translation3::from(t)
                * about
                * Isometry3::from_parts(Translation3::identity(), rot)
                * about.inverse();
            view.misreg_angle_deg = angle;
            view.misreg_shift = shift;
            view
        })
        .collect()
}

/// Pixels per image side at pixel footprint `spacing` (mm at `distance`).
pub fn pixels_per_side(rig: &Rig, spacing: f64) -> usize {
    (2.0 * (0.5 * rig.fov_deg.to_radians()).tan() * rig.distance / spacing).ceil() as usize
}

/// The ray of pixel (row, col) of an n × n image.
fn pixel_ray(view: &View, n: usize, pitch: f64, row: usize, col: usize) -> Vector3<f64> {
    let half = 0.5 * n as f64;
    let x = (col as f64 + 0.5 - half) * pitch;
    let y = (row as f64 + 0.5 - half) * pitch;
    (view.fwd + view.right * x + view.up * y).normalize()
}

/// Number of rays that would return a point at pixel footprint `spacing` (no noise needed).
pub fn count_hits(joint: &Joint, views: &[View], rig: &Rig, spacing: f64) -> usize {
    let n = pixels_per_side(rig, spacing);
    let pitch = spacing / rig.distance;
    (0..views.len() * n)
        .into_par_iter()
        .map(|idx| {
            let view = &views[idx / n];
            let row = idx % n;
            (0..n)
                .filter(|&col| {
                    joint
                        .raycast(&view.camera, &pixel_ray(view, n, pitch, row, col))
                        .is_some()
                })
                .count()
        })
        .sum()
}

/// Scan every view: first hits, range noise N(0, σ) along each ray (seeded per pixel), then the
/// view's misregistration. Points come out ordered by view, row, column.
pub fn scan(
    joint: &Joint,
    views: &[View],
    rig: &Rig,
    spacing: f64,
    sigma: f64,
    noise_seed: u64,
) -> Vec<Sample> {
    let n = pixels_per_side(rig, spacing);
    let pitch = spacing / rig.distance;
    let rows: Vec<Vec<Sample>> = (0..views.len() * n)
        .into_par_iter()
        .map(|idx| {
            let vi = idx / n;
            let view = &views[vi];
            let row = idx % n;
            let mut out = Vec::new();
            for col in 0..n {
                let dir = pixel_ray(view, n, pitch, row, col);
                let Some((s, label, normal)) = joint.raycast(&view.camera, &dir) else {
                    continue;
                };
                let pixel = (row * n + col) as u64;
                let noise = if sigma > 0.0 {
                    let h = hash3(noise_seed, vi as u64, pixel);
                    sigma * gaussian_from(h, hash3(h, 1, 2))
                } else {
                    0.0
                };
                let p = view.camera + dir * (s + noise);
                out.push(Sample {
                    p: view.misreg * p,
                    n: view.misreg.rotation * normal,
                    label,
                    view: vi as u32,
                });
            }
            out
        })
        .collect();
    let total = rows.iter().map(Vec::len).sum();
    let mut all = Vec::with_capacity(total);
    for r in rows {
        all.extend(r);
    }
    all
}

/// Outliers, `count` in all: half uniform in the samples' bounding box grown by 5 mm, half
/// "mixed pixels" — a random sample displaced 2–20 mm (either way) along its view's ray.
pub fn outliers(
    samples: &[Sample],
    views: &[View],
    count: usize,
    rng: &mut Xoshiro256pp,
) -> Vec<Sample> {
    let camera = |i: usize| {
        let v = &views[samples[i].view as usize];
        v.misreg * v.camera
    };
    outlier_points(samples.len(), |i| samples[i].p, camera, count, rng)
        .into_iter()
        .map(|o| Sample {
            p: o.p,
            n: o.n,
            label: Label::Outlier,
            view: o.source.map_or(u32::MAX, |i| samples[i].view),
        })
        .collect()
}

/// One outlier of [`outlier_points`]: its position and normal, and the sample it was displaced
/// from (`None` for a box outlier).
pub(crate) struct OutlierPoint {
    pub p: Point3<f64>,
    pub n: Vector3<f64>,
    pub source: Option<usize>,
}

/// The outlier model of [`outliers`] over `n` samples at `pos(i)` seen from `camera(i)` (shared
/// with the joint cases' sensor).
pub(crate) fn outlier_points(
    n: usize,
    pos: impl Fn(usize) -> Point3<f64>,
    camera: impl Fn(usize) -> Point3<f64>,
    count: usize,
    rng: &mut Xoshiro256pp,
) -> Vec<OutlierPoint> {
    if n == 0 || count == 0 {
        return Vec::new();
    }
    let (mut lo, mut hi) = (pos(0), pos(0));
    for i in 0..n {
        lo = lo.inf(&pos(i));
        hi = hi.sup(&pos(i));
    }
    let grow = Vector3::repeat(5.0);
    let (lo, hi) = (lo - grow, hi + grow);
    let n_box = count / 2;
    let mut out = Vec::with_capacity(count);
    for _ in 0..n_box {
        let p = Point3::new(
            rng.range(lo.x, hi.x),
            rng.range(lo.y, hi.y),
            rng.range(lo.z, hi.z),
        );
        out.push(OutlierPoint {
            p,
            n: rng.unit_vector(),
            source: None,
        });
    }
    for _ in n_box..count {
        let i = rng.below(n);
        let src = pos(i);
        let ray = (src - camera(i)).normalize();
        let sign = if rng.uniform() < 0.5 { -1.0 } else { 1.0 };
        out.push(OutlierPoint {
            p: src + ray * (sign * rng.range(2.0, 20.0)),
            n: -ray,
            source: Some(i),
        });
    }
    out
}

/// Attach the per-point `label` and `view` scalars (`view` −1 for points seen by no camera,
/// i.e. outliers), as every synthetic scan writes them.
pub(crate) fn with_label_view(
    cloud: seamflow_core::PointCloud,
    labels: Vec<f32>,
    views: impl Iterator<Item = u32>,
) -> Result<seamflow_core::PointCloud, seamflow_core::cloud::CloudError> {
    let views = views
        .map(|v| if v == u32::MAX { -1.0 } else { v as f32 })
        .collect();
    cloud
        .with_scalar("label", labels)
        .and_then(|c| c.with_scalar("view", views))
}
