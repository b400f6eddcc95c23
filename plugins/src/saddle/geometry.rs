//! f64 geometry of a branch joint (two cylinders, or a cylinder on a plane): axis relations,
//! and the point where two (locally offset) surfaces cross in a given plane — the kernel of
//! both the model seam and its refinement.

use crate::saddle::{JointModel, PipeModel, SurfacePair};
use nalgebra::{Matrix2, Point3, Vector2, Vector3};
use seamflow_core::value::{Cylinder, Primitive};

/// Two unit vectors perpendicular to `a` and to each other, (u, v, a) right-handed.
/// Deterministic: u is built from the world axis least aligned with `a`.
pub fn perp_basis(a: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let a = a.normalize();
    let pick = if a.x.abs() <= a.y.abs() && a.x.abs() <= a.z.abs() {
        Vector3::x()
    } else if a.y.abs() <= a.z.abs() {
        Vector3::y()
    } else {
        Vector3::z()
    };
    let u = (pick - a * a.dot(&pick)).normalize();
    let v = a.cross(&u);
    (u, v)
}

/// Parameters (s, t) of the closest points `c1 + s a1` and `c2 + t a2` of two lines (unit
/// directions); `None` when the lines are parallel (within 1e-9 rad).
pub fn closest_params(
    c1: &Point3<f64>,
    a1: &Vector3<f64>,
    c2: &Point3<f64>,
    a2: &Vector3<f64>,
) -> Option<(f64, f64)> {
    let w = c1 - c2;
    let b = a1.dot(a2);
    let den = 1.0 - b * b;
    if den < 1e-18 {
        return None;
    }
    let d = a1.dot(&w);
    let e = a2.dot(&w);
    Some(((b * e - d) / den, (e - b * d) / den))
}

/// Angle between two axes (lines, so in [0°, 90°]).
pub fn axis_angle_deg(a1: &Vector3<f64>, a2: &Vector3<f64>) -> f64 {
    let c = (a1.dot(a2) / (a1.norm() * a2.norm())).abs().min(1.0);
    c.acos().to_degrees()
}

/// Distance between the two axes (the nozzle's eccentricity for a branch on a main pipe).
pub fn axis_distance(m: &PipeModel) -> f64 {
    let (a1, a2) = (m.main.axis.into_inner(), m.branch.axis.into_inner());
    match closest_params(&m.main.point, &a1, &m.branch.point, &a2) {
        Some((s, t)) => ((m.main.point + a1 * s) - (m.branch.point + a2 * t)).norm(),
        None => {
            let w = m.branch.point - m.main.point;
            (w - a1 * w.dot(&a1)).norm()
        }
    }
}

/// Why a pipe model is unusable: a non-finite number or a radius ≤ 0 (e.g. from a hand-written
/// config), named by pipe.
pub fn check_pipes(m: &PipeModel) -> Result<(), String> {
    for (name, c) in [("main", &m.main), ("branch", &m.branch)] {
        check_cylinder(name, c)?;
    }
    Ok(())
}

fn check_cylinder(name: &str, c: &Cylinder) -> Result<(), String> {
    let finite = c.point.iter().chain(c.axis.iter()).all(|x| x.is_finite());
    let radius_ok = c.radius.is_finite() && c.radius > 0.0;
    if !finite || !radius_ok {
        return Err(format!(
            "the {name} cylinder is invalid (point {:?}, axis {:?}, radius {})",
            c.point.coords.as_slice(),
            c.axis.as_slice(),
            c.radius
        ));
    }
    Ok(())
}

/// [`check_pipes`] for a joint whose main member may be a plane.
pub fn check_joint(m: &JointModel) -> Result<(), String> {
    check_surface("main", &m.main)?;
    check_cylinder("branch", &m.branch)
}

/// [`check_pipes`] for any two surfaces (planes or cylinders).
pub fn check_pair(m: &SurfacePair) -> Result<(), String> {
    check_surface("main", &m.main)?;
    check_surface("branch", &m.branch)
}

