//! What every exporter writes, before any syntax: the targets in the robot's frame, in order,
//! with their motion kind, blend and configuration.
//!
//! Sequence: a joint move to the approach pose (`approach` mm back along the first pose's
//! torch axis, −Z), a linear move down to the first pose at `travel_speed`, the arc-on lines,
//! linear weld moves at `speed` (a closed seam returns to its first pose), the arc-off lines,
//! a linear retract (`retract` mm back along the last pose's torch axis). With `approach` 0 the
//! joint move goes to the first pose itself; with `retract` 0 there is no retract move.
//!
//! A trajectory of several segments (attribute `segment`: only the observed stretches kept)
//! is welded as that many passes, each the whole sequence above (joint move to its approach,
//! down, arc on, weld, arc off, retract): the gaps between segments were not measured and are
//! not welded. One segment (and a trajectory without the attribute) is one pass, as before.

use nalgebra::{Isometry3, Translation3};
use seamflow_core::value::Trajectory;

use seamflow_core::value::attributes::{OBSERVED, SEGMENT, segment_ranges};

use super::ExportError;
use super::config::ArmConfig;

/// How the robot reaches a target.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MoveKind {
    /// Joint interpolation from wherever the robot is, at the controller's joint speed.
    Joint,
    /// Linear at `travel_speed`, arc off (down to the seam, away from it).
    Travel,
    /// Linear at the weld `speed`, arc on.
    Weld,
}

/// One target of the program, in the frame the program's coordinates are written in.
#[derive(Debug, Clone, PartialEq)]
pub struct Target {
    /// TCP pose (torch frame → robot frame), mm.
    pub pose: Isometry3<f64>,
    pub kind: MoveKind,
    /// Blend radius at this target (mm); 0 = stop exactly (fine).
    pub blend: f64,
    pub config: Option<ArmConfig>,
    /// The trajectory pose this target is (weld targets), or is backed off from.
    pub source: usize,
    /// The pose was measured (`true`) or bridged on the fitted model (`false`); `None` when
    /// the trajectory carries no `observed` flags (and for approach / retract).
    pub observed: Option<bool>,
}

/// The options every exporter shares (from its stage parameters).
#[derive(Debug, Clone)]
pub struct Common {
    /// Weld speed (mm/s).
    pub speed: f64,
    /// Approach / retract speed (mm/s).
    pub travel_speed: f64,
    /// Approach and retract distances along −Z of the torch (mm); 0 = none.
    pub approach: f64,
    pub retract: f64,
    /// Blend radius wanted between weld moves (mm).
    pub blend: f64,
    /// Our (scan) frame → the frame the program's targets are written in.
    pub base: Isometry3<f64>,
    /// A closed trajectory returns to its first pose.
    pub close_loop: bool,
}

/// The targets of a program and what was done to them.
#[derive(Debug, Clone)]
pub struct Program {
    pub targets: Vec<Target>,
    /// Per pass (segment), in order: the index in `targets` of its start (the pose the arc is
    /// struck at) and of its last weld target (where the arc is put out). One pass unless
    /// the trajectory has several segments.
    pub passes: Vec<(usize, usize)>,
    /// Weld blends reduced below `blend` to 45 % of the shorter neighbouring segment, so
    /// neighbouring blend zones never overlap (UR skips overlapping blends; ABB and KUKA
    /// shrink them on their own, unannounced).
    pub blends_reduced: usize,
    /// Configurations came from IK (one per weld pose).
    pub configured: bool,
    /// The trajectory carried `observed` flags.
    pub observed_known: bool,
    /// Runs of bridged weld targets (indices into `targets`, inclusive), in program order.
    pub bridged: Vec<(usize, usize)>,
}

impl Program {
    /// Target `i` is where a pass starts: the arc is struck after the move to it.
    pub fn is_arc_start(&self, i: usize) -> bool {
        self.passes.iter().any(|p| p.0 == i)
    }

    /// Target `i` is a pass's last weld target: the arc is put out after the move to it.
    pub fn is_arc_end(&self, i: usize) -> bool {
        self.passes.iter().any(|p| p.1 == i)
    }

    /// Target `i` is a pass's start or one of its weld targets (the arc burns up to it).
    pub fn in_pass(&self, i: usize) -> bool {
        self.passes.iter().any(|p| (p.0..=p.1).contains(&i))
    }

    /// Weld poses (pass starts and weld targets) over all passes.
    pub fn weld_count(&self) -> usize {
        self.passes.iter().map(|p| p.1 + 1 - p.0).sum()
    }

