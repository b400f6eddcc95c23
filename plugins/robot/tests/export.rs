//! The four exporters against a short tee trajectory: golden files, and independent decoders
//! (hand-written parsers of the emitted text plus rotation matrices built here from the
//! controllers' conventions) that read every pose back and compare it with the trajectory
//! (≤ 1e-3 mm, ≤ 1e-4 rad).
//!
//! `SEAMFLOW_BLESS=1 cargo test -p seamflow-robot --test export` rewrites the golden files.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use seamflow_core::value::Trajectory;
use seamflow_robot::export::{
    ArmConfig, Exporter, ProgramFile, WriteFanucLs, WriteKrl, WriteRapid, WriteUrScript, export,
    export_joints,
};
use seamflow_robot::kin::joint_path::{rotate, solve};
use seamflow_robot::kin::reach::{ReachOptions, pose_xyz_rpy};
use seamflow_robot::kin::{Kinematics, Robot};

const TOL_MM: f64 = 1e-3;
const TOL_RAD: f64 = 1e-4;

// ---------------------------------------------------------------- the test trajectory

/// A DN100 × DN50 tee's saddle seam (main pipe R along x, branch r along z), `n` torch poses:
/// Z into the joint along −(n_main + n_branch), X along travel, TCP 10 mm back from the seam.
fn tee(n: usize) -> Trajectory {
    let (big_r, r) = (57.15, 30.15);
    let poses = (0..n)
        .map(|i| {
            let phi = 2.0 * std::f64::consts::PI * i as f64 / n as f64;
            let (s, c) = phi.sin_cos();
            let (x, y) = (r * c, r * s);
            let z = (big_r * big_r - y * y).sqrt();
            let n1 = Vector3::new(0.0, y, z) / big_r;
            let n2 = Vector3::new(x, y, 0.0) / r;
            let zt = -(n1 + n2).normalize();
            let tangent = Vector3::new(-r * s, r * c, -y * r * c / z);
            let xt = (tangent - zt * zt.dot(&tangent)).normalize();
            let yt = zt.cross(&xt);
            let m = Matrix3::from_columns(&[xt, yt, zt]);
            let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m));
            let p = Vector3::new(x, y, z) - 10.0 * zt;
            Isometry3::from_parts(Translation3::from(p), q)
        })
        .collect();
    Trajectory::new(poses, true)
}

/// Torch straight down with X along base X (diag(1, −1, −1), the 180° case), then tilted
/// either way about base Y: the principal rotation vectors flip sign on the way.
fn straight_down(n: usize) -> Trajectory {
    let down = Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0));
    let poses = (0..n)
        .map(|i| {
            let e = (i as f64 - (n / 2) as f64) * 0.002;
            let m = rodrigues(&Vector3::new(e, 0.2 * e, 0.0)) * down;
            let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m));
            Isometry3::from_parts(Translation3::new(400.0 + i as f64, 0.0, 50.0), q)
        })
        .collect();
    Trajectory::new(poses, false)
}

const BASE: [f64; 6] = [850.0, -120.0, 410.0, 90.0, 0.0, 180.0];
const TOOL: [f64; 6] = [0.0, 12.5, 398.0, 0.0, -22.0, 0.0];

/// `Rz(a)·Ry(b)·Rx(c)` (degrees) from the elementary matrices.
fn zyx_deg(a: f64, b: f64, c: f64) -> Matrix3<f64> {
    let (sa, ca) = a.to_radians().sin_cos();
    let (sb, cb) = b.to_radians().sin_cos();
    let (sc, cc) = c.to_radians().sin_cos();
    Matrix3::new(ca, -sa, 0.0, sa, ca, 0.0, 0.0, 0.0, 1.0)
        * Matrix3::new(cb, 0.0, sb, 0.0, 1.0, 0.0, -sb, 0.0, cb)
        * Matrix3::new(1.0, 0.0, 0.0, 0.0, cc, -sc, 0.0, sc, cc)
}

fn rodrigues(r: &Vector3<f64>) -> Matrix3<f64> {
    let t = r.norm();
    if t == 0.0 {
        return Matrix3::identity();
    }
    let u = r / t;
    let k = Matrix3::new(0.0, -u.z, u.y, u.z, 0.0, -u.x, -u.y, u.x, 0.0);
    Matrix3::identity() + k * t.sin() + k * k * (1.0 - t.cos())
}

/// The unit quaternion `(w, x, y, z)` as a matrix (the standard formula, written out).
fn quat_matrix(w: f64, x: f64, y: f64, z: f64) -> Matrix3<f64> {
    Matrix3::new(
        1.0 - 2.0 * (y * y + z * z),
        2.0 * (x * y - w * z),
        2.0 * (x * z + w * y),
        2.0 * (x * y + w * z),
        1.0 - 2.0 * (x * x + z * z),
        2.0 * (y * z - w * x),
        2.0 * (x * z - w * y),
        2.0 * (y * z + w * x),
        1.0 - 2.0 * (x * x + y * y),
    )
}

/// A decoded pose: position (mm) and rotation matrix.
#[derive(Debug, Clone, Copy)]
struct Pose {
    p: Vector3<f64>,
    r: Matrix3<f64>,
}

fn as_pose(i: &Isometry3<f64>) -> Pose {
    Pose {
        p: i.translation.vector,
        r: i.rotation.to_rotation_matrix().into_inner(),
    }
}

/// What the program must visit, built from the trajectory alone: approach, the weld poses
/// (the first again when closed), retract; all mapped by `base`.
fn expected(t: &Trajectory, base: &Pose, approach: f64, retract: f64) -> Vec<Pose> {
    let map = |q: &Isometry3<f64>, back: f64| {
        let p = as_pose(q);
        let z = p.r.column(2).into_owned();
        Pose {
            p: base.r * (p.p - back * z) + base.p,
            r: base.r * p.r,
        }
    };
    let mut welds: Vec<&Isometry3<f64>> = t.poses.iter().collect();
    if t.closed {
        welds.push(&t.poses[0]);
    }
    let mut out = Vec::new();
    if approach > 0.0 {
        out.push(map(welds[0], approach));
    }
    out.extend(welds.iter().map(|q| map(q, 0.0)));
    if retract > 0.0 {
        out.push(map(welds[welds.len() - 1], retract));
    }
    out
}

fn base_pose() -> Pose {
    Pose {
        p: Vector3::new(BASE[0], BASE[1], BASE[2]),
        r: zyx_deg(BASE[3], BASE[4], BASE[5]),
    }
}

fn compare(what: &str, got: &[Pose], want: &[Pose]) {
    assert_eq!(got.len(), want.len(), "{what}: pose count");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        let dp = (g.p - w.p).norm();
        // the rotation angle between them, from the skew part of RgᵀRw (exact for small angles)
        let rel = g.r.transpose() * w.r;
        let skew = Vector3::new(
            rel[(2, 1)] - rel[(1, 2)],
            rel[(0, 2)] - rel[(2, 0)],
            rel[(1, 0)] - rel[(0, 1)],
        );
        let angle = (0.5 * skew.norm()).atan2(0.5 * (rel.trace() - 1.0));
        assert!(dp <= TOL_MM, "{what}: pose {i} off by {dp} mm");
        assert!(angle <= TOL_RAD, "{what}: pose {i} off by {angle} rad");
    }
}

// ---------------------------------------------------------------- decoders

