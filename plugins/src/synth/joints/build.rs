//! The joints as unions of convex solids, each with its analytic seams (see the module doc of
//! [`super`] for the geometry). All in the part frame, mm; the base plate's top is z = 0.

use std::f64::consts::TAU;

use nalgebra::{Point3, Unit, Vector2, Vector3};

use super::solid::{Solid, Tube};
use super::{Hit, JointKind, Scene, SurfaceMeta, TruthCurve, label};
use crate::synth::config::{SynthConfig, SynthError};
use crate::synth::geometry::Joint;
use seamflow_core::rng::Xoshiro256pp;

/// A union of labelled convex solids.
#[derive(Debug, Clone, Default)]
pub struct Solids {
    pub solids: Vec<(Solid, u8)>,
}

impl Scene for Solids {
    fn hit(&self, o: &Point3<f64>, dir: &Vector3<f64>) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        for (solid, l) in &self.solids {
            if let Some((s, n)) = solid.hit(o, dir)
                && best.is_none_or(|b| s < b.s)
            {
                best = Some(Hit { s, n, label: *l });
            }
        }
        best
    }
    fn contains(&self, p: &Point3<f64>) -> bool {
        self.solids.iter().any(|(s, _)| s.contains(p))
    }
}

/// A joint's seams and the top faces clamps may stand on (x from which a face holds, its z).
type Parts = (Vec<TruthCurve>, Vec<(f64, f64)>);

/// A joint ready to scan.
pub struct Built {
    pub scene: Box<dyn Scene>,
    /// The first is the primary seam (`truth.csv`).
    pub curves: Vec<TruthCurve>,
    pub surfaces: Vec<SurfaceMeta>,
}

fn plane(role: &str, point: [f64; 3], normal: [f64; 3]) -> SurfaceMeta {
    SurfaceMeta {
        role: role.into(),
        kind: "plane".into(),
        point,
        direction: normal,
        radius: 0.0,
    }
}

/// Build the joint `cfg.joint` (the saddle through [`Joint`]).
pub fn build(cfg: &SynthConfig) -> Result<Built, SynthError> {
    if cfg.joint == JointKind::Saddle {
        return saddle(cfg);
    }
    let (l, w, t) = (cfg.plate_length, cfg.plate_width, cfg.plate_thickness);
    let mut sc = Solids::default();
    sc.solids.push((
        Solid::aabb([-l / 2.0, -w / 2.0, -t], [l / 2.0, w / 2.0, 0.0]),
        label::PART_A,
    ));
    let mut surfaces = vec![plane("base_top", [0.0; 3], [0.0, 0.0, 1.0])];
    let probe = cfg.visibility_probe;
    let (curves, tops) = match cfg.joint {
        JointKind::PipeOnPlate => pipe_on_plate(cfg, &mut sc, &mut surfaces)?,
        JointKind::Tee => tee(cfg, &mut sc, &mut surfaces)?,
        JointKind::Corner => {
            let (wt, h) = (cfg.web_thickness, cfg.web_height);
            if wt >= l / 2.0 {
                return Err(SynthError::config(
                    "web_thickness",
                    "must be below half the plate length",
                ));
            }
            let x0 = l / 2.0 - wt;
            sc.solids.push((
                Solid::aabb([x0, -w / 2.0, 0.0], [l / 2.0, w / 2.0, h]),
                label::PART_B,
            ));
            surfaces.push(plane("web_face", [x0, 0.0, 0.0], [-1.0, 0.0, 0.0]));
            let seam = line(
                "seam",
                &[[x0, -w / 2.0], [x0, w / 2.0]],
                &[Vector3::new(-1.0, 0.0, 0.0)],
                cfg.truth_spacing,
                [probe, probe.min(h / 2.0)],
            );
            (vec![seam], vec![(x0, 0.0)])
        }
        JointKind::Lap => {
            // The upper plate from x = 0 to 3/4 l: past the base's end (l/2) by l/4.
            let x1 = 0.75 * l;
            sc.solids.push((
                Solid::aabb([0.0, -w / 2.0, 0.0], [x1, w / 2.0, t]),
                label::PART_B,
            ));
            surfaces.push(plane("upper_edge", [0.0; 3], [-1.0, 0.0, 0.0]));
            surfaces.push(plane("base_end", [l / 2.0, 0.0, 0.0], [1.0, 0.0, 0.0]));
            surfaces.push(plane("upper_bottom", [l / 2.0, 0.0, 0.0], [0.0, 0.0, -1.0]));
            let seam = line(
                "seam",
                &[[0.0, -w / 2.0], [0.0, w / 2.0]],
                &[Vector3::new(-1.0, 0.0, 0.0)],
                cfg.truth_spacing,
                [probe, probe.min(t / 2.0)],
            );
            // Under the overhang: surface 1 = the base's end face (+x), 2 = the upper plate's
            // underside (−z); the seam line is the base's top end edge.
            let mut under = line(
                "seam_under",
                &[[l / 2.0, -w / 2.0], [l / 2.0, w / 2.0]],
                &[Vector3::new(0.0, 0.0, -1.0)],
                cfg.truth_spacing,
                [probe.min(t / 2.0), probe],
            );
            under.n1 = vec![Vector3::x(); under.points.len()];
            (vec![seam, under], vec![(0.0, t)])
        }
        JointKind::Saddle => unreachable!("handled above"),
    };
    clamps(cfg, &mut sc, &tops)?;
    if cfg.table {
        let h = cfg.table_size / 2.0;
        if h < l / 2.0 || h < w / 2.0 {
            return Err(SynthError::config(
                "table_size",
                format!("{} mm is smaller than the base plate", cfg.table_size),
            ));
        }
        sc.solids
            .push((Solid::aabb([-h, -h, -t - 20.0], [h, h, -t]), label::TABLE));
        surfaces.push(plane("table_top", [0.0, 0.0, -t], [0.0, 0.0, 1.0]));
    }
    Ok(Built {
        scene: Box::new(sc),
        curves,
        surfaces,
    })
}

