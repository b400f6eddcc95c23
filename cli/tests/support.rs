//! Issue 11 item 4: a seam no data supports is not a result. `graphs/saddle.ron` on real-like
//! single views (one structured-light view, 2–2.5 mm spacing, σ ≈ 0.6–1 mm): a wrong fit
//! fails with the station counts, the user's explicit model still gives the model seam
//! (marked unobserved), and a sparse scan of the right pipes still succeeds.

mod common;

use std::path::Path;

use common::{saddle, seamflow, text};

/// A real-like single view of the DN100 × DN50 tee (`bench/synth/real_like_pipe_on_plate.json`
/// as a saddle), written to `dir/name`.
fn single_view(dir: &Path, name: &str, seed: u64, table: bool, view: [f64; 5]) {
    let cfg =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../bench/synth/real_like_pipe_on_plate.json");
    let [sigma, spacing, distance, elevation, azimuth] = view;
    let sets = [
        "joint=saddle".to_string(),
        "clamps=0".into(),
        format!("table={table}"),
        "units=\"mm\"".into(),
        format!("noise_sigma={sigma}"),
        format!("point_spacing={spacing}"),
        format!("view_distance={distance}"),
        format!("view_elevation_deg={elevation}"),
        format!("view_azimuth_deg={azimuth}"),
    ];
    let seed = seed.to_string();
    let mut args = vec![
        "synth",
        "--out",
        name,
        "--config",
        cfg.to_str().unwrap(),
        "--seed",
        &seed,
    ];
    for s in &sets {
        args.extend(["--set", s.as_str()]);
    }
    let o = seamflow(&args, dir);
    assert!(o.status.success(), "{:?}", text(&o));
}

/// `saddle.ron` on `dir/name/scan.pcd` with the extra `--set`s, into `dir/name/out`.
fn run_saddle(dir: &Path, name: &str, sets: &[&str]) -> std::process::Output {
    let input = format!("{name}/scan.pcd");
    let out = format!("{name}/out");
    let g = saddle();
    let mut args = vec!["run", g.to_str().unwrap(), "--input", &input, "--out", &out];
    for s in sets {
        args.extend(["--set", s]);
    }
    seamflow(&args, dir)
}

/// The `observed` column of `dir/name/out/seam.csv`.
fn observed(dir: &Path, name: &str) -> Vec<bool> {
    let s = std::fs::read_to_string(dir.join(name).join("out/seam.csv")).unwrap();
    let mut lines = s.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let k = head
        .iter()
        .position(|h| *h == "observed")
        .expect("observed column");
    lines
        .map(|l| l.split(',').nth(k).unwrap().trim() == "1")
        .collect()
}

/// Mean 3-D distance (mm) of `dir/name/out/seam.csv` from the truth, by `seamflow eval`.
fn mean_error(dir: &Path, name: &str) -> f64 {
    let truth = format!("{name}/truth.csv");
    let seam = format!("{name}/out/seam.csv");
    let o = seamflow(&["eval", "--truth", &truth, "--seam", &seam, "--json"], dir);
    assert!(o.status.success(), "{:?}", text(&o));
    let r: serde_json::Value = serde_json::from_str(&text(&o).0).unwrap();
    r["mean_3d_mm"].as_f64().expect("mean_3d_mm")
}

#[test]
fn a_wrong_fit_of_a_single_view_fails_with_the_counts_unless_the_model_is_asked_for() {
    let d = tempfile::tempdir().unwrap();
    // seed 2057: the table is fitted as the main pipe (R ≈ 77 mm) and the main pipe as the
    // branch (r ≈ 57 mm); their seam runs ~180 mm from the real one, where the scan has
    // nothing but one real surface. Before the guards saddle.ron exited 0 with it ("0 of 378
    // stations refined"); now 18 of the 29 stations with data on both surfaces contradict it.
    single_view(
        d.path(),
        "wrong",
        2057,
        true,
        [0.98, 2.46, 537.0, 69.0, 289.0],
    );
    let o = run_saddle(d.path(), "wrong", &[]);
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("node `refine` (SeamRefine) failed: the scan contradicts the fitted model")
            && err.contains("above max_off_model = 50 %")
            && err.contains("378 stations: 0 refined")
            && err.contains("no data around them"),
        "{err}"
    );
    // the user's explicit model: the model seam, marked unobserved
    let o = run_saddle(
        d.path(),
        "wrong",
        &["refine.min_supported=0", "refine.max_off_model=1"],
    );
    assert!(o.status.success(), "{:?}", text(&o));
    let obs = observed(d.path(), "wrong");
    assert!(
        obs.len() > 100 && obs.iter().all(|o| !o),
        "{} points",
        obs.len()
    );
}

#[test]
fn a_sparse_single_view_of_the_right_pipes_still_succeeds() {
    let d = tempfile::tempdir().unwrap();
    // 2.0–2.4 mm spacing: too sparse to refine a station (min_points 30 within 7 mm), but
    // the points around the visible third of the seam lie on both fitted pipes
    for (name, seed, view) in [("a", SPARSE_A.0, SPARSE_A.1), ("b", SPARSE_B.0, SPARSE_B.1)] {
        single_view(d.path(), name, seed, false, view);
        let o = run_saddle(d.path(), name, &[]);
        assert!(o.status.success(), "{name}: {:?}", text(&o));
        let e = mean_error(d.path(), name);
        assert!(e < 1.0, "{name}: mean error {e} mm");
    }
}

/// Seeds and views (σ, spacing, distance, elevation, azimuth) of two right single views.
const SPARSE_A: (u64, [f64; 5]) = (2013, [0.71, 2.05, 550.0, 46.0, 324.0]);
const SPARSE_B: (u64, [f64; 5]) = (1002, [0.76, 2.42, 394.0, 34.0, 47.0]);