fn numbers(s: &str) -> Vec<f64> {
    s.split(',')
        .map(|v| {
            v.trim()
                .parse::<f64>()
                .unwrap_or_else(|_| panic!("`{v}` in `{s}`"))
        })
        .collect()
}

/// URScript: every `movej`/`movel`/`movep` target `p[x, y, z, rx, ry, rz]` (m, rotation
/// vector), its blend radius `r=` (m), the `set_tcp` pose.
struct UrDecoded {
    poses: Vec<Pose>,
    rotvecs: Vec<Vector3<f64>>,
    blends_m: Vec<f64>,
    tcp: Option<Pose>,
}

fn decode_ur(text: &str) -> UrDecoded {
    let parse_p = |l: &str| {
        let a = l.find("p[").unwrap() + 2;
        let b = a + l[a..].find(']').unwrap();
        let v = numbers(&l[a..b]);
        assert_eq!(v.len(), 6, "{l}");
        let r = Vector3::new(v[3], v[4], v[5]);
        (
            Pose {
                p: Vector3::new(v[0], v[1], v[2]) * 1000.0,
                r: rodrigues(&r),
            },
            r,
        )
    };
    let mut d = UrDecoded {
        poses: vec![],
        rotvecs: vec![],
        blends_m: vec![],
        tcp: None,
    };
    assert!(text.lines().any(|l| l.starts_with("def ")) && text.trim_end().ends_with("end"));
    for l in text.lines().map(str::trim) {
        if l.starts_with("set_tcp(") {
            d.tcp = Some(parse_p(l).0);
        } else if ["movej(", "movel(", "movep("]
            .iter()
            .any(|m| l.starts_with(m))
        {
            let (p, r) = parse_p(l);
            d.poses.push(p);
            d.rotvecs.push(r);
            let blend = l
                .split(", r=")
                .nth(1)
                .map(|s| s.trim_end_matches(')').parse::<f64>().unwrap());
            d.blends_m.push(blend.unwrap_or(0.0));
        }
    }
    d
}

/// RAPID: the robtargets by name, then the move instructions' targets in order.
fn decode_rapid(text: &str) -> (Vec<Pose>, Vec<[i64; 4]>) {
    let mut targets: HashMap<String, (Pose, [i64; 4])> = HashMap::new();
    let mut order = vec![];
    let mut in_proc = false;
    for l in text.lines().map(str::trim) {
        if l.contains("robtarget ") {
            let name = l
                .split("robtarget ")
                .nth(1)
                .unwrap()
                .split_whitespace()
                .next()
                .unwrap();
            let body = l.split(":=").nth(1).unwrap().trim().trim_end_matches(';');
            let flat: String = body.chars().filter(|c| *c != '[' && *c != ']').collect();
            let v = numbers(&flat);
            assert_eq!(v.len(), 17, "{l}");
            let (w, x, y, z) = (v[3], v[4], v[5], v[6]);
            assert!(
                (w * w + x * x + y * y + z * z - 1.0).abs() < 1e-8,
                "RAPID wants a normalised quaternion: {l}"
            );
            let conf = [v[7] as i64, v[8] as i64, v[9] as i64, v[10] as i64];
            let pose = Pose {
                p: Vector3::new(v[0], v[1], v[2]),
                r: quat_matrix(w, x, y, z),
            };
            targets.insert(name.to_string(), (pose, conf));
        } else if l.starts_with("PROC ") {
            in_proc = true;
        } else if l.starts_with("ENDPROC") {
            in_proc = false;
        } else if in_proc && (l.starts_with("Move") || l.starts_with("Arc")) {
            let name = l.split_whitespace().nth(1).unwrap().trim_end_matches(',');
            order.push(targets[name]);
        }
    }
    (
        order.iter().map(|t| t.0).collect(),
        order.iter().map(|t| t.1).collect(),
    )
}

/// KRL: the `.dat` E6POS declarations, the `.src` PTP/LIN targets in order, calls into
/// further modules followed; `$VEL.CP` values (m/s) seen.
fn decode_krl(
    files: &HashMap<String, String>,
    module: &str,
    out: &mut Vec<Pose>,
    st: &mut Vec<Option<(i64, i64)>>,
    vel: &mut Vec<f64>,
) {
    let dat = &files[&format!("{module}.dat")];
    assert!(dat.contains(&format!("DEFDAT {module}")) && dat.trim_end().ends_with("ENDDAT"));
    let mut points: HashMap<String, (Pose, Option<(i64, i64)>)> = HashMap::new();
    for l in dat
        .lines()
        .map(str::trim)
        .filter(|l| l.starts_with("DECL E6POS "))
    {
        let rest = &l["DECL E6POS ".len()..];
        let (name, body) = rest.split_once('=').unwrap();
        let body = body.trim().trim_start_matches('{').trim_end_matches('}');
        let mut f: HashMap<&str, f64> = HashMap::new();
        for kv in body.split(',') {
            let (k, v) = kv.trim().split_once(' ').unwrap();
            f.insert(k, v.trim().parse().unwrap());
        }
        let pose = Pose {
            p: Vector3::new(f["X"], f["Y"], f["Z"]),
            r: zyx_deg(f["A"], f["B"], f["C"]),
        };
        let stv = f.get("S").map(|s| (*s as i64, f["T"] as i64));
        points.insert(name.to_string(), (pose, stv));
    }
    let src = &files[&format!("{module}.src")];
    assert!(src.contains(&format!("DEF {module}( )")) && src.trim_end().ends_with("END"));
    for l in src.lines().map(str::trim) {
        if l.starts_with("PTP ") || l.starts_with("LIN ") {
            let name = l.split_whitespace().nth(1).unwrap();
            let (p, s) = points[name];
            out.push(p);
            st.push(s);
        } else if let Some(v) = l.strip_prefix("$VEL.CP = ") {
            vel.push(v.parse().unwrap());
        } else if let Some(part) = l.strip_suffix("( )").filter(|_| !l.starts_with("DEF ")) {
            decode_krl(files, part, out, st, vel);
        }
    }
}

/// Fanuc LS: the /POS positions, the /MN `J`/`L` moves in order, `CALL`s followed.
fn decode_fanuc(
    files: &HashMap<String, String>,
    prog: &str,
    out: &mut Vec<Pose>,
    configs: &mut Vec<String>,
) {
    let text = &files[&format!("{prog}.ls")];
    assert!(text.starts_with(&format!("/PROG  {prog}\n")) && text.trim_end().ends_with("/END"));
    let (mn, pos) = text.split_once("/POS\n").unwrap();
    let mn = mn.split_once("/MN\n").unwrap().1;
    let mut points: HashMap<usize, (Pose, String)> = HashMap::new();
    for block in pos.split("};").filter(|b| b.contains("P[")) {
        let n: usize = block
            .split("P[")
            .nth(1)
            .unwrap()
            .split(']')
            .next()
            .unwrap()
            .parse()
            .unwrap();
        let mut f: HashMap<String, f64> = HashMap::new();
        for piece in block.split([',', '\n']) {
            let w: Vec<&str> = piece.split_whitespace().collect();
            if w.len() == 4 && w[1] == "=" && (w[3] == "mm" || w[3] == "deg") {
                f.insert(w[0].to_string(), w[2].parse().unwrap());
            }
        }
        let cfg = block
            .split("CONFIG : '")
            .nth(1)
            .unwrap()
            .split('\'')
            .next()
            .unwrap()
            .to_string();
        let pose = Pose {
            p: Vector3::new(f["X"], f["Y"], f["Z"]),
            r: zyx_deg(f["R"], f["P"], f["W"]),
        };
        points.insert(n, (pose, cfg));
    }
    for l in mn.lines() {
        let (num, body) = l.split_once(':').unwrap();
        assert!(num.trim().parse::<usize>().is_ok(), "{l}");
        assert!(body.trim_end().ends_with(';'), "{l}");
        let body = body.trim().trim_end_matches(';').trim();
        if body.starts_with("J P[") || body.starts_with("L P[") {
            let n: usize = body[4..].split(']').next().unwrap().parse().unwrap();
            out.push(points[&n].0);
            configs.push(points[&n].1.clone());
        } else if let Some(part) = body.strip_prefix("CALL ") {
            decode_fanuc(files, part.trim(), out, configs);
        } else if let Some(c) = body.strip_prefix('!') {
            assert!(
                c.chars().count() <= 32,
                "comment too long for the pendant: {c}"
            );
        }
    }
}

