//! The parameters all four writers share, the [`Exporter`] trait each implements, and the
//! stage plumbing ([`export_stage!`] declares a writer's stage: shared parameters + its own).

use std::path::Path;

use nalgebra::Isometry3;
use seamflow_core::PortType;
use seamflow_core::stage::{Inputs, Outputs, PortSpec, StageContext, StageError};
use seamflow_core::value::Trajectory;

use super::ExportError;
use super::config::ArmConfig;
use super::program::{self, BLEND_FRACTION, Common, Program};
use super::rotation::{frame_from_values, zyx_euler};
use crate::kin::joint_path::{JOINT_PATH, JointPath};

/// Declare a writer stage: its own parameters after the shared ones (name, path, speeds,
/// approach/retract, tool, base, arc templates, close_loop), the [`SharedParams`] accessor
/// and the `Stage` impl (one `trajectory` input; files written through the run's output
/// folder).
macro_rules! export_stage {
    (
        $(#[doc = $doc:literal])*
        pub struct $name:ident { $($extra:tt)* }
    ) => {
        seamflow_core::stage_params! {
            $(#[doc = $doc])*
            pub struct $name {
                /// Program name, as the controller shows it (KRL and Fanuc: also the file name).
                name: String = "seam", unit "",
                /// Output file; "" = NAME.EXT in the run's output folder. Further files (the
                /// KRL .dat, parts of a split program) go beside it.
                path: String = "", unit "",
                /// Weld (travel) speed along the seam.
                speed: f64 = 10.0, unit "mm/s",
                /// Speed of the linear moves down to the seam and away from it.
                travel_speed: f64 = 100.0, unit "mm/s",
                /// Approach pose this far back along the first pose's torch axis (−Z); 0: none.
                approach: f64 = 20.0, unit "mm",
                /// Retract pose this far back along the last pose's torch axis; 0: none.
                retract: f64 = 20.0, unit "mm",
                /// The torch TCP in the flange frame: x y z (mm) a b c (deg, Rz·Ry·Rx), or
                /// x y z qw qx qy qz, or 16 values row-major. [] = the controller's tool.
                tool: Vec<f64> = Vec::new(), unit "mm, deg",
                /// Our (scan) frame in the robot's base / work-object frame (the hand-eye
                /// calibration times the scan pose), same forms as `tool`. [] = identity.
                base: Vec<f64> = Vec::new(), unit "mm, deg",
                /// Lines after reaching the seam's start (`\n` between lines, `{name}` = program
                /// name), e.g. the arc-on output. "" = none (a dry run).
                arc_on: String = "", unit "",
                /// Lines after the last weld pose, e.g. the arc-off output.
                arc_off: String = "", unit "",
                /// A closed seam returns to its first pose.
                close_loop: bool = true, unit "",
                /// Refuse a trajectory with poses bridged on the fitted model (or without
                /// `observed` flags), naming them, instead of marking them in comments.
                observed_only: bool = false, unit "",
                $($extra)*
            }
        }

        impl $crate::export::stage::SharedParams for $name {
            fn shared(&self) -> $crate::export::stage::Shared {
                $crate::export::stage::Shared {
                    name: self.name.clone(),
                    path: self.path.clone(),
                    speed: self.speed,
                    travel_speed: self.travel_speed,
                    approach: self.approach,
                    retract: self.retract,
                    tool: self.tool.clone(),
                    base: self.base.clone(),
                    arc_on: self.arc_on.clone(),
                    arc_off: self.arc_off.clone(),
                    close_loop: self.close_loop,
                    observed_only: self.observed_only,
                }
            }
        }

        impl seamflow_core::stage::Stage for $name {
            fn inputs(&self) -> Vec<seamflow_core::stage::PortSpec> {
                $crate::export::stage::inputs()
            }
            fn outputs(&self) -> Vec<seamflow_core::stage::PortSpec> {
                vec![]
            }
            fn validate(&self) -> Result<(), String> {
                $crate::export::stage::validate(self)
            }
            fn run(
                &self,
                inputs: &seamflow_core::stage::Inputs,
                ctx: &mut seamflow_core::stage::StageContext,
            ) -> Result<seamflow_core::stage::Outputs, seamflow_core::stage::StageError> {
                $crate::export::stage::run(self, inputs, ctx)
            }
        }
    };
}

/// The shared parameters, as declared by [`export_stage!`].
#[derive(Debug, Clone)]
pub struct Shared {
    pub name: String,
    pub path: String,
    pub speed: f64,
    pub travel_speed: f64,
    pub approach: f64,
    pub retract: f64,
    pub tool: Vec<f64>,
    pub base: Vec<f64>,
    pub arc_on: String,
    pub arc_off: String,
    pub close_loop: bool,
    pub observed_only: bool,
}

/// Access to the shared parameters (written by [`export_stage!`]).
pub trait SharedParams {
    fn shared(&self) -> Shared;
}

/// One file of a program.
#[derive(Debug, Clone, PartialEq)]
pub struct ProgramFile {
    /// File name (no folder).
    pub file_name: String,
    pub text: String,
}

/// What a writer sees besides its own parameters.
#[derive(Debug, Clone)]
pub struct Context {
    pub shared: Shared,
    /// The tool given as `tool`, if any.
    pub tool: Option<Isometry3<f64>>,
    pub base: Isometry3<f64>,
    pub arc_on: Vec<String>,
    pub arc_off: Vec<String>,
    /// Poses in the trajectory, and whether it was closed.
    pub trajectory_poses: usize,
    pub closed: bool,
    /// With IK: what the joints were solved for (header lines).
    pub solved: Option<Vec<String>>,
}

impl Context {
    /// The template lines to write after target `i`: arc-on after each pass's start, arc-off
    /// after its last pose.
    pub fn lines_after<'a>(&'a self, p: &Program, i: usize) -> impl Iterator<Item = &'a String> {
        let on = if p.is_arc_start(i) {
            &self.arc_on[..]
        } else {
            &[]
        };
        let off = if p.is_arc_end(i) {
            &self.arc_off[..]
        } else {
            &[]
        };
        on.iter().chain(off)
    }
}

