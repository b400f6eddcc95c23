//! Reachability of a torch trajectory: IK at every pose, the joint path (see [`super::path`]),
//! the stretches the robot cannot weld named by arc length, singularity distances, joint
//! steps per mm, configuration changes, and optionally the torch's clearance from the scan.
//!
//! Frames (mm): the trajectory's poses map the torch frame into the scan frame. `base` is the
//! robot base frame *in the scan frame* (`p_scan = base · p_robot`), `tool` the TCP frame in
//! the flange frame. The flange target is `base⁻¹ · pose · Rz(spin) · tool⁻¹`, `spin` being
//! a rotation about the torch axis (0 unless [`ReachOptions::spin`] allows others). With
//! tilt bounds in the clearance options, a pose whose torch collides is first tilted about its
//! seam point (the smallest sampled tilt that clears) and the tilted pose is the one solved.
//!
//! A trajectory with a `segment` attribute (an "observed only" seam's stretches,
//! [`seamflow_core::value::attributes::SEGMENT`]) is several welding *passes*: the arm leaves
//! the part between them (retract, approach), so no joint continuity, reorientation, step or
//! configuration change is measured across the gap, the gap is not arc length, a blocked or
//! colliding stretch never spans two passes, and the report gives each pass's figures
//! ([`PassReach`]). Each pass starts fresh from its own approach.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use seamflow_core::spatial::KdIndex;
use seamflow_core::value::Trajectory;
use seamflow_core::value::attributes::{SEGMENT, segment_ranges};
use serde::Serialize;

use super::KinError;
use super::clearance::{ClearanceOptions, clear_by_tilt, clearance, tilted};
use super::config::{Singularity, arm_flags, singularity};
use super::model::{Joints, Robot};
use super::path::{PathOptions, best_path, max_step};

/// A pose from x, y, z (mm) and roll, pitch, yaw (deg) about the fixed X, Y, Z axes:
/// `R = Rz(yaw) · Ry(pitch) · Rx(roll)` (the convention of URDF `rpy` and ROS).
pub fn pose_xyz_rpy(xyz: [f64; 3], rpy_deg: [f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        UnitQuaternion::from_euler_angles(
            rpy_deg[0].to_radians(),
            rpy_deg[1].to_radians(),
            rpy_deg[2].to_radians(),
        ),
    )
}

/// Rotations about the torch axis the process allows, sampled (deg).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SpinRange {
    pub min: f64,
    pub max: f64,
    pub step: f64,
}

/// Everything [`reach`] needs besides the robot and the poses.
#[derive(Debug, Clone, PartialEq)]
pub struct ReachOptions {
    /// The robot base in the scan frame.
    pub base: Isometry3<f64>,
    /// The TCP in the flange frame.
    pub tool: Isometry3<f64>,
    pub path: PathOptions,
    /// Joints (0-based) whose ±360° equivalents are searched where the range holds them.
    pub turns: Vec<usize>,
    /// Free rotation about the torch axis, sampled; `None`: the poses as given.
    pub spin: Option<SpinRange>,
    /// For a closed loop whose path from pose 0 needs a reorientation, how many evenly spaced
    /// start points to try.
    pub start_candidates: usize,
    /// Check the torch against the scan (needs a cloud).
    pub clearance: Option<ClearanceOptions>,
}

impl Default for ReachOptions {
    fn default() -> Self {
        ReachOptions {
            base: Isometry3::identity(),
            tool: Isometry3::identity(),
            path: PathOptions {
                weights: [1.0; 6],
                max_step: 20f64.to_radians(),
            },
            turns: vec![0, 3, 5],
            spin: None,
            start_candidates: 12,
            clearance: None,
        }
    }
}

