//! `PipeOnPlateFit`: a set-on tube standing on a plate — the saddle with R → ∞ (issue 11,
//! item 1) — as a branch cylinder on a main plane.
//!
//! 1. Planes first: up to `max_planes` RANSAC planes, largest first, each
//!    keeping only inliers whose normal agrees with the plane's ([`super::planes`]) (so a strip along the tube's
//!    side is not taken for a plane) and each holding at least `min_plane_fraction` of the
//!    points. They are the plate, the table under it, fixture faces.
//! 2. The tube: one cylinder ([`fit_tube`]) on what no plane explains, its axis within 60° of
//!    the largest plane's normal (the plate, or the table under it, parallel to it): a
//!    standing tube, not the rolled edge of a plate.
//! 3. The plate is the plane the tube stands on, not the biggest one: of the flat planes (a
//!    pipe's flat strip bends: `plate_pair::curved`) the tube axis crosses at 30° or more, that reaches beyond the tube's radius (not its end face),
//!    the one nearly all tube points lie on one side of, and whose nearest tube points are
//!    nearest (the tube's foot). A table 10 mm under the plate, or a
//!    wall beside it, loses on that test. The plate's normal is turned towards the tube and the
//!    branch axis out of the joint (away from the plate); the axis point is where the axis
//!    meets the plate. The foot must reach the plate (`max_foot_gap`): a branch pipe high
//!    above a table is not a tube standing on it.

use std::sync::Arc;

use seamflow_core::spacing::{Length, median_spacing};
use seamflow_core::stage::{Inputs, Outputs, PortSpec, Stage, StageContext, StageError};
use seamflow_core::value::{Cylinder, Metrics, Plane, PortType, Primitive, Value};
use seamflow_core::{PointCloud, stage_params};

use super::cylinder_fit::{CylinderFit, FitError, FitOptions, fit_tube};
use super::pipes::JointModel;
use super::planes::{PlaneSearch, find_planes};
use super::plate_pair::curved;

/// The tube axis must cross the plate at least this steeply (deg from the plate's plane).
const MIN_AXIS_TO_PLATE_DEG: f64 = 30.0;
/// At least this fraction of the tube's inliers lie on the tube's side of the plate.
const ONE_SIDED: f64 = 0.95;
/// `max_foot_gap` = auto: this many point spacings ...
const AUTO_FOOT_SPACINGS: f64 = 6.0;
/// ... and at least this much (mm), as `PlatePairFit`'s `max_gap`.
const AUTO_FOOT_FLOOR: f64 = 10.0;

/// The result of [`fit_pipe_on_plate`].
#[derive(Debug, Clone)]
pub struct PlateFit {
    pub model: JointModel,
    pub plate_inliers: Vec<u32>,
    pub tube_inliers: Vec<u32>,
    /// How many planes step 1 found.
    pub planes: usize,
    /// Median distance of the tube's foot (its 2 % nearest points) from the plate (mm).
    pub foot_gap: f64,
}

/// Why no tube on a plate was found.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlateFitError {
    #[error("the cloud has no normals: PipeOnPlateFit needs them (add a normals stage before it)")]
    NoNormals,
    #[error(
        "no plane holds {need} or more points (min_plane_fraction of {points}): there is no \
         plate in view"
    )]
    NoPlate { need: usize, points: usize },
    #[error("no tube beside the {planes} plane(s) found: {source}")]
    NoTube { planes: usize, source: FitError },
    #[error(
        "the tube (r {radius:.1} mm, {inliers} points) stands on none of the {planes} plane(s) \
         found: {why}"
    )]
    NotOnPlate {
        radius: f64,
        inliers: usize,
        planes: usize,
        why: String,
    },
    #[error("{0}")]
    Plane(String),
}

/// Options of [`fit_pipe_on_plate`].
#[derive(Debug, Clone, PartialEq)]
pub struct PlateFitOptions {
    /// The tube's cylinder fit (its `branch_radius` is the tube's hint).
    pub tube: FitOptions,
    /// RANSAC plane inlier band (mm).
    pub plane_distance: f64,
    pub max_planes: usize,
    pub min_plane_fraction: f64,
    /// Largest foot gap (mm) of a tube standing on its plate.
    pub max_foot_gap: f64,
}

