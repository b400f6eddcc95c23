//! [`SynthConfig`]: everything that defines a synthetic case, and its checks.
//!
//! Lengths in mm, angles in degrees (converted to radians inside). Every field has a default
//! (a DN100 × DN50 tee scanned from four views), so a JSON config names only what differs.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

pub use super::joints::{JointKind, ScanFormat, ScanUnits, SensorKind};

/// What can go wrong when making or writing a synthetic case.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    /// A config value out of range; `field` is the [`SynthConfig`] field name.
    #[error("synth config: `{field}` {msg}")]
    Config { field: &'static str, msg: String },
    /// The geometry is valid but the sensor sees nothing usable.
    #[error("synth: {0}")]
    Scene(String),
    #[error("{path}: {msg}")]
    Io { path: PathBuf, msg: String },
}

impl SynthError {
    pub(crate) fn config(field: &'static str, msg: impl Into<String>) -> Self {
        SynthError::Config {
            field,
            msg: msg.into(),
        }
    }

    pub(crate) fn io(path: &std::path::Path, e: impl std::fmt::Display) -> Self {
        SynthError::Io {
            path: path.to_path_buf(),
            msg: e.to_string(),
        }
    }
}

/// Where the part sits in the scanner frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PoseMode {
    /// A rotation uniform on SO(3) and a translation uniform in a cube of half-size
    /// `pose_translation`: detectors must not assume "z is up".
    Random,
    /// The part frame is the scanner frame (main axis = x, table normal = z).
    Identity,
}