impl ReachOptions {
    pub fn check(&self) -> Result<(), KinError> {
        let p = &self.path;
        if !(p.max_step.is_finite() && p.max_step > 0.0) {
            return Err(KinError::Param("max_step must be > 0".into()));
        }
        if p.weights.iter().any(|w| !(w.is_finite() && *w >= 0.0)) {
            return Err(KinError::Param(
                "joint weights must be finite and ≥ 0".into(),
            ));
        }
        if let Some(j) = self.turns.iter().find(|j| **j > 5) {
            return Err(KinError::Param(format!(
                "turn joint {} does not exist (1–6)",
                j + 1
            )));
        }
        if let Some(s) = &self.spin {
            if !(s.min.is_finite() && s.max.is_finite() && s.min <= s.max) {
                return Err(KinError::Param("spin range: min ≤ max, finite".into()));
            }
            if !(s.step.is_finite() && s.step > 0.0) || (s.max - s.min) / s.step > 360.0 {
                return Err(KinError::Param(
                    "spin step must be > 0 and give at most 361 samples".into(),
                ));
            }
        }
        if let Some(c) = &self.clearance {
            c.check()?;
        }
        Ok(())
    }

    fn spins(&self) -> Vec<f64> {
        match &self.spin {
            None => vec![0.0],
            Some(s) => {
                let n = ((s.max - s.min) / s.step + 1e-9).floor() as usize;
                (0..=n).map(|k| s.min + k as f64 * s.step).collect()
            }
        }
    }
}

/// Why a stretch cannot be welded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Blocked {
    /// No IK solution at all: the pose is outside the arm's workspace.
    OutOfReach,
    /// Solutions exist but every one is outside the joint ranges.
    JointLimits,
}

/// Consecutive poses (in path order) with something in common.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Stretch {
    /// First and last pose index of the trajectory.
    pub first: usize,
    pub last: usize,
    /// Arc length along the path from its start (mm).
    pub from_mm: f64,
    pub to_mm: f64,
    pub poses: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BlockedStretch {
    #[serde(flatten)]
    pub stretch: Stretch,
    pub reason: Blocked,
}

/// A stop between segments where the arm re-configures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Reorientation {
    /// The pose the new segment starts at.
    pub index: usize,
    pub at_mm: f64,
    /// The largest joint move of the reorientation (deg) and its joint (1-based).
    pub move_deg: f64,
    pub joint: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ConfigChange {
    pub index: usize,
    pub at_mm: f64,
    pub from: String,
    pub to: String,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LargestStep {
    pub deg: f64,
    /// 1-based.
    pub joint: usize,
    /// The pose the step arrives at.
    pub index: usize,
    pub at_mm: f64,
}

/// One visit of the path to a pose.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PoseReach {
    /// The trajectory's pose index (a closed loop's last row repeats its start).
    pub index: usize,
    /// Arc length from the path's start (mm, TCP travel).
    pub s_mm: f64,
    pub reachable: bool,
    /// IK solutions inside the joint ranges (with turn equivalents and spins), and before
    /// the ranges were applied (per spin sample).
    pub solutions: usize,
    pub ik_solutions: usize,
    /// The chosen joints (deg), when reachable.
    pub joints_deg: Option<[f64; 6]>,
    /// The chosen rotation about the torch axis (deg).
    pub spin_deg: Option<f64>,
    /// `front|back/up|down/wrist±` of the chosen solution.
    pub config: Option<String>,
    pub singularity: Option<Singularity>,
    /// Largest joint step from the previous pose over the TCP travel (deg/mm).
    pub step_deg_per_mm: Option<f64>,
    /// Which welding segment the pose belongs to (0-based).
    pub segment: Option<usize>,
    /// Torch clearance from the scan (mm; negative = collision), when checked.
    pub clearance_mm: Option<f64>,
    /// The (work, travel) tilt applied to clear a collision (deg), if any.
    pub tilt_deg: Option<[f64; 2]>,
}

/// Torch clearance over the path.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ClearanceSummary {
    pub options: ClearanceOptions,
    pub min_margin_mm: f64,
    pub collisions: Vec<Stretch>,
    /// Poses tilted within the bounds to clear a collision.
    pub tilted_poses: usize,
}

