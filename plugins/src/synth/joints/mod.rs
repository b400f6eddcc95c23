//! Synthetic truth for the joints beside the saddle, and a real-like sensor (issue 11, item 7).
//!
//! [`generate`] turns a [`SynthConfig`] whose `joint` is not the multi-view saddle into a
//! [`JointCase`]: the scan (mm, scanner frame), the exact seam curves with per-point
//! visibility, and [`JointMeta`] (the surfaces with their roles, the cameras, the counts).
//!
//! - [`solid`]: convex solids (half-spaces ∩ a cylinder) and their ray entry.
//! - [`build`]: the joints as unions of solids, with their analytic seams.
//! - [`sensor`]: cameras, projector shadows, grazing dropout, noise, colours, outliers.
//! - [`mod@write`]: `scan.pcd|ply`, `truth*.csv` with a `visible` column, `meta.json`.
//!
//! **Joints** (part frame: the base plate's top face is z = 0, +z up):
//! - `pipe_on_plate`: a set-on tube (radius `branch_radius`, length `branch_length`, tilt
//!   `tube_tilt_deg` about y) standing on the plate; seam: the tube's outer cylinder ∩ the
//!   plate's top plane, a circle or (tilted) an ellipse, closed.
//! - `tee`: a web plate standing on the middle of the base plate, its full width; seams: the two
//!   fillet lines `seam` (−x side) and `seam_far` (+x side), open where the plates end. With
//!   `bend_deg` the web is two mitred segments and each seam is a two-segment polyline.
//! - `corner`: the web at the base plate's +x end, outer faces flush; seam: the inside corner.
//! - `lap`: a second plate (thickness `plate_thickness`) lying on the base from x = 0 to 3/4 of
//!   `plate_length` past it; seams: `seam`, its edge face on the base's top (seen from above),
//!   and `seam_under`, the base's end face under the upper plate (facing down: not visible).
//! - `saddle` with `sensor: "single_view"`: the saddle joint of [`super::geometry`], one view.
//!
//! **Visibility** (the column `visible` of every truth file). Let p be a truth point, n₁ and n₂
//! the outward normals of the two surfaces there, δᵢ = min(`visibility_probe`, half the face's
//! extent away from the seam). On surface i the probe point is qᵢ = p + δᵢ·aᵢ + 0.05 mm·nᵢ, where
//! aᵢ is n_j projected onto surface i's tangent plane and normalised — the direction along
//! surface i away from the seam. p is **visible** when for some view both q₁ and q₂ are
//! (a) inside the camera's field of view, (b) met at an incidence within
//! `max_incidence_deg` from the camera and from the projector (if any), and (c) not hidden:
//! the first hit of the ray from the camera, and from the projector, towards qᵢ is not nearer
//! than qᵢ (minus 1 µm). So a visible point has measured points on both sides within about δ;
//! an invisible one lacks at least one side (shadow, occlusion, grazing, outside the image).
//!
//! Modelling limits: solids are opaque with scanned end caps (a tube's bore is not modelled);
//! no fit-up gap, tacks or ovality outside the saddle; the multi-view sensor here has no
//! misregistration or view jitter (the saddle's own multi-view path has both).

pub mod build;
pub mod sensor;
pub mod solid;
pub mod write;

use std::collections::BTreeMap;

use nalgebra::{Isometry3, Point3, Vector3};
use seamflow_core::PointCloud;
use serde::{Deserialize, Serialize};

use super::config::{SynthConfig, SynthError};
use super::geometry::Joint;
use super::{GENERATOR, PoseMeta};
use seamflow_core::rng::{Xoshiro256pp, stream_seed};

pub use write::write_joint_case;

/// The joint a case shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JointKind {
    Saddle,
    PipeOnPlate,
    Tee,
    Corner,
    Lap,
}

/// The sensor model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SensorKind {
    MultiView,
    SingleView,
}

/// Unit of the written scan.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ScanUnits {
    Mm,
    M,
}

impl ScanUnits {
    /// File units per mm.
    pub fn per_mm(self) -> f64 {
        match self {
            ScanUnits::Mm => 1.0,
            ScanUnits::M => 1e-3,
        }
    }
}