fn by_name(files: &[ProgramFile]) -> HashMap<String, String> {
    files
        .iter()
        .map(|f| (f.file_name.clone(), f.text.clone()))
        .collect()
}

// ---------------------------------------------------------------- golden files

fn golden_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden")
}

fn golden(files: &[ProgramFile]) {
    let dir = golden_dir();
    for f in files {
        let path = dir.join(&f.file_name);
        if std::env::var_os("SEAMFLOW_BLESS").is_some() {
            std::fs::create_dir_all(&dir).unwrap();
            std::fs::write(&path, &f.text).unwrap();
            continue;
        }
        let want = std::fs::read_to_string(&path)
            .unwrap_or_else(|e| panic!("{}: {e} (SEAMFLOW_BLESS=1 writes it)", path.display()));
        if want != f.text {
            let line = want.lines().zip(f.text.lines()).position(|(a, b)| a != b);
            panic!(
                "{} differs from the golden file (first at line {:?}); SEAMFLOW_BLESS=1 rewrites it",
                f.file_name,
                line.map(|l| l + 1)
            );
        }
    }
}

// ---------------------------------------------------------------- the tests

#[test]
fn urscript_decodes_back_to_the_trajectory() {
    let t = tee(24);
    let w = WriteUrScript {
        name: "tee_ur".into(),
        tool: TOOL.to_vec(),
        base: BASE.to_vec(),
        arc_on: "set_digital_out(0, True)\\nsleep(0.3)".into(),
        arc_off: "set_digital_out(0, False)".into(),
        blend: 2.0,
        ..Default::default()
    };
    let out = export(&w, &t, None).unwrap();
    golden(&out.files);
    let text = &out.files[0].text;
    assert!(text.is_ascii());
    let d = decode_ur(text);
    compare("UR", &d.poses, &expected(&t, &base_pose(), 20.0, 20.0));
    // set_tcp first, equal to the tool
    let first_cmd = text
        .lines()
        .map(str::trim)
        .find(|l| !l.starts_with('#') && !l.starts_with("def "))
        .unwrap();
    assert!(first_cmd.starts_with("set_tcp("), "{first_cmd}");
    let tcp = d.tcp.unwrap();
    compare(
        "UR tcp",
        &[tcp],
        &[Pose {
            p: Vector3::new(TOOL[0], TOOL[1], TOOL[2]),
            r: zyx_deg(TOOL[3], TOOL[4], TOOL[5]),
        }],
    );
    // weld blends below half the spacing of the decoded poses (2 mm asked, ~7.9 mm spacing)
    for i in 2..d.poses.len() - 2 {
        let prev = (d.poses[i].p - d.poses[i - 1].p).norm();
        let next = (d.poses[i + 1].p - d.poses[i].p).norm();
        assert!(d.blends_m[i] * 1000.0 < 0.5 * prev.min(next), "pose {i}");
    }
    assert!(d.blends_m.iter().any(|&b| b > 0.0));
    // a full turn about the branch: the rotation vectors follow it without a flip. A flip
    // (u·θ ↔ −u·(2π − θ) near θ = π) moves the vector by ≈ 2π; a 15° step moves it by at most
    // 0.26 rad × θ/(2 sin(θ/2)) ≈ 1.9 on the shell the loop ends on (|r| ≈ 5.5)
    for w in d.rotvecs.windows(2) {
        assert!((w[1] - w[0]).norm() < 3.0, "{} -> {}", w[0], w[1]);
    }
    let principal_jumps = d.rotvecs.windows(2).filter(|w| {
        let p = |r: &Vector3<f64>| {
            if r.norm() > std::f64::consts::PI {
                r - r.normalize() * 2.0 * std::f64::consts::PI
            } else {
                *r
            }
        };
        (p(&w[1]) - p(&w[0])).norm() > 3.0
    });
    assert!(
        principal_jumps.count() > 0,
        "the test must cross the branch cut"
    );
    // arc on after reaching the start, before the first weld move; off after the last
    let lines: Vec<&str> = text.lines().map(str::trim).collect();
    let on = lines
        .iter()
        .position(|l| l.starts_with("set_digital_out(0, True)"))
        .unwrap();
    assert!(lines[on - 1].starts_with("movel(") && lines[on + 2].starts_with("movep("));
    let off = lines
        .iter()
        .position(|l| l.starts_with("set_digital_out(0, False)"))
        .unwrap();
    assert!(lines[off - 1].ends_with("r=0.000000)") && lines[off + 1].starts_with("movel("));
    // speeds in m/s
    assert!(lines[on + 2].contains("v=0.01000"), "{}", lines[on + 2]);
}

#[test]
fn urscript_rotation_vectors_stay_on_one_branch_at_180_degrees() {
    let t = straight_down(21);
    let w = WriteUrScript {
        tool: TOOL.to_vec(),
        approach: 0.0,
        retract: 0.0,
        ..Default::default()
    };
    let d = decode_ur(&export(&w, &t, None).unwrap().files[0].text);
    compare(
        "UR down",
        &d.poses,
        &expected(
            &t,
            &Pose {
                p: Vector3::zeros(),
                r: Matrix3::identity(),
            },
            0.0,
            0.0,
        ),
    );
    // the middle pose is diag(1, −1, −1): the vector (π, 0, 0) (or its negative)
    let mid = d.rotvecs[10];
    assert!(
        (mid.x.abs() - std::f64::consts::PI).abs() < 1e-6 && mid.yz().norm() < 1e-6,
        "{mid}"
    );
    for w in d.rotvecs.windows(2) {
        assert!(
            (w[1] - w[0]).norm() < 0.01,
            "a sign flip between neighbours: {} -> {}",
            w[0],
            w[1]
        );
    }
}