/// One welding pass of a trajectory with a `segment` attribute (module doc).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PassReach {
    /// First and last pose index of the trajectory, and the count.
    pub first: usize,
    pub last: usize,
    pub poses: usize,
    pub reachable_poses: usize,
    /// TCP travel along the pass (mm).
    pub length_mm: f64,
    /// Joint-path segments inside the pass (1 unless a reorientation or a blocked stretch
    /// splits it; 0 when nothing of it is reachable), the reorientations among them, and the
    /// blocked stretches.
    pub segments: usize,
    pub reorientations: usize,
    pub blocked: usize,
    /// The largest joint step inside the pass (deg; not counting its approach).
    pub largest_step_deg: Option<f64>,
    /// Weighted joint motion along the pass, reorientations included (rad).
    pub joint_motion: f64,
}

/// The answer of [`reach`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReachReport {
    pub robot: String,
    pub poses: usize,
    pub closed: bool,
    /// The pose the joint path starts at (a closed loop's choice).
    pub start_index: usize,
    pub length_mm: f64,
    pub reachable_poses: usize,
    pub segments: Vec<Stretch>,
    pub reorientations: Vec<Reorientation>,
    pub blocked: Vec<BlockedStretch>,
    pub config_changes: Vec<ConfigChange>,
    pub largest_step: Option<LargestStep>,
    /// The smallest singularity distances over the chosen path.
    pub min_singularity: Option<Singularity>,
    /// Weighted joint motion along the path, reorientations included (rad).
    pub joint_motion: f64,
    pub clearance: Option<ClearanceSummary>,
    /// Per welding pass, for a trajectory with a `segment` attribute; empty otherwise.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub passes: Vec<PassReach>,
    pub path: Vec<PoseReach>,
    /// The chosen joints of `path` (rad), for program writers (not serialised: `path` has
    /// them in degrees).
    #[serde(skip)]
    pub joints: Vec<Option<Joints>>,
    /// The TCP pose each row solves (scan frame): the trajectory's, tilted and turned about
    /// the torch axis as chosen; what a program must write for `joints` to hold.
    #[serde(skip)]
    pub tcp: Vec<Isometry3<f64>>,
}

impl ReachReport {
    /// Every pose reachable and collision free?
    pub fn ok(&self) -> bool {
        self.blocked.is_empty()
            && self
                .clearance
                .as_ref()
                .is_none_or(|c| c.collisions.is_empty())
    }

    /// `Err` naming each blocked or colliding stretch by pose index and arc length.
    pub fn require_reachable(&self) -> Result<(), KinError> {
        if self.ok() {
            return Ok(());
        }
        let mut parts: Vec<String> = self
            .blocked
            .iter()
            .map(|b| {
                let why = match b.reason {
                    Blocked::OutOfReach => "out of reach",
                    Blocked::JointLimits => "beyond the joint limits",
                };
                format!("{} {why}", describe(&b.stretch))
            })
            .collect();
        if let Some(c) = &self.clearance {
            parts.extend(
                c.collisions
                    .iter()
                    .map(|s| format!("{}: the torch hits the scan", describe(s))),
            );
        }
        Err(KinError::Input(format!(
            "{}: {} of {} poses unreachable{}: {}",
            self.robot,
            self.poses - self.reachable_poses,
            self.poses,
            match &self.clearance {
                Some(c) if !c.collisions.is_empty() => {
                    let k: usize = c.collisions.iter().map(|s| s.poses).sum();
                    format!(", {k} with the torch in collision")
                }
                _ => String::new(),
            },
            parts.join("; ")
        )))
    }