/// Find the tube and the plate it stands on (module doc for the method).
pub fn fit_pipe_on_plate(
    cloud: &PointCloud,
    opts: &PlateFitOptions,
) -> Result<PlateFit, PlateFitError> {
    let nrm = cloud.normals().ok_or(PlateFitError::NoNormals)?;
    let pts = cloud.points();
    let n = cloud.len();
    let need = ((opts.min_plane_fraction * n as f64).ceil() as usize)
        .max(3 * opts.tube.min_inliers)
        .max(3);
    let search = PlaneSearch {
        distance: opts.plane_distance,
        normal_tolerance_deg: opts.tube.normal_tolerance_deg,
        max_planes: opts.max_planes,
        min_inliers: need,
        seed: opts.tube.seed,
        misses: 0,
        absorb: 1.0,
    };
    let (planes, remaining) = find_planes(cloud, nrm, &search);
    if planes.is_empty() {
        return Err(PlateFitError::NoPlate { need, points: n });
    }
    // a standing tube: its axis crosses the plate (and the table, parallel to it) steeply;
    // the largest plane is one of the two
    let cone = (planes[0].normal, MIN_AXIS_TO_PLATE_DEG.to_radians().sin());
    let tube = fit_tube(cloud, &remaining, &opts.tube, Some(cone)).map_err(|source| {
        PlateFitError::NoTube {
            planes: planes.len(),
            source,
        }
    })?;
    let cyl = &tube.cylinder;
    let a = cyl.axis.into_inner();
    // --- which plane the tube stands on
    let mut best: Option<(usize, f64, f64)> = None; // (plane, foot gap, side sign)
    let mut why = Vec::new();
    let min_sine = MIN_AXIS_TO_PLATE_DEG.to_radians().sin();
    for (k, pl) in planes.iter().enumerate() {
        // a flat strip of a pipe (a saddle's main pipe under its branch) is not a plate
        if let Some(b) = curved(pl, pts) {
            why.push(format!(
                "plane {} is curved (radius {:.0} mm across its {:.0} mm): a pipe's side",
                k + 1,
                b.radius,
                b.width
            ));
            continue;
        }
        let nd = pl.normal.dot(&a).abs();
        if nd < min_sine {
            why.push(format!(
                "plane {} is {:.0}° from the axis",
                k + 1,
                nd.min(1.0).asin().to_degrees()
            ));
            continue;
        }
        // the tube's end face (a disc or ring inside its radius) is not a plate
        let outside = pl
            .inliers
            .iter()
            .filter(|&&i| cyl.signed_distance(&pts[i as usize].cast::<f64>()) > opts.plane_distance)
            .count();
        if (outside as f64) < 0.5 * pl.inliers.len() as f64 {
            why.push(format!(
                "plane {} lies within the tube's radius (its end face)",
                k + 1
            ));
            continue;
        }
        let mut d: Vec<f64> = tube
            .inliers
            .iter()
            .map(|&i| pl.distance(&pts[i as usize].cast::<f64>()))
            .collect();
        let pos = d.iter().filter(|&&x| x > 0.0).count();
        let sign = if 2 * pos >= d.len() { 1.0 } else { -1.0 };
        let side = d.iter().filter(|&&x| x * sign > 0.0).count() as f64 / d.len() as f64;
        if side < ONE_SIDED {
            why.push(format!(
                "plane {} cuts through the tube ({:.0} % of its points on one side)",
                k + 1,
                100.0 * side
            ));
            continue;
        }
        // the foot: the 2 % of tube points nearest the plane
        for x in &mut d {
            *x = x.abs();
        }
        let m = (d.len() / 50).max(1);
        d.select_nth_unstable_by(m - 1, f64::total_cmp);
        let mut foot = d[..m].to_vec();
        let gap = crate::stats::median(&mut foot).unwrap_or(f64::INFINITY);
        if best.is_none_or(|(_, g, _)| gap < g) {
            best = Some((k, gap, sign));
        }
    }
    let Some((k, foot_gap, sign)) = best else {
        return Err(PlateFitError::NotOnPlate {
            radius: cyl.radius,
            inliers: tube.inliers.len(),
            planes: planes.len(),
            why: why.join("; "),
        });
    };
    if foot_gap > opts.max_foot_gap {
        return Err(PlateFitError::NotOnPlate {
            radius: cyl.radius,
            inliers: tube.inliers.len(),
            planes: planes.len(),
            why: format!(
                "its foot is {foot_gap:.1} mm from plane {} (max_foot_gap {:.1} mm): it does not \
                 reach the plane",
                k + 1,
                opts.max_foot_gap
            ),
        });
    }
    let pl = &planes[k];
    let normal = pl.normal * sign;
    let offset = pl.offset * sign;
    let axis = if a.dot(&normal) < 0.0 { -a } else { a };
    // the axis point on the plate: n·(c + t a) + offset = 0
    let t = -(normal.dot(&cyl.point.coords) + offset) / normal.dot(&axis);
    let foot = cyl.point + axis * t;
    let plate = Plane {
        point: foot,
        normal: nalgebra::Unit::new_normalize(normal),
        rmse: pl.rmse,
        inliers: pl.inliers.len(),
    };
    let branch = Cylinder {
        point: foot,
        axis: nalgebra::Unit::new_normalize(axis),
        ..cyl.clone()
    };
    Ok(PlateFit {
        model: JointModel {
            main: Primitive::Plane(plate),
            branch,
        },
        plate_inliers: pl.inliers.clone(),
        tube_inliers: tube.inliers,
        planes: planes.len(),
        foot_gap,
    })
}