/// A synthetic saddle-joint scan.
///
/// **Part frame** (before the pose): the main pipe's axis is the x axis; the table (if any) is
/// the plane below it with normal +z; the branch axis has direction
/// `d = (cos α, 0, sin α)` (α = `axis_angle_deg`) and passes through `(0, axis_offset, 0)`,
/// the foot of the common perpendicular of the two axes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SynthConfig {
    // --- geometry ---
    /// Outer radius R of the main pipe (mm). Default 57.15 (DN100, 114.3 mm OD).
    pub main_radius: f64,
    /// Outer radius r of the branch pipe, 0 < r ≤ R (mm). Default 30.15 (DN50, 60.3 mm OD).
    pub branch_radius: f64,
    /// Angle between the axes (deg): 90 = tee, 45–60 = lateral. In (0, 90]. Default 90.
    pub axis_angle_deg: f64,
    /// Distance between the axes (mm), signed along the part frame's y: an eccentric nozzle.
    /// Requires |offset| + r ≤ the main pipe's half-width. Default 0.
    pub axis_offset: f64,
    /// Length of the main pipe, centred on the seam along the main axis (mm). Default 300.
    pub main_length: f64,
    /// Length of the branch from the main axis to its free end, along its axis (mm). Default 150.
    pub branch_length: f64,
    /// Branch wall thickness (mm): the main pipe is open (a bore) inside radius r − wall under
    /// the branch; it only shows through a fit-up gap. In (0, r). Default 3.9.
    pub branch_wall: f64,
    /// Main-pipe ovality (a − b)/R: the cross-section is an ellipse with semi-axes
    /// a = R(1 + o/2), b = R(1 − o/2). In [0, 0.2). Default 0.
    pub ovality: f64,
    /// Direction of the ellipse's major axis, from +z (up) towards +y, around the main axis
    /// (deg). Default 0.
    pub ovality_angle_deg: f64,
    /// Bend radius of the main pipe's axis (mm; see `super::warp`): 0 = straight, else the
    /// axis is an arc of this radius in the table's plane (a torus section), ≥ 5 × main_radius,
    /// and the pipe may not bend past 90° from the seam. Default 0.
    pub main_bend_radius: f64,
    /// Depth of a local dent in the main pipe (mm): a smooth radial depression (cos² profile)
    /// centred on the (undented) seam point at `dent_phi_deg`. 0 = none; at most 0.1 × R and
    /// 5 mm, and at most `dent_width` / 8 (a slope under 0.4). Default 0.
    pub dent_depth: f64,
    /// Diameter of the dent's footprint on the main pipe (mm), in [4, 2R]. Default 20.
    pub dent_width: f64,
    /// Where the dent sits: the branch angle φ of the seam point at its centre (deg; 0 = the
    /// branch frame's u side, 90 = +y). Default 0.
    pub dent_phi_deg: f64,
    /// Branch ovality (a − b)/r, like the main pipe's: the branch's cross-section is an ellipse
    /// with semi-axes r(1 ± o/2). In [0, 0.2). Default 0.
    pub branch_ovality: f64,
    /// Direction of the branch ellipse's major axis, from the branch frame's u towards v (+y)
    /// (deg). Default 0.
    pub branch_ovality_angle_deg: f64,
    /// Bevel of the branch end (weld preparation; see `super::warp`): the angle of the bevel
    /// face from the branch axis (deg). 0 = a square coped end; else in [15, 60] (shops use
    /// 30–45). The truth is then the groove root, where the bevel face meets the main pipe,
    /// with the groove's outer edges as extra truth curves. Default 0.
    pub bevel_angle_deg: f64,
    /// Slant width of the bevel face (mm, along the face): the root lies `bevel_width ·
    /// sin(angle)` inside the branch's outer surface. In [0.5, 5], and the inset must leave a
    /// root face (less than `branch_wall`). Default 2.
    pub bevel_width: f64,
    /// Fit-up gap (mm): the branch's coped end stands off the main pipe by this much along the
    /// branch axis. The truth stays the root line: the branch's outer cylinder, extended through
    /// the gap, intersected with the main pipe's outer surface. Default 0.
    pub gap: f64,
    /// Number of tack welds on the seam (ellipsoidal bumps), evenly spread with jitter. Default 0.
    pub tacks: usize,
    /// Tack length along the seam (mm). Default 4.
    pub tack_length: f64,
    /// Tack width across the seam (mm). Default 4.
    pub tack_width: f64,
    /// Tack height above the seam's corner, along the bisector of the two normals (mm). Default 1.5.
    pub tack_height: f64,
    /// The main pipe lies on a table (a plane tangent to its underside). Default true.
    pub table: bool,
    /// Side of the square table patch, centred under the joint (mm). Default 400.
    pub table_size: f64,
    // --- pose ---
    /// `"random"` or `"identity"`. Default random.
    pub pose: PoseMode,
    /// Half-size of the cube the random translation is drawn from (mm). Default 500.
    pub pose_translation: f64,
    // --- sensor ---
    /// Number of camera views. Default 4.
    pub views: usize,
    /// Camera distance from the joint's centre (mm). Default 400.
    pub view_distance: f64,
    /// Camera elevation above the table plane (deg), in (0, 90]. Default 55.
    pub view_elevation_deg: f64,
    /// Azimuth span the views cover around the up axis (deg): 360 spreads them evenly all
    /// round; less leaves one side unseen (occlusion holes). Default 360.
    pub view_azimuth_span_deg: f64,
    /// Standard deviation of a per-view random perturbation of azimuth and elevation (deg),
    /// like hand-taught robot poses. Default 5.
    pub view_jitter_deg: f64,
    /// Full field of view of each (square) camera (deg). Default 30.
    pub fov_deg: f64,
    /// Pixel footprint at `view_distance` (mm): the grid spacing of each view's rays.
    /// Ignored when `target_points` > 0. Default 0.6.
    pub point_spacing: f64,
    /// If > 0, choose the pixel spacing so that the scan has about this many surface points
    /// (within a few percent). Default 0.
    pub target_points: usize,
    /// Range noise: standard deviation along each ray (mm). Default 0.05.
    pub noise_sigma: f64,
    /// Per-view misregistration: rotation angle about a random axis through the joint's centre,
    /// drawn uniformly in [0.5, 1] × this (deg), i.e. 0.025–0.05° by default. Default 0.05.
    pub misreg_rot_deg: f64,
    /// Per-view misregistration: translation in a random direction, length uniform in
    /// [0.5, 1] × this (mm), i.e. 0.025–0.05 mm by default. Default 0.05.
    pub misreg_trans: f64,
    /// Outliers added, as a fraction of the surface points: half uniform in the scan's bounding
    /// box, half "mixed pixels" displaced 2–20 mm along their ray. In [0, 0.5]. Default 0.002.
    pub outlier_fraction: f64,
    // --- truth and output ---
    /// Spacing of the truth curve (mm); at least 3600 points are written. Default 0.1.
    pub truth_spacing: f64,
    /// Attach per-point scalars `label` (0 main, 1 branch, 2 table, 3 tack, 4 outlier) and
    /// `view` (camera index, −1 for box outliers). For tests and debugging. Default false.
    pub labels: bool,
    /// Attach the exact surface normals (before noise) as the cloud's normals. Default false.
    pub normals: bool,
    // --- joint type, real-like sensor and files (issue 11; see `super::joints`) ---
    /// `"saddle"` (the pipe–pipe joint above), `"pipe_on_plate"`, `"tee"` (plate–plate T
    /// fillets), `"corner"` or `"lap"`. Default saddle.
    pub joint: JointKind,
    /// `"multi_view"` (the camera ring above) or `"single_view"` (one structured-light view
    /// with a projector: shadows, grazing-angle dropout). Default multi_view.
    pub sensor: SensorKind,
    /// Base plate (x × y × thickness, top face z = 0) of the plate joints and pipe on plate (mm).
    /// Defaults 300, 200, 10.
    pub plate_length: f64,
    pub plate_width: f64,
    pub plate_thickness: f64,
    /// Standing plate (web) of the tee and corner joints: height and thickness (mm). Defaults
    /// 80, 10.
    pub web_height: f64,
    pub web_thickness: f64,
    /// Tee only: the web is bent in plan by this angle at its middle (deg, [0, 60]): the seams
    /// are polylines. Default 0.
    pub bend_deg: f64,
    /// Pipe on plate: tilt of the tube's axis from the plate normal (deg, [0, 60]); the seam is
    /// then an ellipse. The tube's radius and length are `branch_radius`, `branch_length`.
    /// Default 0.
    pub tube_tilt_deg: f64,
    /// Clamp jaws (40 × 40 × 25 mm boxes) standing on the base plate's long edges, 0–4 (plate
    /// joints only). Default 0.
    pub clamps: usize,
    /// Azimuth of the (first) camera around the up axis, from +x (deg). Default 210.
    pub view_azimuth_deg: f64,
    /// Projector offset from the camera along its image x axis (mm): points the projector
    /// cannot light are not measured (shadows). 0 = none. single_view only. Default 0.
    pub projector_baseline: f64,
    /// Rays meeting a surface more obliquely than this return nothing (deg). single_view and
    /// plate joints only. Default 80.
    pub max_incidence_deg: f64,
    /// Visibility probe distance (mm): a truth point is visible when, from one view, the
    /// camera (and projector) see both surfaces this far from the seam (see `joints`).
    /// Default 3.
    pub visibility_probe: f64,
    /// Unit of the written scan: `"mm"` or `"m"` (the truth stays in mm). Default mm.
    pub units: ScanUnits,
    /// Format of the written scan: `"ply"` (binary) or `"pcd"` (binary). Default ply.
    pub format: ScanFormat,
    /// Attach per-point colours (shaded by incidence, by surface). Default false.
    pub rgb: bool,
    /// Seed: the case is a pure function of (config, seed).
    pub seed: u64,
}