    /// `joints.csv`: the chosen joints per path row (deg), reachable rows only.
    pub fn joints_csv(&self) -> String {
        use std::fmt::Write as _;
        let mut s = String::from("index,s_mm,segment,j1,j2,j3,j4,j5,j6,spin_deg\n");
        for p in &self.path {
            if let (Some(q), Some(seg)) = (p.joints_deg, p.segment) {
                let _ = writeln!(
                    s,
                    "{},{},{},{},{},{},{},{},{},{}",
                    p.index,
                    p.s_mm,
                    seg,
                    q[0],
                    q[1],
                    q[2],
                    q[3],
                    q[4],
                    q[5],
                    p.spin_deg.unwrap_or(0.0)
                );
            }
        }
        s
    }

    /// A few lines for a terminal.
    pub fn summary(&self) -> String {
        use std::fmt::Write as _;
        let mut s = String::new();
        let _ = writeln!(
            s,
            "{}: {}/{} poses reachable over {:.1} mm ({}, path starts at pose {}), {} segment(s)",
            self.robot,
            self.reachable_poses,
            self.poses,
            self.length_mm,
            if self.closed { "closed" } else { "open" },
            self.start_index,
            self.segments.len()
        );
        for (k, p) in self.passes.iter().enumerate() {
            let _ = writeln!(
                s,
                "  pass {k}: poses {}–{}, {}/{} reachable over {:.1} mm, {} segment(s), {} \
                 reorientation(s){}",
                p.first,
                p.last,
                p.reachable_poses,
                p.poses,
                p.length_mm,
                p.segments,
                p.reorientations,
                p.largest_step_deg
                    .map_or(String::new(), |d| format!(", largest step {d:.2} deg"))
            );
        }
        for b in &self.blocked {
            let _ = writeln!(s, "  blocked ({:?}): {}", b.reason, describe(&b.stretch));
        }
        for r in &self.reorientations {
            let _ = writeln!(
                s,
                "  reorientation before pose {} at {:.1} mm: joint {} moves {:.1} deg",
                r.index, r.at_mm, r.joint, r.move_deg
            );
        }
        if !self.config_changes.is_empty() {
            let _ = writeln!(s, "  configuration changes: {}", self.config_changes.len());
        }
        if let Some(l) = &self.largest_step {
            let _ = writeln!(
                s,
                "  largest joint step: {:.2} deg (joint {}) into pose {} at {:.1} mm",
                l.deg, l.joint, l.index, l.at_mm
            );
        }
        if let Some(m) = &self.min_singularity {
            let _ = writeln!(
                s,
                "  closest to singular: wrist {:.1} deg, elbow {:.1} deg, shoulder {:.1} mm",
                m.wrist_deg, m.elbow_deg, m.shoulder_mm
            );
        }
        if let Some(c) = &self.clearance {
            let _ = writeln!(
                s,
                "  torch clearance: min {:.2} mm, {} colliding stretch(es), {} pose(s) tilted to clear",
                c.min_margin_mm,
                c.collisions.len(),
                c.tilted_poses
            );
            for st in &c.collisions {
                let _ = writeln!(s, "    collision: {}", describe(st));
            }
        }
        s
    }
}

fn describe(s: &Stretch) -> String {
    format!(
        "poses {}–{} ({:.1}–{:.1} mm, {} poses)",
        s.first, s.last, s.from_mm, s.to_mm, s.poses
    )
}

/// One candidate at a pose: joints and the spin they were solved for.
#[derive(Debug, Clone, Copy)]
struct Node {
    q: Joints,
    spin: f64,
}

