use std::f64::consts::PI;
use std::sync::Arc;

use nalgebra::{Point3, Vector3};
use seamflow_core::registry::Registry;
use seamflow_core::{Inputs, PointCloud, Stage, StageContext, StageError, Value};
use serde_json::json;

use super::synth::{self, Sampled};
use super::*;

fn stage(params: serde_json::Value) -> Box<dyn Stage> {
    let map = params.as_object().cloned().unwrap_or_default();
    Registry::builtin().instantiate("PcaNormals", &map).unwrap()
}

fn run(
    stage: &dyn Stage,
    points: Vec<Point3<f32>>,
) -> (Result<PointCloud, StageError>, StageContext) {
    let inputs = Inputs::new().with(
        "cloud",
        Value::Cloud(Arc::new(PointCloud::from_points(points))),
    );
    let mut ctx = StageContext::new("normals", None);
    let out = stage.run(&inputs, &mut ctx).map(|o| match o.get("cloud") {
        Some(Value::Cloud(c)) => c.as_ref().clone(),
        _ => panic!("no cloud output"),
    });
    (out, ctx)
}

fn radial_errors(c: &PointCloud, s: &Sampled) -> f64 {
    synth::mean_angle_deg(c.normals().unwrap(), &s.normals)
}

/// Mean angular error over points at least `margin` from the open ends x = 0 and x = `len`.
fn interior_errors(c: &PointCloud, s: &Sampled, len: f64, margin: f64) -> f64 {
    let keep = |p: &Point3<f32>| (p.x as f64) >= margin && (p.x as f64) <= len - 1.0 - margin;
    let (est, truth): (Vec<Vector3<f32>>, Vec<Vector3<f64>>) = c
        .points()
        .iter()
        .zip(c.normals().unwrap())
        .zip(&s.normals)
        .filter(|((p, _), _)| keep(p))
        .map(|((_, n), t)| (*n, *t))
        .unzip();
    synth::mean_angle_deg(&est, &truth)
}

/// Cylinder R = 50 mm, 1 mm grid, r = 3 mm (about 28 neighbours). Away from the open ends
/// each neighbourhood is mirror-symmetric about its query point both around and along the
/// axis, so the PCA normal is exactly radial and only f32 rounding remains. Within r of an
/// end the neighbourhood is one-sided along x and the normal tilts slightly toward the end.
#[test]
fn clean_cylinder_normals_are_radial() {
    let s = synth::cylinder(50.0, 40.0, (0.0, 2.0 * PI), 1.0, 0.0, 1);
    let (out, ctx) = run(&*stage(json!({"orient": "none"})), s.points.clone());
    let c = out.unwrap();
    let inner = interior_errors(&c, &s, 40.0, 3.0);
    let all = radial_errors(&c, &s);
    eprintln!(
        "clean cylinder: mean angular error {inner:.2e} deg inside, {all:.2e} deg overall, {:?}",
        ctx.log().metrics
    );
    assert!(inner < 1e-3, "mean error {inner} deg");
    assert!(all < 0.05, "mean error {all} deg");
}

/// With σ = 0.05 mm the normal of a disc of N points and radius r has an angular standard
/// deviation about σ / sqrt(N r²/4) per tangent axis: 0.05 / sqrt(28 · 2.25) ≈ 0.36°, so a
/// mean error ≈ 0.36° · sqrt(π/2) ≈ 0.45°.
#[test]
fn noisy_cylinder_normals_within_a_degree() {
    let s = synth::cylinder(50.0, 40.0, (0.0, 2.0 * PI), 1.0, 0.05, 2);
    let (out, _) = run(&*stage(json!({"orient": "none"})), s.points.clone());
    let err = interior_errors(&out.unwrap(), &s, 40.0, 3.0);
    eprintln!("noisy cylinder r=3: mean angular error {err:.3} deg");
    assert!(err > 0.2 && err < 0.7, "mean error {err} deg");
}

#[test]
fn knn_neighbourhood_works_too() {
    let s = synth::cylinder(50.0, 40.0, (0.0, 2.0 * PI), 1.0, 0.05, 3);
    let (out, _) = run(
        &*stage(json!({"k": 30, "orient": "none"})),
        s.points.clone(),
    );
    let err = radial_errors(&out.unwrap(), &s);
    eprintln!("noisy cylinder k=30: mean angular error {err:.3} deg");
    assert!(err < 0.7, "mean error {err} deg");
}

