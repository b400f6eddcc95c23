//! `CylinderIntersection`: the seam of the branch cylinder with the main member — a cylinder
//! (the saddle) or a plane (a set-on tube on a plate) — the model that `SeamRefine` starts
//! from (and a detector in its own right, METHOD §9).
//!
//! Parametrised by the angle φ around the branch axis: a generator of the branch surface is
//! the line q(φ) + t·d with q(φ) = c + r(cos φ u + sin φ v).
//! - Main cylinder: it meets the generator where |P(q + t d − C)|² = R² (P: projection
//!   perpendicular to the main axis), a quadratic in t; the seam is the outer root (the larger
//!   t — the branch axis points out of the joint), where the generator leaves the main pipe.
//!   u is the main axis made perpendicular to d, so for a tee φ = 0 is a crotch point.
//! - Main plane n·(x − p₀) = 0: t = n·(p₀ − q)/(n·d), one root (a circle, or an ellipse for a
//!   tilted tube); u is the plane normal made perpendicular to d (the tilt direction).
//!
//! v = d × u. The loop is resampled to a near-constant arc-length `step` and every point is
//! evaluated exactly (not interpolated).

use std::f64::consts::TAU;
use std::sync::Arc;

use crate::saddle::JointModel;
use nalgebra::{Point3, Vector3};
use seamflow_core::stage::{Inputs, Outputs, PortSpec, Stage, StageContext, StageError};
use seamflow_core::stage_params;
use seamflow_core::value::attributes::OBSERVED;
use seamflow_core::value::{Metrics, Polyline, PortType, Primitive, Value};

use super::geometry::{axis_distance, check_joint, perp_basis};

/// A branch generator that misses the main cylinder by less than this (mm) is taken as
/// tangent to it: fitted radii of an equal tee (r = R) scatter by a few µm either way.
pub const TANGENT_TOLERANCE: f64 = 0.02;

/// A branch axis closer than this to the plate's plane (|n·d| = sin of the angle) meets it too
/// obliquely for a seam: 5°.
const MIN_PLATE_SINE: f64 = 0.087_155_742_747_658_17;

/// The main member's direction that fixes φ = 0: the main axis, or the plate's normal.
fn main_direction(m: &JointModel) -> Option<Vector3<f64>> {
    match &m.main {
        Primitive::Cylinder(c) => Some(c.axis.into_inner()),
        Primitive::Plane(p) => Some(p.normal.into_inner()),
        Primitive::Cone(_) => None,
    }
}

/// The frame of the branch generators: (u, v) perpendicular to the branch axis d.
fn branch_frame(m: &JointModel) -> (Vector3<f64>, Vector3<f64>) {
    let d = m.branch.axis.into_inner();
    let a = main_direction(m).unwrap_or(d);
    match (a - d * a.dot(&d)).try_normalize(1e-9) {
        Some(u) => (u, d.cross(&u)),
        None => perp_basis(&d),
    }
}

/// The seam point at angle `phi` around the branch axis: (point, t along the branch axis from
/// its axis point), or `None` when that generator misses the main member.
pub fn seam_point(m: impl Into<JointModel>, phi: f64) -> Option<(Point3<f64>, f64)> {
    let m = m.into();
    let (u, v) = branch_frame(&m);
    seam_point_in(&m, &u, &v, phi)
}