/// IK, joint path and report for `traj` on `robot`; with `cloud` (points and their kd-tree)
/// and [`ReachOptions::clearance`] set, the torch clearance too.
pub fn reach(
    robot: &Robot,
    traj: &Trajectory,
    opts: &ReachOptions,
    cloud: Option<(&KdIndex, &[Point3<f32>])>,
) -> Result<ReachReport, KinError> {
    opts.check()?;
    let n = traj.poses.len();
    if n == 0 {
        return Err(KinError::Input("the trajectory has no poses".into()));
    }
    if let Some(i) = traj.poses.iter().position(|p| {
        !(p.translation.vector.iter().all(|c| c.is_finite())
            && p.rotation.as_ref().coords.iter().all(|c| c.is_finite()))
    }) {
        return Err(KinError::Input(format!("pose {i} is not finite")));
    }
    let passes = welding_passes(traj)?;
    // pass_start[i]: pose i begins a pass after another (the path order is 0..n then)
    let mut pass_start = vec![false; n];
    for r in passes.iter().flatten().skip(1) {
        pass_start[r.start] = true;
    }
    let _span = tracing::info_span!("reach", robot = robot.name(), poses = n).entered();
    // colliding poses tilted within the bounds, before any IK
    let mut poses = traj.poses.clone();
    let mut tilts: Vec<Option<[f64; 2]>> = vec![None; n];
    if let (Some(c), Some(bounds), Some((index, points))) = (
        &opts.clearance,
        opts.clearance.as_ref().and_then(|c| c.tilt),
        cloud,
    ) {
        let _span = tracing::info_span!("tilt").entered();
        for (pose, tilt) in poses.iter_mut().zip(&mut tilts) {
            if clearance(index, points, pose, c).inside == 0 {
                continue;
            }
            if let Some(t) = clear_by_tilt(index, points, pose, c, &bounds) {
                *pose = tilted(pose, c.standoff, t.work_deg, t.travel_deg);
                *tilt = Some([t.work_deg, t.travel_deg]);
            }
        }
    }
    let spins = opts.spins();
    let base_inv = opts.base.inverse();
    let tool_inv = opts.tool.inverse();
    let mut layers: Vec<Vec<Node>> = Vec::with_capacity(n);
    let mut ik_counts = Vec::with_capacity(n);
    for pose in &poses {
        let mut nodes = Vec::new();
        let mut ik_total = 0;
        for &s in &spins {
            let spin = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), s.to_radians());
            let flange =
                base_inv * pose * Isometry3::from_parts(Translation3::identity(), spin) * tool_inv;
            let (sols, raw) = robot.ik_in_limits(&flange, &opts.turns);
            ik_total += raw;
            nodes.extend(sols.into_iter().map(|q| Node { q, spin: s }));
        }
        layers.push(nodes);
        ik_counts.push(ik_total);
    }

    // path order: a closed, fully reachable loop returns to its start pose
    let all_reachable = layers.iter().all(|l| !l.is_empty());
    let order_from = |start: usize| -> Vec<usize> {
        let mut v: Vec<usize> = (0..n).map(|k| (start + k) % n).collect();
        if traj.closed && all_reachable && n > 1 {
            v.push(start);
        }
        v
    };
    let starts: Vec<usize> = if traj.closed && n > 1 {
        if all_reachable {
            let k = opts.start_candidates.clamp(1, n);
            (0..k).map(|i| i * n / k).collect()
        } else {
            // begin after a blocked pose, so the blocked stretch is not cut in two
            let first = (0..n)
                .find(|&i| layers[i].is_empty() && !layers[(i + 1) % n].is_empty())
                .map_or(0, |i| (i + 1) % n);
            vec![first]
        }
    } else {
        vec![0]
    };
    let mut best: Option<(Vec<usize>, Solved)> = None;
    for (ci, &start) in starts.iter().enumerate() {
        let order = order_from(start);
        let brk: Vec<bool> = order.iter().map(|&i| pass_start[i]).collect();
        let solved = solve_order(&layers, &order, &opts.path, &brk);
        let better = best
            .as_ref()
            .is_none_or(|(_, b)| (solved.splits.len(), solved.motion) < (b.splits.len(), b.motion));
        let done = solved.splits.is_empty() && ci == 0;
        if better {
            best = Some((order, solved));
        }
        if done {
            break; // no reorientation from the trajectory's own start: keep it
        }
    }
    let (
        order,
        Solved {
            choice,
            splits,
            motion,
            run_motion,
        },
    ) = best.expect("at least one start");
    let brk: Vec<bool> = order.iter().map(|&i| pass_start[i]).collect();

    // arc length along the path order
    let mut s_mm = Vec::with_capacity(order.len());
    let mut acc = 0.0;
    for (k, &i) in order.iter().enumerate() {
        if k > 0 && !brk[k] {
            let a = poses[order[k - 1]].translation.vector;
            acc += (poses[i].translation.vector - a).norm();
        }
        s_mm.push(acc);
    }

    let mut rows = Vec::with_capacity(order.len());
    let mut joints = Vec::with_capacity(order.len());
    let mut tcp = Vec::with_capacity(order.len());
    let mut segment = 0usize;
    let mut reorientations = Vec::new();
    let mut config_changes = Vec::new();
    let mut largest: Option<LargestStep> = None;
    let mut min_sing: Option<Singularity> = None;
    let mut prev: Option<(Joints, String)> = None;
    let mut segments: Vec<(usize, usize)> = Vec::new(); // ranges of path rows
    let mut seg_start: Option<usize> = None;
    let mut steps: Vec<Option<f64>> = vec![None; order.len()];
    for (k, &i) in order.iter().enumerate() {
        let node = choice[k].map(|c| layers[i][c]);
        if brk[k] {
            // a new pass: the arm comes from its approach, not from the last pass
            if let Some(s) = seg_start.take() {
                segments.push((s, k - 1));
                segment += 1;
            }
            prev = None;
        }
        let mut row = PoseReach {
            index: i,
            s_mm: s_mm[k],
            reachable: node.is_some(),
            solutions: layers[i].len(),
            ik_solutions: ik_counts[i],
            joints_deg: None,
            spin_deg: None,
            config: None,
            singularity: None,
            step_deg_per_mm: None,
            segment: None,
            clearance_mm: None,
            tilt_deg: tilts[i],
        };
        match node {
            None => {
                if let Some(s) = seg_start.take() {
                    segments.push((s, k - 1));
                    segment += 1;
                }
                prev = None;
            }
            Some(nd) => {
                let split_here = splits.contains(&k);
                if split_here && let Some(s) = seg_start.take() {
                    segments.push((s, k - 1));
                    segment += 1;
                }
                if seg_start.is_none() {
                    seg_start = Some(k);
                }
                let flags = arm_flags(robot, &nd.q).to_string();
                let sing = singularity(robot, &nd.q);
                min_sing = Some(match min_sing {
                    None => sing,
                    Some(m) => Singularity {
                        wrist_deg: m.wrist_deg.min(sing.wrist_deg),
                        elbow_deg: m.elbow_deg.min(sing.elbow_deg),
                        shoulder_mm: m.shoulder_mm.min(sing.shoulder_mm),
                    },
                });
                if let Some((pq, pflags)) = &prev {
                    let (step, j) = max_step(pq, &nd.q);
                    if split_here {
                        reorientations.push(Reorientation {
                            index: i,
                            at_mm: s_mm[k],
                            move_deg: step.to_degrees(),
                            joint: j + 1,
                        });
                    } else {
                        steps[k] = Some(step.to_degrees());
                        let ds = s_mm[k] - s_mm[k - 1];
                        if ds > 0.0 {
                            row.step_deg_per_mm = Some(step.to_degrees() / ds);
                        }
                        if largest.as_ref().is_none_or(|l| step.to_degrees() > l.deg) {
                            largest = Some(LargestStep {
                                deg: step.to_degrees(),
                                joint: j + 1,
                                index: i,
                                at_mm: s_mm[k],
                            });
                        }
                        if *pflags != flags {
                            config_changes.push(ConfigChange {
                                index: i,
                                at_mm: s_mm[k],
                                from: pflags.clone(),
                                to: flags.clone(),
                            });
                        }
                    }
                }
                row.joints_deg = Some(std::array::from_fn(|j| nd.q[j].to_degrees()));
                row.spin_deg = Some(nd.spin);
                row.config = Some(flags.clone());
                row.singularity = Some(sing);
                row.segment = Some(segment);
                prev = Some((nd.q, flags));
            }
        }
        joints.push(node.map(|nd| nd.q));
        let spin = node.map_or(0.0, |nd| nd.spin).to_radians();
        tcp.push(
            poses[i]
                * Isometry3::from_parts(
                    Translation3::identity(),
                    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), spin),
                ),
        );
        rows.push(row);
    }
    if let Some(s) = seg_start {
        segments.push((s, order.len() - 1));
    }

    // a closed loop's last row revisits its first pose: a stretch ending there ends a pose
    // earlier by index and counts that pose once
    let closing = order.len() == n + 1;
    let stretch = |a: usize, b: usize| {
        let revisit = closing && b == n && b > a;
        Stretch {
            first: order[a],
            last: order[if revisit { b - 1 } else { b }],
            from_mm: s_mm[a],
            to_mm: s_mm[b],
            poses: b - a + 1 - usize::from(revisit && a == 0),
        }
    };
    let blocked: Vec<BlockedStretch> = runs(&rows, &brk, |r| {
        (!r.reachable).then(|| {
            if ik_counts[r.index] == 0 {
                Blocked::OutOfReach
            } else {
                Blocked::JointLimits
            }
        })
    })
    .into_iter()
    .map(|(a, b, reason)| BlockedStretch {
        stretch: stretch(a, b),
        reason,
    })
    .collect();

    let clearance_summary = match (&opts.clearance, cloud) {
        (Some(c), Some((index, points))) => {
            let _span = tracing::info_span!("clearance").entered();
            let mut min_margin = f64::INFINITY;
            for (k, row) in rows.iter_mut().enumerate() {
                let pose = poses[order[k]];
                let spin = row.spin_deg.unwrap_or(0.0).to_radians();
                let pose = pose
                    * Isometry3::from_parts(
                        Translation3::identity(),
                        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), spin),
                    );
                let cl = clearance(index, points, &pose, c);
                row.clearance_mm = Some(cl.margin_mm);
                min_margin = min_margin.min(cl.margin_mm);
            }
            let collisions = runs(&rows, &brk, |r| {
                r.clearance_mm.filter(|m| *m < 0.0).map(|_| ())
            })
            .into_iter()
            .map(|(a, b, ())| stretch(a, b))
            .collect();
            Some(ClearanceSummary {
                options: *c,
                min_margin_mm: min_margin,
                collisions,
                tilted_poses: tilts.iter().filter(|t| t.is_some()).count(),
            })
        }
        (Some(_), None) => {
            return Err(KinError::Input(
                "torch clearance needs the scan's points (no cloud given)".into(),
            ));
        }
        _ => None,
    };

    let reachable_poses = (0..n).filter(|&i| !layers[i].is_empty()).count();
    let pass_reports = if traj.attrs.scalars(SEGMENT).is_some() {
        let rows_of = |r: &std::ops::Range<usize>| {
            // path rows of the pass's poses: 0..n in order, or a closed loop's rotation
            (0..order.len())
                .filter(|&k| r.contains(&order[k]))
                .collect::<Vec<usize>>()
        };
        passes
            .iter()
            .flatten()
            .map(|r| {
                let ks = rows_of(r);
                let inside = |k: usize| ks.contains(&k);
                let (a, b) = (ks[0], ks[ks.len() - 1]);
                PassReach {
                    first: r.start,
                    last: r.end - 1,
                    poses: r.len(),
                    reachable_poses: r.clone().filter(|&i| !layers[i].is_empty()).count(),
                    length_mm: s_mm[b] - s_mm[a],
                    segments: segments.iter().filter(|s| inside(s.0)).count(),
                    reorientations: splits.iter().filter(|&&k| inside(k)).count(),
                    blocked: blocked
                        .iter()
                        .filter(|s| r.contains(&s.stretch.first))
                        .count(),
                    largest_step_deg: ks.iter().filter_map(|&k| steps[k]).reduce(f64::max),
                    joint_motion: run_motion
                        .iter()
                        .filter(|(k, _)| inside(*k))
                        .map(|(_, m)| m)
                        .sum(),
                }
            })
            .collect()
    } else {
        Vec::new()
    };
    Ok(ReachReport {
        robot: robot.name().to_string(),
        poses: n,
        closed: traj.closed,
        start_index: order[0],
        length_mm: *s_mm.last().unwrap_or(&0.0),
        reachable_poses,
        segments: segments.iter().map(|&(a, b)| stretch(a, b)).collect(),
        reorientations,
        blocked,
        config_changes,
        largest_step: largest,
        min_singularity: min_sing,
        joint_motion: motion,
        clearance: clearance_summary,
        passes: pass_reports,
        path: rows,
        joints,
        tcp,
    })
}

