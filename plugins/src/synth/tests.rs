//! Tests of the generator against closed forms and independent geometry (the tests re-derive
//! surfaces, occlusion and noise from the config; they do not call the ray caster).

use nalgebra::{Point3, Vector3};
use seamflow_core::value::Polyline;

use super::*;

fn base() -> SynthConfig {
    SynthConfig {
        pose: PoseMode::Identity,
        target_points: 60_000,
        ..SynthConfig::default()
    }
}

fn clean(mut c: SynthConfig) -> SynthConfig {
    c.noise_sigma = 0.0;
    c.misreg_rot_deg = 0.0;
    c.misreg_trans = 0.0;
    c.outlier_fraction = 0.0;
    c.labels = true;
    c
}

fn seg_dist(p: &Point3<f64>, a: &Point3<f64>, b: &Point3<f64>) -> f64 {
    let ab = b - a;
    let t = ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
    (p - (a + ab * t)).norm()
}

fn dist_to_closed(p: &Point3<f64>, line: &Polyline) -> f64 {
    let n = line.points.len();
    (0..n)
        .map(|i| seg_dist(p, &line.points[i], &line.points[(i + 1) % n]))
        .fold(f64::INFINITY, f64::min)
}

fn p64(p: &Point3<f32>) -> Point3<f64> {
    p.cast::<f64>()
}

fn pt(a: [f64; 3]) -> Point3<f64> {
    Point3::from(a)
}

fn err_field(cfg: &SynthConfig) -> &'static str {
    match generate(cfg) {
        Err(SynthError::Config { field, .. }) => field,
        Err(e) => panic!("expected a config error, got {e}"),
        Ok(_) => panic!("expected a config error, got a case"),
    }
}

#[test]
fn truth_lies_on_both_surfaces() {
    let cases = [
        base(),
        SynthConfig {
            axis_angle_deg: 45.0,
            branch_length: 200.0,
            ..base()
        },
        SynthConfig {
            axis_angle_deg: 60.0,
            axis_offset: -20.0,
            branch_radius: 30.0,
            ..base()
        },
        SynthConfig {
            branch_radius: 57.15,
            ..base()
        },
        SynthConfig {
            axis_offset: 17.0,
            branch_radius: 40.15,
            ..base()
        },
        SynthConfig {
            gap: 1.0,
            tacks: 3,
            pose: PoseMode::Random,
            ..base()
        },
        SynthConfig {
            axis_angle_deg: 50.0,
            axis_offset: 8.0,
            pose: PoseMode::Random,
            seed: 9,
            ..base()
        },
    ];
    for cfg in cases {
        let case = generate(&SynthConfig {
            target_points: 2000,
            ..cfg.clone()
        })
        .unwrap();
        let (main, branch) = (&case.pipes.main, &case.pipes.branch);
        let t = &case.truth;
        assert!(t.closed && t.points.len() >= 3600);
        let (n1, n2) = (t.n1().unwrap(), t.n2().unwrap());
        for (i, p) in t.points.iter().enumerate() {
            let (dm, db) = (main.signed_distance(p), branch.signed_distance(p));
            assert!(
                dm.abs() < 1e-9 && db.abs() < 1e-9,
                "{cfg:?}: point {i} off by {dm:e} / {db:e}"
            );
            assert!((n1[i] - main.normal_at(p)).norm() < 1e-9);
            assert!((n2[i] - branch.normal_at(p)).norm() < 1e-9);
            // The branch's side of the main pipe: the seam is where the branch leaves it.
            assert!((p - branch.point).dot(&branch.axis) > 0.0);
        }
    }
}