#[test]
fn rapid_decodes_back_to_the_trajectory() {
    let t = tee(24);
    let w = WriteRapid {
        name: "tee_abb".into(),
        tool: TOOL.to_vec(),
        tool_load: vec![2.5, 0.0, 0.0, 150.0],
        base: BASE.to_vec(),
        start_move: "ArcLStart {target}, {speed}, seam1, weld1, {zone}, {tool}\\WObj:={wobj};"
            .into(),
        weld_move: "ArcL {target}, {speed}, seam1, weld1, {zone}, {tool}\\WObj:={wobj};".into(),
        end_move: "ArcLEnd {target}, {speed}, seam1, weld1, {zone}, {tool}\\WObj:={wobj};".into(),
        blend: 1.0,
        ..Default::default()
    };
    let out = export(&w, &t, None).unwrap();
    golden(&out.files);
    let text = &out.files[0].text;
    let (poses, conf) = decode_rapid(text);
    compare("RAPID", &poses, &expected(&t, &base_pose(), 20.0, 20.0));
    assert!(conf.iter().all(|c| *c == [0, 0, 0, 0]));
    assert!(text.contains("ConfL \\Off;") && text.contains("not derived from IK"));
    assert!(text.contains("ArcLStart p1, vTravel, seam1, weld1, fine, tWeldGun\\WObj:=wobj0;"));
    assert!(text.contains("ArcLEnd p25, vWeld, seam1, weld1, fine,"));
    assert!(text.contains("LOCAL CONST speeddata vWeld := [10.000,500,5000,1000];"));
    // with IK configurations: confdata from them, ConfL on
    let cfgs: Vec<ArmConfig> = (0..25)
        .map(|i| ArmConfig {
            joints_deg: [10.0, 0.0, 0.0, -100.0, 45.0, 15.0 * i as f64 - 180.0],
            front: true,
            elbow_up: true,
        })
        .collect();
    let text = export(&w, &t, Some(&cfgs)).unwrap().files[0].text.clone();
    let (poses, conf) = decode_rapid(&text);
    compare(
        "RAPID with IK",
        &poses,
        &expected(&t, &base_pose(), 20.0, 20.0),
    );
    assert_eq!(
        conf[0],
        [0, -2, -2, 0],
        "approach takes the first pose's configuration"
    );
    assert_eq!(conf[13], [0, -2, 0, 0]);
    assert_eq!(conf[26], [0, -2, 2, 0], "retract takes the last pose's");
    assert!(text.contains("ConfL \\On;") && !text.contains("not derived from IK"));
}

#[test]
fn krl_decodes_back_to_the_trajectory_and_splits() {
    let t = tee(24);
    let w = WriteKrl {
        name: "tee_kuka".into(),
        tool: TOOL.to_vec(),
        base: BASE.to_vec(),
        arc_on: "$OUT[1] = TRUE".into(),
        arc_off: "$OUT[1] = FALSE".into(),
        max_moves: 10,
        ..Default::default()
    };
    let out = export(&w, &t, None).unwrap();
    golden(&out.files);
    let names: Vec<&str> = out.files.iter().map(|f| f.file_name.as_str()).collect();
    assert_eq!(
        names,
        [
            "tee_kuka.src",
            "tee_kuka.dat",
            "tee_kuka_1.src",
            "tee_kuka_1.dat",
            "tee_kuka_2.src",
            "tee_kuka_2.dat",
            "tee_kuka_3.src",
            "tee_kuka_3.dat"
        ]
    );
    let files = by_name(&out.files);
    let (mut poses, mut st, mut vel) = (vec![], vec![], vec![]);
    decode_krl(&files, "tee_kuka", &mut poses, &mut st, &mut vel);
    compare("KRL", &poses, &expected(&t, &base_pose(), 20.0, 20.0));
    assert!(st.iter().all(Option::is_none), "no IK: S and T not written");
    assert_eq!(
        vel,
        [0.1, 0.01, 0.1],
        "$VEL.CP in m/s: travel, weld, travel"
    );
    // the same program unsplit decodes to the same poses
    let whole = export(
        &WriteKrl {
            max_moves: 1000,
            ..w.clone()
        },
        &t,
        None,
    )
    .unwrap();
    assert_eq!(whole.files.len(), 2);
    let (mut p2, mut s2, mut v2) = (vec![], vec![], vec![]);
    decode_krl(
        &by_name(&whole.files),
        "tee_kuka",
        &mut p2,
        &mut s2,
        &mut v2,
    );
    compare("KRL whole", &p2, &expected(&t, &base_pose(), 20.0, 20.0));
    // with IK: S and T on every point
    let cfgs = vec![
        ArmConfig {
            joints_deg: [-10.0, -90.0, 90.0, 0.0, 30.0, 0.0],
            front: true,
            elbow_up: true
        };
        25
    ];
    let with = export(&w, &t, Some(&cfgs)).unwrap();
    let (mut p3, mut s3, mut v3) = (vec![], vec![], vec![]);
    decode_krl(&by_name(&with.files), "tee_kuka", &mut p3, &mut s3, &mut v3);
    assert!(s3.iter().all(|s| *s == Some((2, 3))), "{s3:?}");
}

#[test]
fn fanuc_decodes_back_to_the_trajectory_and_splits() {
    let t = tee(24);
    let w = WriteFanucLs {
        name: "tee_fanuc".into(),
        tool: TOOL.to_vec(),
        base: BASE.to_vec(),
        arc_on: "Arc Start[1]".into(),
        arc_off: "Arc End[1]".into(),
        max_moves: 10,
        ..Default::default()
    };
    let out = export(&w, &t, None).unwrap();
    golden(&out.files);
    let files = by_name(&out.files);
    assert_eq!(files.len(), 4, "{:?}", files.keys());
    let (mut poses, mut cfgs) = (vec![], vec![]);
    decode_fanuc(&files, "TEE_FANUC", &mut poses, &mut cfgs);
    compare("Fanuc", &poses, &expected(&t, &base_pose(), 20.0, 20.0));
    assert!(cfgs.iter().all(|c| c == "N U T, 0, 0, 0"));
    let main = &files["TEE_FANUC.ls"];
    assert!(main.contains("L P[2] 100mm/sec FINE ;"));
    let part = &files["TEE_FANUC_3.ls"];
    assert!(part.contains("10mm/sec CNT50 ;"), "{part}");
    let last_move = files["TEE_FANUC_3.ls"]
        .lines()
        .rfind(|l| l.contains(" P["))
        .unwrap()
        .to_string();
    assert!(last_move.ends_with("10mm/sec FINE ;"), "{last_move}");
    // LINE_COUNT is the /MN line count
    for (name, text) in &files {
        let mn = text
            .split("/MN\n")
            .nth(1)
            .unwrap()
            .split("/POS")
            .next()
            .unwrap();
        let count: usize = text
            .split("LINE_COUNT\t= ")
            .nth(1)
            .unwrap()
            .split(';')
            .next()
            .unwrap()
            .parse()
            .unwrap();
        assert_eq!(count, mn.lines().count(), "{name}");
    }
}

/// The error `export` gives for `w` on `t`.
fn refused<E: Exporter>(w: &E, t: &Trajectory) -> String {
    export(w, t, None).unwrap_err().to_string()
}