    /// The weld targets of each pass (those after its start) in parts of at most `max_moves`,
    /// for the writers that split long programs (KRL, Fanuc), and whether any pass needs more
    /// than one part (then every pass's weld moves go into parts).
    pub fn weld_parts(&self, max_moves: usize) -> (bool, Vec<Vec<Vec<usize>>>) {
        let welds: Vec<Vec<usize>> = self
            .passes
            .iter()
            .map(|&(a, e)| (a + 1..=e).collect())
            .collect();
        let split = welds.iter().any(|w| w.len() > max_moves);
        let parts = welds
            .iter()
            .map(|w| w.chunks(max_moves).map(<[usize]>::to_vec).collect())
            .collect();
        (split, parts)
    }

    /// For a program of several passes, a header line saying so and which poses each welds.
    pub fn passes_summary(&self) -> Option<String> {
        if self.passes.len() < 2 {
            return None;
        }
        let runs: Vec<String> = self
            .passes
            .iter()
            .map(|&(a, b)| format!("{}-{}", self.targets[a].source, self.targets[b].source))
            .collect();
        Some(format!(
            "segments: {} welded as separate passes (arc off, retract, approach between them): \
             poses {}; the gaps between them were NOT measured and are NOT welded",
            self.passes.len(),
            runs.join(", ")
        ))
    }

    /// The comment to write before the move to target `i` where the weld passes from measured
    /// poses to poses bridged on the model or back: a bridged pose is never presented as
    /// measured.
    pub fn observed_note(&self, i: usize) -> Option<String> {
        let run = self.bridged.iter().find(|r| r.0 == i);
        if let Some(&(a, b)) = run {
            let (fa, fb) = (self.targets[a].source, self.targets[b].source);
            return Some(format!(
                "BRIDGED on the fitted model, NOT MEASURED: poses {fa}-{fb} ({} moves)",
                b + 1 - a
            ));
        }
        self.bridged
            .iter()
            .any(|r| r.1 + 1 == i && self.in_pass(i))
            .then(|| "measured again from here".to_string())
    }

    /// How many weld targets were bridged, and a header line saying so.
    pub fn observed_summary(&self) -> String {
        if !self.observed_known {
            return "observed: the trajectory carries no observed flags (measured or bridged unknown)".into();
        }
        let welds = self.weld_count();
        let bridged: usize = self.bridged.iter().map(|r| r.1 + 1 - r.0).sum();
        if bridged == 0 {
            return format!("observed: all {welds} weld poses measured");
        }
        let runs: Vec<String> = self
            .bridged
            .iter()
            .map(|&(a, b)| format!("{}-{}", self.targets[a].source, self.targets[b].source))
            .collect();
        format!(
            "observed: {bridged} of {welds} weld poses bridged on the model (NOT measured): poses {}; marked below",
            runs.join(", ")
        )
    }
}

/// The largest blend radius allowed, as a fraction of the shorter neighbouring segment.
pub const BLEND_FRACTION: f64 = 0.45;

/// The exported weld poses of `t`: its poses, and its first again when it is closed and
/// `close_loop`. `configs`, when given, must have one entry per exported pose.
pub fn weld_pose_count(t: &Trajectory, close_loop: bool) -> usize {
    t.poses.len() + usize::from(t.closed && close_loop && t.poses.len() > 1)
}