/// A noisy plane: λ0 ≈ σ², λ1 = λ2 ≈ r²/4 for a uniformly covered disc, so the surface
/// variation ≈ σ² / (σ² + r²/2).
#[test]
fn surface_variation_on_planes() {
    let (out, _) = run(
        &*stage(json!({"orient": "none"})),
        synth::plane(30.0, 0.5, 7.0, 0.0, 4),
    );
    let c = out.unwrap();
    let sv = c.scalar("surface_variation").unwrap();
    assert!(
        sv.iter().all(|&v| v.abs() < 1e-6),
        "max {:?}",
        sv.iter().cloned().fold(0f32, f32::max)
    );

    let sigma = 0.1;
    let pts = synth::plane(60.0, 0.5, 7.0, sigma, 5);
    let (out, _) = run(&*stage(json!({"orient": "none"})), pts.clone());
    let c = out.unwrap();
    let sv = c.scalar("surface_variation").unwrap();
    // Interior points only (full discs).
    let inner: Vec<f64> = pts
        .iter()
        .zip(sv)
        .filter(|(p, _)| p.x > 4.0 && p.x < 55.0 && p.y > 4.0 && p.y < 55.0)
        .map(|(_, &v)| v as f64)
        .collect();
    let mean = inner.iter().sum::<f64>() / inner.len() as f64;
    let want = sigma * sigma / (sigma * sigma + 9.0 / 2.0);
    eprintln!("noisy plane: surface variation {mean:.3e}, expected {want:.3e}");
    assert!((mean / want - 1.0).abs() < 0.15, "{mean} vs {want}");
}

#[test]
fn viewpoint_orientation_faces_the_viewpoint() {
    let s = synth::cylinder(50.0, 40.0, (0.0, PI), 1.0, 0.05, 6);
    let vp = [20.0, 0.0, 300.0];
    let (out, ctx) = run(&*stage(json!({"viewpoint": vp})), s.points.clone());
    let c = out.unwrap();
    let v = Point3::new(vp[0], vp[1], vp[2]);
    for (p, n) in c.points().iter().zip(c.normals().unwrap()) {
        assert!(n.cast::<f64>().dot(&(v - p.cast::<f64>())) >= 0.0);
    }
    // The sign the eigen-solver leaves is arbitrary: some normals had to turn.
    assert!(ctx.log().counts["normals_flipped"] > 0);
}

#[test]
fn input_orientation_keeps_the_scanners_side_and_needs_normals() {
    // a scanner's normals: the true ones, but every third one inward (a fused scan's views
    // each oriented to their own sensor would disagree like this on a closed part)
    let s = synth::cylinder(50.0, 40.0, (0.0, PI), 1.0, 0.05, 7);
    let given: Vec<Vector3<f32>> = s
        .normals
        .iter()
        .enumerate()
        .map(|(i, n)| if i % 3 == 0 { -n } else { *n }.cast::<f32>())
        .collect();
    let cloud = PointCloud::from_points(s.points.clone())
        .with_normals(given.clone())
        .unwrap();
    let st = stage(json!({"orient": "input"}));
    let inputs = Inputs::new().with("cloud", Value::Cloud(Arc::new(cloud)));
    let mut ctx = StageContext::new("normals", None);
    let out = st.run(&inputs, &mut ctx).unwrap();
    let Some(Value::Cloud(c)) = out.get("cloud") else {
        panic!("no cloud output")
    };
    for (n, g) in c.normals().unwrap().iter().zip(&given) {
        assert!(n.dot(g) > 0.0, "{n} vs the scanner's {g}");
    }
    // no normals to follow: an error that says what to use instead
    let (out, _) = run(&*st, s.points.clone());
    let e = out.unwrap_err().to_string();
    assert!(e.contains("input") && e.contains("viewpoint"), "{e}");
}

fn count_against(c: &PointCloud, s: &Sampled) -> usize {
    c.normals()
        .unwrap()
        .iter()
        .zip(&s.normals)
        .filter(|(n, t)| n.cast::<f64>().dot(t) <= 0.0)
        .count()
}

