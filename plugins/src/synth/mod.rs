//! Synthetic saddle-joint scans with analytic ground truth (`seamflow synth`, METHOD.md §0, §8).
//!
//! [`generate`] turns a [`SynthConfig`] into a [`SynthCase`]: a multi-view scan, the exact seam
//! (the intersection of the two outer surfaces, dense and closed, with both surface normals at
//! every point) and the true cylinders, all in the scanner frame, plus [`SynthMeta`] for
//! `meta.json`. The case is a pure function of the config (including its seed).
//!
//! - [`config`]: the config and its checks.
//! - [`geometry`]: the joint, the seam solver, the ray caster.
//! - [`warp`]: a bent or dented main pipe and an oval branch, solved numerically.
//! - [`joints`]: pipe on plate, plate–plate joints, the single-view real-like sensor, per-point
//!   visibility (issue 11); `joint`/`sensor` configs other than the multi-view saddle.
//! - [`sensor`]: cameras, noise, misregistration, outliers.
//! - [`mod@suite`]: the named benchmark cases.
//! - [`mod@write`]: `truth.csv`, `meta.json`, a case folder.
//! - [`stage`]: the `SynthScan` source stage.
//!
//! **The truth is the root line.** With a fit-up gap the branch's coped end stands off the
//! main pipe by `gap` along its axis; the truth is still the branch's outer cylinder extended
//! through the gap and intersected with the main pipe's outer surface — the line on the main
//! pipe where the weld's root goes, which the torch must track. It lies on the main pipe's
//! scanned surface, at the foot of the (extended) branch wall. Tack welds do not change it.
//!
//! Modelling limits: pipes are thin-walled shells with opaque, unscanned end caps (a
//! structured-light bore usually returns no data); the branch's coped end face and the pipe
//! bores are not scanned; noise is constant along the ray (no incidence-angle dependence).

pub mod config;
pub mod geometry;
pub mod joints;
pub mod sensor;
pub mod stage;
pub mod suite;
pub mod warp;
pub mod write;

use crate::saddle::PipeModel;
use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
use seamflow_core::PointCloud;
use seamflow_core::value::{Cylinder, Polyline};
use serde::{Deserialize, Serialize};

pub use config::{PoseMode, SynthConfig, SynthError};
pub use geometry::{Joint, Label};
pub use suite::{quick_suite, suite};
pub use write::{write_case, write_meta_json, write_suite, write_truth_csv};

use geometry::{SeamPoint, Tack};
use seamflow_core::rng::{Random, Xoshiro256pp, stream_seed};
use sensor::{Rig, Sample, View};

/// One synthetic case: the scan and its ground truth, all in the scanner frame.
#[derive(Debug, Clone)]
pub struct SynthCase {
    /// The merged multi-view scan (outliers appended after the surface points).
    pub scan: PointCloud,
    /// The exact seam: closed, dense, with `normals_main` (n1) and `normals_branch` (n2).
    pub truth: Polyline,
    /// A bevelled branch's groove edges, point for point with `truth` (the root): the bevel's
    /// top edge on the branch, and the main pipe's point under it along the main's normal at
    /// the root (`synth::warp`). `None` without a bevel.
    pub groove: Option<[Polyline; 2]>,
    /// The true cylinders (for an oval main pipe: the nominal circle of radius R).
    pub pipes: PipeModel,
    pub meta: SynthMeta,
}

/// Everything about a case that is not a point: written as `meta.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SynthMeta {
    pub generator: String,
    pub config: SynthConfig,
    pub seed: u64,
    /// Part frame → scanner frame.
    pub pose: PoseMeta,
    pub main: MainMeta,
    pub branch: BranchMeta,
    pub table: Option<TableMeta>,
    pub counts: Counts,
    pub views: Vec<ViewMeta>,
    pub tacks: Vec<TackMeta>,
    pub truth: TruthMeta,
    /// The pixel footprint used at `view_distance` (mm); chosen from `target_points` if set.
    pub point_spacing: f64,
}