/// Build the program's targets from a trajectory.
pub fn build(
    t: &Trajectory,
    c: &Common,
    configs: Option<&[ArmConfig]>,
) -> Result<Program, ExportError> {
    if t.poses.is_empty() {
        return Err(ExportError::Input("the trajectory has no poses".into()));
    }
    if let Some(i) = t.poses.iter().position(|p| {
        !(p.translation.vector.iter().all(|v| v.is_finite())
            && p.rotation.coords.iter().all(|v| v.is_finite()))
    }) {
        return Err(ExportError::Input(format!("pose {i} is not finite")));
    }
    let n = weld_pose_count(t, c.close_loop);
    if let Some(cf) = configs {
        if cf.len() != n {
            return Err(ExportError::Input(format!(
                "{} configurations for {n} exported poses ({} trajectory poses{})",
                cf.len(),
                t.poses.len(),
                if n > t.poses.len() {
                    ", plus the first again to close the loop"
                } else {
                    ""
                }
            )));
        }
        if let Some(i) = cf
            .iter()
            .position(|a| a.joints_deg.iter().any(|j| !j.is_finite()))
        {
            return Err(ExportError::Input(format!(
                "configuration {i} has a joint angle that is not finite"
            )));
        }
    }
    let welds: Vec<Isometry3<f64>> = (0..n)
        .map(|i| c.base * t.poses[i % t.poses.len()])
        .collect();
    let flags = t.attrs.scalars(OBSERVED);
    if let Some(f) = flags
        && f.len() != t.poses.len()
    {
        return Err(ExportError::Input(format!(
            "{} observed flags for {} poses",
            f.len(),
            t.poses.len()
        )));
    }
    let seen = |i: usize| flags.map(|f| f[i % t.poses.len()] >= 1.0);
    let src = |i: usize| i % t.poses.len();
    let cfg = |i: usize| configs.map(|cf| cf[i]);
    let back = |p: &Isometry3<f64>, d: f64| p * Translation3::new(0.0, 0.0, -d);
    // the weld poses of each pass: one pass of all n, or one per segment
    let segments = match t.attrs.scalars(SEGMENT) {
        None => std::iter::once(0..n).collect(),
        Some(v) if v.len() != t.poses.len() => {
            return Err(ExportError::Input(format!(
                "{} segment values for {} poses",
                v.len(),
                t.poses.len()
            )));
        }
        Some(v) => {
            let r = segment_ranges(v).map_err(ExportError::Input)?;
            if r.len() > 1 && t.closed {
                return Err(ExportError::Input(format!(
                    "a closed trajectory is one piece, but this one has {} segments",
                    r.len()
                )));
            }
            if r.len() > 1 {
                r
            } else {
                std::iter::once(0..n).collect()
            }
        }
    };

    let mut targets = Vec::with_capacity(n + 2 * segments.len());
    let mut passes = Vec::with_capacity(segments.len());
    let mut blends_reduced = 0;
    for seg in &segments {
        let (first, end) = (seg.start, seg.end);
        if c.approach > 0.0 {
            targets.push(Target {
                pose: back(&welds[first], c.approach),
                kind: MoveKind::Joint,
                blend: 0.0,
                config: cfg(first),
                source: src(first),
                observed: None,
            });
        }
        let arc_start = targets.len();
        targets.push(Target {
            pose: welds[first],
            kind: if c.approach > 0.0 {
                MoveKind::Travel
            } else {
                MoveKind::Joint
            },
            blend: 0.0,
            config: cfg(first),
            source: src(first),
            observed: seen(first),
        });
        for i in first + 1..end {
            let blend = if i + 1 < end {
                let d_prev = (welds[i].translation.vector - welds[i - 1].translation.vector).norm();
                let d_next = (welds[i + 1].translation.vector - welds[i].translation.vector).norm();
                let limit = BLEND_FRACTION * d_prev.min(d_next);
                if c.blend > limit {
                    blends_reduced += 1;
                    limit
                } else {
                    c.blend
                }
            } else {
                0.0
            };
            targets.push(Target {
                pose: welds[i],
                kind: MoveKind::Weld,
                blend,
                config: cfg(i),
                source: src(i),
                observed: seen(i),
            });
        }
        passes.push((arc_start, targets.len() - 1));
        if c.retract > 0.0 {
            targets.push(Target {
                pose: back(&welds[end - 1], c.retract),
                kind: MoveKind::Travel,
                blend: 0.0,
                config: cfg(end - 1),
                source: src(end - 1),
                observed: None,
            });
        }
    }
    let mut bridged: Vec<(usize, usize)> = Vec::new();
    for &(arc_start, arc_end) in &passes {
        for (k, t) in targets.iter().enumerate().take(arc_end + 1).skip(arc_start) {
            if t.observed == Some(false) {
                match bridged.last_mut() {
                    Some(r) if r.1 + 1 == k => r.1 = k,
                    _ => bridged.push((k, k)),
                }
            }
        }
    }
    Ok(Program {
        targets,
        passes,
        blends_reduced,
        configured: configs.is_some(),
        observed_known: flags.is_some(),
        bridged,
    })
}

/// Arc-on / arc-off template text as lines: `\n` (or a literal `\n` typed on a command line)
/// separates lines; `{name}` is replaced by the program name. Blank lines are dropped.
pub fn template_lines(template: &str, name: &str) -> Vec<String> {
    template
        .replace("\\n", "\n")
        .lines()
        .map(|l| l.trim().replace("{name}", name))
        .filter(|l| !l.is_empty())
        .collect()
}