fn seam_point_in(
    m: &JointModel,
    u: &Vector3<f64>,
    v: &Vector3<f64>,
    phi: f64,
) -> Option<(Point3<f64>, f64)> {
    let d = m.branch.axis.into_inner();
    let q = m.branch.point + (u * phi.cos() + v * phi.sin()) * m.branch.radius;
    let main = match &m.main {
        Primitive::Cylinder(c) => c,
        Primitive::Plane(p) => {
            let n = p.normal.into_inner();
            let nd = n.dot(&d);
            if nd.abs() < MIN_PLATE_SINE {
                return None;
            }
            let t = n.dot(&(p.point - q)) / nd;
            return Some((q + d * t, t));
        }
        Primitive::Cone(_) => return None,
    };
    let a = main.axis.into_inner();
    let w = q - main.point;
    let w0 = w - a * w.dot(&a);
    let wd = d - a * d.dot(&a);
    let qa = wd.norm_squared();
    let qb = w0.dot(&wd);
    let qc = w0.norm_squared() - main.radius * main.radius;
    let mut disc = qb * qb - qa * qc;
    if qa < 1e-18 {
        return None;
    }
    if disc < 0.0 {
        // the generator passes outside the main cylinder by `miss`; a graze within
        // TANGENT_TOLERANCE (an equal tee whose fitted r came out a hair above R) touches
        let closest = (w0.norm_squared() - qb * qb / qa).max(0.0).sqrt();
        if closest - main.radius > TANGENT_TOLERANCE {
            return None;
        }
        disc = 0.0;
    }
    // larger root, written to avoid cancellation: t = (−b + √D)/a = −c / (b + √D) when b < 0
    let s = disc.sqrt();
    let t = if qb <= 0.0 {
        (s - qb) / qa
    } else {
        -qc / (qb + s)
    };
    Some((q + d * t, t))
}

/// Why a branch and its main member have no closed seam.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IntersectError {
    #[error("the pipe axes are parallel: the branch cannot meet the main pipe in a saddle")]
    Parallel,
    #[error(
        "the branch axis lies within {angle_deg:.1}° of the plate's plane (at least 5° needed): \
         the tube does not stand on the plate"
    )]
    AlongPlate { angle_deg: f64 },
    #[error(
        "the branch does not meet the main pipe all the way round: the branch generator at \
         φ = {phi_deg:.1}° misses the main cylinder (axis offset {offset:.3} mm + branch radius \
         {r:.3} mm = {sum:.3} mm > main radius {big_r:.3} mm: the nozzle overhangs)"
    )]
    Overhang {
        phi_deg: f64,
        offset: f64,
        r: f64,
        sum: f64,
        big_r: f64,
    },
    #[error("step must be > 0 mm, got {0}")]
    BadStep(f64),
    #[error("{0}")]
    BadModel(String),
}

/// The closed seam of `m`, sampled every `step` mm of arc length (at least 16 points), with
/// the outward normals of both surfaces at each point.
pub fn intersect_pipes(m: impl Into<JointModel>, step: f64) -> Result<Polyline, IntersectError> {
    let m = &m.into();
    if !(step.is_finite() && step > 0.0) {
        return Err(IntersectError::BadStep(step));
    }
    check_joint(m).map_err(IntersectError::BadModel)?;
    let (u, v) = branch_frame(m);
    let d = m.branch.axis.into_inner();
    match &m.main {
        Primitive::Cylinder(c) => {
            let a = c.axis.into_inner();
            if (d - a * a.dot(&d)).norm() < 1e-9 {
                return Err(IntersectError::Parallel);
            }
        }
        Primitive::Plane(p) => {
            let nd = p.normal.dot(&d).abs();
            if nd < MIN_PLATE_SINE {
                return Err(IntersectError::AlongPlate {
                    angle_deg: nd.min(1.0).asin().to_degrees(),
                });
            }
        }
        Primitive::Cone(_) => {
            return Err(IntersectError::BadModel(
                "a cone main surface is not supported".into(),
            ));
        }
    }
    // fine table of φ → cumulative length, then exact evaluation at equal arc lengths
    let fine = 4096usize;
    let mut table = Vec::with_capacity(fine + 1);
    for k in 0..=fine {
        let phi = k as f64 / fine as f64 * TAU;
        match seam_point_in(m, &u, &v, phi) {
            Some((p, _)) => table.push((phi, p)),
            None => {
                let Some(pipes) = m.pipes() else {
                    return Err(IntersectError::Parallel);
                };
                let offset = axis_distance(&pipes);
                return Err(IntersectError::Overhang {
                    phi_deg: phi.to_degrees(),
                    offset,
                    r: m.branch.radius,
                    sum: offset + m.branch.radius,
                    big_r: pipes.main.radius,
                });
            }
        }
    }
    let mut cum = vec![0.0; table.len()];
    for k in 1..table.len() {
        cum[k] = cum[k - 1] + (table[k].1 - table[k - 1].1).norm();
    }
    let total = cum[fine];
    let n = ((total / step).ceil() as usize).max(16);
    let mut points = Vec::with_capacity(n);
    let mut nm = Vec::with_capacity(n);
    let mut nb = Vec::with_capacity(n);
    let mut k = 0;
    for i in 0..n {
        let s = total * i as f64 / n as f64;
        while k + 1 < fine && cum[k + 1] < s {
            k += 1;
        }
        let span = cum[k + 1] - cum[k];
        let f = if span > 0.0 { (s - cum[k]) / span } else { 0.0 };
        let phi = table[k].0 + f * (table[k + 1].0 - table[k].0);
        let (p, _) = seam_point_in(m, &u, &v, phi).ok_or(IntersectError::Parallel)?;
        let radial_b = u * phi.cos() + v * phi.sin();
        let radial_m = match &m.main {
            Primitive::Cylinder(c) => {
                let a = c.axis.into_inner();
                let w = p - c.point;
                (w - a * w.dot(&a)).normalize()
            }
            Primitive::Plane(pl) => pl.normal.into_inner(),
            Primitive::Cone(c) => c.normal_at(&p),
        };
        points.push(p);
        nm.push(radial_m);
        nb.push(radial_b);
    }
    // the model intersected: nothing here was measured at the seam
    let mut seam = Polyline::new(points, true).with_normals(nm, nb);
    seam.attrs
        .set_scalars(OBSERVED, vec![0.0; seam.points.len()]);
    Ok(seam)
}