impl Default for SynthConfig {
    fn default() -> Self {
        Self {
            main_radius: 57.15,
            branch_radius: 30.15,
            axis_angle_deg: 90.0,
            axis_offset: 0.0,
            main_length: 300.0,
            branch_length: 150.0,
            branch_wall: 3.9,
            ovality: 0.0,
            ovality_angle_deg: 0.0,
            main_bend_radius: 0.0,
            dent_depth: 0.0,
            dent_width: 20.0,
            dent_phi_deg: 0.0,
            branch_ovality: 0.0,
            branch_ovality_angle_deg: 0.0,
            bevel_angle_deg: 0.0,
            bevel_width: 2.0,
            gap: 0.0,
            tacks: 0,
            tack_length: 4.0,
            tack_width: 4.0,
            tack_height: 1.5,
            table: true,
            table_size: 400.0,
            pose: PoseMode::Random,
            pose_translation: 500.0,
            views: 4,
            view_distance: 400.0,
            view_elevation_deg: 55.0,
            view_azimuth_span_deg: 360.0,
            view_jitter_deg: 5.0,
            fov_deg: 30.0,
            point_spacing: 0.6,
            target_points: 0,
            noise_sigma: 0.05,
            misreg_rot_deg: 0.05,
            misreg_trans: 0.05,
            outlier_fraction: 0.002,
            truth_spacing: 0.1,
            labels: false,
            normals: false,
            joint: JointKind::Saddle,
            sensor: SensorKind::MultiView,
            plate_length: 300.0,
            plate_width: 200.0,
            plate_thickness: 10.0,
            web_height: 80.0,
            web_thickness: 10.0,
            bend_deg: 0.0,
            tube_tilt_deg: 0.0,
            clamps: 0,
            view_azimuth_deg: 210.0,
            projector_baseline: 0.0,
            max_incidence_deg: 80.0,
            visibility_probe: 3.0,
            units: ScanUnits::Mm,
            format: ScanFormat::Ply,
            rgb: false,
            seed: 1,
        }
    }
}

