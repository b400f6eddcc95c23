//! The sensor for the joint cases: pinhole cameras on a regular pixel grid (the pixel footprint
//! at `view_distance` is `point_spacing`), the first hit of each ray, and a structured-light
//! projector beside the camera: a point is measured only if the projector lights it too
//! (shadows), and only if both meet the surface within `max_incidence_deg` (grazing dropout).
//! Range noise N(0, σ) along the ray (seeded per pixel), colours shaded by incidence, outliers
//! (half in the bounding box, half mixed pixels 2–20 mm along their ray).
//!
//! `single_view`: one camera at azimuth `view_azimuth_deg`, elevation `view_elevation_deg`,
//! distance `view_distance` from the primary seam's centroid, its projector `projector_baseline`
//! to the camera's right. `multi_view`: `views` cameras spread over `view_azimuth_span_deg`
//! from that azimuth, each with its projector.

use nalgebra::{Isometry3, Point3, Vector3};
use rayon::prelude::*;

use super::SensorKind;
use super::{Scene, label};
use crate::synth::config::{SynthConfig, SynthError};
use crate::synth::sensor::{image_axes, outlier_points};
use seamflow_core::rng::{Xoshiro256pp, gaussian_from, hash3, unit_f64};

/// A camera (part frame).
#[derive(Debug, Clone)]
pub struct Camera {
    pub centre: Point3<f64>,
    pub target: Point3<f64>,
    pub projector: Option<Point3<f64>>,
    fwd: Vector3<f64>,
    right: Vector3<f64>,
    up: Vector3<f64>,
    /// Pixels per side and the pixel pitch (tangent units).
    n: usize,
    pitch: f64,
}

impl Camera {
    fn ray(&self, row: usize, col: usize) -> Vector3<f64> {
        let half = 0.5 * self.n as f64;
        let x = (col as f64 + 0.5 - half) * self.pitch;
        let y = (row as f64 + 0.5 - half) * self.pitch;
        (self.fwd + self.right * x + self.up * y).normalize()
    }

    /// Whether the direction `dir` from the centre falls on the image.
    fn in_view(&self, dir: &Vector3<f64>) -> bool {
        let f = dir.dot(&self.fwd);
        if f <= 0.0 {
            return false;
        }
        let half = 0.5 * self.n as f64 * self.pitch;
        (dir.dot(&self.right) / f).abs() <= half && (dir.dot(&self.up) / f).abs() <= half
    }
}

/// A measured point (part frame).
#[derive(Debug, Clone, Copy)]
pub struct Shot {
    pub p: Point3<f64>,
    pub n: Vector3<f64>,
    pub label: u8,
    /// Camera index; `u32::MAX` for a box outlier.
    pub view: u32,
    /// cos of the camera ray's incidence.
    pub cos_inc: f64,
}

/// The cameras `cfg` describes, aimed at `target` (+z up).
pub fn cameras(cfg: &SynthConfig, target: Point3<f64>) -> Vec<Camera> {
    let count = match cfg.sensor {
        SensorKind::SingleView => 1,
        SensorKind::MultiView => cfg.views,
    };
    let step = if count <= 1 {
        0.0
    } else if cfg.view_azimuth_span_deg >= 360.0 {
        360.0 / count as f64
    } else {
        cfg.view_azimuth_span_deg / (count - 1) as f64
    };
    let n = (2.0 * (0.5 * cfg.fov_deg.to_radians()).tan() * cfg.view_distance / cfg.point_spacing)
        .ceil() as usize;
    (0..count)
        .map(|i| {
            let az = (cfg.view_azimuth_deg + step * i as f64).to_radians();
            let el = cfg.view_elevation_deg.to_radians();
            let dir = Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
            let centre = target + dir * cfg.view_distance;
            let fwd = -dir;
            let (right, up) = image_axes(&fwd);
            Camera {
                centre,
                target,
                projector: (cfg.projector_baseline > 0.0)
                    .then(|| centre + right * cfg.projector_baseline),
                fwd,
                right,
                up,
                n,
                pitch: cfg.point_spacing / cfg.view_distance,
            }
        })
        .collect()
}

/// Tolerance (mm) for "the first hit is the point itself".
const SAME_POINT: f64 = 1e-3;

/// Whether the light from `from` reaches the surface point `p` (normal `n`) within the
/// incidence limit, unoccluded.
fn lit(
    scene: &dyn Scene,
    from: &Point3<f64>,
    p: &Point3<f64>,
    n: &Vector3<f64>,
    cos_max: f64,
) -> bool {
    let d = p - from;
    let dist = d.norm();
    let dir = d / dist;
    if -n.dot(&dir) < cos_max {
        return false;
    }
    scene
        .hit(from, &dir)
        .is_none_or(|h| h.s >= dist - SAME_POINT - 1e-9 * dist)
}

