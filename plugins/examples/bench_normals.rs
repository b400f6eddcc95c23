//! Timings of `PcaNormals` and `MlsSmooth` on a synthetic pipe tee (no assertions).
//!
//! ```text
//! cargo run --release -p seamflow-plugins --example bench_normals [points] [order] [part]
//! ```
//! `points` defaults to 1,000,000 (density chosen for ~750 neighbours within 3 mm);
//! `order` is `random` (as sampled) or `sorted` (grid order, like a scanner's rows); a third
//! argument `raw`, `knn`, `voxel` or `mls` runs one part only (`kdtree`: the radius normals
//! from per-point kd-tree queries instead of the grid, for comparison).
//! The stage runs with default parameters (radius 3 mm, viewpoint orientation), as the
//! comparison with PCL (`pcl_normal_estimation -radius 3`) and Open3D
//! (`estimate_normals(KDTreeSearchParamRadius(3))`) does.

use std::collections::HashMap;
use std::time::Instant;

use nalgebra::{Point3, Vector3};
use seamflow_core::cpu::cpu_seconds;
use seamflow_core::rng::{Random, SplitMix64};
use seamflow_core::{PointCloud, StageContext};
use seamflow_plugins::mls::MlsSmooth;
use seamflow_plugins::normals::PcaNormals;

/// Upper half of a main pipe (R = 50, along x, length 200) with a branch (r = 25, along z,
/// up to z = 110) at x = 100; uniform random samples, isotropic noise σ = 0.05 mm.
/// Returns the points and the analytic outward normals.
fn tee(n: usize, seed: u64) -> (Vec<Point3<f32>>, Vec<Vector3<f64>>) {
    let (big_r, r, len, top, sigma) = (50.0f64, 25.0f64, 200.0f64, 110.0f64, 0.05);
    let pi = std::f64::consts::PI;
    let a_main = pi * big_r * len;
    let a_branch = 2.0 * pi * r * top;
    let mut rng = SplitMix64(seed);
    let mut pts = Vec::with_capacity(n);
    let mut nrm = Vec::with_capacity(n);
    while pts.len() < n {
        let (p, normal) = if rng.uniform() < a_main / (a_main + a_branch) {
            let (x, t) = (rng.uniform() * len, rng.uniform() * pi);
            let (y, z) = (big_r * t.cos(), big_r * t.sin());
            if (x - 100.0).powi(2) + y * y < r * r {
                continue;
            }
            (Point3::new(x, y, z), Vector3::new(0.0, t.cos(), t.sin()))
        } else {
            let (f, z) = (rng.uniform() * 2.0 * pi, rng.uniform() * top);
            let (x, y) = (100.0 + r * f.cos(), r * f.sin());
            if z * z < big_r * big_r - y * y {
                continue;
            }
            (Point3::new(x, y, z), Vector3::new(f.cos(), f.sin(), 0.0))
        };
        let noise = rng.gaussian3(sigma);
        pts.push((p + noise).cast::<f32>());
        nrm.push(normal);
    }
    (pts, nrm)
}

fn voxelise(points: &[Point3<f32>], leaf: f64) -> Vec<Point3<f32>> {
    let mut cells: HashMap<[i64; 3], (Vector3<f64>, u32)> = HashMap::new();
    for p in points {
        let k = [0, 1, 2].map(|i| (p[i] as f64 / leaf).floor() as i64);
        let e = cells.entry(k).or_insert((Vector3::zeros(), 0));
        e.0 += p.coords.cast::<f64>();
        e.1 += 1;
    }
    cells
        .values()
        .map(|(s, c)| Point3::from(s / *c as f64).cast::<f32>())
        .collect()
}

fn grid_sorted(pts: &mut [Point3<f32>], nrm: &mut [Vector3<f64>]) {
    let key = |p: &Point3<f32>| {
        let c = |v: f32| ((v + 1000.0) / 4.0) as u64;
        (c(p.z), c(p.y), c(p.x))
    };
    let mut idx: Vec<usize> = (0..pts.len()).collect();
    idx.sort_by_key(|&i| key(&pts[i]));
    let (p2, n2): (Vec<_>, Vec<_>) = idx.iter().map(|&i| (pts[i], nrm[i])).unzip();
    pts.copy_from_slice(&p2);
    nrm.copy_from_slice(&n2);
}