stage_params! {
    /// A set-on tube on a plate: planes by RANSAC, the tube as one cylinder on the rest, the
    /// plate = the plane the tube stands on (not the biggest: a table under the plate stays
    /// out). Output: the plate as the `main` plane, the tube as the `branch` cylinder.
    pub struct PipeOnPlateFit {
        /// Nominal tube outer radius, if known (absent or 0: unknown).
        branch_radius: Option<f64> = None, unit "mm" range >= 0.0,
        /// A hinted radius is accepted within ± this.
        radius_tolerance: f64 = 2.0, unit "mm" range > 0.0,
        /// Smallest tube radius considered.
        min_radius: f64 = 2.0, unit "mm" range > 0.0,
        /// Largest tube radius considered.
        max_radius: f64 = 400.0, unit "mm" range > 0.0,
        /// RANSAC inlier band of the tube's cylinder.
        eps: f64 = 1.0, unit "mm" range > 0.0,
        /// Largest angle between a point's normal and its surface's normal.
        normal_tolerance: f64 = 20.0, unit "deg" range > 0.0 and <= 90.0,
        /// RANSAC inlier band of the planes (plate, table, fixtures).
        plane_distance: f64 = 2.0, unit "mm" range > 0.0,
        /// Most planes looked for before the tube.
        max_planes: usize = 3, unit "" range >= 1,
        /// Smallest plane, as a fraction of the points (and at least 3 × `min_inliers`
        /// points, so that a flat strip of the tube is not taken for a plane).
        min_plane_fraction: f64 = 0.1, unit "" range > 0.0 and < 1.0,
        /// Fewest inlier points for the tube.
        min_inliers: usize = 200, unit "",
        /// Largest distance of the tube's foot from the plate it stands on (a fillet bead,
        /// a fit-up gap, a sparse scan's last rows): mm, or "auto" (6 point spacings, at
        /// least 10 mm).
        max_foot_gap: Length = Length::Auto, unit "mm" range > 0.0,
        /// PRNG seed (the same seed gives the same fit).
        seed: u64 = 1, unit "",
    }
}