/// Every camera's measured points, ordered by camera, row, column.
pub fn scan(scene: &dyn Scene, cams: &[Camera], cfg: &SynthConfig, noise_seed: u64) -> Vec<Shot> {
    let cos_max = cfg.max_incidence_deg.to_radians().cos();
    let sigma = cfg.noise_sigma;
    let mut all = Vec::new();
    for (vi, cam) in cams.iter().enumerate() {
        let rows: Vec<Vec<Shot>> = (0..cam.n)
            .into_par_iter()
            .map(|row| {
                let mut out = Vec::new();
                for col in 0..cam.n {
                    let dir = cam.ray(row, col);
                    let Some(h) = scene.hit(&cam.centre, &dir) else {
                        continue;
                    };
                    let cos_inc = -h.n.dot(&dir);
                    if cos_inc < cos_max {
                        continue;
                    }
                    let p = cam.centre + dir * h.s;
                    if let Some(pr) = &cam.projector
                        && !lit(scene, pr, &p, &h.n, cos_max)
                    {
                        continue;
                    }
                    let pixel = (row * cam.n + col) as u64;
                    let noise = if sigma > 0.0 {
                        let k = hash3(noise_seed, vi as u64, pixel);
                        sigma * gaussian_from(k, hash3(k, 1, 2))
                    } else {
                        0.0
                    };
                    out.push(Shot {
                        p: cam.centre + dir * (h.s + noise),
                        n: h.n,
                        label: h.label,
                        view: vi as u32,
                        cos_inc,
                    });
                }
                out
            })
            .collect();
        for r in rows {
            all.extend(r);
        }
    }
    all
}

/// Outliers as the saddle's sensor makes them ([`outlier_points`]): half in the bounding box,
/// half mixed pixels along their camera's ray.
pub fn outliers(
    shots: &[Shot],
    cams: &[Camera],
    count: usize,
    rng: &mut Xoshiro256pp,
) -> Vec<Shot> {
    let camera = |i: usize| cams[shots[i].view as usize].centre;
    outlier_points(shots.len(), |i| shots[i].p, camera, count, rng)
        .into_iter()
        .map(|o| Shot {
            p: o.p,
            n: o.n,
            label: label::OUTLIER,
            view: o.source.map_or(u32::MAX, |i| shots[i].view),
            cos_inc: o.source.map_or(1.0, |i| shots[i].cos_inc),
        })
        .collect()
}

/// Lift of the probe points off their surface (mm): clears the surface's own hit.
const PROBE_LIFT: f64 = 0.05;

/// The visibility of truth point `p` (see [`super`]'s module doc).
pub fn visible(
    scene: &dyn Scene,
    cams: &[Camera],
    cfg: &SynthConfig,
    p: &Point3<f64>,
    n1: &Vector3<f64>,
    n2: &Vector3<f64>,
    probe: [f64; 2],
) -> bool {
    let cos_max = cfg.max_incidence_deg.to_radians().cos();
    let probes: Vec<(Point3<f64>, Vector3<f64>)> = [(n1, n2, probe[0]), (n2, n1, probe[1])]
        .iter()
        .map(|&(ni, nj, d)| {
            let a = nj - ni * nj.dot(ni);
            let a = if a.norm() > 1e-9 { a.normalize() } else { *nj };
            (p + a * d + ni * PROBE_LIFT, *ni)
        })
        .collect();
    cams.iter().any(|cam| {
        probes.iter().all(|(q, n)| {
            let dir = (q - cam.centre).normalize();
            // The lifted probe stands PROBE_LIFT above its surface: the hit is just beyond it.
            let seen_by = |from: &Point3<f64>| {
                let d = q - from;
                let dist = d.norm();
                let dir = d / dist;
                -n.dot(&dir) >= cos_max && scene.hit(from, &dir).is_none_or(|h| h.s >= dist - 1e-3)
            };
            cam.in_view(&dir) && seen_by(&cam.centre) && cam.projector.as_ref().is_none_or(seen_by)
        })
    })
}

/// Base colour by label (steel greys, a wooden table, red clamps).
const COLOURS: [[f64; 3]; 6] = [
    [150.0, 152.0, 158.0],
    [120.0, 126.0, 138.0],
    [140.0, 105.0, 70.0],
    [175.0, 160.0, 120.0],
    [128.0, 128.0, 128.0],
    [200.0, 40.0, 30.0],
];

/// The scan as a cloud in the scanner frame (mm): colours if `rgb`, normals if `normals`,
/// scalars `label` and `view` if `labels`.
pub fn cloud(
    cfg: &SynthConfig,
    pose: &Isometry3<f64>,
    shots: &[Shot],
) -> Result<seamflow_core::PointCloud, SynthError> {
    let internal = |e: seamflow_core::cloud::CloudError| SynthError::Scene(e.to_string());
    let pts = shots.iter().map(|s| (pose * s.p).cast::<f32>()).collect();
    let mut c = seamflow_core::PointCloud::from_points(pts);
    if cfg.rgb {
        let colours = shots
            .iter()
            .enumerate()
            .map(|(i, s)| {
                let base = COLOURS[s.label as usize];
                let shade = 0.3 + 0.7 * s.cos_inc.clamp(0.0, 1.0);
                let jitter = 12.0 * (unit_f64(hash3(cfg.seed, 7, i as u64)) - 0.5);
                base.map(|b| (b * shade + jitter).clamp(0.0, 255.0) as u8)
            })
            .collect();
        c = c.with_colors(colours).map_err(internal)?;
    }
    if cfg.normals {
        let normals = shots
            .iter()
            .map(|s| (pose.rotation * s.n).cast::<f32>())
            .collect();
        c = c.with_normals(normals).map_err(internal)?;
    }
    if cfg.labels {
        let labels = shots.iter().map(|s| f32::from(s.label)).collect();
        c = crate::synth::sensor::with_label_view(c, labels, shots.iter().map(|s| s.view))
            .map_err(internal)?;
    }
    Ok(c)
}
