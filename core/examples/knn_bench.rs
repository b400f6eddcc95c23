//! Timing of the batch k-NN grid against per-point kd-tree queries on a cloud file.
//!
//!     cargo run -p seamflow-core --release --example knn_bench -- scan.ply [k] [--kdtree]
use std::time::Instant;

use seamflow_core::io::{ReadOptions, read_cloud};
use seamflow_core::knn::KnnGrid;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let path = args.get(1).expect("usage: knn_bench FILE [k] [--kdtree]");
    let k: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(21);
    let cloud = read_cloud(path, &ReadOptions::default())
        .expect("read")
        .cloud;
    let pts = cloud.points();
    for _ in 0..3 {
        let t = Instant::now();
        let grid = KnnGrid::new(pts, k);
        let built = t.elapsed();
        let sums = grid.map(
            || (),
            |_, _, nb| nb.iter().map(|n| f64::from(n.d2).sqrt()).sum::<f64>(),
        );
        let total = t.elapsed();
        println!(
            "grid: {} points, k {k}, cell {:.4} mm: build {:.1} ms, total {:.1} ms (checksum {:.6})",
            pts.len(),
            grid.cell_size(),
            built.as_secs_f64() * 1e3,
            total.as_secs_f64() * 1e3,
            sums.iter().sum::<f64>()
        );
    }
    if args.iter().any(|a| a == "--kdtree") {
        use rayon::prelude::*;
        let t = Instant::now();
        let tree = seamflow_core::spatial::KdIndex::build(pts);
        let built = t.elapsed();
        let sums: Vec<f64> = pts
            .par_iter()
            .map_init(Vec::new, |buf, p| {
                tree.knn(p, k, buf);
                buf.iter().map(|&(_, d2)| f64::from(d2).sqrt()).sum::<f64>()
            })
            .collect();
        println!(
            "kd-tree: build {:.1} ms, total {:.1} ms (checksum {:.6})",
            built.as_secs_f64() * 1e3,
            t.elapsed().as_secs_f64() * 1e3,
            sums.iter().sum::<f64>()
        );
    }
}