#[test]
fn oval_truth_lies_on_the_ellipse_and_the_branch() {
    let cfg = SynthConfig {
        ovality: 0.02,
        ovality_angle_deg: 30.0,
        branch_radius: 40.0,
        axis_angle_deg: 70.0,
        axis_offset: 5.0,
        target_points: 2000,
        ..base()
    };
    let case = generate(&cfg).unwrap();
    // The ellipse re-derived from the config: semi-axes R(1 ± o/2), major axis 30° from z to y.
    let (a, b) = (57.15 * 1.01, 57.15 * 0.99);
    let psi = 30f64.to_radians();
    let (m, k) = (
        Vector3::new(0.0, psi.sin(), psi.cos()),
        Vector3::new(0.0, psi.cos(), -psi.sin()),
    );
    let f = |p: &Point3<f64>| (p.coords.dot(&m) / a).powi(2) + (p.coords.dot(&k) / b).powi(2) - 1.0;
    let grad = |p: &Point3<f64>| {
        m * (2.0 * p.coords.dot(&m) / (a * a)) + k * (2.0 * p.coords.dot(&k) / (b * b))
    };
    let n1 = case.truth.n1().unwrap();
    for (i, p) in case.truth.points.iter().enumerate() {
        let g = grad(p);
        assert!(
            f(p).abs() / g.norm() < 1e-9,
            "off the ellipse by {:e}",
            f(p) / g.norm()
        );
        assert!(case.pipes.branch.signed_distance(p).abs() < 1e-9);
        assert!((n1[i] - g.normalize()).norm() < 1e-9);
    }
    assert_eq!(case.meta.main.semi_axes, [a, b]);
    // Scan points on the main pipe lie on the ellipse too (noise-free run).
    let c2 = generate(&clean(SynthConfig {
        target_points: 20_000,
        ..cfg
    }))
    .unwrap();
    let labels = c2.scan.scalar("label").unwrap();
    let mut n = 0;
    for (p, l) in c2.scan.points().iter().zip(labels) {
        if *l == 0.0 {
            let p = p64(p);
            assert!(f(&p).abs() / grad(&p).norm() < 2e-4);
            n += 1;
        }
    }
    assert!(n > 1000);
}

#[test]
fn tee_truth_matches_the_closed_form() {
    // Main axis x, branch axis z, axes meeting: x = r cos φ, y = r sin φ on the branch, and on
    // the main pipe y² + z² = R², so z = sqrt(R² − r² sin² φ) (the upper root).
    for r in [17.0, 30.15, 50.0, 57.15] {
        let cfg = SynthConfig {
            branch_radius: r,
            target_points: 2000,
            ..base()
        };
        let case = generate(&cfg).unwrap();
        let big_r: f64 = 57.15;
        let mut phis = Vec::new();
        for p in &case.truth.points {
            let phi = p.y.atan2(p.x);
            assert!(((p.x * p.x + p.y * p.y).sqrt() - r).abs() < 1e-9);
            let z = (big_r * big_r - r * r * phi.sin().powi(2)).max(0.0).sqrt();
            // At r = R the flanks are tangent (double root): √ amplifies rounding there.
            let tol = if r == big_r { 1e-6 } else { 1e-9 };
            assert!((p.z - z).abs() < tol, "r {r} φ {phi}: z {} vs {z}", p.z);
            phis.push(phi.rem_euclid(std::f64::consts::TAU));
        }
        if r == big_r {
            // The tangent flanks are corners, kept as exact vertices.
            let lowest = case
                .truth
                .points
                .iter()
                .map(|p| p.z)
                .fold(f64::INFINITY, f64::min);
            assert!(
                lowest.abs() < 1e-9,
                "corner vertex missing: lowest z {lowest}"
            );
        }
        phis.sort_by(f64::total_cmp);
        let gap = phis.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max);
        assert!(
            gap < 2.0 * std::f64::consts::TAU / 3600.0,
            "the loop has a hole of {gap} rad"
        );
        // The curve's length against the closed form, integrated finely.
        let n = 200_000;
        let q = |i: usize| {
            let phi = std::f64::consts::TAU * i as f64 / n as f64;
            Point3::new(
                r * phi.cos(),
                r * phi.sin(),
                (big_r * big_r - r * r * phi.sin().powi(2)).max(0.0).sqrt(),
            )
        };
        let len: f64 = (0..n).map(|i| (q(i + 1) - q(i)).norm()).sum();
        // At r = R the flanks are corners (the surfaces are tangent), which a 0.1 mm chord cuts.
        let tol = if r == big_r { 2e-5 } else { 1e-5 };
        assert!(
            (case.meta.truth.length - len).abs() / len < tol,
            "r {r}: {} vs {len}",
            case.meta.truth.length
        );
        assert!(
            case.meta.truth.max_spacing <= 0.1 * 1.05,
            "spacing {}",
            case.meta.truth.max_spacing
        );
    }
}