#[test]
fn every_writer_refuses_bad_input_and_parameters() {
    let t = tee(6);
    let e = refused(&WriteUrScript::default(), &Trajectory::default());
    assert!(e.contains("no poses"), "{e}");
    let e = refused(
        &WriteUrScript {
            speed: 0.0,
            ..Default::default()
        },
        &t,
    );
    assert!(e.contains("speed must be > 0"), "{e}");
    let e = refused(
        &WriteRapid {
            tool: TOOL.to_vec(),
            ..Default::default()
        },
        &t,
    );
    assert!(e.contains("tool_load"), "{e}");
    let e = refused(
        &WriteKrl {
            name: "a_very_long_program_name".into(),
            ..Default::default()
        },
        &t,
    );
    assert!(e.contains("characters"), "{e}");
    let e = refused(
        &WriteFanucLs {
            speed: 7.5,
            ..Default::default()
        },
        &t,
    );
    assert!(e.contains("whole mm/sec"), "{e}");
    let e = refused(
        &WriteFanucLs {
            config: "X U T, 0, 0, 0".into(),
            ..Default::default()
        },
        &t,
    );
    assert!(e.contains("config"), "{e}");
    let e = refused(
        &WriteUrScript {
            base: vec![1.0; 5],
            ..Default::default()
        },
        &t,
    );
    assert!(e.contains("base: 5 values"), "{e}");
    let e = refused(
        &WriteKrl {
            path: "progs/other.src".into(),
            ..Default::default()
        },
        &t,
    );
    assert!(e.contains("named after the program `seam`"), "{e}");
    let krl = WriteKrl {
        path: "progs/SEAM.src".into(),
        ..Default::default()
    };
    assert!(export(&krl, &t, None).is_ok());
    let rapid = WriteRapid {
        arc_on: "! Schweißen".into(),
        ..Default::default()
    };
    let e = refused(&rapid, &t);
    assert!(
        e.contains("seam.mod line") && e.contains("not ASCII"),
        "{e}"
    );
    let cfg = ArmConfig {
        joints_deg: [0.0; 6],
        front: true,
        elbow_up: true,
    };
    let e = export(&WriteKrl::default(), &t, Some(&[cfg; 2]))
        .unwrap_err()
        .to_string();
    assert!(e.contains("2 configurations for 7 exported poses"), "{e}");
}

#[test]
fn stages_write_into_the_run_folder_and_export_file_reads_trajectory_json() {
    use seamflow_core::registry::Registry;
    use seamflow_core::stage::{Inputs, StageContext};
    use seamflow_core::value::Value;
    seamflow_robot::link();
    let dir = tempfile::tempdir().unwrap();
    let t = tee(8);
    let reg = Registry::builtin();
    let mut params = serde_json::Map::new();
    params.insert("max_moves".into(), 4.into());
    let st = reg.instantiate("WriteKrl", &params).unwrap();
    let mut ctx = StageContext::new("krl", Some(dir.path().to_path_buf()));
    st.run(
        &Inputs::new().with(
            "trajectory",
            Value::Trajectory(std::sync::Arc::new(t.clone())),
        ),
        &mut ctx,
    )
    .unwrap();
    ctx.commit_files().unwrap();
    let mut names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    // 8 poses, closed: the start and 8 weld moves, 4 per part
    assert_eq!(
        names,
        [
            "seam.dat",
            "seam.src",
            "seam_1.dat",
            "seam_1.src",
            "seam_2.dat",
            "seam_2.src"
        ]
    );
    for name in ["WriteUrScript", "WriteRapid", "WriteFanucLs"] {
        assert!(reg.instantiate(name, &Default::default()).is_ok(), "{name}");
    }
    let e = reg
        .instantiate(
            "WriteUrScript",
            &serde_json::from_str("{\"blendd\": 1}").unwrap(),
        )
        .unwrap_err()
        .to_string();
    assert!(e.contains("blend"), "{e}");

    // trajectory.json as WriteTrajectory writes it (closed, the first pose repeated)
    let mut poses: Vec<serde_json::Value> = t.poses.iter().map(|p| {
        let q = p.rotation.as_ref();
        serde_json::json!({"position": [p.translation.x, p.translation.y, p.translation.z], "quaternion_wxyz": [q.w, q.i, q.j, q.k]})
    }).collect();
    poses.push(poses[0].clone());
    let json = serde_json::json!({"format": "seamflow-trajectory", "version": 1, "closed": true, "repeats_first": true, "count": poses.len(), "poses": poses});
    let tj = dir.path().join("trajectory.json");
    std::fs::write(&tj, json.to_string()).unwrap();
    let out = dir.path().join("prog/weld.script");
    let mut params = serde_json::Map::new();
    params.insert("tool".into(), serde_json::json!(TOOL));
    let written = seamflow_robot::export::export_file(
        seamflow_robot::export::Format::Ur,
        &tj,
        &out,
        params,
        None,
    )
    .unwrap();
    assert_eq!(written, std::slice::from_ref(&out));
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(text.contains("def weld():"), "the name follows the file");
    let d = decode_ur(&text);
    compare(
        "export_file",
        &d.poses,
        &expected(
            &t,
            &Pose {
                p: Vector3::zeros(),
                r: Matrix3::identity(),
            },
            20.0,
            20.0,
        ),
    );
    // KRL needs the file named after the program
    let e = seamflow_robot::export::export_file(
        seamflow_robot::export::Format::Kuka,
        &tj,
        &dir.path().join("x.src"),
        serde_json::from_str("{\"name\": \"other\"}").unwrap(),
        None,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("other.src"), "{e}");
    let e = seamflow_robot::export::export_file(
        seamflow_robot::export::Format::Ur,
        &dir.path().join("none.json"),
        &out,
        Default::default(),
        None,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("none.json"), "{e}");
}

// ---------------------------------------------------------------- IK configurations

/// The configuration a controller must get for joints `q_deg` of an OPW arm, computed here
/// from the joints and the arm's geometry as the vendors define it: the wrist centre's side
/// of axis 1 (x in the frame turning with axis 1) and of the line through the upper arm
/// (axis 2 → axis 3), then the quadrant, sign and turn rules of each controller.
struct Expected {
    abb: [i64; 4],
    kuka: (i64, i64),
    fanuc: String,
}

fn expected_config(robot: &Robot, q_deg: &[f64; 6]) -> Expected {
    let Kinematics::Opw(o) = &robot.model.kinematics else {
        panic!("an OPW arm")
    };
    let q: [f64; 6] = std::array::from_fn(|j| q_deg[j].to_radians());
    let flange = robot.fk(&q);
    let wc = flange.translation.vector - o.c4 * (flange.rotation * Vector3::z());
    let th: [f64; 6] =
        std::array::from_fn(|j| q[j] * f64::from(o.signs[j]) - o.offsets_deg[j].to_radians());
    let a1 = Rotation3::from_axis_angle(&Vector3::z_axis(), th[0]);
    let x1 = a1 * Vector3::x();
    let y1 = a1 * Vector3::y();
    let front = wc.dot(&x1) > 0.0;
    let axis2 = a1 * Vector3::new(o.a1, o.b, o.c1);
    let axis3 = axis2
        + a1 * Rotation3::from_axis_angle(&Vector3::y_axis(), th[1]) * Vector3::new(0.0, 0.0, o.c2);
    let elbow_up = (axis3 - axis2).cross(&(wc - axis3)).dot(&y1) > 0.0;
    let quadrant = |d: f64| (d / 90.0).floor() as i64;
    let cfx = 4 * i64::from(!front) + 2 * i64::from(!elbow_up) + i64::from(q_deg[4] < 0.0);
    let s = i64::from(!front) + 2 * i64::from(elbow_up) + 4 * i64::from(q_deg[4] < 0.0);
    let t = (0..6).map(|j| i64::from(q_deg[j] < 0.0) << j).sum();
    // Fanuc turn numbers: 0 on (−180°, 180°]
    let turn = |d: f64| {
        let mut k = 0i64;
        let mut v = d;
        while v > 180.0 {
            v -= 360.0;
            k += 1;
        }
        while v <= -180.0 {
            v += 360.0;
            k -= 1;
        }
        k
    };
    Expected {
        abb: [
            quadrant(q_deg[0]),
            quadrant(q_deg[3]),
            quadrant(q_deg[5]),
            cfx,
        ],
        kuka: (s, t),
        fanuc: format!(
            "{} {} {}, {}, {}, {}",
            if q_deg[4] > 0.0 { 'F' } else { 'N' },
            if elbow_up { 'U' } else { 'D' },
            if front { 'T' } else { 'B' },
            turn(q_deg[0]),
            turn(q_deg[3]),
            turn(q_deg[5])
        ),
    }
}