fn check_surface(name: &str, s: &Primitive) -> Result<(), String> {
    match s {
        Primitive::Cylinder(c) => check_cylinder(name, c),
        Primitive::Plane(p) => {
            if p.point.iter().chain(p.normal.iter()).all(|x| x.is_finite()) {
                Ok(())
            } else {
                Err(format!(
                    "the {name} plane is invalid (point {:?}, normal {:?})",
                    p.point.coords.as_slice(),
                    p.normal.as_slice()
                ))
            }
        }
        other => Err(format!(
            "a {} {name} surface is not supported",
            other.kind()
        )),
    }
}

/// Signed distance from the surface of `c` (positive outside) and the outward radial unit
/// vector; the radial vector is undefined on the axis (returns `None` there).
#[inline]
pub fn radial(c: &Cylinder, p: &Point3<f64>) -> Option<(f64, Vector3<f64>)> {
    let a = c.axis.into_inner();
    let d = p - c.point;
    let w = d - a * d.dot(&a);
    let rho = w.norm();
    if rho < 1e-12 {
        return None;
    }
    Some((rho - c.radius, w / rho))
}

/// [`radial`] for the main member of a joint: for a plane, the signed distance along its
/// (outward) normal and the normal itself — defined everywhere.
#[inline]
pub fn surface_radial(s: &Primitive, p: &Point3<f64>) -> Option<(f64, Vector3<f64>)> {
    match s {
        Primitive::Cylinder(c) => radial(c, p),
        Primitive::Plane(pl) => Some((pl.signed_distance(p), pl.normal.into_inner())),
        Primitive::Cone(c) => Some((c.signed_distance(p), c.normal_at(p))),
    }
}

/// A surface described relative to a cylinder near a point `origin`: signed distance from
/// the cylinder equals `offset + tilt · (x − origin)` (a locally offset and tilted cylinder;
/// `tilt` is perpendicular to the cylinder normal at `origin`).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LocalOffset {
    pub offset: f64,
    pub tilt: Vector3<f64>,
}

impl LocalOffset {
    pub const ZERO: LocalOffset = LocalOffset {
        offset: 0.0,
        tilt: Vector3::new(0.0, 0.0, 0.0),
    };

    /// A constant offset, no tilt.
    pub fn flat(offset: f64) -> Self {
        LocalOffset {
            offset,
            tilt: Vector3::zeros(),
        }
    }
}

/// The point near `origin`, in the plane through `origin` normal to `tangent`, that lies on
/// both offset surfaces (Newton's method on the 2×2 system; quadratic convergence, a few
/// iterations). `None` when the surfaces are (nearly) parallel there or Newton leaves a
/// `max_step` neighbourhood of `origin`.
pub fn solve_two_surfaces(
    pipes: &SurfacePair,
    origin: &Point3<f64>,
    tangent: &Vector3<f64>,
    main: &LocalOffset,
    branch: &LocalOffset,
    max_step: f64,
) -> Option<Point3<f64>> {
    let (e1, e2) = perp_basis(tangent);
    let mut x = *origin;
    for _ in 0..40 {
        let (d1, n1) = surface_radial(&pipes.main, &x)?;
        let (d2, n2) = surface_radial(&pipes.branch, &x)?;
        let dx = x - origin;
        let f = Vector2::new(
            d1 - main.offset - main.tilt.dot(&dx),
            d2 - branch.offset - branch.tilt.dot(&dx),
        );
        let g1 = n1 - main.tilt;
        let g2 = n2 - branch.tilt;
        let j = Matrix2::new(g1.dot(&e1), g1.dot(&e2), g2.dot(&e1), g2.dot(&e2));
        // |det| = sin of the angle between the surfaces (in the plane): reject near-tangency.
        if j.determinant().abs() < 1e-6 {
            return None;
        }
        let step = j.try_inverse()? * f;
        x -= e1 * step.x + e2 * step.y;
        if !x.coords.iter().all(|c| c.is_finite()) || (x - origin).norm() > max_step {
            return None;
        }
        if step.norm() < 1e-13 {
            return Some(x);
        }
    }
    // Newton did not settle to 1e-13 mm in 40 steps: accept only a tiny residual.
    let (d1, _) = surface_radial(&pipes.main, &x)?;
    let (d2, _) = surface_radial(&pipes.branch, &x)?;
    let dx = x - origin;
    let r1 = d1 - main.offset - main.tilt.dot(&dx);
    let r2 = d2 - branch.offset - branch.tilt.dot(&dx);
    (r1.abs() < 1e-9 && r2.abs() < 1e-9).then_some(x)
}

