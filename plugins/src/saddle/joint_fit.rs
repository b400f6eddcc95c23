//! `JointFit`: which joint is in view — two pipes, a tube on a plate, or two plates (issue 11,
//! item 3; `graphs/auto.ron`).
//!
//! Each joint model is fitted by its own stage ([`CylinderFit`], [`PipeOnPlateFit`],
//! [`PlatePairFit`], with their parameters nested here) and gives its model seam (the
//! intersection of the two fitted surfaces, or the plates' line). A model can fit *something*
//! in a scene that is not its joint: a narrow flat strip of a pipe passes for a plate, and a
//! table passes for the plate a tube stands on. What tells them apart is the data along the
//! seam each model claims:
//!
//! 1. **The band.** The points within `band` of the model seam.
//! 2. **Explained.** A band point is explained when it lies within `tolerance` of either
//!    fitted surface. The tolerance is common to all models and measured on the data, not on
//!    any model: 3 × the scan's noise, the median RMS thickness (√λ₀ of the PCA) of
//!    neighbourhoods of 20 points (so that a model with a loose fit does not loosen its own
//!    test).
//! 3. **Choice.** Models explaining less than `min_explained` of their band are refused (a
//!    flat strip across a pipe leaves most of the pipe near its "seam" unexplained), and so
//!    are models whose surfaces fit worse than 5 noise σ (RMSE). The right model explains
//!    90–99 % of its band on synthetic scans (the rest: the corner the normals blur), the
//!    wrong ones that fit at all 52–88 %. Of the rest, the one with the most band points on
//!    its thinner side, times its explained fraction, wins (a seam needs data on both
//!    surfaces: a circle on a plate is all plate; a longer seam seen on both is more
//!    evidence than a short one). Within 2 % the simpler model wins (plates, then a tube on
//!    a plate, then two pipes).
//!
//! The choice is a fact of the run (`joint` in report.json and on the terminal); with no
//! model left, the stage fails with each model's reason.

use std::collections::BTreeSet;
use std::sync::Arc;

use nalgebra::Point3;
use seamflow_core::spacing::{Length, median_spacing};
use seamflow_core::stage::{
    Inputs, Outputs, PortSpec, Stage, StageContext, StageError, StageParams,
};
use seamflow_core::value::{Metrics, Polyline, PortType, Surfaces, Value};
use seamflow_core::{PointCloud, stage_params};

use super::cylinder_fit::CylinderFit;
use super::intersection::CylinderIntersection;
use super::pipes::SurfacePair;
use super::plate_fit::PipeOnPlateFit;
use super::plate_pair::PlatePairFit;

/// The joints `JointFit` knows, simplest model first (the order of the 2 % tie rule).
pub const JOINTS: [&str; 3] = ["plate_plate", "pipe_on_plate", "pipe_on_pipe"];
/// Scores within this fraction of the best count as a tie.
const TIE: f64 = 0.02;
/// Band points sampled along the seam every this fraction of the band's half-width.
const SAMPLE_STEP: f64 = 0.5;
/// The explained tolerance in noise σ, and its floor (mm).
const NOISE_K: f64 = 3.0;
const MIN_TOLERANCE: f64 = 0.1;
/// A model whose surfaces fit worse than this many noise σ is not the data's shape.
const RMSE_NOISE: f64 = 5.0;

stage_params! {
    /// Which joint is in view: fits two pipes, a tube on a plate and two plates, keeps the
    /// model whose seam the data supports best (the most band points on its two surfaces),
    /// and says which (`joint`). Fails with each model's reason when none fits.
    pub struct JointFit {
        /// The joints to try, of "pipe_on_pipe", "pipe_on_plate", "plate_plate".
        joints: Vec<String> = JOINTS.iter().map(|s| s.to_string()).collect::<Vec<String>>(), unit "",
        /// The two-pipe fit's parameters (`CylinderFit`'s).
        pipes: CylinderFit = CylinderFit::default(), unit "",
        /// The tube-on-plate fit's parameters (`PipeOnPlateFit`'s).
        on_plate: PipeOnPlateFit = PipeOnPlateFit::default(), unit "",
        /// The plate-pair fit's parameters (`PlatePairFit`'s).
        plates: PlatePairFit = PlatePairFit::default(), unit "",
        /// Half-width of the band around each model seam whose points are counted: mm, or
        /// "auto" (6 point spacings, at least 10 mm).
        band: Length = Length::Auto, unit "mm" range > 0.0,
        /// A band point within this distance of either surface is explained; absent: 3 ×
        /// the scan's noise (module doc), at least 0.1 mm.
        tolerance: Option<f64> = None, unit "mm" range > 0.0,
        /// Fewest of its band's points a model must explain.
        min_explained: f64 = 0.8, unit "" range > 0.0 and <= 1.0,
        /// Spacing of the pipe models' seam points (their intersection).
        step: f64 = 0.5, unit "mm" range > 0.0,
    }
}