/// The first base behind the tee (the scan's −x, 300–1600 mm, 400 mm below to 400 mm above)
/// from which the straight torch (TCP 200 mm along the flange Z) welds the whole loop without
/// a reorientation.
fn placement(robot: &Robot, t: &Trajectory) -> ReachOptions {
    for dx in (300..=1600).step_by(100) {
        for dz in [0, -200, 200, -400, 400] {
            let opts = ReachOptions {
                base: pose_xyz_rpy([-f64::from(dx), 0.0, f64::from(dz)], [0.0; 3]),
                tool: pose_xyz_rpy([0.0, 0.0, 200.0], [0.0; 3]),
                ..ReachOptions::default()
            };
            let r = seamflow_robot::kin::reach(robot, t, &opts, None).unwrap();
            if r.ok() && r.reorientations.is_empty() {
                return opts;
            }
        }
    }
    panic!("{}: no placement welds the loop in one go", robot.name());
}

/// The tee solved on each spherical-wrist arm placed behind it: the RAPID confdata, KRL S/T
/// and Fanuc CONFIG of every weld target agree with the joints the path chose (computed
/// independently above), and every program still decodes to the trajectory, started where
/// the path starts.
#[test]
fn ik_configurations_reach_every_program_and_match_the_joints() {
    let n = 90;
    let t = tee(n);
    for name in ["irb2600", "kr6_r700", "r2000ib"] {
        let robot = Robot::load(name).unwrap();
        // the first placement behind the tee (away from the shoulder singularity) whose
        // joint path goes all round in one segment
        let opts = placement(&robot, &t);
        let base = opts.base;
        let (jp, report) = solve(&robot, &t, &opts).unwrap();
        assert!(
            report.ok() && report.reorientations.is_empty(),
            "{name}: {}",
            report.summary()
        );
        // the joints per weld target, from the report (deg)
        let joints: Vec<[f64; 6]> = report.path.iter().map(|r| r.joints_deg.unwrap()).collect();
        assert_eq!(
            joints.len(),
            n + 1,
            "{name}: the loop and its closing visit"
        );
        // what the program must hold: FK of the chosen joints times the tool (robot frame),
        // backed off 20 mm for the approach and retract
        let tcp: Vec<Isometry3<f64>> = joints
            .iter()
            .map(|q| robot.fk(&std::array::from_fn(|j| q[j].to_radians())) * opts.tool)
            .collect();
        let back = |p: &Isometry3<f64>| as_pose(&(p * Translation3::new(0.0, 0.0, -20.0)));
        let mut want = vec![back(&tcp[0])];
        want.extend(tcp.iter().map(as_pose));
        want.push(back(&tcp[n]));
        // ... and that is the trajectory, started where the path starts, up to the turn
        // about the torch axis: same TCP, same torch axis
        let rotated = rotate(&t, report.start_index);
        for (k, p) in tcp.iter().enumerate() {
            let scan = base * p;
            let traj = rotated.poses[k % n];
            assert!((scan.translation.vector - traj.translation.vector).norm() < 1e-6);
            let (za, zb) = (scan.rotation * Vector3::z(), traj.rotation * Vector3::z());
            assert!((za - zb).norm() < 1e-9, "{name}: row {k} torch axis");
        }
        let inv = base.inverse();
        let exp: Vec<Expected> = joints.iter().map(|q| expected_config(&robot, q)).collect();
        let mut checked = 0;

        let rapid = WriteRapid {
            name: "tee".into(),
            ..Default::default()
        };
        let text = export_joints(&rapid, &t, &jp).unwrap().files[0]
            .text
            .clone();
        let (poses, conf) = decode_rapid(&text);
        compare(&format!("{name} RAPID"), &poses, &want);
        for (k, e) in exp.iter().enumerate() {
            assert_eq!(
                conf[k + 1],
                e.abb,
                "{name} RAPID weld target {k}: {:?}",
                joints[k]
            );
            checked += 1;
        }
        assert_eq!(
            conf[0], exp[0].abb,
            "the approach takes the first weld pose's"
        );
        assert!(text.contains("ConfL \\On;") && text.contains(&format!("robot model `{name}`")));

        let krl = WriteKrl {
            name: "tee".into(),
            ..Default::default()
        };
        let files = by_name(&export_joints(&krl, &t, &jp).unwrap().files);
        let (mut poses, mut st, mut vel) = (vec![], vec![], vec![]);
        decode_krl(&files, "tee", &mut poses, &mut st, &mut vel);
        compare(&format!("{name} KRL"), &poses, &want);
        for (k, e) in exp.iter().enumerate() {
            assert_eq!(
                st[k + 1],
                Some(e.kuka),
                "{name} KRL weld target {k}: {:?}",
                joints[k]
            );
        }

        let ls = WriteFanucLs {
            name: "tee".into(),
            ..Default::default()
        };
        let files = by_name(&export_joints(&ls, &t, &jp).unwrap().files);
        let (mut poses, mut cfgs) = (vec![], vec![]);
        decode_fanuc(&files, "TEE", &mut poses, &mut cfgs);
        compare(&format!("{name} Fanuc"), &poses, &want);
        for (k, e) in exp.iter().enumerate() {
            assert_eq!(
                cfgs[k + 1],
                e.fanuc,
                "{name} Fanuc weld target {k}: {:?}",
                joints[k]
            );
        }
        // the path crosses more than one code somewhere (else the test says little)
        let distinct: std::collections::HashSet<String> = exp
            .iter()
            .map(|e| format!("{:?}{:?}{}", e.abb, e.kuka, e.fanuc))
            .collect();
        eprintln!(
            "{name}: start {}, {} distinct configurations over {checked} poses",
            report.start_index,
            distinct.len()
        );
        assert!(distinct.len() > 1, "{name}: one configuration all round");

        // a writer's base that is not the solved one is refused, the solved one accepted
        let wrong = WriteRapid {
            base: BASE.to_vec(),
            ..rapid.clone()
        };
        let e = export_joints(&wrong, &t, &jp).unwrap_err().to_string();
        assert!(
            e.contains("not the frame the joints were solved for"),
            "{e}"
        );
        let right = WriteRapid {
            base: seamflow_robot::export::stage::frame_values(&inv),
            ..rapid.clone()
        };
        assert!(export_joints(&right, &t, &jp).is_ok());
    }

    // a UR: the approach movej asks for the solution nearest the chosen joints
    let robot = Robot::load("ur5e").unwrap();
    let opts = ReachOptions {
        base: pose_xyz_rpy([-500.0, 0.0, -200.0], [0.0; 3]),
        tool: pose_xyz_rpy([0.0, 0.0, 200.0], [0.0; 3]),
        ..ReachOptions::default()
    };
    let (jp, report) = solve(&robot, &t, &opts).unwrap();
    let ur = WriteUrScript {
        name: "tee".into(),
        ..Default::default()
    };
    let text = export_joints(&ur, &t, &jp).unwrap().files[0].text.clone();
    let q0 = report.path[0].joints_deg.unwrap();
    let qnear = text
        .split("qnear=[")
        .nth(1)
        .unwrap()
        .split(']')
        .next()
        .unwrap();
    for (a, b) in numbers(qnear).iter().zip(q0) {
        assert!((a - b.to_radians()).abs() < 1e-6, "{qnear} vs {q0:?}");
    }
    let d = decode_ur(&text);
    compare(
        "UR IK",
        &d.poses,
        &expected(
            &rotate(&t, report.start_index),
            &as_pose(&opts.base.inverse()),
            20.0,
            20.0,
        ),
    );

    // out of reach: no program, the stretch named
    let far = ReachOptions {
        base: pose_xyz_rpy([-3000.0, 0.0, 0.0], [0.0; 3]),
        ..opts
    };
    let (jp, _) = solve(&robot, &t, &far).unwrap();
    let e = export_joints(&ur, &t, &jp).unwrap_err().to_string();
    assert!(e.contains("cannot weld") && e.contains("poses 0–89"), "{e}");
}