#[test]
fn lateral_and_eccentric_truth_match_the_closed_form() {
    // Branch generator c + r(cos φ u + sin φ v) + t d with d = (cos α, 0, sin α), v = y,
    // u = (sin α, 0, −cos α), c = (0, e, 0): y = e + r sin φ, z = √(R² − y²),
    // t = (z + r cos φ cos α)/sin α, x = r cos φ sin α + t cos α.
    let (big_r, r, e, alpha_deg): (f64, f64, f64, f64) = (57.15, 28.0, 12.0, 55.0);
    let cfg = SynthConfig {
        branch_radius: r,
        axis_offset: e,
        axis_angle_deg: alpha_deg,
        target_points: 2000,
        ..base()
    };
    let case = generate(&cfg).unwrap();
    let al = alpha_deg.to_radians();
    let mut worst: f64 = 0.0;
    for p in &case.truth.points {
        // Recover φ from the point's branch-frame coordinates.
        let u = Vector3::new(al.sin(), 0.0, -al.cos());
        let w = p.coords - Vector3::new(0.0, e, 0.0);
        let phi = (w.y).atan2(w.dot(&u));
        let y = e + r * phi.sin();
        let z = (big_r * big_r - y * y).sqrt();
        let t = (z + r * phi.cos() * al.cos()) / al.sin();
        let x = r * phi.cos() * al.sin() + t * al.cos();
        worst = worst.max((p - Point3::new(x, y, z)).norm());
    }
    assert!(worst < 1e-9, "worst {worst:e}");
}

#[test]
fn truth_is_symmetric() {
    let tee = generate(&SynthConfig {
        target_points: 2000,
        ..base()
    })
    .unwrap();
    let lat = generate(&SynthConfig {
        axis_angle_deg: 50.0,
        target_points: 2000,
        ..base()
    })
    .unwrap();
    for (i, p) in tee.truth.points.iter().enumerate().step_by(37) {
        for m in [Point3::new(-p.x, p.y, p.z), Point3::new(p.x, -p.y, p.z)] {
            assert!(dist_to_closed(&m, &tee.truth) < 1e-5, "tee point {i}");
        }
    }
    for (i, p) in lat.truth.points.iter().enumerate().step_by(37) {
        assert!(
            dist_to_closed(&Point3::new(p.x, -p.y, p.z), &lat.truth) < 1e-5,
            "lateral point {i}"
        );
    }
}

/// Independent occlusion test for a circular main pipe in the part frame (identity pose, no
/// gap, no tacks, no table): is `q` inside the part?
fn inside_part(q: &Point3<f64>, cfg: &SynthConfig, meta: &SynthMeta) -> bool {
    let big_r = cfg.main_radius;
    let [x_lo, x_hi] = meta.main.axis_range;
    let in_main = q.x >= x_lo && q.x <= x_hi && q.y * q.y + q.z * q.z < big_r * big_r;
    let c = pt(meta.branch.axis_point);
    let d = Vector3::from(meta.branch.axis_dir);
    let w = q - c;
    let t = w.dot(&d);
    let radial = (w - d * t).norm();
    // Generators project to vertical lines in y–z: outside the main pipe with z > 0 is above it.
    let in_branch = radial < cfg.branch_radius && q.z > 0.0 && !in_main && t <= meta.branch.length;
    in_main || in_branch
}

fn occluded(
    cam: &Point3<f64>,
    p: &Point3<f64>,
    cfg: &SynthConfig,
    meta: &SynthMeta,
    stop_short: f64,
) -> bool {
    let dir = p - cam;
    let len = dir.norm();
    let dir = dir / len;
    let step = 0.25;
    let mut s = 0.0;
    while s < len - stop_short {
        if inside_part(&(cam + dir * s), cfg, meta) {
            return true;
        }
        s += step;
    }
    false
}