/// A controller's writer.
pub trait Exporter: SharedParams {
    /// Extension of the main file (no dot).
    const EXT: &'static str;
    /// Longest program name the controller takes (after any suffix the writer adds).
    const MAX_NAME: usize;
    /// The controller needs the file named after the program (KRL, Fanuc).
    const NAME_IS_FILE: bool = false;
    /// Blend radius wanted between weld moves (mm); 0 where the controller has no distance
    /// blend (Fanuc's CNT is a percentage).
    fn blend(&self) -> f64;
    /// Checks of the writer's own parameters.
    fn check(&self) -> Result<(), String> {
        Ok(())
    }
    fn render(&self, p: &Program, ctx: &Context) -> Result<Vec<ProgramFile>, ExportError>;
}

/// The stage's inputs: the poses, and optionally the joints a `Reach` chose for them.
pub fn inputs() -> Vec<PortSpec> {
    vec![
        PortSpec::new(
            "trajectory",
            PortType::Trajectory,
            "torch poses (TorchPoses.trajectory), mm, torch frame → scan frame",
        ),
        PortSpec::new(
            "joints",
            PortType::Custom(JOINT_PATH),
            "the joints Reach chose for these poses (Reach.joints): real configurations, frames from Reach",
        )
        .optional(),
    ]
}