/// One model that fitted.
#[derive(Debug)]
struct Candidate {
    joint: &'static str,
    surfaces: Arc<Surfaces>,
    pair: SurfacePair,
    seam: Arc<Polyline>,
    metrics: Metrics,
    warnings: Vec<String>,
}

/// A candidate's support along its seam.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Support {
    band: usize,
    /// Band points on the main surface and on the branch surface (the nearer, if both).
    main: usize,
    branch: usize,
}

impl Support {
    fn explained(&self) -> usize {
        self.main + self.branch
    }
    fn fraction(&self) -> f64 {
        self.explained() as f64 / self.band.max(1) as f64
    }
    /// The evidence for the seam: the points on its thinner side (a seam needs data on
    /// both surfaces; a circle drawn on a plate is all plate), weighted by the fraction of
    /// the band explained (a model that leaves a third of its band unexplained is not the
    /// shape there, however many points it takes).
    fn score(&self) -> f64 {
        self.main.min(self.branch) as f64 * self.fraction()
    }
}

impl JointFit {
    /// Fit joint model `joint` by its stage; its surfaces and model seam.
    fn fit(&self, joint: &'static str, cloud: &Arc<PointCloud>) -> Result<Candidate, String> {
        let inputs = Inputs::new().with("cloud", Value::Cloud(cloud.clone()));
        let mut ctx = StageContext::new(joint, None);
        let (out, surfaces_port) = match joint {
            "pipe_on_pipe" => (self.pipes.run(&inputs, &mut ctx), "pipes"),
            "pipe_on_plate" => (self.on_plate.run(&inputs, &mut ctx), "surfaces"),
            _ => (self.plates.run(&inputs, &mut ctx), "surfaces"),
        };
        let out = out.map_err(|e| e.to_string())?;
        let Some(Value::Surfaces(surfaces)) = out.get(surfaces_port) else {
            return Err(format!("the fit gave no `{surfaces_port}` output"));
        };
        let pair = SurfacePair::from_surfaces(surfaces)?;
        let seam = match joint {
            "plate_plate" => out.get("seam").cloned(),
            _ => {
                let model = CylinderIntersection { step: self.step };
                let inputs = Inputs::new().with("pipes", Value::Surfaces(surfaces.clone()));
                model
                    .run(&inputs, &mut ctx)
                    .map_err(|e| format!("the model seam: {e}"))?
                    .get("seam")
                    .cloned()
            }
        };
        let Some(Value::Polyline(seam)) = seam else {
            return Err("the fit gave no model seam".into());
        };
        if seam.points.len() < 2 {
            return Err("the model seam has fewer than 2 points".into());
        }
        let metrics = ctx.log().metrics.clone();
        let warnings = ctx.log().warnings.clone();
        Ok(Candidate {
            joint,
            surfaces: surfaces.clone(),
            pair,
            seam: seam.clone(),
            metrics,
            warnings,
        })
    }
}

/// The band points of `seam` (within `band`) and how many lie within `tol` of either surface.
fn support(cloud: &PointCloud, c: &Candidate, band: f64, tol: f64) -> Support {
    let tree = cloud.kdtree();
    let pts = cloud.points();
    let mut near = BTreeSet::new();
    let mut found = Vec::new();
    let mut last: Option<Point3<f64>> = None;
    let step = SAMPLE_STEP * band;
    let n = c.seam.points.len();
    for (i, p) in c.seam.points.iter().enumerate() {
        // sample the seam every half band (and always at its ends)
        if i + 1 < n && last.is_some_and(|q| (p - q).norm() < step) {
            continue;
        }
        last = Some(*p);
        tree.within(&p.cast::<f32>(), band as f32, &mut found);
        near.extend(found.iter().copied());
    }
    let (mut main, mut branch) = (0, 0);
    for &i in &near {
        let q = pts[i as usize].cast::<f64>();
        let (dm, db) = (
            c.pair.main.signed_distance(&q).abs(),
            c.pair.branch.signed_distance(&q).abs(),
        );
        if dm <= tol && dm <= db {
            main += 1;
        } else if db <= tol {
            branch += 1;
        }
    }
    Support {
        band: near.len(),
        main,
        branch,
    }
}