/// Angle between the two outward surface normals at `p` (degrees): 90° at a tee's crotch,
/// under 20° at the flanks when r → R (METHOD §11); the seam is ill-conditioned as it → 0.
pub fn surface_angle_deg(pipes: &SurfacePair, p: &Point3<f64>) -> Option<f64> {
    let (_, n1) = surface_radial(&pipes.main, p)?;
    let (_, n2) = surface_radial(&pipes.branch, p)?;
    Some(n1.dot(&n2).clamp(-1.0, 1.0).acos().to_degrees())
}

#[cfg(test)]
mod tests {

    use super::*;

    fn cyl(point: Point3<f64>, axis: Vector3<f64>, radius: f64) -> Cylinder {
        Cylinder::exact(point, axis, radius)
    }

    #[test]
    fn basis_is_orthonormal_right_handed() {
        for a in [
            Vector3::new(0.0, 0.0, 1.0),
            Vector3::new(1.0, 2.0, -3.0),
            Vector3::new(-1.0, 0.0, 0.0),
        ] {
            let (u, v) = perp_basis(&a);
            let a = a.normalize();
            assert!(u.dot(&a).abs() < 1e-15 && v.dot(&a).abs() < 1e-15);
            assert!(u.dot(&v).abs() < 1e-15);
            assert!((u.cross(&v) - a).norm() < 1e-15);
        }
    }

    #[test]
    fn closest_points_of_skew_lines() {
        // x axis and a line along z through (0, 5, 0): common perpendicular along y, length 5.
        let (s, t) = closest_params(
            &Point3::new(3.0, 0.0, 0.0),
            &Vector3::x(),
            &Point3::new(0.0, 5.0, 2.0),
            &Vector3::z(),
        )
        .unwrap();
        assert!((s + 3.0).abs() < 1e-12 && (t + 2.0).abs() < 1e-12);
        let m = PipeModel {
            main: cyl(Point3::origin(), Vector3::x(), 10.0),
            branch: cyl(Point3::new(0.0, 5.0, 2.0), Vector3::z(), 3.0),
        };
        assert!((axis_distance(&m) - 5.0).abs() < 1e-12);
        assert!((axis_angle_deg(&Vector3::x(), &Vector3::new(-1.0, 1.0, 0.0)) - 45.0).abs() < 1e-9);
    }

    #[test]
    fn newton_finds_the_tee_seam_point_and_an_offset_one() {
        let (rm, rb) = (10.0, 6.0);
        let m = PipeModel {
            main: cyl(Point3::origin(), Vector3::x(), rm),
            branch: cyl(Point3::origin(), Vector3::z(), rb),
        };
        // the seam point at φ = 0 is (rb, 0, rm); its tangent is y
        let start = Point3::new(rb + 0.3, 0.0, rm - 0.2);
        let j = SurfacePair::from(m.clone());
        let p = solve_two_surfaces(
            &j,
            &start,
            &Vector3::y(),
            &LocalOffset::ZERO,
            &LocalOffset::ZERO,
            5.0,
        )
        .unwrap();
        assert!((p - Point3::new(rb, 0.0, rm)).norm() < 1e-12, "{p}");
        // both surfaces pushed out by 0.1: the crossing moves to (rb + 0.1, 0, rm + 0.1)
        let off = LocalOffset {
            offset: 0.1,
            tilt: Vector3::zeros(),
        };
        let q = solve_two_surfaces(&j, &p, &Vector3::y(), &off, &off, 5.0).unwrap();
        assert!(
            (q - Point3::new(rb + 0.1, 0.0, rm + 0.1)).norm() < 1e-12,
            "{q}"
        );
        assert!((surface_angle_deg(&j, &p).unwrap() - 90.0).abs() < 1e-9);
    }
}