/// Poses bridged on the fitted model are marked where the weld enters and leaves them in
/// every format, the header counts them, and `observed_only` refuses them by name.
#[test]
fn bridged_poses_are_marked_in_every_program_and_refused_on_request() {
    use seamflow_core::value::attributes::OBSERVED;
    let mut t = tee(24);
    t.attrs.set_scalars(
        OBSERVED,
        (0..24)
            .map(|i| if (5..=8).contains(&i) { 0.0 } else { 1.0 })
            .collect(),
    );
    let texts: Vec<(&str, String)> = vec![
        (
            "UR",
            export(&WriteUrScript::default(), &t, None).unwrap().files[0]
                .text
                .clone(),
        ),
        (
            "RAPID",
            export(&WriteRapid::default(), &t, None).unwrap().files[0]
                .text
                .clone(),
        ),
        (
            "KRL",
            export(&WriteKrl::default(), &t, None).unwrap().files[0]
                .text
                .clone(),
        ),
        (
            "Fanuc",
            export(&WriteFanucLs::default(), &t, None).unwrap().files[0]
                .text
                .clone(),
        ),
    ];
    for (what, text) in &texts {
        assert!(
            text.contains("4 of 25 weld poses"),
            "{what}: header\n{text}"
        );
        let lines: Vec<&str> = text.lines().collect();
        let bridged = lines
            .iter()
            .position(|l| l.contains("BRIDGED on the fitted"))
            .unwrap_or_else(|| panic!("{what}"));
        let again = lines
            .iter()
            .position(|l| l.contains("measured again"))
            .unwrap_or_else(|| panic!("{what}"));
        // between the two marks: exactly the four bridged weld moves
        let moves = lines[bridged..again]
            .iter()
            .filter(|l| {
                // a Fanuc line's number off
                let l = match l.trim().split_once(':') {
                    Some((num, rest)) if num.chars().all(|c| c.is_ascii_digit()) => rest.trim(),
                    _ => l.trim(),
                };
                ["movel(", "movep(", "MoveL ", "LIN ", "L P["]
                    .iter()
                    .any(|m| l.starts_with(m))
            })
            .count();
        assert_eq!(moves, 4, "{what}: {:?}", &lines[bridged..again]);
    }
    let only = WriteKrl {
        observed_only: true,
        ..Default::default()
    };
    let e = export(&only, &t, None).unwrap_err().to_string();
    assert!(
        e.contains("observed_only") && e.contains("poses 5-8"),
        "{e}"
    );
    t.attrs.remove(OBSERVED);
    let e = export(&only, &t, None).unwrap_err().to_string();
    assert!(e.contains("no observed flags"), "{e}");
    assert!(export(&WriteKrl::default(), &t, None).is_ok());
}

/// The stage path: `Reach` hands its chosen joints to a writer on `joints`; the program gets
/// the real configurations, and a writer `base` that contradicts Reach's is refused on that
/// port.
#[test]
fn the_reach_stage_feeds_a_writer_its_joints() {
    use seamflow_core::registry::Registry;
    use seamflow_core::stage::{Inputs, StageContext};
    use seamflow_core::value::Value;
    seamflow_robot::link();
    let t = tee(90);
    let robot = Robot::load("irb2600").unwrap();
    let opts = placement(&robot, &t);
    let b = opts.base.translation.vector;
    let reg = Registry::builtin();
    let dir = tempfile::tempdir().unwrap();
    let reach = reg
        .instantiate(
            "Reach",
            &serde_json::from_value(serde_json::json!({
                "robot": "irb2600", "base": [b.x, b.y, b.z], "tool": [0.0, 0.0, 200.0],
                "json_path": "", "csv_path": "",
            }))
            .unwrap(),
        )
        .unwrap();
    let traj = Value::Trajectory(std::sync::Arc::new(t.clone()));
    let mut ctx = StageContext::new("reach", Some(dir.path().to_path_buf()));
    let out = reach
        .run(&Inputs::new().with("trajectory", traj.clone()), &mut ctx)
        .unwrap();
    let joints = out.get("joints").expect("a joints output").clone();
    assert_eq!(joints.port_type().to_string(), "JointPath");
    let write = |params: serde_json::Value| {
        let st = reg
            .instantiate("WriteRapid", &serde_json::from_value(params).unwrap())
            .unwrap();
        let mut ctx = StageContext::new("rapid", Some(dir.path().to_path_buf()));
        st.run(
            &Inputs::new()
                .with("trajectory", traj.clone())
                .with("joints", joints.clone()),
            &mut ctx,
        )
        .map(|_| ctx.commit_files().unwrap())
    };
    write(serde_json::json!({"name": "tee"})).unwrap();
    let text = std::fs::read_to_string(dir.path().join("tee.mod")).unwrap();
    let (_, conf) = decode_rapid(&text);
    let (_, report) = solve(&robot, &t, &opts).unwrap();
    for (k, row) in report.path.iter().enumerate() {
        assert_eq!(
            conf[k + 1],
            expected_config(&robot, &row.joints_deg.unwrap()).abb
        );
    }
    assert!(text.contains("ConfL \\On;"));
    let e = write(serde_json::json!({"name": "tee", "base": BASE}))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("not the frame the joints were solved for"),
        "{e}"
    );
}

// ---------------------------------------------------------------- segments: one pass each

/// Three stretches of the tee's loop (poses 0–7, 12–19, 27–33 of 36) as one open trajectory
/// with `segment` 0, 1, 2: what `unobserved: "omit"` hands the writers.
fn three_segments() -> (Trajectory, Vec<Trajectory>) {
    use seamflow_core::value::attributes::SEGMENT;
    let all = tee(36);
    let ranges = [0..8, 12..20, 27..34];
    let parts: Vec<Trajectory> = ranges
        .iter()
        .map(|r| Trajectory::new(all.poses[r.clone()].to_vec(), false))
        .collect();
    let mut t = Trajectory::new(parts.iter().flat_map(|p| p.poses.clone()).collect(), false);
    let seg: Vec<f64> = ranges
        .iter()
        .enumerate()
        .flat_map(|(k, r)| std::iter::repeat_n(k as f64, r.len()))
        .collect();
    t.attrs.set_scalars(SEGMENT, seg);
    (t, parts)
}