/// Parameter checks shared by all writers, then the writer's own.
pub fn validate<E: Exporter>(e: &E) -> Result<(), String> {
    let s = e.shared();
    program::check_identifier("name", &s.name, E::MAX_NAME)?;
    for (what, v) in [("speed", s.speed), ("travel_speed", s.travel_speed)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(format!("{what} must be > 0 mm/s (got {v})"));
        }
    }
    for (what, v) in [
        ("approach", s.approach),
        ("retract", s.retract),
        ("blend", e.blend()),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(format!("{what} must be ≥ 0 mm (got {v})"));
        }
    }
    frame_from_values(&s.tool).map_err(|m| format!("tool: {m}"))?;
    frame_from_values(&s.base).map_err(|m| format!("base: {m}"))?;
    if !s.path.trim().is_empty() {
        let p = Path::new(&s.path);
        let Some(stem) = p.file_stem().map(|x| x.to_string_lossy()) else {
            return Err(format!("path `{}` does not name a file", s.path));
        };
        if E::NAME_IS_FILE && !stem.eq_ignore_ascii_case(&s.name) {
            return Err(format!(
                "path `{}`: this controller needs the file named after the program `{}` ({}.{})",
                s.path,
                s.name,
                s.name,
                E::EXT
            ));
        }
    }
    e.check()
}

/// The program's files for trajectory `t`: one [`ArmConfig`] per exported weld pose when the
/// caller has solved IK ([`program::weld_pose_count`] of them), else `None`.
pub fn export<E: Exporter>(
    e: &E,
    t: &Trajectory,
    configs: Option<&[ArmConfig]>,
) -> Result<Exported, ExportError> {
    export_with(e, t, configs, None)
}

/// The program for `t` with the joints a `Reach` solved ([`JointPath`]): the trajectory in the
/// path's order, one configuration per weld pose, and the writer's `base` and `tool` taken
/// from the frames the joints solve (the writer's `base` is the scan frame in the robot's,
/// the inverse of the path's) or, when given, checked against them.
pub fn export_joints<E: Exporter>(
    e: &E,
    t: &Trajectory,
    jp: &JointPath,
) -> Result<Exported, ExportError> {
    validate(e).map_err(ExportError::Params)?;
    let s = e.shared();
    let base = jp.base.inverse();
    let same = |a: &Isometry3<f64>, b: &Isometry3<f64>| {
        (a.translation.vector - b.translation.vector).norm() < 1e-6
            && a.rotation.angle_to(&b.rotation) < 1e-9
    };
    let differs = |what: &str, given: &[f64], want: &Isometry3<f64>| -> Result<(), ExportError> {
        let g = frame_from_values(given).map_err(ExportError::Params)?;
        if given.is_empty() || same(&g, want) {
            return Ok(());
        }
        Err(ExportError::Params(format!(
            "{what} ({}) is not the frame the joints were solved for ({}); give one or the other",
            describe_frame(&g),
            describe_frame(want)
        )))
    };
    differs("base", &s.base, &base)?;
    differs("tool", &s.tool, &jp.tool)?;
    let n = program::weld_pose_count(t, s.close_loop);
    let (rotated, configs) = jp.for_export(t, n).map_err(ExportError::Input)?;
    let (spun, tilted) = jp.adjusted_poses();
    let solved = Solved {
        adjusted: (spun > 0 || tilted > 0).then(|| {
            format!(
                "{spun} pose(s) turned about the torch axis and {tilted} tilted to be reachable / clear (the poses written are the ones the joints solve)"
            )
        }),
        robot: jp.robot.clone(),
        base,
        tool: jp.tool,
        start_index: jp.start_index,
    };
    export_with(e, &rotated, Some(&configs), Some(&solved))
}

/// What the configurations were solved for, for the writer's header.
struct Solved {
    robot: String,
    /// The scan frame in the robot's base frame.
    base: Isometry3<f64>,
    tool: Isometry3<f64>,
    start_index: usize,
    /// Poses the path turned or tilted.
    adjusted: Option<String>,
}