/// A rigid transform, as a unit quaternion (w, x, y, z), a translation and the 4 × 4 matrix
/// (row-major).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseMeta {
    pub rotation_wxyz: [f64; 4],
    pub translation: [f64; 3],
    pub matrix: [[f64; 4]; 4],
}

impl PoseMeta {
    fn of(iso: &Isometry3<f64>) -> Self {
        let q = iso.rotation.quaternion();
        let h = iso.to_homogeneous();
        let mut matrix = [[0.0; 4]; 4];
        for (i, row) in matrix.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = h[(i, j)];
            }
        }
        Self {
            rotation_wxyz: [q.w, q.i, q.j, q.k],
            translation: iso.translation.vector.into(),
            matrix,
        }
    }

    /// The transform back as an isometry.
    pub fn isometry(&self) -> Isometry3<f64> {
        let [w, x, y, z] = self.rotation_wxyz;
        Isometry3::from_parts(
            Translation3::from(Vector3::from(self.translation)),
            UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z)),
        )
    }
}

/// The main pipe in the scanner frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MainMeta {
    /// The axis point nearest the branch axis.
    pub axis_point: [f64; 3],
    pub axis_dir: [f64; 3],
    /// Nominal radius R = (a + b)/2.
    pub radius: f64,
    /// Ellipse semi-axes [a, b] (equal without ovality).
    pub semi_axes: [f64; 2],
    /// Direction of semi-axis a.
    pub major_dir: [f64; 3],
    /// Extent along the axis, from `axis_point` (mm).
    pub axis_range: [f64; 2],
}

/// The branch pipe in the scanner frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BranchMeta {
    /// The axis point nearest the main axis (the axes' common perpendicular's foot).
    pub axis_point: [f64; 3],
    pub axis_dir: [f64; 3],
    pub radius: f64,
    /// Free end: `axis_point + length · axis_dir`.
    pub length: f64,
    pub gap: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TableMeta {
    pub point: [f64; 3],
    pub normal: [f64; 3],
    pub size: f64,
}