/// The moves (`M`) and arc on / off lines of a program's main text, in order.
fn events(text: &str, is_move: impl Fn(&str) -> bool, on: &str, off: &str) -> String {
    text.lines()
        .map(str::trim)
        .filter_map(|l| {
            if l.contains(on) {
                Some('+')
            } else if l.contains(off) {
                Some('-')
            } else if is_move(l) {
                Some('M')
            } else {
                None
            }
        })
        .collect()
}

#[test]
fn segments_are_welded_as_separate_passes_by_every_writer() {
    let (t, parts) = three_segments();
    // each pass: approach, the segment's poses, retract, as a trajectory of its own gives
    let want: Vec<Pose> = parts
        .iter()
        .flat_map(|p| expected(p, &base_pose(), 20.0, 20.0))
        .collect();
    // joint move to the approach, down, arc on, 7 weld moves, arc off, retract; 3 times
    let pass = |welds: usize| format!("MM+{}-M", "M".repeat(welds));
    let pattern = [pass(7), pass(7), pass(6)].concat();
    let header_says = |text: &str| {
        assert!(
            text.contains("segments: 3 welded as separate passes")
                && text.contains("poses 0-7, 8-15, 16-22")
                && text.contains("NOT welded"),
            "{text}"
        );
    };

    let ur = WriteUrScript {
        base: BASE.to_vec(),
        arc_on: "set_digital_out(0, True)".into(),
        arc_off: "set_digital_out(0, False)".into(),
        ..Default::default()
    };
    let text = export(&ur, &t, None).unwrap().files[0].text.clone();
    header_says(&text);
    compare("UR passes", &decode_ur(&text).poses, &want);
    let is_ur_move = |l: &str| {
        ["movej(", "movel(", "movep("]
            .iter()
            .any(|m| l.starts_with(m))
    };
    assert_eq!(events(&text, is_ur_move, "True)", "False)"), pattern);
    // every pass begins with a joint move, and its travel down is linear at travel speed
    let starts: Vec<&str> = text
        .lines()
        .map(str::trim)
        .filter(|l| l.starts_with("movej("))
        .collect();
    assert_eq!(starts.len(), 3);

    let rapid = WriteRapid {
        base: BASE.to_vec(),
        arc_on: "SetDO doArc, 1;".into(),
        arc_off: "SetDO doArc, 0;".into(),
        ..Default::default()
    };
    let text = export(&rapid, &t, None).unwrap().files[0].text.clone();
    header_says(&text);
    compare("RAPID passes", &decode_rapid(&text).0, &want);
    let is_rapid_move = |l: &str| l.starts_with("Move");
    assert_eq!(
        events(&text, is_rapid_move, "doArc, 1", "doArc, 0"),
        pattern
    );

    for max_moves in [1000, 4] {
        let krl = WriteKrl {
            name: "seg_kuka".into(),
            base: BASE.to_vec(),
            arc_on: "$OUT[1] = TRUE".into(),
            arc_off: "$OUT[1] = FALSE".into(),
            max_moves,
            ..Default::default()
        };
        let files = by_name(&export(&krl, &t, None).unwrap().files);
        header_says(&files["seg_kuka.src"]);
        let (mut poses, mut st, mut vel) = (vec![], vec![], vec![]);
        decode_krl(&files, "seg_kuka", &mut poses, &mut st, &mut vel);
        compare("KRL passes", &poses, &want);
        // travel speed down to each pass, weld speed along it, travel speed away
        assert_eq!(
            vel,
            [0.1, 0.01, 0.1, 0.01, 0.1, 0.01, 0.1],
            "max_moves {max_moves}"
        );
        let main = &files["seg_kuka.src"];
        let is_krl_move = |l: &str| l.starts_with("PTP ") || l.starts_with("LIN ");
        if max_moves == 1000 {
            assert_eq!(events(main, is_krl_move, "TRUE", "FALSE"), pattern);
        } else {
            // 7, 7, 6 weld moves in parts of at most 4: 2 + 2 + 2 calls
            assert_eq!(files.len(), 2 * 7, "{:?}", files.keys());
            let calls = |l: &str| is_krl_move(l) || (l.ends_with("( )") && !l.starts_with("DEF"));
            assert_eq!(events(main, calls, "TRUE", "FALSE"), "MM+MM-M".repeat(3));
        }
    }

    for max_moves in [1000, 4] {
        let fanuc = WriteFanucLs {
            name: "seg_fanuc".into(),
            base: BASE.to_vec(),
            arc_on: "Arc Start[1]".into(),
            arc_off: "Arc End[1]".into(),
            max_moves,
            ..Default::default()
        };
        let files = by_name(&export(&fanuc, &t, None).unwrap().files);
        let (mut poses, mut cfgs) = (vec![], vec![]);
        decode_fanuc(&files, "SEG_FANUC", &mut poses, &mut cfgs);
        compare("Fanuc passes", &poses, &want);
        let main = &files["SEG_FANUC.ls"];
        let mn = main
            .split("/MN\n")
            .nth(1)
            .unwrap()
            .split("/POS")
            .next()
            .unwrap();
        let body = |l: &str| {
            l.split_once(':')
                .map(|x| x.1.trim().to_string())
                .unwrap_or_default()
        };
        let lines: Vec<String> = mn.lines().map(body).collect();
        let is_fanuc_move = |l: &str| l.starts_with("J P[") || l.starts_with("L P[");
        let ev = events(&lines.join("\n"), is_fanuc_move, "Arc Start", "Arc End");
        if max_moves == 1000 {
            assert_eq!(ev, pattern);
            // each pass's last weld move stops: FINE, 3 times
            let fine_welds = lines
                .iter()
                .filter(|l| l.ends_with("10mm/sec FINE ;"))
                .count();
            assert_eq!(fine_welds, 3, "{mn}");
        } else {
            let calls = |l: &str| is_fanuc_move(l) || l.starts_with("CALL ");
            assert_eq!(
                events(&lines.join("\n"), calls, "Arc Start", "Arc End"),
                "MM+MM-M".repeat(3)
            );
            assert_eq!(files.len(), 1 + 6);
        }
    }
}

#[test]
fn one_segment_writes_what_no_segment_writes_and_bad_segments_are_refused() {
    use seamflow_core::value::attributes::SEGMENT;
    let t = tee(24);
    let mut one = t.clone();
    one.attrs.set_scalars(SEGMENT, vec![0.0; 24]);
    let w = WriteRapid::default();
    assert_eq!(
        export(&w, &t, None).unwrap().files,
        export(&w, &one, None).unwrap().files
    );
    // a loop cannot be cut, and ids must be whole and never decrease
    let mut closed = one.clone();
    closed
        .attrs
        .set_scalars(SEGMENT, [vec![0.0; 12], vec![1.0; 12]].concat());
    assert!(refused(&w, &closed).contains("closed trajectory is one piece"));
    let mut open = closed.clone();
    open.closed = false;
    assert!(export(&w, &open, None).is_ok());
    let mut bad = open.clone();
    bad.attrs
        .set_scalars(SEGMENT, [vec![1.0; 12], vec![0.0; 12]].concat());
    assert!(refused(&w, &bad).contains("segment[12] = 0 after 1"));
    bad.attrs.set_scalars(SEGMENT, vec![0.5; 24]);
    assert!(refused(&w, &bad).contains("whole number"));
    bad.attrs.set_scalars(SEGMENT, vec![0.0; 3]);
    assert!(refused(&w, &bad).contains("3 segment values for 24 poses"));
}