impl Stage for JointFit {
    fn inputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::cloud(
            "cloud",
            "the joint, with normals oriented toward the sensor (plate pairs need them)",
        )]
    }
    fn outputs(&self) -> Vec<PortSpec> {
        vec![
            PortSpec::new(
                "surfaces",
                PortType::Surfaces,
                "the chosen joint's main and branch surfaces",
            ),
            PortSpec::new(
                "seam",
                PortType::Polyline,
                "the chosen joint's model seam (closed loop for a branch, open line for plates)",
            ),
            PortSpec::new(
                "metrics",
                PortType::Metrics,
                "each model's explained fraction and band points, the chosen model's fit",
            ),
        ]
    }
    fn validate(&self) -> Result<(), String> {
        if self.joints.is_empty() {
            return Err(format!("joints: name at least one of {JOINTS:?}"));
        }
        for j in &self.joints {
            if !JOINTS.contains(&j.as_str()) {
                return Err(format!(
                    "joints: unknown joint {j:?}; the joints are {JOINTS:?}"
                ));
            }
        }
        // the nested fits' own declared ranges and checks
        let nested = |name: &str, r: Result<(), String>| r.map_err(|e| format!("{name}: {e}"));
        nested(
            "pipes",
            self.pipes.check_ranges().and(self.pipes.validate()),
        )?;
        nested(
            "on_plate",
            self.on_plate.check_ranges().and(self.on_plate.validate()),
        )?;
        nested(
            "plates",
            self.plates.check_ranges().and(self.plates.validate()),
        )?;
        Ok(())
    }
    fn run(&self, inputs: &Inputs, ctx: &mut StageContext) -> Result<Outputs, StageError> {
        let cloud = inputs.nonempty_cloud("cloud")?;
        if cloud.normals().is_none() {
            return Err(StageError::Input {
                port: "cloud".into(),
                msg: "the cloud has no normals: JointFit needs them (add a normals stage)".into(),
            });
        }
        // 1. every model the user allows, each by its own stage
        let mut fitted = Vec::new();
        let mut reasons = Vec::new(); // (joint, why not), for the failure message
        let mut outcome = Vec::new(); // (joint, what became of it), for the facts
        for joint in JOINTS {
            if !self.joints.iter().any(|j| j == joint) {
                continue;
            }
            let _span = tracing::info_span!("joint", joint).entered();
            match self.fit(joint, cloud) {
                Ok(c) => fitted.push(c),
                Err(e) => {
                    tracing::info!("{joint} does not fit: {e}");
                    outcome.push((joint, "no fit".to_string()));
                    reasons.push(format!("{joint}: {e}"));
                }
            }
        }
        if fitted.is_empty() {
            return Err(StageError::failed(format!(
                "no joint model fits the scan: {}",
                reasons.join("; ")
            )));
        }
        // 2. a common yardstick: band width from the spacing, tolerance from the noise
        let band = self
            .band
            .resolve_at_least(6.0, 10.0, || median_spacing(cloud.points()))
            .ok_or_else(|| {
                StageError::failed(
                    "band: \"auto\" needs the point spacing, and the cloud has too few points \
                     to measure it",
                )
            })?;
        let noise = seamflow_core::noise::surface_noise(cloud);
        if let Some(n) = noise {
            ctx.metric("noise", n, "mm");
        }
        let tol = self
            .tolerance
            .unwrap_or_else(|| (NOISE_K * noise.unwrap_or(0.0)).max(MIN_TOLERANCE));
        ctx.metric("band", band, "mm");
        ctx.metric("tolerance", tol, "mm");
        // 3. the support of each, and the choice; `fitted` runs from the simplest model up,
        // so a later one must beat the best by TIE
        let mut supports = Vec::new();
        let mut best: Option<(usize, Support)> = None;
        for (k, c) in fitted.iter().enumerate() {
            let s = support(cloud, c, band, tol);
            supports.push(s);
            ctx.metric(&format!("{}_explained", c.joint), s.fraction(), "");
            ctx.metric(&format!("{}_band_points", c.joint), s.band as f64, "");
            if s.fraction() < self.min_explained {
                let why = format!(
                    "its surfaces ({}) explain {:.0} % of the {} points within {band:.1} mm of its \
                     seam (min_explained {:.0} %, tolerance {tol:.2} mm)",
                    c.pair.describe(),
                    100.0 * s.fraction(),
                    s.band,
                    100.0 * self.min_explained
                );
                tracing::info!("{} refused: {why}", c.joint);
                outcome.push((c.joint, format!("{:.0} % explained", 100.0 * s.fraction())));
                reasons.push(format!("{}: {why}", c.joint));
                continue;
            }
            if let Some(n) = noise {
                let worst = c.pair.main_rmse().max(c.pair.branch_rmse());
                if worst > RMSE_NOISE * n.max(MIN_TOLERANCE / NOISE_K) {
                    let why = format!(
                        "its surfaces ({}) fit with an RMSE of {worst:.2} mm, {:.1} × the scan's \
                         noise of {n:.2} mm (at most {RMSE_NOISE}): not the shape of the data",
                        c.pair.describe(),
                        worst / n
                    );
                    tracing::info!("{} refused: {why}", c.joint);
                    outcome.push((c.joint, format!("RMSE {worst:.2} mm")));
                    reasons.push(format!("{}: {why}", c.joint));
                    continue;
                }
            }
            if best.is_none_or(|(_, b)| s.score() > (1.0 + TIE) * b.score()) {
                best = Some((k, s));
            }
        }
        let Some((k, s)) = best else {
            return Err(StageError::failed(format!(
                "no joint model is supported by the data along its seam: {}",
                reasons.join("; ")
            )));
        };
        let chosen = &fitted[k];
        for (j, c) in fitted.iter().enumerate() {
            let sj = supports[j];
            if j != k && !outcome.iter().any(|(o, _)| *o == c.joint) {
                outcome.push((
                    c.joint,
                    format!("{} / {} band points on its surfaces", sj.main, sj.branch),
                ));
            }
        }
        for w in &chosen.warnings {
            ctx.warn(w.clone());
        }
        ctx.fact("joint", chosen.joint);
        outcome.sort_by_key(|(j, _)| JOINTS.iter().position(|x| x == j));
        let others: Vec<String> = outcome.iter().map(|(j, o)| format!("{j} {o}")).collect();
        ctx.fact(
            "joint_evidence",
            format!(
                "{} ({}): of the {} points within {band:.1} mm of its seam, {} lie on the main \
                 and {} on the branch surface ({:.0} %, tolerance {tol:.2} mm); others: {}",
                chosen.joint,
                chosen.pair.describe(),
                s.band,
                s.main,
                s.branch,
                100.0 * s.fraction(),
                if others.is_empty() {
                    "none tried".to_string()
                } else {
                    others.join(", ")
                }
            ),
        );
        let mut metrics = chosen.metrics.clone();
        for (name, m) in &chosen.metrics.values {
            ctx.metric(name, m.value, &m.unit);
        }
        metrics.insert("explained", s.fraction(), "");
        ctx.metric("explained", s.fraction(), "");
        Ok(Outputs::new()
            .with("surfaces", Value::Surfaces(chosen.surfaces.clone()))
            .with("seam", Value::Polyline(chosen.seam.clone()))
            .with("metrics", Value::Metrics(Arc::new(metrics))))
    }
}

#[cfg(test)]
mod tests {
    use seamflow_core::registry::Registry;

    #[test]
    fn bad_joints_and_nested_parameters_are_named() {
        let reg = Registry::builtin();
        let make = |params: serde_json::Value| {
            let serde_json::Value::Object(p) = params else {
                unreachable!()
            };
            reg.instantiate("JointFit", &p).map(|_| ())
        };
        assert!(make(serde_json::json!({})).is_ok());
        let e = make(serde_json::json!({"joints": ["pipe_on_pipe", "butt"]}))
            .unwrap_err()
            .to_string();
        assert!(e.contains("unknown joint \"butt\""), "{e}");
        let e = make(serde_json::json!({"joints": []}))
            .unwrap_err()
            .to_string();
        assert!(e.contains("name at least one"), "{e}");
        // a nested fit's declared range, named with its fit
        let e = make(serde_json::json!({"plates": {"min_leg": -1.0}}))
            .unwrap_err()
            .to_string();
        assert!(e.contains("plates:") && e.contains("min_leg"), "{e}");
        let e = make(serde_json::json!({"min_explained": 1.5}))
            .unwrap_err()
            .to_string();
        assert!(e.contains("min_explained"), "{e}");
    }
}