stage_params! {
    /// The seam as a model: the analytic intersection of the fitted branch cylinder with the
    /// main cylinder or plate, a closed loop sampled every `step` mm, with both surface
    /// normals per point.
    pub struct CylinderIntersection {
        /// Arc-length spacing of the output points.
        step: f64 = 0.5, unit "mm" range > 0.0,
    }
}

impl Stage for CylinderIntersection {
    fn inputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::new(
            "pipes",
            PortType::Surfaces,
            "main cylinder or plane and branch cylinder (branch axis out of the joint)",
        )]
    }
    fn outputs(&self) -> Vec<PortSpec> {
        vec![
            PortSpec::new(
                "seam",
                PortType::Polyline,
                "closed seam loop with main/branch normals",
            ),
            PortSpec::new("metrics", PortType::Metrics, "seam length"),
        ]
    }
    fn run(&self, inputs: &Inputs, ctx: &mut StageContext) -> Result<Outputs, StageError> {
        let pipes = JointModel::from_input(inputs, "pipes")?;
        let seam =
            intersect_pipes(pipes, self.step).map_err(|e| StageError::failed(e.to_string()))?;
        let len = seam.length();
        let mut metrics = Metrics::default();
        metrics.insert("length", len, "mm");
        ctx.metric("length", len, "mm");
        Ok(Outputs::new()
            .with("seam", Value::Polyline(Arc::new(seam)))
            .with("metrics", Value::Metrics(Arc::new(metrics))))
    }
}

#[cfg(test)]
mod tests {
    use crate::saddle::PipeModel;
    use seamflow_core::registry::Registry;
    use seamflow_core::value::Cylinder;

    use super::*;

    fn cyl(point: Point3<f64>, axis: Vector3<f64>, radius: f64) -> Cylinder {
        Cylinder::exact(point, axis, radius)
    }

    fn tee(big_r: f64, r: f64) -> PipeModel {
        PipeModel {
            main: cyl(Point3::origin(), Vector3::x(), big_r),
            branch: cyl(Point3::origin(), Vector3::z(), r),
        }
    }