#[test]
fn mst_orients_a_cylinder_patch_outward() {
    // Upper half of a pipe lying along x: the highest point faces +z = outward.
    let s = synth::cylinder(50.0, 60.0, (0.1, PI - 0.1), 1.0, 0.05, 7);
    let (out, ctx) = run(&*stage(json!({"orient": "mst"})), s.points.clone());
    let c = out.unwrap();
    assert_eq!(count_against(&c, &s), 0);
    assert_eq!(ctx.log().counts["mst_components"], 1);
    // A lower half: the seed (highest point, at an edge) has a nearly horizontal normal, so it
    // points away from the centroid — outward again.
    let s = synth::cylinder(50.0, 60.0, (PI + 0.2, 2.0 * PI - 0.2), 1.0, 0.05, 8);
    let (out, _) = run(&*stage(json!({"orient": "mst"})), s.points.clone());
    assert_eq!(count_against(&out.unwrap(), &s), 0);
}

#[test]
fn mst_and_outward_orient_a_sphere_outward() {
    let s = synth::sphere(Point3::new(10.0, -20.0, 5.0), 30.0, 1.0, 0.05, 9);
    for mode in ["mst", "outward"] {
        let (out, _) = run(&*stage(json!({"orient": mode})), s.points.clone());
        assert_eq!(count_against(&out.unwrap(), &s), 0, "{mode}");
    }
}

#[test]
fn mst_seeds_every_component() {
    // Two spheres far apart: two components, both outward.
    let a = synth::sphere(Point3::new(0.0, 0.0, 0.0), 15.0, 1.0, 0.0, 10);
    let b = synth::sphere(Point3::new(100.0, 0.0, -40.0), 10.0, 1.0, 0.0, 11);
    let s = Sampled {
        points: [a.points, b.points].concat(),
        normals: [a.normals, b.normals].concat(),
    };
    let (out, ctx) = run(&*stage(json!({"orient": "mst"})), s.points.clone());
    assert_eq!(count_against(&out.unwrap(), &s), 0);
    assert_eq!(ctx.log().counts["mst_components"], 2);
}

#[test]
fn too_small_radius_is_an_error() {
    let s = synth::cylinder(50.0, 10.0, (0.0, 1.0), 1.0, 0.0, 12);
    let (out, _) = run(&*stage(json!({"radius": 0.2})), s.points);
    let msg = out.unwrap_err().to_string();
    assert!(
        msg.contains("`radius`") && msg.contains("too small"),
        "{msg}"
    );
}

#[test]
fn empty_cloud_is_an_error() {
    let (out, _) = run(&*stage(json!({})), Vec::new());
    assert!(matches!(out, Err(StageError::Input { .. })));
}

#[test]
fn bad_parameters_are_refused_with_their_name() {
    let reg = Registry::builtin();
    for (p, name) in [
        (json!({"radius": 0.0}), "radius"),
        (json!({"radius": -1.0}), "radius"),
        (json!({"radius": "0x"}), "radius"),
        (json!({"k": 2}), "k"),
        (json!({"min_neighbors": 2}), "min_neighbors"),
        (json!({"orient": "up"}), "orient"),
        (json!({"sparse": "ignore"}), "sparse"),
        (json!({"viewpoint": [0.0, 1.0]}), "viewpoint"),
    ] {
        let err = reg
            .instantiate("PcaNormals", p.as_object().unwrap())
            .unwrap_err()
            .to_string();
        assert!(err.contains(&format!("`{name}`")), "{err}");
    }
}