fn mean_angle_deg(est: &[Vector3<f32>], truth: &[Vector3<f64>]) -> f64 {
    est.iter()
        .zip(truth)
        .map(|(e, t)| {
            let e = e.cast::<f64>();
            e.cross(t).norm().atan2(e.dot(t).abs()).to_degrees()
        })
        .sum::<f64>()
        / est.len() as f64
}

/// Wall and CPU seconds of `f`.
fn timed<T>(f: impl FnOnce() -> T) -> (T, String) {
    let (c, t) = (cpu_seconds(), Instant::now());
    let out = f();
    let s = format!(
        "{:.3} s wall, {:.2} s CPU",
        t.elapsed().as_secs_f64(),
        cpu_seconds() - c
    );
    (out, s)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args
        .get(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(1_000_000);
    let sorted = args.get(2).is_some_and(|a| a == "sorted");
    println!(
        "threads: {}, points: {n}, order: {}",
        rayon::current_num_threads(),
        if sorted { "sorted" } else { "random" }
    );
    let (mut pts, mut truth) = tee(n, 7);
    if sorted {
        grid_sorted(&mut pts, &mut truth);
    }
    let cloud = PointCloud::from_points(pts.clone());
    let only = args.get(3).map(String::as_str).unwrap_or("all");

    let (_, t) = timed(|| cloud.kdtree());
    println!("kd-tree build on {n}: {t}");

    let stage = PcaNormals::default();
    if only == "all" || only == "raw" {
        let mut ctx = StageContext::new("normals", None);
        let (out, t) = timed(|| stage.apply(&cloud, &mut ctx).expect("normals"));
        println!(
            "PcaNormals r=3 mm on {n} raw: {t} (mean neighbours {:.0}, mean error {:.3} deg)",
            ctx.log().metrics.get("mean_neighbors").unwrap_or(0.0),
            mean_angle_deg(out.normals().unwrap(), &truth)
        );
    }

    if only == "kdtree" {
        // The same radius normals from per-point kd-tree queries (visitor accumulating the
        // moments), for comparison with the grid.
        let index = cloud.kdtree();
        let (est, t) = timed(|| {
            seamflow_plugins::normals::estimate_subset(
                cloud.points(),
                &index,
                seamflow_plugins::normals::Neighborhood::Radius(3.0),
                None,
            )
        });
        println!(
            "kd-tree radius normals r=3 mm on {n} raw: {t} (mean error {:.3} deg)",
            mean_angle_deg(&est.normals, &truth)
        );
    }

    if only == "all" || only == "knn" {
        let knn = PcaNormals {
            k: 30,
            ..PcaNormals::default()
        };
        let mut ctx = StageContext::new("normals", None);
        let (out, t) = timed(|| knn.apply(&cloud, &mut ctx).expect("normals"));
        println!(
            "PcaNormals k=30 on {n} raw: {t} (mean error {:.3} deg)",
            mean_angle_deg(out.normals().unwrap(), &truth)
        );
    }

    if only == "all" || only == "voxel" {
        let vox = PointCloud::from_points(voxelise(&pts, 1.0));
        let (_, t) = timed(|| vox.kdtree());
        println!("kd-tree build on {} voxelised (1 mm): {t}", vox.len());
        let mut ctx = StageContext::new("normals", None);
        let (_, t) = timed(|| stage.apply(&vox, &mut ctx).expect("normals"));
        println!(
            "PcaNormals r=3 mm on {} voxelised: {t} (mean neighbours {:.0})",
            vox.len(),
            ctx.log().metrics.get("mean_neighbors").unwrap_or(0.0)
        );
        let mst = PcaNormals {
            orient: "mst".into(),
            ..PcaNormals::default()
        };
        let mut ctx = StageContext::new("normals", None);
        let (_, t) = timed(|| mst.apply(&vox, &mut ctx).expect("normals"));
        println!("PcaNormals orient=mst on {} voxelised: {t}", vox.len());
    }

    if only == "all" || only == "mls" {
        let mut ctx = StageContext::new("mls", None);
        let (_, t) = timed(|| MlsSmooth::default().apply(&cloud, &mut ctx).expect("mls"));
        println!("MlsSmooth r=3 mm order 2 on {n} raw: {t}");
    }
}
