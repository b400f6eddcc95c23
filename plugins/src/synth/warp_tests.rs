//! The out-of-shape saddle synth ([`super::warp`]) against independent geometry: truth on the
//! re-derived surfaces, the numeric solver equal to the closed forms where both apply, the dent
//! as deep as asked, and the config checks.

use nalgebra::{Point3, Vector3};

use super::*;

fn base() -> SynthConfig {
    SynthConfig {
        pose: PoseMode::Identity,
        target_points: 2000,
        ..SynthConfig::default()
    }
}

/// The torus (bend radius `rb`, tube radius `r`) re-derived: the distance from the axis arc.
fn torus_distance(p: &Point3<f64>, rb: f64, r: f64) -> f64 {
    let rho = p.x.hypot(rb - p.y);
    (rho - rb).hypot(p.z) - r
}

#[test]
fn a_bent_main_truth_lies_on_the_torus_and_the_branch() {
    let rb = 400.0;
    for (alpha, offset) in [(90.0, 0.0), (60.0, 10.0)] {
        let cfg = SynthConfig {
            main_bend_radius: rb,
            axis_angle_deg: alpha,
            axis_offset: offset,
            branch_length: 200.0,
            ..base()
        };
        let case = generate(&cfg).unwrap();
        let (c, d) = (case.pipes.branch.point, case.pipes.branch.axis.into_inner());
        let n1 = case.truth.n1().unwrap();
        for (i, p) in case.truth.points.iter().enumerate() {
            let dm = torus_distance(p, rb, 57.15);
            let w = p - c;
            let db = (w - d * w.dot(&d)).norm() - 30.15;
            assert!(
                dm.abs() < 1e-9 && db.abs() < 1e-9,
                "{alpha}: {i} {dm:e} {db:e}"
            );
            // The torus normal: from the nearest axis point to p.
            let rho = p.x.hypot(rb - p.y);
            let axis = Point3::new(p.x * rb / rho, rb - (rb - p.y) * rb / rho, 0.0);
            assert!((n1[i] - (p - axis).normalize()).norm() < 1e-6);
        }
        // The bend moves the seam: its flank points (φ = ±90°, x ≈ 0) stay, the crotch at
        // ±x rises towards the bend's inside.
        assert!(case.truth.points.len() >= 3600);
    }
}

#[test]
fn the_numeric_solver_equals_the_closed_form_where_both_apply() {
    // A branch ovality of 1e-12 switches to the numeric path with (to 1e-11 mm) the same shape.
    for (alpha, offset, ovality) in [(90.0, 0.0, 0.0), (50.0, 8.0, 0.02)] {
        let cfg = SynthConfig {
            axis_angle_deg: alpha,
            axis_offset: offset,
            ovality,
            ovality_angle_deg: 30.0,
            branch_length: 220.0,
            ..base()
        };
        let exact = Joint::new(&cfg).unwrap();
        let numeric = Joint::new(&SynthConfig {
            branch_ovality: 1e-12,
            ..cfg.clone()
        })
        .unwrap();
        assert!(exact.warp.is_none() && numeric.warp.is_some());
        for i in 0..360 {
            let phi = (i as f64).to_radians();
            let (a, b) = (exact.seam(phi).unwrap(), numeric.seam(phi).unwrap());
            assert!(
                (a.p - b.p).norm() < 1e-8,
                "{alpha} {phi}: {}",
                (a.p - b.p).norm()
            );
            assert!((a.n_main - b.n_main).norm() < 1e-6);
            assert!((a.n_branch - b.n_branch).norm() < 1e-6);
        }
        // The ray caster too: rays from a camera ring at the joint.
        let mut hits = 0;
        for i in 0..400 {
            let az = i as f64 * 0.3;
            let cam = Point3::new(300.0 * az.cos(), 300.0 * az.sin(), 250.0);
            let target = Point3::new(
                40.0 * (i as f64 * 0.7).sin(),
                40.0 * (i as f64 * 1.3).cos(),
                30.0,
            );
            let dir = (target - cam).normalize();
            match (exact.raycast(&cam, &dir), numeric.raycast(&cam, &dir)) {
                (Some((s1, l1, n1)), Some((s2, l2, n2))) => {
                    assert_eq!(l1, l2);
                    assert!(
                        (s1 - s2).abs() < 1e-8 && (n1 - n2).norm() < 1e-6,
                        "{s1} {s2}"
                    );
                    hits += 1;
                }
                (None, None) => {}
                (a, b) => panic!("ray {i}: closed form {a:?}, numeric {b:?}"),
            }
        }
        assert!(hits > 300, "{hits}");
    }
}