fn export_with<E: Exporter>(
    e: &E,
    t: &Trajectory,
    configs: Option<&[ArmConfig]>,
    solved: Option<&Solved>,
) -> Result<Exported, ExportError> {
    validate(e).map_err(ExportError::Params)?;
    let mut s = e.shared();
    let tool = (!s.tool.is_empty())
        .then(|| frame_from_values(&s.tool))
        .transpose()
        .map_err(ExportError::Params)?;
    let base = match solved {
        Some(sv) => {
            s.base = frame_values(&sv.base);
            sv.base
        }
        None => frame_from_values(&s.base).map_err(ExportError::Params)?,
    };
    let common = Common {
        speed: s.speed,
        travel_speed: s.travel_speed,
        approach: s.approach,
        retract: s.retract,
        blend: e.blend(),
        base,
        close_loop: s.close_loop,
    };
    let p = program::build(t, &common, configs)?;
    if s.observed_only && (!p.observed_known || !p.bridged.is_empty()) {
        return Err(ExportError::Input(format!(
            "observed_only: {}",
            p.observed_summary().trim_end_matches("; marked below")
        )));
    }
    let ctx = Context {
        arc_on: program::template_lines(&s.arc_on, &s.name),
        arc_off: program::template_lines(&s.arc_off, &s.name),
        shared: s,
        tool,
        base,
        trajectory_poses: t.poses.len(),
        closed: t.closed,
        solved: solved.map(|sv| {
            let mut lines = vec![format!(
                "joints solved on the robot model `{}`{}",
                sv.robot,
                if sv.start_index > 0 {
                    format!(", the loop starting at trajectory pose {}", sv.start_index)
                } else {
                    String::new()
                }
            )];
            lines.extend(sv.adjusted.clone());
            if tool.is_none() {
                lines.push(format!(
                    "the configurations assume the TCP {}",
                    describe_frame(&sv.tool)
                ));
            }
            lines
        }),
    };
    let files = e.render(&p, &ctx)?;
    // controllers read ASCII (KRL and RAPID editors Latin-1, Fanuc's MakeTP ASCII): templates
    // are the only way anything else gets in
    for f in &files {
        if let Some((line, l)) = f.text.lines().enumerate().find(|(_, l)| !l.is_ascii()) {
            return Err(ExportError::Params(format!(
                "{} line {}: `{l}` is not ASCII (from arc_on, arc_off or a move template?)",
                f.file_name,
                line + 1
            )));
        }
    }
    Ok(Exported {
        files,
        poses: p.targets.len(),
        blends_reduced: p.blends_reduced,
    })
}

/// A program's files and what to tell the user about them.
#[derive(Debug, Clone)]
pub struct Exported {
    pub files: Vec<ProgramFile>,
    /// Targets written (approach, weld poses, retract).
    pub poses: usize,
    pub blends_reduced: usize,
}

/// The stage's run: export, then stage each file in the output folder.
pub fn run<E: Exporter>(
    e: &E,
    inputs: &Inputs,
    ctx: &mut StageContext,
) -> Result<Outputs, StageError> {
    let t = inputs.trajectory("trajectory")?;
    let joints = if inputs.all("joints").is_empty() {
        None
    } else {
        Some(inputs.custom::<JointPath>("joints", JOINT_PATH)?)
    };
    let out = match joints {
        None => export(e, t, None),
        Some(jp) => export_joints(e, t, jp),
    }
    .map_err(|err| match err {
        ExportError::Input(msg) => StageError::Input {
            port: if joints.is_some() {
                "joints"
            } else {
                "trajectory"
            }
            .into(),
            msg,
        },
        other => StageError::failed(other.to_string()),
    })?;
    let s = e.shared();
    let dir = Path::new(&s.path).parent().unwrap_or(Path::new(""));
    for (i, f) in out.files.iter().enumerate() {
        let rel = if i == 0 && !s.path.trim().is_empty() {
            s.path.clone()
        } else {
            dir.join(&f.file_name).to_string_lossy().into_owned()
        };
        let tmp = ctx.output_path(&rel)?;
        if let Err(err) = std::fs::write(&tmp, f.text.as_bytes()) {
            let _ = std::fs::remove_file(&tmp);
            return Err(StageError::file(&tmp, err));
        }
    }
    if out.blends_reduced > 0 {
        ctx.warn(format!(
            "{} blend radii reduced below {} mm to {:.0} % of the shorter neighbouring segment",
            out.blends_reduced,
            e.blend(),
            100.0 * BLEND_FRACTION
        ));
    }
    ctx.count("targets", out.poses as u64);
    ctx.count("files", out.files.len() as u64);
    Ok(Outputs::new())
}