/// The welding passes of `traj`: its `segment` ranges (module doc), else one pass.
fn welding_passes(traj: &Trajectory) -> Result<Option<Vec<std::ops::Range<usize>>>, KinError> {
    let n = traj.poses.len();
    let Some(v) = traj.attrs.scalars(SEGMENT) else {
        return Ok(None);
    };
    if v.len() != n {
        return Err(KinError::Input(format!(
            "{n} poses but {} `{SEGMENT}` values",
            v.len()
        )));
    }
    let passes = segment_ranges(v).map_err(KinError::Input)?;
    if traj.closed && passes.len() > 1 {
        return Err(KinError::Input(format!(
            "a closed trajectory is one pass, but this one has {} (attribute `{SEGMENT}`)",
            passes.len()
        )));
    }
    Ok(Some(passes))
}

/// Maximal runs of consecutive rows where `f` gives the same `Some` value; a row where `brk`
/// is set (a new pass) starts a new run.
fn runs<T: Copy + PartialEq>(
    rows: &[PoseReach],
    brk: &[bool],
    f: impl Fn(&PoseReach) -> Option<T>,
) -> Vec<(usize, usize, T)> {
    let mut out: Vec<(usize, usize, T)> = Vec::new();
    for (k, r) in rows.iter().enumerate() {
        if let Some(v) = f(r) {
            match out.last_mut() {
                Some(last) if last.1 + 1 == k && last.2 == v && !brk[k] => last.1 = k,
                _ => out.push((k, k, v)),
            }
        }
    }
    out
}

