//! Wall time of each filter stage on a synthetic 1M-point scene (prints seconds; asserts
//! nothing about time). Run with
//! `cargo test -p seamflow-plugins --release --test filter_timing -- --ignored --nocapture`.

use std::sync::Arc;
use std::time::Instant;

use nalgebra::Point3;
use seamflow_core::cpu::cpu_seconds;
use seamflow_core::registry::Registry;
use seamflow_core::rng::{Random, SplitMix64};
use seamflow_core::stage::{Inputs, StageContext};
use seamflow_core::{PointCloud, Value};

/// A 400×300 mm table (z = 0), a pipe of radius 50 mm lying along x above it, 1 % uniform
/// outliers; σ = 0.05 mm noise. About 3–6 points per mm².
fn scene(n: usize) -> PointCloud {
    let mut g = SplitMix64(1);
    let mut pts = Vec::with_capacity(n);
    for i in 0..n {
        let p = match i % 100 {
            0 => Point3::new(
                g.uniform() * 400.0 - 200.0,
                g.uniform() * 300.0 - 150.0,
                g.uniform() * 150.0 - 20.0,
            ),
            1..=40 => Point3::new(
                g.uniform() * 400.0 - 200.0,
                g.uniform() * 300.0 - 150.0,
                0.05 * g.gaussian(),
            ),
            _ => {
                let a = g.uniform() * std::f64::consts::TAU;
                let r = 50.0 + 0.05 * g.gaussian();
                Point3::new(g.uniform() * 300.0 - 150.0, r * a.cos(), 60.0 + r * a.sin())
            }
        };
        pts.push(p.cast::<f32>());
    }
    PointCloud::from_points(pts)
}

fn time_stage(name: &str, params: serde_json::Value, cloud: &Arc<PointCloud>) {
    let reg = Registry::builtin();
    let stage = reg.instantiate(name, params.as_object().unwrap()).unwrap();
    let inputs = Inputs::new().with("cloud", Value::Cloud(cloud.clone()));
    let mut ctx = StageContext::new(name, None);
    let (t, c) = (Instant::now(), cpu_seconds());
    let out = stage.run(&inputs, &mut ctx).unwrap();
    let (s, cpu) = (t.elapsed().as_secs_f64(), cpu_seconds() - c);
    let size = out.get("cloud").map(|v| v.size()).unwrap_or(0);
    println!(
        "{name:<28} wall {s:>7.3} s  cpu {cpu:>7.2} s   {} -> {size} points   {params}",
        cloud.len()
    );
}

#[test]
#[ignore]
fn filter_stages_on_one_million_points() {
    let cloud = Arc::new(scene(1_000_000));
    println!("threads: {}", rayon::current_num_threads());
    // Stages that need neighbours build the kd-tree on first use; time it on its own.
    let (t, c) = (Instant::now(), cpu_seconds());
    let _ = cloud.kdtree();
    println!(
        "{:<28} wall {:>7.3} s  cpu {:>7.2} s",
        "kd-tree build (shared)",
        t.elapsed().as_secs_f64(),
        cpu_seconds() - c
    );
    for _ in 0..2 {
        time_stage("VoxelGrid", serde_json::json!({"leaf": 1.0}), &cloud);
        time_stage(
            "CropBox",
            serde_json::json!({"min": [-100.0, -100.0, -1.0], "max": [100.0, 100.0, 200.0]}),
            &cloud,
        );
        time_stage(
            "StatisticalOutlierRemoval",
            serde_json::json!({"mean_k": 20, "std_ratio": 2.0}),
            &cloud,
        );
        time_stage(
            "RadiusOutlierRemoval",
            serde_json::json!({"radius": 1.0, "min_neighbors": 2}),
            &cloud,
        );
        time_stage(
            "RansacPlane",
            serde_json::json!({"distance": 0.5, "seed": 1}),
            &cloud,
        );
    }
}