/// File format of the written scan.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ScanFormat {
    Ply,
    Pcd,
}

/// Point labels (the scalar `label` with `labels: true`): the saddle's 0–4, plus clamps.
pub mod label {
    /// Main pipe, or the base plate.
    pub const PART_A: u8 = 0;
    /// Branch pipe, tube, web or upper lap plate.
    pub const PART_B: u8 = 1;
    pub const TABLE: u8 = 2;
    pub const TACK: u8 = 3;
    pub const OUTLIER: u8 = 4;
    pub const CLAMP: u8 = 5;
    pub const NAMES: [&str; 6] = ["part_a", "part_b", "table", "tack", "outlier", "clamp"];
}

/// A ray's first hit.
#[derive(Debug, Clone, Copy)]
pub struct Hit {
    pub s: f64,
    /// Outward unit normal.
    pub n: Vector3<f64>,
    pub label: u8,
}

/// Something rays can be cast against (part frame, mm).
pub trait Scene: Sync {
    fn hit(&self, o: &Point3<f64>, dir: &Vector3<f64>) -> Option<Hit>;
    /// Whether `p` is inside a solid (cameras must not be).
    fn contains(&self, p: &Point3<f64>) -> bool;
}

impl Scene for Joint {
    fn hit(&self, o: &Point3<f64>, dir: &Vector3<f64>) -> Option<Hit> {
        self.raycast(o, dir).map(|(s, l, n)| Hit {
            s,
            n,
            label: l as u8,
        })
    }
    fn contains(&self, p: &Point3<f64>) -> bool {
        self.inside_pipes(p)
            || self.tacks.iter().any(|t| t.contains(p))
            || self.table.is_some_and(|(z, _, _)| p.z <= z)
    }
}

/// One exact seam curve in the part frame (or, in a [`JointCase`], the scanner frame).
#[derive(Debug, Clone, PartialEq)]
pub struct TruthCurve {
    /// `seam` for the primary curve (`truth.csv`), else the suffix of `truth_<name>.csv`.
    pub name: String,
    pub points: Vec<Point3<f64>>,
    /// Outward normals of surface 1 (the base plate / main pipe) and surface 2.
    pub n1: Vec<Vector3<f64>>,
    pub n2: Vec<Vector3<f64>>,
    pub closed: bool,
    /// Probe distance on surface 1 and 2 (mm), see the module doc.
    pub probe: [f64; 2],
    /// Per point: visible by the module doc's definition.
    pub visible: Vec<bool>,
}

impl TruthCurve {
    pub fn length(&self) -> f64 {
        let n = self.points.len();
        let open: f64 = self.points.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
        if self.closed && n > 1 {
            open + (self.points[0] - self.points[n - 1]).norm()
        } else {
            open
        }
    }

    fn transformed(&self, pose: &Isometry3<f64>) -> Self {
        Self {
            points: self.points.iter().map(|p| pose * p).collect(),
            n1: self.n1.iter().map(|n| pose.rotation * n).collect(),
            n2: self.n2.iter().map(|n| pose.rotation * n).collect(),
            ..self.clone()
        }
    }
}

/// One analytic surface of the joint, with its role (scanner frame).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SurfaceMeta {
    /// `base_top`, `tube`, `web_face`, `main_pipe`, `branch_pipe`, …
    pub role: String,
    /// `plane` or `cylinder`.
    pub kind: String,
    /// A point of the plane, or of the cylinder's axis.
    pub point: [f64; 3],
    /// The plane's outward normal, or the cylinder's axis direction.
    pub direction: [f64; 3],
    /// Cylinder radius (mm); 0 for a plane.
    pub radius: f64,
}

/// A camera (and its projector) in the scanner frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraMeta {
    pub centre: [f64; 3],
    pub target: [f64; 3],
    pub projector: Option<[f64; 3]>,
    pub points: usize,
}

/// One truth file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CurveMeta {
    pub name: String,
    pub file: String,
    pub points: usize,
    pub length: f64,
    pub closed: bool,
    pub visible_fraction: f64,
    pub probe: [f64; 2],
}