#[test]
fn a_dent_lowers_the_seam_by_its_depth_and_an_oval_branch_is_an_ellipse() {
    let cfg = base();
    let plain = Joint::new(&cfg).unwrap();
    let dented = Joint::new(&SynthConfig {
        dent_depth: 1.5,
        dent_width: 24.0,
        dent_phi_deg: 0.0,
        ..cfg.clone()
    })
    .unwrap();
    // At φ = 0 of a tee the generator is vertical and the main normal is +z: the seam point
    // drops by the depth exactly; a quarter turn away (beyond the dent) nothing changes.
    let (a, b) = (plain.seam(0.0).unwrap(), dented.seam(0.0).unwrap());
    assert!(
        (a.p - b.p - Vector3::z() * 1.5).norm() < 1e-9,
        "{:?}",
        a.p - b.p
    );
    let q = std::f64::consts::FRAC_PI_2;
    assert!((plain.seam(q).unwrap().p - dented.seam(q).unwrap().p).norm() < 1e-9);

    let oval = Joint::new(&SynthConfig {
        branch_ovality: 0.1,
        branch_ovality_angle_deg: 90.0,
        ..cfg
    })
    .unwrap();
    // Major axis along v = +y: semi-axes 30.15 × 1.05 along y, × 0.95 along u = x.
    let (r, tol) = (30.15, 1e-9);
    let s = oval.seam(std::f64::consts::FRAC_PI_2).unwrap();
    assert!((s.p.y - r * 1.05).abs() < tol && s.p.x.abs() < tol);
    let s = oval.seam(0.0).unwrap();
    assert!((s.p.x - r * 0.95).abs() < tol && s.p.y.abs() < tol);
    for s in oval.truth(0.5, 3600) {
        let e = (s.p.x / (r * 0.95)).powi(2) + (s.p.y / (r * 1.05)).powi(2) - 1.0;
        assert!(e.abs() < 1e-9 && oval.main_f(&s.p).abs() < 1e-9);
        let n = Vector3::new(s.p.x / (r * 0.95).powi(2), s.p.y / (r * 1.05).powi(2), 0.0);
        assert!((s.n_branch - n.normalize()).norm() < 1e-6);
    }
}

#[test]
fn warped_cases_scan_both_surfaces_and_the_dent() {
    let cfg = SynthConfig {
        main_bend_radius: 400.0,
        dent_depth: 1.5,
        dent_width: 24.0,
        branch_ovality: 0.05,
        labels: true,
        noise_sigma: 0.0,
        outlier_fraction: 0.0,
        misreg_rot_deg: 0.0,
        misreg_trans: 0.0,
        ..base()
    };
    let case = generate(&cfg).unwrap();
    let joint = Joint::new(&cfg).unwrap();
    // The warps barely change the surfaces' areas: each surface gets about the points it gets
    // on the unwarped joint (a tracer that missed crossings would lose whole patches).
    let straight = generate(&SynthConfig {
        main_bend_radius: 0.0,
        dent_depth: 0.0,
        branch_ovality: 0.0,
        ..cfg.clone()
    })
    .unwrap();
    let (c, c0) = (&case.meta.counts, &straight.meta.counts);
    for (name, n, n0) in [("main", c.main, c0.main), ("branch", c.branch, c0.branch)] {
        let ratio = n as f64 / n0 as f64;
        assert!((0.8..1.25).contains(&ratio), "{name}: {n} vs {n0} unwarped");
    }
    // Every surface point lies on the surface its label names.
    let w = joint.warp.as_ref().unwrap();
    let labels = case.scan.scalar("label").unwrap();
    for (p, l) in case.scan.points().iter().zip(labels) {
        let p = p.cast::<f64>();
        let f = match *l as u8 {
            0 => w.main_f(&p),
            1 => w.branch_f(&p, &joint.c, &joint.d),
            _ => continue,
        };
        assert!(f.abs() < 1e-3, "label {l}: {f}");
    }
}