/// A frame as the 16 row-major values `tool` and `base` accept.
pub fn frame_values(f: &Isometry3<f64>) -> Vec<f64> {
    let m = f.to_homogeneous();
    (0..16).map(|i| m[(i / 4, i % 4)]).collect()
}

/// `v` with `d` decimals, never `-0.000`.
pub fn fixed(v: f64, d: usize) -> String {
    let s = format!("{v:.d$}");
    if s.starts_with('-') && s[1..].chars().all(|c| c == '0' || c == '.') {
        s[1..].to_string()
    } else {
        s
    }
}

/// A frame as `x y z (mm), a b c (deg, Rz·Ry·Rx)`, for file headers.
pub fn describe_frame(f: &Isometry3<f64>) -> String {
    let (a, b, c) = zyx_euler(&f.rotation);
    let v = f.translation.vector;
    format!(
        "x {} y {} z {} mm, a {} b {} c {} deg (Rz*Ry*Rx)",
        fixed(v.x, 3),
        fixed(v.y, 3),
        fixed(v.z, 3),
        fixed(a.to_degrees(), 4),
        fixed(b.to_degrees(), 4),
        fixed(c.to_degrees(), 4)
    )
}

/// The header every program carries (without comment markers): what made it, for which
/// controller, from what, in which frame, and what it does not know.
pub fn header(ctx: &Context, p: &Program, controller: &str, config_note: &str) -> Vec<String> {
    let s = &ctx.shared;
    let welds = p.weld_count();
    let mut h = vec![
        format!(
            "{} by seamflow {}: do not edit, export again",
            s.name,
            env!("CARGO_PKG_VERSION")
        ),
        format!("target: {controller}"),
        format!(
            "{welds} weld poses from a {} trajectory of {} poses{}; approach {} mm, retract {} mm",
            if ctx.closed { "closed" } else { "open" },
            ctx.trajectory_poses,
            if welds > ctx.trajectory_poses {
                " (the first again to close the loop)"
            } else {
                ""
            },
            s.approach,
            s.retract
        ),
        format!(
            "weld speed {} mm/s, travel speed {} mm/s",
            s.speed, s.travel_speed
        ),
    ];
    if p.blends_reduced > 0 {
        h.push(format!(
            "{} blends reduced to {:.0} % of the shorter neighbouring segment (no overlapping zones)",
            p.blends_reduced,
            100.0 * BLEND_FRACTION
        ));
    }
    h.push(if s.base.is_empty() {
        "frame: targets in the scan frame (no `base` given): the robot's frame must coincide with it".into()
    } else {
        format!("frame: targets = base * pose, base = {}", describe_frame(&ctx.base))
    });
    h.push(match &ctx.tool {
        Some(t) => format!("tool (flange -> TCP): {}", describe_frame(t)),
        None => "tool: not given here; the controller's tool must have the torch's TCP".into(),
    });
    h.push(format!("configuration: {config_note}"));
    h.extend(ctx.solved.iter().flatten().cloned());
    h.push(p.observed_summary());
    h.extend(p.passes_summary());
    if ctx.arc_on.is_empty() && ctx.arc_off.is_empty() {
        h.push("no arc-on/arc-off lines: a dry run that switches nothing".into());
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fixed_never_writes_negative_zero() {
        assert_eq!(fixed(-0.00001, 3), "0.000");
        assert_eq!(fixed(-0.0006, 3), "-0.001");
        assert_eq!(fixed(2.5, 1), "2.5");
    }
}