/// The saddle: its own scene and truth (the curve solver of [`Joint`]), with its tacks.
fn saddle(cfg: &SynthConfig) -> Result<Built, SynthError> {
    let mut joint = Joint::new(cfg)?;
    let truth = joint.truth(cfg.truth_spacing, 3600);
    if truth.len() < 3600 {
        return Err(SynthError::Scene(
            "the seam could not be solved all round".into(),
        ));
    }
    joint.tacks =
        crate::synth::place_tacks(&joint, cfg, &mut Xoshiro256pp::stream(cfg.seed, "tacks"));
    let p = cfg.visibility_probe;
    let curve = TruthCurve {
        name: "seam".into(),
        points: truth.iter().map(|s| s.p).collect(),
        n1: truth.iter().map(|s| s.n_main).collect(),
        n2: truth.iter().map(|s| s.n_branch).collect(),
        closed: true,
        probe: [p, p],
        visible: Vec::new(),
    };
    let surfaces = vec![
        SurfaceMeta {
            role: "main_pipe".into(),
            kind: "cylinder".into(),
            point: [0.0; 3],
            direction: [1.0, 0.0, 0.0],
            radius: cfg.main_radius,
        },
        SurfaceMeta {
            role: "branch_pipe".into(),
            kind: "cylinder".into(),
            point: joint.c.coords.into(),
            direction: joint.d.into(),
            radius: joint.r,
        },
    ];
    Ok(Built {
        scene: Box::new(joint),
        curves: vec![curve],
        surfaces,
    })
}