/// The DP's answer over a path order.
struct Solved {
    /// The chosen node per path row (`None` where blocked).
    choice: Vec<Option<usize>>,
    /// The rows that start after a reorientation.
    splits: Vec<usize>,
    motion: f64,
    /// Each solved run's first row and weighted joint motion.
    run_motion: Vec<(usize, f64)>,
}

/// The DP over the reachable runs of `order`, each pass (`brk` starts one) on its own.
fn solve_order(layers: &[Vec<Node>], order: &[usize], opts: &PathOptions, brk: &[bool]) -> Solved {
    let mut choice = vec![None; order.len()];
    let mut splits = Vec::new();
    let mut motion = 0.0;
    let mut run_motion = Vec::new();
    let mut k = 0;
    let mut qs: Vec<Vec<Joints>> = Vec::new();
    while k < order.len() {
        if layers[order[k]].is_empty() {
            k += 1;
            continue;
        }
        let a = k;
        k += 1;
        while k < order.len() && !layers[order[k]].is_empty() && !brk[k] {
            k += 1;
        }
        qs.clear();
        qs.extend(
            order[a..k]
                .iter()
                .map(|&i| layers[i].iter().map(|nd| nd.q).collect()),
        );
        let refs: Vec<&[Joints]> = qs.iter().map(|v| v.as_slice()).collect();
        if let Some(c) = best_path(&refs, opts) {
            for (r, node) in c.nodes.iter().enumerate() {
                choice[a + r] = Some(*node);
            }
            splits.extend(c.splits.iter().map(|s| a + s));
            motion += c.motion;
            run_motion.push((a, c.motion));
        }
    }
    Solved {
        choice,
        splits,
        motion,
        run_motion,
    }
}