#[test]
fn one_view_sees_only_what_faces_it_and_is_not_hidden() {
    for cfg in [
        clean(SynthConfig {
            views: 1,
            table: false,
            target_points: 40_000,
            seed: 3,
            ..base()
        }),
        clean(SynthConfig {
            views: 1,
            table: false,
            target_points: 40_000,
            axis_angle_deg: 50.0,
            axis_offset: 15.0,
            branch_radius: 35.0,
            view_elevation_deg: 35.0,
            seed: 4,
            ..base()
        }),
    ] {
        let case = generate(&cfg).unwrap();
        let cam = pt(case.meta.views[0].camera);
        let labels = case.scan.scalar("label").unwrap();
        let (main, branch) = (&case.pipes.main, &case.pipes.branch);
        let mut checked = 0;
        for (i, (p, l)) in case.scan.points().iter().zip(labels).enumerate() {
            let p = p64(p);
            let n = match *l as u8 {
                0 => main.normal_at(&p),
                1 => branch.normal_at(&p),
                other => panic!("unexpected label {other}"),
            };
            assert!(
                n.dot(&(cam - p)) > 0.0,
                "point {i} faces away from the only camera"
            );
            if i % 8 == 0 {
                assert!(
                    !occluded(&cam, &p, &cfg, &case.meta, 0.05),
                    "point {i} is hidden from the camera"
                );
                checked += 1;
            }
        }
        assert!(checked > 3000);

        // Completeness: surface points that face the camera, are in its field of view and are
        // not hidden have a scan point within about one pixel footprint.
        let tree = case.scan.kdtree();
        let mut rng = Xoshiro256pp::new(99);
        let target = pt(case.meta.views[0].target);
        let axis = (target - cam).normalize();
        let half_fov = 0.5 * cfg.fov_deg.to_radians();
        let (big_r, r) = (cfg.main_radius, cfg.branch_radius);
        let [x_lo, x_hi] = case.meta.main.axis_range;
        let al = cfg.axis_angle_deg.to_radians();
        let (c, d) = (
            pt(case.meta.branch.axis_point),
            Vector3::from(case.meta.branch.axis_dir),
        );
        let u = Vector3::new(al.sin(), 0.0, -al.cos());
        let (mut tested, mut missed) = (0, 0);
        while tested < 1500 {
            let (p, n) = if rng.uniform() < 0.5 {
                let th = rng.range(0.0, std::f64::consts::TAU);
                let p = Point3::new(rng.range(x_lo, x_hi), big_r * th.cos(), big_r * th.sin());
                let w = p - c;
                if (w - d * w.dot(&d)).norm() < r + 0.5 && p.z > 0.0 {
                    continue; // under (or at the edge of) the branch
                }
                (p, Vector3::new(0.0, th.cos(), th.sin()))
            } else {
                let phi = rng.range(0.0, std::f64::consts::TAU);
                let y = cfg.axis_offset + r * phi.sin();
                let t0 = ((big_r * big_r - y * y).sqrt() + r * phi.cos() * al.cos()) / al.sin();
                let radial = u * phi.cos() + Vector3::y() * phi.sin();
                let t = rng.range(t0 + 0.5, case.meta.branch.length - 0.5);
                (c + radial * r + d * t, radial)
            };
            let ray = p - cam;
            let dist = ray.norm();
            let cos_i = -n.dot(&ray) / dist;
            if cos_i < 0.3
                || ray.angle(&axis) > 0.9 * half_fov
                || occluded(&cam, &p, &cfg, &case.meta, 1.0)
            {
                continue;
            }
            tested += 1;
            let footprint = case.meta.point_spacing * dist / cfg.view_distance / cos_i;
            let (_, near) = tree.nearest(&p.cast::<f32>()).unwrap();
            if f64::from(near) > 0.75 * footprint + 0.01 {
                missed += 1;
            }
        }
        assert!(
            missed <= tested / 200,
            "{missed} of {tested} visible surface points have no scan point"
        );
    }
}

