//! The joint vocabulary over core's generic surfaces: a branch cylinder in the role [`BRANCH`]
//! standing on a main member in the role [`MAIN`] — a pipe ([`PipeModel`], the saddle) or a
//! plate ([`JointModel`] with a plane main: a set-on tube on a plate, the saddle with R → ∞).

use std::sync::Arc;

use seamflow_core::stage::{Inputs, StageError};
use seamflow_core::value::{Cylinder, Primitive, Surfaces, Value};

/// The role of the main (run) pipe.
pub const MAIN: &str = "main";
/// The role of the branch pipe (nozzle) that stands on the main pipe.
pub const BRANCH: &str = "branch";

/// The two pipes of a saddle joint.
#[derive(Debug, Clone, PartialEq)]
pub struct PipeModel {
    pub main: Cylinder,
    pub branch: Cylinder,
}

impl PipeModel {
    /// As generic surfaces: `main` then `branch`.
    pub fn to_surfaces(&self) -> Surfaces {
        Surfaces::default()
            .with(MAIN, Primitive::Cylinder(self.main.clone()))
            .with(BRANCH, Primitive::Cylinder(self.branch.clone()))
    }

    /// As a graph value.
    pub fn to_value(&self) -> Value {
        Value::Surfaces(Arc::new(self.to_surfaces()))
    }

    /// The `main` and `branch` cylinders of a surface set, or what is missing.
    pub fn from_surfaces(s: &Surfaces) -> Result<Self, String> {
        Ok(PipeModel {
            main: s.cylinder(MAIN)?.clone(),
            branch: s.cylinder(BRANCH)?.clone(),
        })
    }

    /// The pipes on input `port`, with an error naming the port when they are not there.
    pub fn from_input(inputs: &Inputs, port: &str) -> Result<Self, StageError> {
        Self::from_surfaces(inputs.surfaces(port)?).map_err(|msg| StageError::Input {
            port: port.to_string(),
            msg: format!("{msg}; a saddle needs a main and a branch cylinder"),
        })
    }
}

/// A branch cylinder on a main surface: a cylinder (the saddle) or a plane (pipe on plate).
/// The model intersection and `SeamRefine` work on this; the seam is where the branch's outer
/// surface meets the main member's.
#[derive(Debug, Clone, PartialEq)]
pub struct JointModel {
    /// [`Primitive::Cylinder`] or [`Primitive::Plane`] (outward normal towards the branch).
    pub main: Primitive,
    pub branch: Cylinder,
}

impl From<PipeModel> for JointModel {
    fn from(m: PipeModel) -> Self {
        JointModel {
            main: Primitive::Cylinder(m.main),
            branch: m.branch,
        }
    }
}

impl From<&PipeModel> for JointModel {
    fn from(m: &PipeModel) -> Self {
        m.clone().into()
    }
}

impl From<&JointModel> for JointModel {
    fn from(m: &JointModel) -> Self {
        m.clone()
    }
}

impl JointModel {
    /// As generic surfaces: `main` then `branch`.
    pub fn to_surfaces(&self) -> Surfaces {
        Surfaces::default()
            .with(MAIN, self.main.clone())
            .with(BRANCH, Primitive::Cylinder(self.branch.clone()))
    }

    /// As a graph value.
    pub fn to_value(&self) -> Value {
        Value::Surfaces(Arc::new(self.to_surfaces()))
    }

    /// The main cylinder, when the main member is a pipe.
    pub fn main_cylinder(&self) -> Option<&Cylinder> {
        match &self.main {
            Primitive::Cylinder(c) => Some(c),
            _ => None,
        }
    }

    /// The two pipes, when the main member is a pipe.
    pub fn pipes(&self) -> Option<PipeModel> {
        self.main_cylinder().map(|m| PipeModel {
            main: m.clone(),
            branch: self.branch.clone(),
        })
    }

    /// RMS residual of the main surface's fit (mm; 0 for an exact model).
    pub fn main_rmse(&self) -> f64 {
        rmse_of(&self.main)
    }

    /// The main member in words, for messages: "main R 57.0 mm" or "plate".
    pub fn describe(&self) -> String {
        SurfacePair::from(self).describe()
    }

    /// The `branch` cylinder and a `main` plane or cylinder of a surface set, or what is
    /// missing.
    pub fn from_surfaces(s: &Surfaces) -> Result<Self, String> {
        let branch = s.cylinder(BRANCH)?.clone();
        let main = SurfacePair::from_surfaces(s)?.main;
        Ok(JointModel { main, branch })
    }

    /// The joint on input `port`, with an error naming the port when it is not there.
    pub fn from_input(inputs: &Inputs, port: &str) -> Result<Self, StageError> {
        Self::from_surfaces(inputs.surfaces(port)?).map_err(|msg| StageError::Input {
            port: port.to_string(),
            msg: format!(
                "{msg}; a branch joint needs a main plane or cylinder and a branch cylinder"
            ),
        })
    }
}