#[test]
fn radius_from_the_measured_spacing() {
    // A plane sampled every 1.5 mm: "auto" = 4 spacings = 6 mm, "2x" = 3 mm; the normals are
    // exact either way and the radius used is reported.
    let pts: Vec<Point3<f32>> = (0..60)
        .flat_map(|i| (0..60).map(move |j| Point3::new(i as f32 * 1.5, j as f32 * 1.5, 0.0)))
        .collect();
    for (radius, want, nbrs) in [(json!("auto"), 6.0, 49.0), (json!("2x"), 3.0, 13.0)] {
        let (out, ctx) = run(
            &*stage(json!({"radius": radius, "orient": "none"})),
            pts.clone(),
        );
        let c = out.unwrap();
        let m = &ctx.log().metrics;
        assert!((m.get("radius").unwrap() - want).abs() < 1e-4, "{radius}");
        assert!((m.get("point_spacing").unwrap() - 1.5).abs() < 1e-5);
        // Interior points have the full disc: (2⌊r/h⌋+1)² minus the corners outside r.
        assert!(m.get("mean_neighbors").unwrap() <= nbrs, "{radius}");
        assert!(c.normals().unwrap().iter().all(|n| n.z.abs() > 0.999_999));
    }
    // A fixed radius measures nothing.
    let (_, ctx) = run(&*stage(json!({"radius": 2.0, "orient": "none"})), pts);
    assert_eq!(ctx.log().metrics.get("radius"), Some(2.0));
    assert_eq!(ctx.log().metrics.get("point_spacing"), None);
}

/// A cylinder plus an isolated point 20 mm away from it.
fn with_outlier() -> Vec<Point3<f32>> {
    let mut pts = synth::cylinder(50.0, 20.0, (0.0, 1.0), 1.0, 0.0, 13).points;
    pts.push(Point3::new(10.0, 0.0, -20.0));
    pts.push(Point3::new(f32::NAN, 0.0, 0.0));
    pts
}

#[test]
fn sparse_points_are_kept_dropped_or_refused() {
    let pts = with_outlier();
    let n = pts.len() - 1; // the NaN point always goes
    let (out, ctx) = run(&*stage(json!({"orient": "none"})), pts.clone());
    let c = out.unwrap();
    assert_eq!(c.len(), n);
    assert_eq!(ctx.log().counts["sparse_points"], 1);
    assert_eq!(ctx.log().counts["non_finite_dropped"], 1);
    let last = c.normals().unwrap()[n - 1];
    assert!((last.norm() - 1.0).abs() < 1e-5 && last.iter().all(|v| v.is_finite()));

    let (out, ctx) = run(&*stage(json!({"sparse": "drop"})), pts.clone());
    assert_eq!(out.unwrap().len(), n - 1);
    assert_eq!(ctx.log().warnings.len(), 2);

    let (out, _) = run(&*stage(json!({"sparse": "fail"})), pts);
    assert!(
        out.unwrap_err()
            .to_string()
            .contains("fewer than 3 neighbours")
    );
}

#[test]
fn library_estimate_reports_neighbour_counts() {
    let pts = synth::plane(10.0, 1.0, 0.0, 0.0, 14);
    let cloud = PointCloud::from_points(pts);
    let est = estimate(&cloud, Neighborhood::Radius(1.0));
    // An interior grid point has itself and its 4 axis neighbours within 1 mm.
    assert_eq!(est.neighbors[5 * 10 + 5], 5);
    assert_eq!(est.neighbors[0], 3);
    let n: Vector3<f32> = est.normals[55];
    assert!(n.z.abs() > 1.0 - 1e-6);
}

/// The grid path (f32 lanes, closed-form eigenpair) against per-point kd-tree queries (f64
/// accumulation, iterative eigen-solver): same neighbourhoods, same normals.
#[test]
fn grid_and_kd_tree_estimates_agree() {
    let s = synth::cylinder(30.0, 30.0, (0.0, 2.0), 0.5, 0.05, 15);
    let cloud = PointCloud::from_points(s.points);
    let grid = estimate(&cloud, Neighborhood::Radius(2.0));
    let tree = estimate_subset(
        cloud.points(),
        &cloud.kdtree(),
        Neighborhood::Radius(2.0),
        None,
    );
    let mut worst = 0.0f64;
    for i in 0..cloud.len() {
        assert_eq!(grid.neighbors[i], tree.neighbors[i], "point {i}");
        let (a, b) = (grid.normals[i].cast::<f64>(), tree.normals[i].cast::<f64>());
        worst = worst.max(a.cross(&b).norm().atan2(a.dot(&b).abs()));
        let (va, vb) = (grid.surface_variation[i], tree.surface_variation[i]);
        assert!(
            (va - vb).abs() <= 1e-4 * vb.max(1e-3),
            "point {i}: {va} vs {vb}"
        );
    }
    assert!(worst < 1e-5, "normals differ by up to {worst} rad");
}