    #[test]
    fn tee_matches_the_closed_form_curve() {
        for (big_r, r) in [(50.0, 20.0), (50.0, 47.5), (30.0, 30.0)] {
            let m = tee(big_r, r);
            for k in 0..360 {
                let phi = (k as f64).to_radians();
                let (p, _) = seam_point(&m, phi).unwrap();
                let want = Point3::new(
                    r * phi.cos(),
                    r * phi.sin(),
                    (big_r * big_r - r * r * phi.sin().powi(2)).sqrt(),
                );
                assert!(
                    (p - want).norm() < 1e-9,
                    "R {big_r} r {r} φ {k}°: {p} vs {want}"
                );
            }
            let seam = intersect_pipes(&m, 0.5).unwrap();
            assert!(seam.closed);
            let nm = seam.n1().unwrap();
            let nb = seam.n2().unwrap();
            for (i, p) in seam.points.iter().enumerate() {
                // on both cylinders, and the closed form holds with φ = atan2(y, x)
                let phi = p.y.atan2(p.x);
                let z = (big_r * big_r - r * r * phi.sin().powi(2)).sqrt();
                assert!((p.x.hypot(p.y) - r).abs() < 1e-9);
                assert!((p.z - z).abs() < 1e-9, "{p}");
                assert!((nm[i] - Vector3::new(0.0, p.y, p.z) / big_r).norm() < 1e-9);
                assert!((nb[i] - Vector3::new(p.x, p.y, 0.0) / r).norm() < 1e-9);
            }
            // spacing near the requested step (the r = R tee has a kink at the flanks, where
            // the φ table's linear inversion is least exact)
            let n = seam.points.len();
            for i in 0..n {
                let s = (seam.points[(i + 1) % n] - seam.points[i]).norm();
                assert!(s > 0.35 && s <= 0.5 + 1e-6, "spacing {s}");
            }
            assert!((seam.length() / n as f64 - 0.5).abs() < 0.01);
        }
    }

    #[test]
    fn a_rigid_motion_moves_the_seam_with_it() {
        let m = tee(40.0, 25.0);
        let iso = nalgebra::Isometry3::new(
            Vector3::new(100.0, -300.0, 250.0),
            Vector3::new(0.3, -1.1, 0.7),
        );
        let moved = PipeModel {
            main: cyl(
                iso * m.main.point,
                iso.rotation * m.main.axis.into_inner(),
                40.0,
            ),
            branch: cyl(
                iso * (m.branch.point + Vector3::z() * 7.0),
                iso.rotation * m.branch.axis.into_inner(),
                25.0,
            ),
        };
        for k in 0..36 {
            let phi = (k as f64 * 10.0).to_radians();
            let (p, _) = seam_point(&m, phi).unwrap();
            let (q, _) = seam_point(&moved, phi).unwrap();
            assert!((iso * p - q).norm() < 1e-9);
        }
    }

    #[test]
    fn lateral_points_lie_on_both_cylinders() {
        let a = 45f64.to_radians();
        let m = PipeModel {
            main: cyl(Point3::new(1.0, 2.0, 3.0), Vector3::x(), 40.0),
            branch: cyl(
                Point3::new(1.0, 7.0, 3.0),
                Vector3::new(a.cos(), 0.0, a.sin()),
                20.0,
            ),
        };
        let seam = intersect_pipes(&m, 0.5).unwrap();
        for p in &seam.points {
            assert!(m.main.signed_distance(p).abs() < 1e-9);
            assert!(m.branch.signed_distance(p).abs() < 1e-9);
            // the outer root: on the branch side of the main axis
            assert!((p - m.main.point).dot(&Vector3::z()) > 0.0);
        }
    }

    #[test]
    fn overhanging_nozzle_is_an_error_naming_the_numbers() {
        let mut m = tee(30.0, 20.0);
        m.branch.point = Point3::new(0.0, 15.0, 0.0);
        let e = intersect_pipes(&m, 0.5).unwrap_err().to_string();
        assert!(
            e.contains("15.000") && e.contains("20.000") && e.contains("30.000"),
            "{e}"
        );
        let reg = Registry::builtin();
        let stage = reg
            .instantiate("CylinderIntersection", &Default::default())
            .unwrap();
        let inputs = Inputs::new().with("pipes", m.to_value());
        let mut ctx = StageContext::new("x", None);
        assert!(stage.run(&inputs, &mut ctx).is_err());
        let mut bad = serde_json::Map::new();
        bad.insert("step".into(), serde_json::json!(0.0));
        assert!(reg.instantiate("CylinderIntersection", &bad).is_err());
    }