/// `meta.json` of a joint case.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointMeta {
    pub generator: String,
    pub config: SynthConfig,
    pub seed: u64,
    pub joint: JointKind,
    pub sensor: SensorKind,
    /// Part frame → scanner frame.
    pub pose: PoseMeta,
    /// Unit of the scan file; the truth files and everything here are in mm.
    pub scan_units: ScanUnits,
    pub surfaces: Vec<SurfaceMeta>,
    pub cameras: Vec<CameraMeta>,
    /// Points by label name (see [`label::NAMES`]).
    pub counts: BTreeMap<String, usize>,
    pub total_points: usize,
    pub curves: Vec<CurveMeta>,
    /// Pixel footprint at `view_distance` (mm).
    pub point_spacing: f64,
    /// The visibility rule, in one sentence.
    pub visibility: String,
}

/// A joint case: scan (mm, scanner frame), truth curves (the first is `truth.csv`), meta.
#[derive(Debug, Clone)]
pub struct JointCase {
    pub scan: PointCloud,
    pub curves: Vec<TruthCurve>,
    pub meta: JointMeta,
}

const VISIBILITY: &str = "visible = from one view, camera and projector both see (in view, within \
                          max_incidence_deg, unoccluded) each surface at min(visibility_probe, \
                          half the face) from the seam";

/// Whether `cfg` is made here rather than by [`super::generate`].
pub fn handles(cfg: &SynthConfig) -> bool {
    cfg.joint != JointKind::Saddle || cfg.sensor == SensorKind::SingleView
}

impl SynthConfig {
    /// Checks of the issue-11 fields.
    pub fn validate_joint(&self) -> Result<(), SynthError> {
        for (field, v) in [
            ("plate_length", self.plate_length),
            ("plate_width", self.plate_width),
            ("plate_thickness", self.plate_thickness),
            ("web_height", self.web_height),
            ("web_thickness", self.web_thickness),
            ("visibility_probe", self.visibility_probe),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(SynthError::config(
                    field,
                    format!("must be > 0 mm, got {v}"),
                ));
            }
        }
        for (field, v, hi) in [
            ("bend_deg", self.bend_deg, 60.0),
            ("tube_tilt_deg", self.tube_tilt_deg, 60.0),
            ("max_incidence_deg", self.max_incidence_deg, 89.0),
        ] {
            if !(v.is_finite() && (0.0..=hi).contains(&v)) {
                return Err(SynthError::config(
                    field,
                    format!("must be in [0, {hi}] deg, got {v}"),
                ));
            }
        }
        if !(self.projector_baseline.is_finite() && self.projector_baseline >= 0.0) {
            return Err(SynthError::config(
                "projector_baseline",
                format!("must be ≥ 0 mm, got {}", self.projector_baseline),
            ));
        }
        if !self.view_azimuth_deg.is_finite() {
            return Err(SynthError::config("view_azimuth_deg", "must be finite"));
        }
        if self.clamps > 4 {
            return Err(SynthError::config(
                "clamps",
                format!("at most 4, got {}", self.clamps),
            ));
        }
        let plate_joint = !matches!(self.joint, JointKind::Saddle);
        if self.clamps > 0 && !plate_joint {
            return Err(SynthError::config(
                "clamps",
                "clamps stand on a base plate: use a plate joint (pipe_on_plate, tee, corner, lap)",
            ));
        }
        if self.bend_deg > 0.0 && self.joint != JointKind::Tee {
            return Err(SynthError::config(
                "bend_deg",
                "applies to joint \"tee\" only",
            ));
        }
        if !handles(self)
            && (self.units != ScanUnits::Mm || self.format != ScanFormat::Ply || self.rgb)
        {
            return Err(SynthError::config(
                "units",
                "units, format and rgb other than mm/ply/false need sensor \"single_view\" or a \
                 joint other than the saddle",
            ));
        }
        if self.projector_baseline > 0.0 && !handles(self) {
            return Err(SynthError::config(
                "projector_baseline",
                "needs sensor \"single_view\" or a joint other than the saddle",
            ));
        }
        Ok(())
    }
}