/// Two surfaces that meet along a seam, each a plane or a cylinder: the view of the geometry
/// kernel ([`super::geometry::solve_two_surfaces`]) and of `SeamRefine`, which need no more
/// than each surface's signed distance and outward normal. A branch joint ([`JointModel`]) is
/// one; two plates (a fillet, corner or lap joint) are another.
#[derive(Debug, Clone, PartialEq)]
pub struct SurfacePair {
    /// The surface in the role [`MAIN`] (the run pipe, the base plate).
    pub main: Primitive,
    /// The surface in the role [`BRANCH`] (the nozzle, the web or the upper plate).
    pub branch: Primitive,
}

impl From<JointModel> for SurfacePair {
    fn from(m: JointModel) -> Self {
        SurfacePair {
            main: m.main,
            branch: Primitive::Cylinder(m.branch),
        }
    }
}

impl From<&JointModel> for SurfacePair {
    fn from(m: &JointModel) -> Self {
        m.clone().into()
    }
}

impl From<PipeModel> for SurfacePair {
    fn from(m: PipeModel) -> Self {
        JointModel::from(m).into()
    }
}

impl From<&PipeModel> for SurfacePair {
    fn from(m: &PipeModel) -> Self {
        m.clone().into()
    }
}

impl From<&SurfacePair> for SurfacePair {
    fn from(m: &SurfacePair) -> Self {
        m.clone()
    }
}

fn rmse_of(p: &Primitive) -> f64 {
    match p {
        Primitive::Plane(p) => p.rmse,
        Primitive::Cylinder(c) => c.rmse,
        Primitive::Cone(c) => c.rmse,
    }
}

impl SurfacePair {
    /// RMS residual of the main surface's fit (mm; 0 for an exact model).
    pub fn main_rmse(&self) -> f64 {
        rmse_of(&self.main)
    }

    /// The pair in words, for messages: "main R 57.0 mm, branch r 30.1 mm", "main plane,
    /// branch plane".
    pub fn describe(&self) -> String {
        let main = match &self.main {
            Primitive::Cylinder(c) => format!("main R {:.1} mm", c.radius),
            other => format!("main {}", other.kind()),
        };
        let branch = match &self.branch {
            Primitive::Cylinder(c) => format!("branch r {:.1} mm", c.radius),
            other => format!("branch {}", other.kind()),
        };
        format!("{main}, {branch}")
    }

    /// RMS residual of the branch surface's fit (mm).
    pub fn branch_rmse(&self) -> f64 {
        rmse_of(&self.branch)
    }

    /// As generic surfaces: `main` then `branch`.
    pub fn to_surfaces(&self) -> Surfaces {
        Surfaces::default()
            .with(MAIN, self.main.clone())
            .with(BRANCH, self.branch.clone())
    }

    /// As a graph value.
    pub fn to_value(&self) -> Value {
        Value::Surfaces(Arc::new(self.to_surfaces()))
    }

    /// The `main` and `branch` surfaces (each a plane or a cylinder) of a set, or what is
    /// missing.
    pub fn from_surfaces(s: &Surfaces) -> Result<Self, String> {
        let pick = |role: &str| match s.get(role) {
            Some(p @ (Primitive::Plane(_) | Primitive::Cylinder(_))) => Ok(p.clone()),
            Some(other) => Err(format!(
                "the `{role}` surface is a {}: a plane or a cylinder is needed",
                other.kind()
            )),
            None => Err(format!("no `{role}` surface (roles: {:?})", s.roles())),
        };
        Ok(SurfacePair {
            main: pick(MAIN)?,
            branch: pick(BRANCH)?,
        })
    }

    /// The pair on input `port`, with an error naming the port when it is not there.
    pub fn from_input(inputs: &Inputs, port: &str) -> Result<Self, StageError> {
        Self::from_surfaces(inputs.surfaces(port)?).map_err(|msg| StageError::Input {
            port: port.to_string(),
            msg: format!("{msg}; a seam needs a main and a branch surface (plane or cylinder)"),
        })
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{Point3, Vector3};
    use seamflow_core::value::Plane;

    use super::*;

    #[test]
    fn round_trip_and_a_plate_is_refused_by_name() {
        let m = PipeModel {
            main: Cylinder::exact(Point3::origin(), Vector3::x(), 50.0),
            branch: Cylinder::exact(Point3::origin(), Vector3::z(), 25.0),
        };
        assert_eq!(PipeModel::from_surfaces(&m.to_surfaces()).unwrap(), m);
        let plate = Surfaces::default()
            .with(
                MAIN,
                Primitive::Plane(Plane::exact(Point3::origin(), Vector3::z())),
            )
            .with(BRANCH, Primitive::Cylinder(m.branch.clone()));
        let inputs = Inputs::new().with("pipes", Value::Surfaces(Arc::new(plate)));
        let e = PipeModel::from_input(&inputs, "pipes")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("input `pipes`") && e.contains("`main` surface is a plane, not a cylinder"),
            "{e}"
        );
    }
}