/// Point counts by surface and by view.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Counts {
    pub total: usize,
    pub main: usize,
    pub branch: usize,
    pub table: usize,
    pub tack: usize,
    pub outliers: usize,
    pub per_view: Vec<usize>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ViewMeta {
    /// Camera centre (scanner frame, where it was, before its registration error).
    pub camera: [f64; 3],
    pub target: [f64; 3],
    pub misreg_angle_deg: f64,
    pub misreg_shift: f64,
    /// The registration error as it acts on this view's points in the scanner frame.
    pub misreg: PoseMeta,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TackMeta {
    /// Angle around the branch axis (deg), the truth's parameter.
    pub phi_deg: f64,
    pub centre: [f64; 3],
    /// Full length along the seam, width across, height above the corner (mm).
    pub length: f64,
    pub width: f64,
    pub height: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TruthMeta {
    pub points: usize,
    pub length: f64,
    pub max_spacing: f64,
    pub closed: bool,
}

const GENERATOR: &str = concat!("seamflow-synth ", env!("CARGO_PKG_VERSION"));

/// Make the case `cfg` describes. Invalid configs give [`SynthError::Config`] naming the field.
pub fn generate(cfg: &SynthConfig) -> Result<SynthCase, SynthError> {
    cfg.validate()?;
    cfg.validate_joint()?;
    if joints::handles(cfg) {
        return Err(SynthError::config(
            "joint",
            "this joint or sensor is made by `synth::joints::generate` (a JointCase)",
        ));
    }
    let seed = cfg.seed;
    let mut joint = Joint::new(cfg)?;
    let truth = joint.truth(cfg.truth_spacing, 3600);
    if truth.len() < 3600 {
        return Err(SynthError::Scene(
            "the seam could not be solved all round".into(),
        ));
    }
    joint.tacks = place_tacks(&joint, cfg, &mut Xoshiro256pp::stream(seed, "tacks"));

    let n_truth = truth.len() as f64;
    let target = Point3::from(truth.iter().map(|s| s.p.coords).sum::<Vector3<f64>>() / n_truth);
    let rig = Rig {
        views: cfg.views,
        distance: cfg.view_distance,
        elevation_deg: cfg.view_elevation_deg,
        span_deg: cfg.view_azimuth_span_deg,
        jitter_deg: cfg.view_jitter_deg,
        fov_deg: cfg.fov_deg,
        misreg_rot_deg: cfg.misreg_rot_deg,
        misreg_trans: cfg.misreg_trans,
    };
    let views = sensor::place_views(
        &rig,
        target,
        &mut Xoshiro256pp::stream(seed, "cameras"),
        &mut Xoshiro256pp::stream(seed, "misreg"),
    );
    for (i, v) in views.iter().enumerate() {
        let below_table = joint.table.is_some_and(|(z, _, _)| v.camera.z <= z);
        if joint.inside_pipes(&v.camera)
            || below_table
            || joint.tacks.iter().any(|t| t.contains(&v.camera))
        {
            return Err(SynthError::config(
                "view_distance",
                format!(
                    "camera {i} at {} mm is inside the part or below the table",
                    cfg.view_distance
                ),
            ));
        }
    }

    let spacing = pixel_spacing(cfg, &joint, &views, &rig)?;
    let samples = sensor::scan(
        &joint,
        &views,
        &rig,
        spacing,
        cfg.noise_sigma,
        stream_seed(seed, "noise"),
    );
    if samples.is_empty() {
        return Err(SynthError::Scene(
            "no camera sees any surface (check fov_deg, view_distance, view_elevation_deg)".into(),
        ));
    }
    let n_out = (cfg.outlier_fraction * samples.len() as f64).round() as usize;
    let extra = sensor::outliers(
        &samples,
        &views,
        n_out,
        &mut Xoshiro256pp::stream(seed, "outliers"),
    );

    let pose = draw_pose(cfg);

    let counts = count(&samples, &extra, cfg.views);
    let scan = build_cloud(cfg, &pose, samples.iter().chain(extra.iter()), counts.total)?;
    let truth_line = truth_polyline(&truth, &pose);
    let groove = groove_polylines(&joint, &truth, &pose)?;
    let pipes = pipe_model(cfg, &joint, &pose, &counts);
    let meta = SynthMeta {
        generator: GENERATOR.to_string(),
        config: cfg.clone(),
        seed,
        pose: PoseMeta::of(&pose),
        main: MainMeta {
            axis_point: (pose * Point3::origin()).coords.into(),
            axis_dir: (pose.rotation * Vector3::x()).into(),
            radius: cfg.main_radius,
            semi_axes: [joint.a, joint.b],
            major_dir: (pose.rotation * joint.m).into(),
            axis_range: [joint.x_lo, joint.x_hi],
        },
        branch: BranchMeta {
            axis_point: (pose * joint.c).coords.into(),
            axis_dir: (pose.rotation * joint.d).into(),
            radius: joint.r,
            length: joint.len,
            gap: joint.gap,
        },
        table: joint.table.map(|(z, c, half)| TableMeta {
            point: (pose * Point3::new(c[0], c[1], z)).coords.into(),
            normal: (pose.rotation * Vector3::z()).into(),
            size: 2.0 * half,
        }),
        counts,
        views: views.iter().map(|v| view_meta(v, &pose)).collect(),
        tacks: joint
            .tacks
            .iter()
            .map(|t| TackMeta {
                phi_deg: t.phi.to_degrees(),
                centre: (pose * t.centre).coords.into(),
                length: 2.0 * t.semi[0],
                width: 2.0 * t.semi[2],
                height: t.semi[1],
            })
            .collect(),
        truth: TruthMeta {
            points: truth_line.points.len(),
            length: truth_line.length(),
            max_spacing: max_spacing(&truth_line),
            closed: true,
        },
        point_spacing: spacing,
    };
    Ok(SynthCase {
        scan,
        truth: truth_line,
        groove,
        pipes,
        meta,
    })
}

/// The part → scanner pose: identity, or a uniform rotation and a translation in the cube of
/// half-size `pose_translation` (its own random stream).
pub(crate) fn draw_pose(cfg: &SynthConfig) -> Isometry3<f64> {
    match cfg.pose {
        PoseMode::Identity => Isometry3::identity(),
        PoseMode::Random => {
            let mut r = Xoshiro256pp::stream(cfg.seed, "pose");
            let rot = r.rotation();
            let h = cfg.pose_translation;
            let t = Vector3::new(r.range(-h, h), r.range(-h, h), r.range(-h, h));
            Isometry3::from_parts(Translation3::from(t), rot)
        }
    }
}

/// The pixel footprint: as configured, or solved for `target_points` from a coarse pass
/// (hits scale as 1/spacing²).
fn pixel_spacing(
    cfg: &SynthConfig,
    joint: &Joint,
    views: &[View],
    rig: &Rig,
) -> Result<f64, SynthError> {
    if cfg.target_points == 0 {
        return Ok(cfg.point_spacing);
    }
    let side = 2.0 * (0.5 * cfg.fov_deg.to_radians()).tan() * cfg.view_distance;
    // A coarse grid with about target/8 rays in all.
    let coarse = side * (8.0 * cfg.views as f64 / cfg.target_points as f64).sqrt();
    let hits = sensor::count_hits(joint, views, rig, coarse);
    if hits == 0 {
        return Err(SynthError::Scene(
            "no camera sees any surface (check fov_deg, view_distance, view_elevation_deg)".into(),
        ));
    }
    let spacing = coarse * (hits as f64 / cfg.target_points as f64).sqrt();
    if cfg.rays_at(spacing) > config::MAX_RAYS {
        return Err(SynthError::config(
            "target_points",
            format!(
                "{} points need {:.3e} rays (limit {:.0e}); ask for fewer points or a smaller fov_deg",
                cfg.target_points,
                cfg.rays_at(spacing),
                config::MAX_RAYS
            ),
        ));
    }
    Ok(spacing)
}

/// Tack welds spread evenly round the seam (random start, jitter of ±¼ step), sizes ±20 %.
fn place_tacks(joint: &Joint, cfg: &SynthConfig, rng: &mut Xoshiro256pp) -> Vec<Tack> {
    let n = cfg.tacks;
    if n == 0 {
        return Vec::new();
    }
    let tau = std::f64::consts::TAU;
    let step = tau / n as f64;
    let phi0 = rng.range(0.0, tau);
    (0..n)
        .filter_map(|i| {
            let phi = (phi0 + step * (i as f64 + rng.range(-0.25, 0.25))).rem_euclid(tau);
            let s = joint.seam(phi)?;
            let h = 1e-4;
            let along = (joint.seam(phi + h)?.p - joint.seam(phi - h)?.p).normalize();
            let bis = (s.n_main + s.n_branch).normalize();
            let across = along.cross(&bis).normalize();
            let along = bis.cross(&across);
            let scale = |rng: &mut Xoshiro256pp| rng.range(0.8, 1.2);
            let semi = [
                0.5 * cfg.tack_length * scale(rng),
                cfg.tack_height * scale(rng),
                0.5 * cfg.tack_width * scale(rng),
            ];
            Some(Tack {
                centre: s.p,
                axes: [along, bis, across],
                semi,
                phi,
            })
        })
        .collect()
}

fn count(samples: &[Sample], extra: &[Sample], views: usize) -> Counts {
    let mut c = Counts {
        total: samples.len() + extra.len(),
        main: 0,
        branch: 0,
        table: 0,
        tack: 0,
        outliers: extra.len(),
        per_view: vec![0; views],
    };
    for s in samples {
        match s.label {
            Label::Main => c.main += 1,
            Label::Branch => c.branch += 1,
            Label::Table => c.table += 1,
            Label::Tack => c.tack += 1,
            Label::Outlier => c.outliers += 1,
        }
        if let Some(v) = c.per_view.get_mut(s.view as usize) {
            *v += 1;
        }
    }
    c
}

fn build_cloud<'a>(
    cfg: &SynthConfig,
    pose: &Isometry3<f64>,
    samples: impl Iterator<Item = &'a Sample> + Clone,
    total: usize,
) -> Result<PointCloud, SynthError> {
    let to_f32 = |p: Point3<f64>| Point3::new(p.x as f32, p.y as f32, p.z as f32);
    let mut points = Vec::with_capacity(total);
    points.extend(samples.clone().map(|s| to_f32(pose * s.p)));
    let mut cloud = PointCloud::from_points(points);
    let internal = |e: seamflow_core::cloud::CloudError| SynthError::Scene(e.to_string());
    if cfg.normals {
        let normals = samples
            .clone()
            .map(|s| (pose.rotation * s.n).cast::<f32>())
            .collect();
        cloud = cloud.with_normals(normals).map_err(internal)?;
    }
    if cfg.labels {
        let labels = samples.clone().map(|s| s.label as u8 as f32).collect();
        cloud =
            sensor::with_label_view(cloud, labels, samples.map(|s| s.view)).map_err(internal)?;
    }
    Ok(cloud)
}

fn truth_polyline(truth: &[SeamPoint], pose: &Isometry3<f64>) -> Polyline {
    Polyline::new(truth.iter().map(|s| pose * s.p).collect(), true).with_normals(
        truth.iter().map(|s| pose.rotation * s.n_main).collect(),
        truth.iter().map(|s| pose.rotation * s.n_branch).collect(),
    )
}

/// The groove edges at every truth point of a bevelled joint, in the scanner frame.
fn groove_polylines(
    joint: &Joint,
    truth: &[SeamPoint],
    pose: &Isometry3<f64>,
) -> Result<Option<[Polyline; 2]>, SynthError> {
    if joint.warp.as_ref().and_then(|w| w.bevel.as_ref()).is_none() {
        return Ok(None);
    }
    let mut top = Vec::with_capacity(truth.len());
    let mut under = Vec::with_capacity(truth.len());
    for s in truth {
        let (a, b) = joint.groove_edges(s).ok_or_else(|| {
            SynthError::Scene(format!(
                "the groove edge at φ = {:.2}° misses the main pipe",
                s.phi.to_degrees()
            ))
        })?;
        top.push(pose * a);
        under.push(pose * b);
    }
    Ok(Some([Polyline::new(top, true), Polyline::new(under, true)]))
}

fn pipe_model(
    cfg: &SynthConfig,
    joint: &Joint,
    pose: &Isometry3<f64>,
    counts: &Counts,
) -> PipeModel {
    PipeModel {
        main: Cylinder {
            point: pose * Point3::origin(),
            axis: Unit::new_normalize(pose.rotation * Vector3::x()),
            radius: cfg.main_radius,
            rmse: 0.0,
            inliers: counts.main,
        },
        branch: Cylinder {
            point: pose * joint.c,
            axis: Unit::new_normalize(pose.rotation * joint.d),
            radius: joint.r,
            rmse: 0.0,
            inliers: counts.branch,
        },
    }
}

fn view_meta(v: &View, pose: &Isometry3<f64>) -> ViewMeta {
    ViewMeta {
        camera: (pose * v.camera).coords.into(),
        target: (pose * v.target).coords.into(),
        misreg_angle_deg: v.misreg_angle_deg,
        misreg_shift: v.misreg_shift,
        misreg: PoseMeta::of(&(pose * v.misreg * pose.inverse())),
    }
}

fn max_spacing(line: &Polyline) -> f64 {
    let n = line.points.len();
    (0..n)
        .map(|i| (line.points[(i + 1) % n] - line.points[i]).norm())
        .fold(0.0, f64::max)
}

#[cfg(test)]
mod tests;
#[cfg(test)]
mod warp_tests;