impl PipeOnPlateFit {
    /// The parameters as [`PlateFitOptions`], the foot gap resolved with the point spacing
    /// (mm) that `spacing` measures when needed.
    pub fn options_at(&self, spacing: impl FnOnce() -> Option<f64>) -> Option<PlateFitOptions> {
        let max_foot_gap =
            self.max_foot_gap
                .resolve_at_least(AUTO_FOOT_SPACINGS, AUTO_FOOT_FLOOR, spacing)?;
        Some(PlateFitOptions {
            max_foot_gap,
            ..self.options()
        })
    }

    /// The parameters as [`PlateFitOptions`], with no limit on the foot gap.
    pub fn options(&self) -> PlateFitOptions {
        let base = CylinderFit::default().options();
        PlateFitOptions {
            tube: FitOptions {
                eps: self.eps,
                normal_tolerance_deg: self.normal_tolerance,
                seed: self.seed,
                min_radius: self.min_radius,
                max_radius: self.max_radius,
                main_radius: None,
                branch_radius: self.branch_radius,
                radius_tolerance: self.radius_tolerance,
                min_inliers: self.min_inliers,
                ..base
            },
            plane_distance: self.plane_distance,
            max_planes: self.max_planes,
            min_plane_fraction: self.min_plane_fraction,
            max_foot_gap: f64::INFINITY,
        }
    }
}

impl Stage for PipeOnPlateFit {
    fn inputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::cloud(
            "cloud",
            "the plate and the tube, with normals (unoriented PCA normals are fine)",
        )]
    }
    fn outputs(&self) -> Vec<PortSpec> {
        vec![
            PortSpec::new(
                "surfaces",
                PortType::Surfaces,
                "the plate (main plane) and the tube (branch cylinder)",
            ),
            PortSpec::cloud("plate", "inliers of the plate"),
            PortSpec::cloud("tube", "inliers of the tube"),
            PortSpec::new(
                "metrics",
                PortType::Metrics,
                "tube radius, tilt, RMSE, foot gap",
            ),
        ]
    }
    fn validate(&self) -> Result<(), String> {
        // Beyond the declared ranges: the tube fit's checks across its parameters.
        self.options().tube.check()
    }
    fn run(&self, inputs: &Inputs, ctx: &mut StageContext) -> Result<Outputs, StageError> {
        let cloud = inputs.nonempty_cloud("cloud")?;
        let opts = self
            .options_at(|| median_spacing(cloud.points()))
            .ok_or_else(|| StageError::Input {
                port: "cloud".into(),
                msg: "`max_foot_gap` = auto: the point spacing cannot be measured".into(),
            })?;
        let fit = fit_pipe_on_plate(cloud, &opts).map_err(|e| match e {
            PlateFitError::NoNormals => StageError::Input {
                port: "cloud".into(),
                msg: e.to_string(),
            },
            other => StageError::failed(other.to_string()),
        })?;
        let (Primitive::Plane(plate), tube) = (&fit.model.main, &fit.model.branch) else {
            return Err(StageError::failed("the fitted main surface is not a plane"));
        };
        let tilt = plate
            .normal
            .dot(&tube.axis)
            .abs()
            .min(1.0)
            .acos()
            .to_degrees();
        let mut metrics = Metrics::default();
        for (k, v, u) in [
            ("branch_radius", tube.radius, "mm"),
            ("branch_rmse", tube.rmse, "mm"),
            ("branch_inliers", tube.inliers as f64, ""),
            ("plate_rmse", plate.rmse, "mm"),
            ("plate_inliers", plate.inliers as f64, ""),
            ("tube_tilt", tilt, "deg"),
            ("foot_gap", fit.foot_gap, "mm"),
            ("planes", fit.planes as f64, ""),
        ] {
            metrics.insert(k, v, u);
            ctx.metric(k, v, u);
        }
        Ok(Outputs::new()
            .with("surfaces", fit.model.to_value())
            .with(
                "plate",
                Value::Cloud(Arc::new(cloud.select(&fit.plate_inliers))),
            )
            .with(
                "tube",
                Value::Cloud(Arc::new(cloud.select(&fit.tube_inliers))),
            )
            .with("metrics", Value::Metrics(Arc::new(metrics))))
    }
}