#[test]
fn range_noise_along_the_ray_has_the_configured_sigma() {
    let sigma = 0.1;
    let cfg = SynthConfig {
        noise_sigma: sigma,
        ..clean(SynthConfig {
            target_points: 80_000,
            ..base()
        })
    };
    let case = generate(&cfg).unwrap();
    let labels = case.scan.scalar("label").unwrap();
    let views = case.scan.scalar("view").unwrap();
    let cams: Vec<Point3<f64>> = case.meta.views.iter().map(|v| pt(v.camera)).collect();
    let table_z = case.meta.table.as_ref().unwrap().point[2];
    let (main, branch) = (&case.pipes.main, &case.pipes.branch);
    let (mut along, mut normal) = (Vec::new(), Vec::new());
    for (i, p) in case.scan.points().iter().enumerate() {
        let p = p64(p);
        let (sd, n) = match labels[i] as u8 {
            0 => (main.signed_distance(&p), main.normal_at(&p)),
            1 => (branch.signed_distance(&p), branch.normal_at(&p)),
            2 => (p.z - table_z, Vector3::z()),
            _ => continue,
        };
        let ray = (p - cams[views[i] as usize]).normalize();
        let cos_i = -n.dot(&ray);
        normal.push(sd);
        if cos_i > 0.3 {
            along.push(sd / cos_i);
        }
    }
    let stats = |v: &[f64]| {
        let m = v.iter().sum::<f64>() / v.len() as f64;
        (
            m,
            (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt(),
        )
    };
    let (mean, std) = stats(&along);
    assert!(along.len() > 50_000);
    assert!(mean.abs() < 0.03 * sigma, "mean {mean}");
    assert!(
        (std - sigma).abs() < 0.03 * sigma,
        "std along the ray {std} vs σ {sigma}"
    );
    // Measured along the surface normal the noise is smaller (σ cos i), never larger.
    let (_, std_n) = stats(&normal);
    assert!(std_n < sigma && std_n > 0.5 * sigma, "normal std {std_n}");
}

#[test]
fn misregistration_is_a_rigid_motion_per_view() {
    let still = clean(SynthConfig {
        target_points: 0,
        point_spacing: 1.5,
        ..base()
    });
    let moved = SynthConfig {
        misreg_rot_deg: 0.05,
        misreg_trans: 0.05,
        ..still.clone()
    };
    let (a, b) = (generate(&still).unwrap(), generate(&moved).unwrap());
    assert_eq!(a.scan.len(), b.scan.len());
    let views = a.scan.scalar("view").unwrap();
    let mut max_shift: f64 = 0.0;
    for (k, vm) in b.meta.views.iter().enumerate() {
        assert!(
            (0.025..=0.05).contains(&vm.misreg_angle_deg)
                && (0.025..=0.05).contains(&vm.misreg_shift)
        );
        let iso = vm.misreg.isometry();
        let target = pt(vm.target);
        for (i, (pa, pb)) in a.scan.points().iter().zip(b.scan.points()).enumerate() {
            if views[i] as usize != k {
                continue;
            }
            let (pa, pb) = (p64(pa), p64(pb));
            assert!((iso * pa - pb).norm() < 2e-4, "view {k} point {i}");
            let shift = (pb - pa).norm();
            let bound = vm.misreg_angle_deg.to_radians() * (pa - target).norm() + vm.misreg_shift;
            assert!(shift <= bound + 1e-4);
            max_shift = max_shift.max(shift);
        }
    }
    assert!(
        max_shift > 0.02,
        "misregistration had no effect ({max_shift})"
    );
}

#[test]
fn outliers_are_counted_and_labelled() {
    let cfg = SynthConfig {
        outlier_fraction: 0.01,
        ..clean(SynthConfig {
            target_points: 30_000,
            ..base()
        })
    };
    let case = generate(&cfg).unwrap();
    let c = &case.meta.counts;
    let surface = c.main + c.branch + c.table + c.tack;
    assert_eq!(c.outliers, (0.01 * surface as f64).round() as usize);
    assert_eq!(c.total, surface + c.outliers);
    assert_eq!(case.scan.len(), c.total);
    let labels = case.scan.scalar("label").unwrap();
    assert_eq!(labels.iter().filter(|l| **l == 4.0).count(), c.outliers);
    assert_eq!(c.per_view.iter().sum::<usize>(), surface);
    // Surface counts (within the noise-free labels) add up.
    for (lab, n) in [(0.0, c.main), (1.0, c.branch), (2.0, c.table)] {
        assert_eq!(labels.iter().filter(|l| **l == lab).count(), n);
    }
}

#[test]
fn target_point_count_is_met() {
    for target in [50_000, 150_000] {
        let case = generate(&SynthConfig {
            target_points: target,
            outlier_fraction: 0.0,
            ..base()
        })
        .unwrap();
        let n = case.scan.len() as f64;
        assert!(
            (n / target as f64 - 1.0).abs() < 0.05,
            "{n} points for a target of {target}"
        );
    }
}

#[test]
fn deterministic_per_seed_and_thread_count() {
    let cfg = SynthConfig {
        pose: PoseMode::Random,
        tacks: 2,
        target_points: 30_000,
        ..base()
    };
    let a = generate(&cfg).unwrap();
    let b = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(|| generate(&cfg).unwrap());
    assert_eq!(a.scan.points(), b.scan.points());
    assert_eq!(a.truth, b.truth);
    assert_eq!(a.meta, b.meta);
    let c = generate(&SynthConfig { seed: 2, ..cfg }).unwrap();
    assert_ne!(a.scan.points(), c.scan.points());
    assert_ne!(a.meta.pose, c.meta.pose);
}

#[test]
fn pose_moves_everything_rigidly() {
    let cfg = SynthConfig {
        target_points: 20_000,
        tacks: 2,
        ..base()
    };
    let part = generate(&cfg).unwrap();
    let placed = generate(&SynthConfig {
        pose: PoseMode::Random,
        ..cfg
    })
    .unwrap();
    let pose = placed.meta.pose.isometry();
    assert!(pose.translation.vector.norm() > 1.0);
    for (a, b) in part.truth.points.iter().zip(&placed.truth.points) {
        assert!((pose * a - b).norm() < 1e-9);
    }
    assert_eq!(part.scan.len(), placed.scan.len());
    for (a, b) in part.scan.points().iter().zip(placed.scan.points()) {
        assert!((pose * p64(a) - p64(b)).norm() < 1e-3);
    }
    let n = placed.truth.n1().unwrap()[0];
    assert!((n - pose.rotation * part.truth.n1().unwrap()[0]).norm() < 1e-12);
}

#[test]
fn gap_keeps_the_root_line_and_lifts_the_branch() {
    let gap = 1.0;
    let plain = generate(&clean(SynthConfig {
        target_points: 40_000,
        ..base()
    }))
    .unwrap();
    let gapped = generate(&clean(SynthConfig {
        gap,
        target_points: 40_000,
        ..base()
    }))
    .unwrap();
    assert_eq!(plain.truth, gapped.truth);
    let labels = gapped.scan.scalar("label").unwrap();
    let big_r: f64 = 57.15;
    let mut lowest = f64::INFINITY;
    for (p, l) in gapped.scan.points().iter().zip(labels) {
        if *l == 1.0 {
            let p = p64(p);
            // Tee: the branch surface starts `gap` above z = √(R² − y²).
            lowest = lowest.min(p.z - (big_r * big_r - p.y * p.y).sqrt());
        }
    }
    assert!(
        lowest >= gap - 1e-3 && lowest < gap + 0.5,
        "lowest branch point {lowest} above the main pipe"
    );
}

#[test]
fn tack_welds_sit_on_the_seam_and_are_scanned() {
    let cfg = clean(SynthConfig {
        tacks: 4,
        target_points: 150_000,
        ..base()
    });
    let case = generate(&cfg).unwrap();
    assert_eq!(case.meta.tacks.len(), 4);
    for t in &case.meta.tacks {
        let c = pt(t.centre);
        assert!(
            case.pipes.main.signed_distance(&c).abs() < 1e-9
                && case.pipes.branch.signed_distance(&c).abs() < 1e-9
        );
        assert!(dist_to_closed(&c, &case.truth) < 1e-4);
        assert!((0.8 * 1.5..=1.2 * 1.5).contains(&t.height));
    }
    assert!(
        case.meta.counts.tack > 40,
        "{:?} spacing {}",
        case.meta.counts,
        case.meta.point_spacing
    );
    let labels = case.scan.scalar("label").unwrap();
    for (p, l) in case.scan.points().iter().zip(labels) {
        if *l == 3.0 {
            let p = p64(p);
            let near = case
                .meta
                .tacks
                .iter()
                .map(|t| {
                    (p - pt(t.centre)).norm() - 0.5 * t.length.max(t.width).max(2.0 * t.height)
                })
                .fold(f64::INFINITY, f64::min);
            assert!(near < 1e-3, "tack point {near} mm outside every tack");
            // A tack point is outside both pipes (it is on extra material).
            assert!(
                case.pipes.main.signed_distance(&p) > -1e-3
                    || case.pipes.branch.signed_distance(&p) > -1e-3
            );
        }
    }
}

#[test]
fn config_errors_name_the_field() {
    let b = base();
    assert_eq!(
        err_field(&SynthConfig {
            branch_radius: 60.0,
            ..b.clone()
        }),
        "branch_radius"
    );
    assert_eq!(
        err_field(&SynthConfig {
            axis_offset: 30.0,
            ..b.clone()
        }),
        "axis_offset"
    );
    assert_eq!(
        err_field(&SynthConfig {
            axis_angle_deg: 0.0,
            ..b.clone()
        }),
        "axis_angle_deg"
    );
    assert_eq!(
        err_field(&SynthConfig {
            axis_angle_deg: 95.0,
            ..b.clone()
        }),
        "axis_angle_deg"
    );
    assert_eq!(
        err_field(&SynthConfig {
            noise_sigma: -0.1,
            ..b.clone()
        }),
        "noise_sigma"
    );
    assert_eq!(
        err_field(&SynthConfig {
            main_radius: f64::NAN,
            ..b.clone()
        }),
        "main_radius"
    );
    assert_eq!(
        err_field(&SynthConfig {
            main_length: 50.0,
            ..b.clone()
        }),
        "main_length"
    );
    assert_eq!(
        err_field(&SynthConfig {
            branch_length: 40.0,
            ..b.clone()
        }),
        "branch_length"
    );
    assert_eq!(
        err_field(&SynthConfig {
            views: 0,
            ..b.clone()
        }),
        "views"
    );
    assert_eq!(
        err_field(&SynthConfig {
            view_distance: 20.0,
            ..b.clone()
        }),
        "view_distance"
    );
    assert_eq!(
        err_field(&SynthConfig {
            outlier_fraction: 0.9,
            ..b.clone()
        }),
        "outlier_fraction"
    );
    assert_eq!(
        err_field(&SynthConfig {
            target_points: 0,
            point_spacing: 0.001,
            ..b.clone()
        }),
        "point_spacing"
    );
    // r = R fits a round pipe but not an oval one that is narrower across.
    assert!(
        generate(&SynthConfig {
            branch_radius: 57.15,
            target_points: 1000,
            ..b.clone()
        })
        .is_ok()
    );
    assert_eq!(
        err_field(&SynthConfig {
            branch_radius: 57.15,
            ovality: 0.02,
            ovality_angle_deg: 0.0,
            ..b.clone()
        }),
        "branch_radius"
    );
    let msg = generate(&SynthConfig {
        branch_radius: 60.0,
        ..b.clone()
    })
    .unwrap_err()
    .to_string();
    assert!(
        msg.contains("branch_radius") && msg.contains("57.15"),
        "{msg}"
    );
    // Overrides: known fields replace, unknown ones are refused by name.
    let mut m = serde_json::Map::new();
    m.insert("noise_sigma".into(), serde_json::json!(0.2));
    assert_eq!(b.with_overrides(&m).unwrap().noise_sigma, 0.2);
    m.insert("noise_sigm".into(), serde_json::json!(0.2));
    assert!(
        b.with_overrides(&m)
            .unwrap_err()
            .to_string()
            .contains("noise_sigm")
    );
    // JSON configs name only what differs; typos are refused.
    let c: SynthConfig =
        serde_json::from_str(r#"{"axis_angle_deg": 45, "pose": "identity"}"#).unwrap();
    assert_eq!(
        (c.axis_angle_deg, c.pose, c.main_radius),
        (45.0, PoseMode::Identity, 57.15)
    );
    assert!(serde_json::from_str::<SynthConfig>(r#"{"axis_angel_deg": 45}"#).is_err());
}

#[test]
fn suite_covers_the_mix_and_every_case_generates() {
    let s = suite(7);
    assert!(s.len() >= 12);
    let mut names: Vec<&str> = s.iter().map(|(n, _)| n.as_str()).collect();
    names.sort();
    names.dedup();
    assert_eq!(names.len(), s.len(), "duplicate case names");
    let any = |f: &dyn Fn(&SynthConfig) -> bool| s.iter().any(|(_, c)| f(c));
    assert!(any(&|c| c.axis_angle_deg == 90.0 && c.axis_offset == 0.0));
    assert!(any(&|c| c.axis_angle_deg == 45.0));
    assert!(any(&|c| c.axis_angle_deg == 60.0));
    assert!(any(&|c| c.axis_offset != 0.0));
    assert!(any(
        &|c| (c.branch_radius / c.main_radius - 0.95).abs() < 1e-9
    ));
    assert!(any(
        &|c| (c.branch_radius / c.main_radius - 0.30).abs() < 1e-9
    ));
    assert!(any(&|c| c.noise_sigma == 0.02) && any(&|c| c.noise_sigma == 0.2));
    assert!(any(&|c| c.tacks > 0) && any(&|c| c.gap > 0.0) && any(&|c| c.ovality > 0.0));
    assert!(any(&|c| c.views <= 2) && any(&|c| c.table) && any(&|c| c.pose == PoseMode::Random));
    assert!(
        s.iter()
            .all(|(_, c)| (100_000..=600_000).contains(&c.target_points))
    );
    for (name, cfg) in &s {
        let case = generate(&SynthConfig {
            target_points: 8_000,
            ..cfg.clone()
        })
        .unwrap_or_else(|e| panic!("case {name}: {e}"));
        assert!(
            case.meta.counts.main > 0 && case.meta.counts.branch > 0,
            "case {name}"
        );
    }
    let q = quick_suite(7);
    assert!(
        q.len() >= 4
            && q.iter()
                .all(|(n, c)| names.contains(&n.as_str()) && c.target_points <= 150_000)
    );
    assert_eq!(suite(7), suite(7));
    assert_ne!(suite(7)[0].1.seed, suite(8)[0].1.seed);
}

fn json_close(a: &serde_json::Value, b: &serde_json::Value) {
    use serde_json::Value as J;
    match (a, b) {
        (J::Number(x), J::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            assert!(
                (x - y).abs() <= 1e-14 * x.abs().max(y.abs()).max(1.0),
                "{x} vs {y}"
            );
        }
        (J::Array(x), J::Array(y)) => {
            assert_eq!(x.len(), y.len());
            x.iter().zip(y).for_each(|(x, y)| json_close(x, y));
        }
        (J::Object(x), J::Object(y)) => {
            assert_eq!(x.keys().collect::<Vec<_>>(), y.keys().collect::<Vec<_>>());
            x.iter().for_each(|(k, v)| json_close(v, &y[k]));
        }
        _ => assert_eq!(a, b),
    }
}

#[test]
fn case_files_are_written_and_read_back() {
    let case = generate(&SynthConfig {
        target_points: 5_000,
        tacks: 1,
        ..base()
    })
    .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("case");
    let files = write_case(&out, &case, |path, cloud| {
        assert!(path.extension().is_some_and(|e| e == "ply"));
        let text: String = cloud
            .points()
            .iter()
            .map(|p| format!("{} {} {}\n", p.x, p.y, p.z))
            .collect();
        std::fs::write(path, text).map_err(|e| e.to_string())
    })
    .unwrap();
    let scan = std::fs::read_to_string(&files.scan).unwrap();
    assert_eq!(scan.lines().count(), case.scan.len());
    let truth = std::fs::read_to_string(&files.truth).unwrap();
    let mut lines = truth.lines();
    assert!(case.truth.closed);
    assert_eq!(lines.next(), Some("# closed: true"));
    assert_eq!(lines.next(), Some("x,y,z,n1x,n1y,n1z,n2x,n2y,n2z"));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), case.truth.points.len());
    for (row, p) in rows.iter().zip(&case.truth.points) {
        assert_eq!(
            [row[0], row[1], row[2]],
            [p.x, p.y, p.z],
            "round-trip precision"
        );
    }
    let text = std::fs::read_to_string(&files.meta).unwrap();
    let meta: SynthMeta = serde_json::from_str(&text).unwrap();
    assert_eq!(
        (meta.counts, meta.config),
        (case.meta.counts.clone(), case.meta.config.clone())
    );
    // serde_json parses floats to within an ulp or so (no `float_roundtrip`): compare so.
    json_close(
        &serde_json::from_str(&text).unwrap(),
        &serde_json::to_value(&case.meta).unwrap(),
    );
    let names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names.len(), 3, "temporaries left behind: {names:?}");
    // A failing scan writer leaves no files behind.
    let out2 = dir.path().join("bad");
    let err = write_case(&out2, &case, |_, _| Err("disk full".into())).unwrap_err();
    assert!(err.to_string().contains("disk full"));
    assert_eq!(std::fs::read_dir(&out2).unwrap().count(), 0);
    // A suite folder with its index.
    let cases: Vec<(String, SynthConfig)> = quick_suite(1)
        .into_iter()
        .take(2)
        .map(|(n, c)| {
            (
                n,
                SynthConfig {
                    target_points: 3_000,
                    ..c
                },
            )
        })
        .collect();
    let entries = write_suite(&dir.path().join("suite"), &cases, |p, _| {
        std::fs::write(p, "").map_err(|e| e.to_string())
    })
    .unwrap();
    assert_eq!(entries.len(), 2);
    assert!(
        dir.path()
            .join("suite")
            .join(&entries[1].dir)
            .join("truth.csv")
            .exists()
    );
    let index: Vec<write::SuiteEntry> = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("suite/suite.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(index, entries);
}

#[test]
fn synth_scan_stage_runs_and_validates() {
    use seamflow_core::registry::Registry;
    use seamflow_core::stage::{Inputs, StageContext};
    let reg = Registry::builtin();
    let mut params = serde_json::Map::new();
    params.insert("target_points".into(), serde_json::json!(20_000));
    params.insert("axis_angle_deg".into(), serde_json::json!(60.0));
    let stage = reg.instantiate("SynthScan", &params).unwrap();
    let mut ctx = StageContext::new("synth", None);
    let out = stage.run(&Inputs::new(), &mut ctx).unwrap();
    let cloud = out.get("cloud").unwrap();
    assert!((19_000..22_000).contains(&cloud.size()), "{}", cloud.size());
    assert!(out.get("truth").unwrap().size() >= 3600);
    assert_eq!(
        out.get("pipes").unwrap().port_type(),
        seamflow_core::PortType::Surfaces
    );
    assert!(ctx.log().counts["points"] > 0);
    let bad = |k: &str, v: serde_json::Value| {
        let mut p = serde_json::Map::new();
        p.insert(k.into(), v);
        reg.instantiate("SynthScan", &p).unwrap_err().to_string()
    };
    assert!(bad("branch_radius", serde_json::json!(70.0)).contains("branch_radius"));
    assert!(bad("pose", serde_json::json!("sideways")).contains("pose"));
}
