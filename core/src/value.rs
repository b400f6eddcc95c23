//! The values that flow along graph edges, and their port types.
//!
//! Geometry other than clouds is `f64`: there are few such values (key points, curves, poses)
//! and they are the product's output, so they keep full precision.

use std::collections::BTreeMap;
use std::fmt;
use std::sync::Arc;

use nalgebra::{Isometry3, Point3, Unit, Vector3};
use serde::{Deserialize, Serialize};

use crate::cloud::PointCloud;
use crate::curve::BSpline;

/// The type of a port; an edge is valid only between ports of equal type.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum PortType {
    /// A point cloud ([`PointCloud`]).
    Cloud,
    /// Indices into the cloud a stage was given.
    Indices,
    /// An ordered list of 3-D points (key points, a sampled seam), optionally with normals.
    Polyline,
    /// A parametric curve (B-spline).
    Curve,
    /// A sequence of torch poses.
    Trajectory,
    /// A rigid transform.
    Transform,
    /// The two fitted pipes (main and branch cylinders).
    Cylinders,
    /// Named numbers with units (evaluation results, fit statistics).
    Metrics,
}

impl fmt::Display for PortType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Debug::fmt(self, f)
    }
}

/// A value on an edge. Clones are cheap (reference counted).
#[derive(Debug, Clone)]
pub enum Value {
    Cloud(Arc<PointCloud>),
    Indices(Arc<Vec<u32>>),
    Polyline(Arc<Polyline>),
    Curve(Arc<BSpline>),
    Trajectory(Arc<Trajectory>),
    Transform(Isometry3<f64>),
    Cylinders(Arc<PipeModel>),
    Metrics(Arc<Metrics>),
}

impl Value {
    pub fn port_type(&self) -> PortType {
        match self {
            Value::Cloud(_) => PortType::Cloud,
            Value::Indices(_) => PortType::Indices,
            Value::Polyline(_) => PortType::Polyline,
            Value::Curve(_) => PortType::Curve,
            Value::Trajectory(_) => PortType::Trajectory,
            Value::Transform(_) => PortType::Transform,
            Value::Cylinders(_) => PortType::Cylinders,
            Value::Metrics(_) => PortType::Metrics,
        }
    }

    /// A number that says how big the value is (points, indices, poses...), for reports.
    pub fn size(&self) -> usize {
        match self {
            Value::Cloud(c) => c.len(),
            Value::Indices(i) => i.len(),
            Value::Polyline(p) => p.points.len(),
            Value::Curve(c) => c.control.len(),
            Value::Trajectory(t) => t.poses.len(),
            Value::Transform(_) => 1,
            Value::Cylinders(_) => 2,
            Value::Metrics(m) => m.values.len(),
        }
    }

    /// What [`Value::size`] counts, for reports ("points", "poses", ...).
    pub fn size_unit(&self) -> &'static str {
        match self {
            Value::Cloud(_) | Value::Polyline(_) => "points",
            Value::Indices(_) => "indices",
            Value::Curve(_) => "control points",
            Value::Trajectory(_) => "poses",
            Value::Transform(_) => "transform",
            Value::Cylinders(_) => "cylinders",
            Value::Metrics(_) => "metrics",
        }
    }
}

/// An ordered list of points; for a seam, each point may carry the two surface normals
/// (main pipe `n1`, branch pipe `n2`, both pointing out of the material).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Polyline {
    pub points: Vec<Point3<f64>>,
    /// Whether the last point connects back to the first.
    pub closed: bool,
    /// Main-pipe surface normal at each point, if known.
    pub normals_main: Option<Vec<Vector3<f64>>>,
    /// Branch-pipe surface normal at each point, if known.
    pub normals_branch: Option<Vec<Vector3<f64>>>,
}

impl Polyline {
    pub fn new(points: Vec<Point3<f64>>, closed: bool) -> Self {
        Self {
            points,
            closed,
            normals_main: None,
            normals_branch: None,
        }
    }

    /// Total length, including the closing segment of a closed polyline.
    pub fn length(&self) -> f64 {
        let open: f64 = self.points.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
        match (self.closed, self.points.first(), self.points.last()) {
            (true, Some(a), Some(b)) => open + (a - b).norm(),
            _ => open,
        }
    }
}

/// Torch poses along the seam: each maps the torch frame into the base frame (mm).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    pub poses: Vec<Isometry3<f64>>,
    pub closed: bool,
}

/// An infinite cylinder: axis through `point` along `axis`, with `radius` (mm).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cylinder {
    pub point: Point3<f64>,
    pub axis: Unit<Vector3<f64>>,
    pub radius: f64,
    /// RMS of the radial residuals of the inliers (mm).
    pub rmse: f64,
    pub inliers: usize,
}

impl Cylinder {
    /// A cylinder with no fit behind it (`rmse` 0, no inliers): a nominal pipe or a test's
    /// ground truth. `axis` need not be of unit length.
    pub fn exact(point: Point3<f64>, axis: Vector3<f64>, radius: f64) -> Self {
        Cylinder {
            point,
            axis: nalgebra::Unit::new_normalize(axis),
            radius,
            rmse: 0.0,
            inliers: 0,
        }
    }

    /// Signed distance of `p` from the surface (positive outside).
    pub fn signed_distance(&self, p: &Point3<f64>) -> f64 {
        let d = p - self.point;
        (d - self.axis.into_inner() * d.dot(&self.axis)).norm() - self.radius
    }

    /// Outward unit normal of the surface at (or nearest to) `p`.
    pub fn normal_at(&self, p: &Point3<f64>) -> Vector3<f64> {
        let d = p - self.point;
        let radial = d - self.axis.into_inner() * d.dot(&self.axis);
        radial.normalize()
    }
}

/// The two pipes of a saddle joint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PipeModel {
    pub main: Cylinder,
    pub branch: Cylinder,
}

/// One named number with its unit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metric {
    pub value: f64,
    pub unit: String,
}

/// Named numbers with units, in insertion-independent (sorted) order.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    pub values: BTreeMap<String, Metric>,
}

impl Metrics {
    pub fn insert(&mut self, name: &str, value: f64, unit: &str) {
        self.values.insert(
            name.to_string(),
            Metric {
                value,
                unit: unit.to_string(),
            },
        );
    }

    pub fn get(&self, name: &str) -> Option<f64> {
        self.values.get(name).map(|m| m.value)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closed_polyline_length_includes_closing_segment() {
        let sq = vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(1.0, 1.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
        ];
        assert_eq!(Polyline::new(sq.clone(), false).length(), 3.0);
        assert_eq!(Polyline::new(sq, true).length(), 4.0);
    }

    #[test]
    fn cylinder_distance_and_normal() {
        let c = Cylinder::exact(Point3::origin(), Vector3::z() * 3.0, 2.0);
        assert_eq!(c.axis.into_inner(), Vector3::z());
        let p = Point3::new(3.0, 0.0, 7.0);
        assert!((c.signed_distance(&p) - 1.0).abs() < 1e-12);
        assert!((c.normal_at(&p) - Vector3::x()).norm() < 1e-12);
    }
}