/// A tube standing on the plate, tilted by τ about y; seam: its cylinder ∩ the plane z = 0.
fn pipe_on_plate(
    cfg: &SynthConfig,
    sc: &mut Solids,
    surfaces: &mut Vec<SurfaceMeta>,
) -> Result<Parts, SynthError> {
    let (r, len) = (cfg.branch_radius, cfg.branch_length);
    let tau = cfg.tube_tilt_deg.to_radians();
    let d = Vector3::new(tau.sin(), 0.0, tau.cos());
    let u = Vector3::new(tau.cos(), 0.0, -tau.sin());
    let v = Vector3::y();
    let semi_major = r / tau.cos();
    let room = 0.5 * cfg.plate_length.min(cfg.plate_width) - 10.0;
    if semi_major > room {
        return Err(SynthError::config(
            "branch_radius",
            format!(
                "the tube's footprint (semi-axis {semi_major:.1} mm) does not fit on the plate \
                 with 10 mm to spare ({room:.1} mm)"
            ),
        ));
    }
    if len * tau.cos() <= r * tau.sin() + 1.0 {
        return Err(SynthError::config(
            "branch_length",
            "too short for the tilt: the tube's top would reach the plate",
        ));
    }
    sc.solids.push((
        Solid {
            planes: vec![(-Vector3::z(), 0.0), (d, len)],
            tube: Some(Tube {
                point: Point3::origin(),
                axis: Unit::new_normalize(d),
                radius: r,
            }),
        },
        label::PART_B,
    ));
    surfaces.push(SurfaceMeta {
        role: "tube".into(),
        kind: "cylinder".into(),
        point: [0.0; 3],
        direction: d.into(),
        radius: r,
    });
    let n = ((TAU * semi_major / cfg.truth_spacing).ceil() as usize).max(3600);
    let (mut points, mut n2) = (Vec::with_capacity(n), Vec::with_capacity(n));
    for i in 0..n {
        let phi = TAU * i as f64 / n as f64;
        let e = u * phi.cos() + v * phi.sin();
        let t = -r * e.z / d.z;
        points.push(Point3::from(e * r + d * t));
        n2.push(e);
    }
    let p = cfg.visibility_probe;
    let seam = TruthCurve {
        name: "seam".into(),
        n1: vec![Vector3::z(); n],
        n2,
        points,
        closed: true,
        probe: [p, p],
        visible: Vec::new(),
    };
    Ok((vec![seam], vec![(0.0, 0.0)]))
}

/// The tee: a web across the plate (two mitred segments with a bend), seams on both sides.
fn tee(
    cfg: &SynthConfig,
    sc: &mut Solids,
    surfaces: &mut Vec<SurfaceMeta>,
) -> Result<Parts, SynthError> {
    let (l, w) = (cfg.plate_length, cfg.plate_width);
    let (wt, h) = (cfg.web_thickness, cfg.web_height);
    let hw = wt / 2.0;
    if wt >= l / 4.0 {
        return Err(SynthError::config(
            "web_thickness",
            "must be below a quarter of the plate length",
        ));
    }
    let beta = cfg.bend_deg.to_radians();
    let e_a = Vector3::y();
    let e_b = Vector3::new(-beta.sin(), beta.cos(), 0.0);
    let nb = Vector3::new(beta.cos(), beta.sin(), 0.0);
    let z_slab = |s: Solid| s.with_plane(-Vector3::z(), 0.0).with_plane(Vector3::z(), h);
    let slab_a = z_slab(
        Solid::default()
            .with_plane(Vector3::x(), hw)
            .with_plane(-Vector3::x(), hw)
            .with_plane(-e_a, w / 2.0),
    );
    if beta == 0.0 {
        sc.solids
            .push((slab_a.with_plane(e_a, w / 2.0), label::PART_B));
    } else {
        let m = (e_a + e_b).normalize();
        sc.solids.push((slab_a.with_plane(m, 0.0), label::PART_B));
        let slab_b = z_slab(
            Solid::default()
                .with_plane(nb, hw)
                .with_plane(-nb, hw)
                .with_plane(e_b, w / 2.0)
                .with_plane(-m, 0.0),
        );
        sc.solids.push((slab_b, label::PART_B));
        // The segment's far end must stand on the plate.
        for side in [-1.0, 1.0] {
            let q = e_b * (w / 2.0) + nb * (side * hw);
            if q.x.abs() > l / 2.0 || q.y.abs() > w / 2.0 + 1e-9 {
                return Err(SynthError::config(
                    "bend_deg",
                    format!(
                        "the bent web runs off the plate at ({:.1}, {:.1}) mm",
                        q.x, q.y
                    ),
                ));
            }
        }
    }
    let probe = [cfg.visibility_probe, cfg.visibility_probe.min(h / 2.0)];
    let mut curves = Vec::new();
    for (name, side) in [("seam", -1.0), ("seam_far", 1.0)] {
        let na = Vector3::new(side, 0.0, 0.0);
        let start = [side * hw, -w / 2.0];
        let mut verts = vec![start];
        let mut normals = vec![na];
        if beta > 0.0 {
            let nbs = nb * side;
            let corner = [side * hw, side * hw * (beta / 2.0).tan()];
            let end = e_b * (w / 2.0) + nbs * hw;
            verts.push(corner);
            verts.push([end.x, end.y]);
            normals.push(nbs);
        } else {
            verts.push([side * hw, w / 2.0]);
        }
        surfaces.push(plane(
            if side < 0.0 {
                "web_face"
            } else {
                "web_face_far"
            },
            [side * hw, 0.0, 0.0],
            na.into(),
        ));
        curves.push(line(name, &verts, &normals, cfg.truth_spacing, probe));
    }
    Ok((curves, vec![(0.0, 0.0)]))
}