    #[test]
    fn stage_reports_the_length() {
        let reg = Registry::builtin();
        let stage = reg
            .instantiate("CylinderIntersection", &Default::default())
            .unwrap();
        let inputs = Inputs::new().with("pipes", tee(50.0, 10.0).to_value());
        let mut ctx = StageContext::new("x", None);
        let out = stage.run(&inputs, &mut ctx).unwrap();
        let Some(Value::Metrics(m)) = out.get("metrics") else {
            panic!("no metrics")
        };
        // r ≪ R: nearly a circle of radius r
        let len = m.get("length").unwrap();
        assert!((len - TAU * 10.0).abs() < 0.05 * TAU * 10.0, "{len}");
    }

    fn tube_on_plate(r: f64, tilt_deg: f64) -> JointModel {
        let t = tilt_deg.to_radians();
        JointModel {
            main: Primitive::Plane(seamflow_core::value::Plane::exact(
                Point3::new(0.0, 0.0, 0.0),
                Vector3::z(),
            )),
            branch: cyl(
                Point3::new(0.0, 0.0, 0.0),
                Vector3::new(t.sin(), 0.0, t.cos()),
                r,
            ),
        }
    }

    #[test]
    fn a_tube_on_a_plate_meets_it_in_a_circle_or_an_ellipse() {
        // upright: the circle of radius r; tilted by α about y: the ellipse with semi-axes
        // r / cos α (along x) and r (along y), centred on the axis foot
        for (r, tilt) in [(30.0, 0.0), (20.0, 25.0), (12.5, 45.0)] {
            let m = tube_on_plate(r, tilt);
            let seam = intersect_pipes(&m, 0.5).unwrap();
            assert!(seam.closed && seam.points.len() >= 16);
            let a = r / tilt.to_radians().cos();
            for (i, p) in seam.points.iter().enumerate() {
                assert!(p.z.abs() < 1e-12, "off the plate: {p}");
                let e = (p.x / a).powi(2) + (p.y / r).powi(2);
                assert!(
                    (e - 1.0).abs() < 1e-12,
                    "r {r} tilt {tilt}: {p} not on the ellipse"
                );
                assert!(m.branch.signed_distance(p).abs() < 1e-9);
                let n1 = seam.n1().unwrap()[i];
                assert!((n1 - Vector3::z()).norm() < 1e-15);
                let n2 = seam.n2().unwrap()[i];
                assert!((n2 - m.branch.normal_at(p)).norm() < 1e-9);
            }
            // Ramanujan's perimeter of that ellipse
            let h = ((a - r) / (a + r)).powi(2);
            let perimeter =
                std::f64::consts::PI * (a + r) * (1.0 + 3.0 * h / (10.0 + (4.0 - 3.0 * h).sqrt()));
            assert!(
                (seam.length() - perimeter).abs() < 1e-3 * perimeter,
                "{}",
                seam.length()
            );
        }
    }

    #[test]
    fn a_tube_lying_on_the_plate_is_an_error() {
        let e = intersect_pipes(tube_on_plate(20.0, 88.0), 0.5)
            .unwrap_err()
            .to_string();
        assert!(e.contains("plate's plane") && e.contains("2.0°"), "{e}");
        // a plate main reaches the stage through the generic surfaces
        let reg = Registry::builtin();
        let stage = reg
            .instantiate("CylinderIntersection", &Default::default())
            .unwrap();
        let inputs = Inputs::new().with("pipes", tube_on_plate(20.0, 10.0).to_value());
        let mut ctx = StageContext::new("x", None);
        assert!(stage.run(&inputs, &mut ctx).is_ok());
    }
}