/// Check an identifier the controller will see: ASCII letter first, then letters, digits or
/// `_`, at most `max` characters.
pub fn check_identifier(what: &str, s: &str, max: usize) -> Result<(), String> {
    let ok_first = s.chars().next().is_some_and(|c| c.is_ascii_alphabetic());
    let ok_rest = s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
    if !ok_first || !ok_rest {
        return Err(format!(
            "{what} `{s}` must start with a letter and hold only letters, digits and `_`"
        ));
    }
    if s.len() > max {
        return Err(format!(
            "{what} `{s}` has {} characters; this controller allows {max}",
            s.len()
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{UnitQuaternion, Vector3};

    fn line(n: usize, step: f64, closed: bool) -> Trajectory {
        let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        Trajectory::new(
            (0..n)
                .map(|i| Isometry3::from_parts(Translation3::new(i as f64 * step, 0.0, 0.0), down))
                .collect(),
            closed,
        )
    }

    fn common() -> Common {
        Common {
            speed: 10.0,
            travel_speed: 100.0,
            approach: 20.0,
            retract: 30.0,
            blend: 0.5,
            base: Isometry3::translation(1000.0, 0.0, 0.0),
            close_loop: true,
        }
    }

    #[test]
    fn sequence_approach_weld_retract() {
        let p = build(&line(4, 1.0, false), &common(), None).unwrap();
        let kinds: Vec<MoveKind> = p.targets.iter().map(|t| t.kind).collect();
        use MoveKind::*;
        assert_eq!(kinds, [Joint, Travel, Weld, Weld, Weld, Travel]);
        assert_eq!(p.passes, [(1, 4)]);
        // the torch points down (Z = −base Z): back along −Z is up
        let a = p.targets[0].pose.translation.vector;
        assert!((a - Vector3::new(1000.0, 0.0, 20.0)).norm() < 1e-12, "{a}");
        let r = p.targets[5].pose.translation.vector;
        assert!((r - Vector3::new(1003.0, 0.0, 30.0)).norm() < 1e-12, "{r}");
        // 0.5 mm > 45 % of 1 mm: reduced; the last weld target stops
        let blends: Vec<f64> = p.targets.iter().map(|t| t.blend).collect();
        assert_eq!(blends, [0.0, 0.0, 0.45, 0.45, 0.0, 0.0]);
        assert_eq!(p.blends_reduced, 2);
        assert!(!p.configured);
    }

    #[test]
    fn closed_loops_return_and_configs_are_counted() {
        let t = line(3, 2.0, true);
        let c = Common {
            approach: 0.0,
            retract: 0.0,
            ..common()
        };
        let p = build(&t, &c, None).unwrap();
        assert_eq!(p.targets.len(), 4);
        assert_eq!(p.targets[0].kind, MoveKind::Joint);
        assert_eq!(p.targets[3].pose, p.targets[0].pose);
        assert_eq!(p.blends_reduced, 0);
        let a = ArmConfig {
            joints_deg: [0.0; 6],
            front: true,
            elbow_up: true,
        };
        let e = build(&t, &c, Some(&[a; 3])).unwrap_err().to_string();
        assert!(e.contains("3 configurations for 4 exported poses"), "{e}");
        assert!(build(&t, &c, Some(&[a; 4])).unwrap().configured);
        let e = build(&Trajectory::default(), &c, None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("no poses"), "{e}");
    }

    #[test]
    fn bridged_runs_are_found_and_noted() {
        let mut t = line(6, 2.0, true);
        t.attrs
            .set_scalars(OBSERVED, vec![1.0, 0.0, 0.0, 1.0, 1.0, 0.0]);
        let p = build(&t, &common(), None).unwrap();
        // approach, 6 welds, the first again (observed), retract
        assert_eq!(p.passes, [(1, 7)]);
        assert_eq!(p.bridged, [(2, 3), (6, 6)]);
        assert!(p.observed_note(2).unwrap().contains("poses 1-2 (2 moves)"));
        assert_eq!(
            p.observed_note(4).as_deref(),
            Some("measured again from here")
        );
        assert!(p.observed_note(6).unwrap().contains("poses 5-5"));
        assert_eq!(
            p.observed_note(7).as_deref(),
            Some("measured again from here")
        );
        assert_eq!(p.observed_note(8), None);
        assert!(p.observed_summary().contains("3 of 7 weld poses bridged"));
        let p = build(&line(3, 2.0, false), &common(), None).unwrap();
        assert!(p.observed_summary().contains("no observed flags"));
        t.attrs.set_scalars(OBSERVED, vec![1.0; 5]);
        assert!(build(&t, &common(), None).is_err());
    }

    #[test]
    fn templates_and_identifiers() {
        assert_eq!(
            template_lines("SetDO doArc, 1;\\n  WaitTime 0.2; \n\n! {name}", "seam"),
            ["SetDO doArc, 1;", "WaitTime 0.2;", "! seam"]
        );
        assert!(check_identifier("name", "seam_1", 24).is_ok());
        assert!(check_identifier("name", "1seam", 24).is_err());
        assert!(check_identifier("name", "se-am", 24).is_err());
        assert!(
            check_identifier("name", &"a".repeat(25), 24)
                .unwrap_err()
                .contains("25 characters")
        );
    }
}
