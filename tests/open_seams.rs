//! "Observed only" end to end (issue 11, item 4): real-like single views (the sensor of
//! `bench/synth/real_like_pipe_on_plate.json`: 2.2 mm spacing, σ 0.8 mm, metres, shadows,
//! clamps) of a tube on a plate and of a plate T, each run twice, `unobserved` "bridge" (the
//! default) and `--var unobserved=omit`:
//! - the omit run's seam.csv and trajectory hold only observed rows, in segments 0, 1, ...
//!   that never decrease;
//! - its seam points are exactly the bridge run's observed points (the same curve, sampled the
//!   same way), and each lies within the observed-point tolerance of the truth (ME ≤ 0.8 mm
//!   per axis, issue 11's target);
//! - a robot program written from its trajectory.json welds one pass per segment.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use nalgebra::{Point3, Vector3};
use seamflow_core::value::attributes::{OBSERVED, SEGMENT};
use seamflow_plugins::eval::read_curve_csv;
use seamflow_plugins::synth::SynthConfig;
use seamflow_plugins::synth::joints::{JointCase, generate, write_joint_case};
use seamflow_plugins::torch::read_trajectory_csv;
use seamflow_robot::export::{Format, export_file};
use seamflow_tests::run_graph_file_vars;

const OBSERVED_ME_MM: f64 = 0.8;

fn real_like(joint: &str) -> SynthConfig {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../bench/synth/real_like_pipe_on_plate.json"),
    )
    .unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["joint"] = joint.into();
    serde_json::from_value(v).unwrap()
}

/// The rows of a CSV file by column name.
fn columns(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let head: Vec<String> = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    let rows = lines
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    (head, rows)
}

fn col(head: &[String], name: &str) -> usize {
    head.iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("no column `{name}` in {head:?}"))
}

/// Per axis, the offset of `p` from the nearest point of the polyline `truth`.
fn offset(truth: &[Point3<f64>], p: &Point3<f64>) -> Vector3<f64> {
    truth
        .windows(2)
        .map(|w| {
            let e = w[1] - w[0];
            let t = ((p - w[0]).dot(&e) / e.norm_squared().max(1e-300)).clamp(0.0, 1.0);
            p - (w[0] + e * t)
        })
        .min_by(|a, b| a.norm().total_cmp(&b.norm()))
        .unwrap()
}

fn check_case(name: &str, case: &JointCase, scan: &Path, truth: &Path, root: &Path) {
    let set: Vec<String> = if name == "tee" {
        let c = case.meta.cameras[0].centre;
        vec![format!("normals.viewpoint=[{}, {}, {}]", c[0], c[1], c[2])]
    } else {
        vec![]
    };
    let graph = if name == "tee" {
        "fillet_plates.ron"
    } else {
        "pipe_on_plate.ron"
    };
    let bridge = root.join("bridge");
    let omit = root.join("omit");
    run_graph_file_vars(graph, scan, &bridge, &set, &[])
        .unwrap_or_else(|e| panic!("{name} bridge: {e}"));
    run_graph_file_vars(graph, scan, &omit, &set, &["unobserved=omit".into()])
        .unwrap_or_else(|e| panic!("{name} omit: {e}"));

    // seam.csv: observed rows only, segments that never decrease
    let (bh, brows) = columns(&bridge.join("seam.csv"));
    let (oh, orows) = columns(&omit.join("seam.csv"));
    assert!(
        !bh.contains(&SEGMENT.to_string()),
        "{name}: bridge has no segments"
    );
    let (bo, oo, og) = (col(&bh, OBSERVED), col(&oh, OBSERVED), col(&oh, SEGMENT));
    assert!(
        orows.iter().all(|r| r[oo] == "1"),
        "{name}: an omitted row is unobserved"
    );
    let seg: Vec<u32> = orows.iter().map(|r| r[og].parse().unwrap()).collect();
    assert!(seg.windows(2).all(|w| w[1] >= w[0]), "{name}: {seg:?}");
    let segments = seg.last().map_or(0, |s| s + 1);
    assert!(segments >= 1, "{name}");
    // exactly the bridge run's observed points (a closed bridge seam repeats its first row)
    let xyz = |r: &Vec<String>| r[..3].join(",");
    let observed: BTreeSet<String> = brows.iter().filter(|r| r[bo] == "1").map(xyz).collect();
    let kept: BTreeSet<String> = orows.iter().map(xyz).collect();
    assert_eq!(kept.len(), orows.len(), "{name}: no point twice");
    assert_eq!(
        kept, observed,
        "{name}: omit keeps the observed points, all of them"
    );

    // each segment against the truth
    let truth = read_curve_csv(truth).unwrap();
    let mut pts = truth.points.clone();
    if truth.closed {
        pts.push(pts[0]);
    }
    let seam = read_curve_csv(&omit.join("seam.csv")).unwrap();
    let mut me = vec![Vector3::<f64>::zeros(); segments as usize];
    for (p, &s) in seam.points.iter().zip(&seg) {
        me[s as usize] = me[s as usize].sup(&offset(&pts, p).abs());
    }
    println!(
        "{name:<14} {} observed of {} bridge rows, {segments} segment(s); ME per segment (mm): {:?}",
        orows.len(),
        brows.len(),
        me.iter()
            .map(|v| format!("{:.3} {:.3} {:.3}", v.x, v.y, v.z))
            .collect::<Vec<_>>()
    );
    for (k, v) in me.iter().enumerate() {
        assert!(v.max() <= OBSERVED_ME_MM, "{name}: segment {k} ME {v}");
    }

    // the trajectory: observed poses only, the same segments
    let t = read_trajectory_csv(&omit.join("trajectory.csv")).unwrap();
    assert!(t.attrs.scalars(OBSERVED).unwrap().iter().all(|&o| o == 1.0));
    let tseg = t.attrs.scalars(SEGMENT).unwrap();
    assert_eq!(tseg.last().map(|&s| s as u32 + 1), Some(segments), "{name}");
    assert_eq!(t.closed, segments == 1 && seam.closed);

    // a program welds each segment as a pass: one approach (movej) and one arc-on each
    let prog = omit.join("seam.script");
    let mut params = serde_json::Map::new();
    params.insert("arc_on".into(), "set_digital_out(0, True)".into());
    params.insert("arc_off".into(), "set_digital_out(0, False)".into());
    export_file(
        Format::Ur,
        &omit.join("trajectory.json"),
        &prog,
        params,
        None,
    )
    .unwrap();
    let text = std::fs::read_to_string(&prog).unwrap();
    let count = |s: &str| {
        text.lines()
            .filter(|l| l.trim_start().starts_with(s))
            .count()
    };
    assert_eq!(count("movej("), segments as usize, "{name}");
    assert_eq!(
        count("set_digital_out(0, True)"),
        segments as usize,
        "{name}"
    );
    assert_eq!(
        count("set_digital_out(0, False)"),
        segments as usize,
        "{name}"
    );
    let welds = count("movep(");
    assert_eq!(
        welds + segments as usize,
        t.poses.len() + usize::from(t.closed),
        "{name}"
    );
}

#[test]
fn observed_only_keeps_the_measured_stretches_as_passes() {
    let root = tempfile::tempdir().unwrap();
    for joint in ["pipe_on_plate", "tee"] {
        let dir: PathBuf = root.path().join(joint);
        let case = generate(&real_like(joint)).unwrap_or_else(|e| panic!("{joint}: {e}"));
        let files = write_joint_case(&dir, &case).unwrap();
        let truth = dir.join(&case.meta.curves[0].file);
        check_case(joint, &case, &files[0], &truth, &dir);
    }
}