/// Most points a case may have (memory guard: ~40 bytes per point while generating).
pub const MAX_POINTS: usize = 20_000_000;
/// Most rays all views together may cast.
pub const MAX_RAYS: f64 = 1.0e8;

impl SynthConfig {
    /// This config with the JSON fields in `overrides` replaced (unknown names are an error
    /// naming them): the CLI's `--set key=value` and per-case tweaks.
    pub fn with_overrides(
        &self,
        overrides: &serde_json::Map<String, serde_json::Value>,
    ) -> Result<Self, SynthError> {
        let mut v = serde_json::to_value(self)
            .map_err(|e| SynthError::Scene(format!("cannot serialise the config: {e}")))?;
        if let serde_json::Value::Object(m) = &mut v {
            for (k, val) in overrides {
                if !m.contains_key(k) {
                    return Err(SynthError::Scene(format!(
                        "unknown synth config field `{k}`; fields are: {}",
                        m.keys().cloned().collect::<Vec<_>>().join(", ")
                    )));
                }
                m.insert(k.clone(), val.clone());
            }
        }
        serde_json::from_value(v).map_err(|e| SynthError::Scene(format!("synth config: {e}")))
    }

    /// Range checks that need no geometry (those that do — pipe lengths long enough, cameras
    /// outside the part — are made by [`super::generate`]).
    pub fn validate(&self) -> Result<(), SynthError> {
        let finite: [(&'static str, f64); 34] = [
            ("bevel_angle_deg", self.bevel_angle_deg),
            ("bevel_width", self.bevel_width),
            ("main_bend_radius", self.main_bend_radius),
            ("dent_depth", self.dent_depth),
            ("dent_width", self.dent_width),
            ("dent_phi_deg", self.dent_phi_deg),
            ("branch_ovality", self.branch_ovality),
            ("branch_ovality_angle_deg", self.branch_ovality_angle_deg),
            ("main_radius", self.main_radius),
            ("branch_radius", self.branch_radius),
            ("axis_angle_deg", self.axis_angle_deg),
            ("axis_offset", self.axis_offset),
            ("main_length", self.main_length),
            ("branch_length", self.branch_length),
            ("branch_wall", self.branch_wall),
            ("ovality", self.ovality),
            ("ovality_angle_deg", self.ovality_angle_deg),
            ("gap", self.gap),
            ("tack_length", self.tack_length),
            ("tack_width", self.tack_width),
            ("tack_height", self.tack_height),
            ("table_size", self.table_size),
            ("pose_translation", self.pose_translation),
            ("view_distance", self.view_distance),
            ("view_elevation_deg", self.view_elevation_deg),
            ("view_azimuth_span_deg", self.view_azimuth_span_deg),
            ("view_jitter_deg", self.view_jitter_deg),
            ("fov_deg", self.fov_deg),
            ("point_spacing", self.point_spacing),
            ("noise_sigma", self.noise_sigma),
            ("misreg_rot_deg", self.misreg_rot_deg),
            ("misreg_trans", self.misreg_trans),
            ("outlier_fraction", self.outlier_fraction),
            ("truth_spacing", self.truth_spacing),
        ];
        for (field, v) in finite {
            if !v.is_finite() {
                return Err(SynthError::config(
                    field,
                    format!("must be finite, got {v}"),
                ));
            }
        }
        let positive = [
            ("main_radius", self.main_radius),
            ("branch_radius", self.branch_radius),
            ("main_length", self.main_length),
            ("branch_length", self.branch_length),
            ("branch_wall", self.branch_wall),
            ("view_distance", self.view_distance),
            ("fov_deg", self.fov_deg),
            ("point_spacing", self.point_spacing),
            ("truth_spacing", self.truth_spacing),
        ];
        for (field, v) in positive {
            if v <= 0.0 {
                return Err(SynthError::config(field, format!("must be > 0, got {v}")));
            }
        }
        let non_negative = [
            ("gap", self.gap),
            ("pose_translation", self.pose_translation),
            ("view_jitter_deg", self.view_jitter_deg),
            ("noise_sigma", self.noise_sigma),
            ("misreg_rot_deg", self.misreg_rot_deg),
            ("misreg_trans", self.misreg_trans),
        ];
        for (field, v) in non_negative {
            if v < 0.0 {
                return Err(SynthError::config(field, format!("must be ≥ 0, got {v}")));
            }
        }
        let (r_main, r) = (self.main_radius, self.branch_radius);
        if r > r_main {
            return Err(SynthError::config(
                "branch_radius",
                format!("must be ≤ main_radius ({r_main} mm), got {r}"),
            ));
        }
        if !(self.axis_angle_deg > 0.0 && self.axis_angle_deg <= 90.0) {
            return Err(SynthError::config(
                "axis_angle_deg",
                format!("must be in (0, 90] (90 = tee), got {}", self.axis_angle_deg),
            ));
        }
        if self.axis_angle_deg < 15.0 {
            return Err(SynthError::config(
                "axis_angle_deg",
                format!(
                    "{} deg is below the 15 deg this generator supports (the seam would run \
                     off along the main pipe)",
                    self.axis_angle_deg
                ),
            ));
        }
        if self.axis_offset.abs() + r > r_main {
            return Err(SynthError::config(
                "axis_offset",
                format!(
                    "|axis_offset| + branch_radius = {} mm exceeds main_radius ({r_main} mm): the \
                     branch would overhang the main pipe",
                    self.axis_offset.abs() + r
                ),
            ));
        }
        if self.branch_wall >= r {
            return Err(SynthError::config(
                "branch_wall",
                format!("must be < branch_radius ({r} mm), got {}", self.branch_wall),
            ));
        }
        if !(0.0..0.2).contains(&self.ovality) {
            return Err(SynthError::config(
                "ovality",
                format!("must be in [0, 0.2), got {}", self.ovality),
            ));
        }
        self.validate_shape()?;
        if self.gap > 0.5 * r {
            return Err(SynthError::config(
                "gap",
                format!("{} mm is more than half the branch radius", self.gap),
            ));
        }
        if self.tacks > 64 {
            return Err(SynthError::config(
                "tacks",
                format!("at most 64, got {}", self.tacks),
            ));
        }
        if self.tacks > 0 {
            for (field, v) in [
                ("tack_length", self.tack_length),
                ("tack_width", self.tack_width),
                ("tack_height", self.tack_height),
            ] {
                if !(v > 0.0 && v <= 0.5 * r) {
                    return Err(SynthError::config(
                        field,
                        format!("must be in (0, branch_radius/2] when tacks > 0, got {v}"),
                    ));
                }
            }
        }
        if self.table && self.table_size <= 0.0 {
            return Err(SynthError::config(
                "table_size",
                format!("must be > 0, got {}", self.table_size),
            ));
        }
        if !(1..=64).contains(&self.views) {
            return Err(SynthError::config(
                "views",
                format!("must be in 1..=64, got {}", self.views),
            ));
        }
        if !(self.view_elevation_deg > 0.0 && self.view_elevation_deg <= 90.0) {
            return Err(SynthError::config(
                "view_elevation_deg",
                format!("must be in (0, 90], got {}", self.view_elevation_deg),
            ));
        }
        if !(0.0..=360.0).contains(&self.view_azimuth_span_deg) {
            return Err(SynthError::config(
                "view_azimuth_span_deg",
                format!("must be in [0, 360], got {}", self.view_azimuth_span_deg),
            ));
        }
        if self.view_jitter_deg > 30.0 {
            return Err(SynthError::config(
                "view_jitter_deg",
                format!("must be ≤ 30, got {}", self.view_jitter_deg),
            ));
        }
        if self.fov_deg >= 120.0 {
            return Err(SynthError::config(
                "fov_deg",
                format!("must be < 120, got {}", self.fov_deg),
            ));
        }
        if self.misreg_rot_deg > 5.0 {
            return Err(SynthError::config(
                "misreg_rot_deg",
                format!("must be ≤ 5, got {}", self.misreg_rot_deg),
            ));
        }
        if !(0.0..=0.5).contains(&self.outlier_fraction) {
            return Err(SynthError::config(
                "outlier_fraction",
                format!("must be in [0, 0.5], got {}", self.outlier_fraction),
            ));
        }
        if self.target_points > MAX_POINTS {
            return Err(SynthError::config(
                "target_points",
                format!("at most {MAX_POINTS}, got {}", self.target_points),
            ));
        }
        if self.truth_spacing > 10.0 {
            return Err(SynthError::config(
                "truth_spacing",
                format!("must be ≤ 10 mm, got {}", self.truth_spacing),
            ));
        }
        if self.target_points == 0 {
            let rays = self.rays_at(self.point_spacing);
            if rays > MAX_RAYS {
                return Err(SynthError::config(
                    "point_spacing",
                    format!(
                        "{} mm would cast {rays:.3e} rays (limit {MAX_RAYS:.0e}); use a larger \
                         spacing, a smaller fov_deg or fewer views",
                        self.point_spacing
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Checks of the out-of-shape fields (bend, dent, branch ovality; see `super::warp`).
    fn validate_shape(&self) -> Result<(), SynthError> {
        let r_main = self.main_radius;
        let rb = self.main_bend_radius;
        if rb != 0.0 && rb < 5.0 * r_main {
            return Err(SynthError::config(
                "main_bend_radius",
                format!(
                    "must be 0 (straight) or ≥ 5 × main_radius ({} mm), got {rb}",
                    5.0 * r_main
                ),
            ));
        }
        if self.bevel_angle_deg != 0.0 {
            if !(15.0..=60.0).contains(&self.bevel_angle_deg) {
                return Err(SynthError::config(
                    "bevel_angle_deg",
                    format!(
                        "must be 0 (none) or in [15, 60] deg, got {}",
                        self.bevel_angle_deg
                    ),
                ));
            }
            if !(0.5..=5.0).contains(&self.bevel_width) {
                return Err(SynthError::config(
                    "bevel_width",
                    format!("must be in [0.5, 5] mm, got {}", self.bevel_width),
                ));
            }
            let inset = self.bevel_width * self.bevel_angle_deg.to_radians().sin();
            if inset >= self.branch_wall {
                return Err(SynthError::config(
                    "bevel_width",
                    format!(
                        "the bevel's inset {inset:.3} mm leaves no root face on a {} mm wall",
                        self.branch_wall
                    ),
                ));
            }
            if self.gap != 0.0 {
                return Err(SynthError::config(
                    "gap",
                    "a bevelled branch is modelled without a fit-up gap (set gap: 0)",
                ));
            }
        }
        if !(0.0..0.2).contains(&self.branch_ovality) {
            return Err(SynthError::config(
                "branch_ovality",
                format!("must be in [0, 0.2), got {}", self.branch_ovality),
            ));
        }
        if self.dent_depth != 0.0 {
            let max_depth = (0.1 * r_main).min(5.0);
            if !(self.dent_depth > 0.0 && self.dent_depth <= max_depth) {
                return Err(SynthError::config(
                    "dent_depth",
                    format!(
                        "must be 0 (none) or in (0, {max_depth}] mm (0.1 × main_radius, at most \
                         5), got {}",
                        self.dent_depth
                    ),
                ));
            }
            if !(4.0..=2.0 * r_main).contains(&self.dent_width) {
                return Err(SynthError::config(
                    "dent_width",
                    format!(
                        "must be in [4, {}] mm (2 × main_radius), got {}",
                        2.0 * r_main,
                        self.dent_width
                    ),
                ));
            }
            if self.dent_depth > self.dent_width / 8.0 {
                return Err(SynthError::config(
                    "dent_depth",
                    format!(
                        "{} mm is too steep for dent_width {} mm: at most dent_width / 8 ({} mm)",
                        self.dent_depth,
                        self.dent_width,
                        self.dent_width / 8.0
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Rays all views cast at pixel footprint `spacing` (mm at `view_distance`).
    pub(crate) fn rays_at(&self, spacing: f64) -> f64 {
        let per_axis =
            (2.0 * (0.5 * self.fov_deg.to_radians()).tan() * self.view_distance / spacing).ceil();
        per_axis * per_axis * self.views as f64
    }
}