/// Make the joint case `cfg` describes (see the module doc). Errors name the field.
pub fn generate(cfg: &SynthConfig) -> Result<JointCase, SynthError> {
    cfg.validate()?;
    cfg.validate_joint()?;
    let seed = cfg.seed;
    let built = build::build(cfg)?;
    let target = {
        let c = &built.curves[0];
        Point3::from(
            c.points.iter().map(|p| p.coords).sum::<Vector3<f64>>() / c.points.len() as f64,
        )
    };
    let cams = sensor::cameras(cfg, target);
    for (i, c) in cams.iter().enumerate() {
        for (what, p) in
            std::iter::once(("camera", c.centre)).chain(c.projector.map(|p| ("projector", p)))
        {
            if built.scene.contains(&p) {
                return Err(SynthError::config(
                    "view_distance",
                    format!(
                        "{what} {i} at {} mm is inside the part, a clamp or the table",
                        cfg.view_distance
                    ),
                ));
            }
        }
    }
    let scene: &dyn Scene = built.scene.as_ref();
    let mut shots = sensor::scan(scene, &cams, cfg, stream_seed(seed, "noise"));
    if shots.is_empty() {
        return Err(SynthError::Scene(
            "the camera sees no surface (check fov_deg, view_distance, view_elevation_deg, view_azimuth_deg)".into(),
        ));
    }
    let n_out = (cfg.outlier_fraction * shots.len() as f64).round() as usize;
    let extra = sensor::outliers(
        &shots,
        &cams,
        n_out,
        &mut Xoshiro256pp::stream(seed, "outliers"),
    );
    shots.extend(extra);

    let mut curves = built.curves;
    for c in &mut curves {
        c.visible = c
            .points
            .iter()
            .zip(c.n1.iter().zip(&c.n2))
            .map(|(p, (n1, n2))| sensor::visible(scene, &cams, cfg, p, n1, n2, c.probe))
            .collect();
    }

    let pose = super::draw_pose(cfg);
    let scan = sensor::cloud(cfg, &pose, &shots)?;
    let mut counts = BTreeMap::new();
    for s in &shots {
        *counts
            .entry(label::NAMES[s.label as usize].to_string())
            .or_insert(0) += 1;
    }
    let per_cam = (0..cams.len())
        .map(|i| {
            shots
                .iter()
                .filter(|s| s.view == i as u32 && s.label != label::OUTLIER)
                .count()
        })
        .collect::<Vec<_>>();
    let curves: Vec<TruthCurve> = curves.iter().map(|c| c.transformed(&pose)).collect();
    let v3 = |v: Vector3<f64>| -> [f64; 3] { v.into() };
    let p3 = |p: Point3<f64>| -> [f64; 3] { (pose * p).coords.into() };
    let meta = JointMeta {
        generator: GENERATOR.to_string(),
        config: cfg.clone(),
        seed,
        joint: cfg.joint,
        sensor: cfg.sensor,
        pose: PoseMeta::of(&pose),
        scan_units: cfg.units,
        surfaces: built
            .surfaces
            .iter()
            .map(|s| SurfaceMeta {
                point: p3(Point3::from(s.point)),
                direction: v3(pose.rotation * Vector3::from(s.direction)),
                ..s.clone()
            })
            .collect(),
        cameras: cams
            .iter()
            .zip(&per_cam)
            .map(|(c, &n)| CameraMeta {
                centre: p3(c.centre),
                target: p3(c.target),
                projector: c.projector.map(p3),
                points: n,
            })
            .collect(),
        counts,
        total_points: shots.len(),
        curves: curves.iter().map(curve_meta).collect(),
        point_spacing: cfg.point_spacing,
        visibility: VISIBILITY.to_string(),
    };
    Ok(JointCase { scan, curves, meta })
}

/// The truth file a curve is written to.
pub fn curve_file(name: &str) -> String {
    if name == "seam" {
        "truth.csv".into()
    } else {
        format!("truth_{name}.csv")
    }
}

fn curve_meta(c: &TruthCurve) -> CurveMeta {
    CurveMeta {
        name: c.name.clone(),
        file: curve_file(&c.name),
        points: c.points.len(),
        length: c.length(),
        closed: c.closed,
        visible_fraction: c.visible.iter().filter(|&&v| v).count() as f64
            / c.visible.len().max(1) as f64,
        probe: c.probe,
    }
}

#[cfg(test)]
mod tests;