#[test]
fn out_of_shape_fields_are_checked() {
    let field = |cfg: SynthConfig| match generate(&cfg) {
        Err(SynthError::Config { field, .. }) => field,
        other => panic!("expected a config error, got {other:?}"),
    };
    assert_eq!(
        field(SynthConfig {
            main_bend_radius: 200.0,
            ..base()
        }),
        "main_bend_radius"
    );
    assert_eq!(
        field(SynthConfig {
            main_bend_radius: f64::NAN,
            ..base()
        }),
        "main_bend_radius"
    );
    assert_eq!(
        field(SynthConfig {
            main_bend_radius: 300.0,
            main_length: 1000.0,
            ..base()
        }),
        "main_length"
    );
    assert_eq!(
        field(SynthConfig {
            dent_depth: 3.0,
            dent_width: 16.0,
            ..base()
        }),
        "dent_depth"
    );
    assert_eq!(
        field(SynthConfig {
            dent_depth: -1.0,
            ..base()
        }),
        "dent_depth"
    );
    assert_eq!(
        field(SynthConfig {
            dent_depth: 1.0,
            dent_width: 2.0,
            ..base()
        }),
        "dent_width"
    );
    assert_eq!(
        field(SynthConfig {
            branch_ovality: 0.3,
            ..base()
        }),
        "branch_ovality"
    );
}

#[test]
fn a_bevelled_branch_has_its_root_on_the_main_and_its_face_in_view() {
    let cfg = SynthConfig {
        bevel_angle_deg: 40.0,
        bevel_width: 2.0,
        ..base()
    };
    let joint = Joint::new(&cfg).unwrap();
    let (r, th) = (30.15, 40f64.to_radians());
    let (inset, rise) = (2.0 * th.sin(), 2.0 * th.cos());
    let (c, d) = (joint.c, joint.d);
    let radial = |p: &Point3<f64>| {
        let w = p - c;
        (w - d * w.dot(&d)).norm()
    };
    for i in 0..24 {
        let phi = (15.0 * i as f64).to_radians();
        let root = joint.seam(phi).unwrap();
        assert!(joint.main_f(&root.p).abs() < 1e-9);
        assert!((radial(&root.p) - (r - inset)).abs() < 1e-9);
        let (top, under) = joint.groove_edges(&root).unwrap();
        assert!((radial(&top) - r).abs() < 1e-9);
        assert!(((top - root.p).dot(&d) - rise).abs() < 1e-9);
        assert!(joint.main_f(&under).abs() < 1e-9);
        assert!((top - under).cross(&root.n_main).norm() < 1e-9);
        // the face: a ray straight at its middle hits it, labelled branch
        let mid = Point3::from((root.p.coords + top.coords) / 2.0);
        let n = joint.branch_normal(&mid);
        // the face's normal is normal to its ruling (root → top) and to the face along φ
        let mid_at = |phi: f64| {
            let root = joint.seam(phi).unwrap();
            let (top, _) = joint.groove_edges(&root).unwrap();
            (root.p.coords + top.coords) / 2.0
        };
        let along = (mid_at(phi + 1e-5) - mid_at(phi - 1e-5)).normalize();
        assert!(
            n.dot(&(top - root.p).normalize()).abs() < 1e-6,
            "{phi}: {n:?}"
        );
        assert!(n.dot(&along).abs() < 1e-4, "{phi}: {}", n.dot(&along));
        assert!(n.dot(&radial_dir(&joint, phi)) > 0.5 && n.dot(&d) < -0.5 * th.sin());
        // from outside the branch and a little above the face (a camera low over the main
        // pipe: the face looks outwards and down, at the bevel angle below the horizontal)
        let view = (radial_dir(&joint, phi) + d * 0.3).normalize();
        assert!(view.dot(&n) > 0.5);
        let hit = joint.raycast(&(mid + view * 100.0), &-view);
        match hit {
            Some((s, Label::Branch, _)) => assert!((s - 100.0).abs() < 1e-6, "{phi}: {s}"),
            other => panic!("φ = {:.0}°: {other:?}", phi.to_degrees()),
        }
    }
}

fn radial_dir(joint: &Joint, phi: f64) -> Vector3<f64> {
    joint.u * phi.cos() + joint.v * phi.sin()
}