/// A polyline on z = 0 through `verts` (x, y), sampled every ≤ `step` mm, surface 1 = the base
/// top (+z), surface 2's normal `normals[k]` on segment k (a vertex takes the segment before).
fn line(
    name: &str,
    verts: &[[f64; 2]],
    normals: &[Vector3<f64>],
    step: f64,
    probe: [f64; 2],
) -> TruthCurve {
    let (mut points, mut n2) = (Vec::new(), Vec::new());
    for (k, seg) in verts.windows(2).enumerate() {
        let (a, b) = (Vector2::from(seg[0]), Vector2::from(seg[1]));
        let m = (((b - a).norm() / step).ceil() as usize).max(1);
        let first = if k == 0 { 0 } else { 1 };
        for i in first..=m {
            let q = a + (b - a) * (i as f64 / m as f64);
            points.push(Point3::new(q.x, q.y, 0.0));
            n2.push(normals[k]);
        }
    }
    TruthCurve {
        name: name.into(),
        n1: vec![Vector3::z(); points.len()],
        n2,
        points,
        closed: false,
        probe,
        visible: Vec::new(),
    }
}

/// Clamp jaws (40 × 40 × 25 mm) straddling the base plate's long edges near its ends, standing
/// on whatever top face is there (`tops`: (x from which it holds, its z), the last that applies
/// wins). They must not cut into the part.
fn clamps(cfg: &SynthConfig, sc: &mut Solids, tops: &[(f64, f64)]) -> Result<(), SynthError> {
    let (l, w) = (cfg.plate_length, cfg.plate_width);
    let spots = [(-1.0, 1.0), (1.0, -1.0), (-1.0, -1.0), (1.0, 1.0)];
    let mut jaws = Vec::new();
    for &(sx, sy) in spots.iter().take(cfg.clamps) {
        let cx = sx * (l / 2.0 - 60.0);
        let z0 = tops
            .iter()
            .filter(|(x0, _)| cx >= *x0)
            .map(|&(_, z)| z)
            .next_back()
            .unwrap_or(0.0);
        let (y_in, y_out) = (sy * (w / 2.0 - 25.0), sy * (w / 2.0 + 15.0));
        let lo = [cx - 20.0, y_in.min(y_out), z0];
        let hi = [cx + 20.0, y_in.max(y_out), z0 + 25.0];
        // Corners, edge midpoints and the centre, nudged 1 µm inside.
        for i in 0..27 {
            let f = [
                (i % 3) as f64 / 2.0,
                ((i / 3) % 3) as f64 / 2.0,
                (i / 9) as f64 / 2.0,
            ];
            let p = Point3::new(
                lo[0] + 1e-3 + (hi[0] - lo[0] - 2e-3) * f[0],
                lo[1] + 1e-3 + (hi[1] - lo[1] - 2e-3) * f[1],
                lo[2] + 1e-3 + (hi[2] - lo[2] - 2e-3) * f[2],
            );
            if sc.contains(&p) {
                return Err(SynthError::config(
                    "clamps",
                    format!(
                        "a clamp at x = {cx:.0} mm would cut into the part; use fewer clamps or \
                         a longer plate"
                    ),
                ));
            }
        }
        jaws.push(Solid::aabb(lo, hi));
    }
    sc.solids
        .extend(jaws.into_iter().map(|j| (j, label::CLAMP)));
    Ok(())
}
