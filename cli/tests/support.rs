//! Issue 11 item 4: a seam no data supports is not a result. `graphs/saddle.ron` on real-like
//! single views (one structured-light view, 2–2.5 mm spacing, σ ≈ 0.6–1 mm): a wrong fit
//! fails with the station counts, the user's explicit model still gives the model seam
//! (marked unobserved), and a sparse scan of the right pipes still succeeds.

mod common;

use std::path::Path;

use common::{saddle, seamflow, text};

/// `seamflow synth` of `bench/synth/real_like_pipe_on_plate.json` with `sets` into `dir/name`.
fn synth_real_like(dir: &Path, name: &str, seed: u64, sets: &[String]) {
    let cfg =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../bench/synth/real_like_pipe_on_plate.json");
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
    for s in sets {
        args.extend(["--set", s.as_str()]);
    }
    let o = seamflow(&args, dir);
    assert!(o.status.success(), "{:?}", text(&o));
}

/// A real-like single view of the DN100 × DN50 tee (the real-like sensor as a saddle, in
/// mm), written to `dir/name`.
fn single_view(dir: &Path, name: &str, seed: u64, table: bool, view: [f64; 5]) {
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
    synth_real_like(dir, name, seed, &sets);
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

#[test]
fn a_wrong_fit_of_a_single_view_fails_with_the_counts_unless_the_model_is_asked_for() {
    let d = tempfile::tempdir().unwrap();
    // seed 2057, seen from 69° elevation: the branch's wall is seen edge-on. With the fixed
    // front end of before (1 mm table band, 2.5 mm normals) the table stays in and is fitted as
    // the main pipe (R ≈ 77 mm), the main pipe as the branch (r ≈ 57 mm); their seam runs
    // ~180 mm from the real one. saddle.ron exited 0 with it before the guards.
    single_view(
        d.path(),
        "wrong",
        2057,
        true,
        [0.98, 2.46, 537.0, 69.0, 289.0],
    );
    // today's defaults remove the table (its band from the measured noise) and fit the main
    // pipe right; the branch is too thin a sliver to fit, and the run says so
    let o = run_saddle(d.path(), "wrong", &[]);
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("node `pipes` (CylinderFit) failed: found only one pipe")
            && err.contains("is the branch visible?"),
        "{err}"
    );
    // the old front end: the wrong fit, refused at `refine` with the station counts
    const OLD: [&str; 2] = ["table.noise_scale=0", "normals.radius=2.5"];
    let o = run_saddle(d.path(), "wrong", &OLD);
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("node `refine` (SeamRefine) failed: no data supports the fitted model")
            && err.contains("below min_supported = 25 %")
            && err.contains("378 stations:")
            && err.contains("no data around them"),
        "{err}"
    );
    // the user's explicit model: the model seam, next to nothing of it marked observed
    let mut sets = OLD.to_vec();
    sets.extend(["refine.min_supported=0", "refine.max_off_model=1"]);
    let o = run_saddle(d.path(), "wrong", &sets);
    assert!(o.status.success(), "{:?}", text(&o));
    let obs = observed(d.path(), "wrong");
    let share = obs.iter().filter(|&&o| o).count() as f64 / obs.len() as f64;
    assert!(
        obs.len() > 100 && share < 0.1,
        "{} points, {share} observed",
        obs.len()
    );
}

/// `seamflow eval --json` of `dir/name/out/seam.csv` against the truth.
fn eval(dir: &Path, name: &str) -> serde_json::Value {
    let truth = format!("{name}/truth.csv");
    let seam = format!("{name}/out/seam.csv");
    let o = seamflow(&["eval", "--truth", &truth, "--seam", &seam, "--json"], dir);
    assert!(o.status.success(), "{:?}", text(&o));
    serde_json::from_str(&text(&o).0).unwrap()
}

#[test]
fn a_real_like_view_in_metres_with_a_table_needs_no_flags() {
    // the generator's real-like sensor as it is (metres, binary PCD with rgb, σ 0.8 mm, 2.2 mm
    // spacing, a table) as a saddle from 35° elevation: units, the table's band, the radii and
    // the points a side all come from the scan (issue 11 item 6)
    let d = tempfile::tempdir().unwrap();
    let sets = ["joint=saddle", "clamps=0", "view_elevation_deg=35"].map(String::from);
    synth_real_like(d.path(), "rl", 5, &sets);
    let o = run_saddle(d.path(), "rl", &[]);
    assert!(o.status.success(), "{:?}", text(&o));
    let e = eval(d.path(), "rl");
    let obs = &e["observed"];
    // measured: ME 0.032 / 0.045 / 0.032 mm, 0.90 of the visible truth, none outside it
    for axis in ["x", "y", "z"] {
        let me = obs["me_mm"][axis].as_f64().unwrap();
        assert!(me <= 0.8, "observed ME {axis} {me} mm");
    }
    let cov = obs["coverage_of_visible"].as_f64().unwrap();
    assert!(cov >= 0.85, "coverage of the visible truth {cov}");
    assert_eq!(obs["observed_not_visible"].as_f64(), Some(0.0), "{obs}");
}

#[test]
fn a_sparse_single_view_of_the_right_pipes_still_succeeds() {
    let d = tempfile::tempdir().unwrap();
    // 2.0–2.4 mm spacing: the stations' disc and points a side follow the density (6
    // spacings, 10 a side), so the visible third of the seam is measured
    for (name, seed, view) in [("a", SPARSE_A.0, SPARSE_A.1), ("b", SPARSE_B.0, SPARSE_B.1)] {
        single_view(d.path(), name, seed, false, view);
        let o = run_saddle(d.path(), name, &[]);
        assert!(o.status.success(), "{name}: {:?}", text(&o));
        let e = eval(d.path(), name);
        let mean = e["mean_3d_mm"].as_f64().unwrap();
        assert!(mean < 1.0, "{name}: mean error {mean} mm");
        let obs = &e["observed"];
        assert!(
            obs["coverage_of_visible"].as_f64().unwrap() > 0.5
                && obs["observed_not_visible"].as_f64() == Some(0.0),
            "{name}: {obs}"
        );
    }
}

/// Seeds and views (σ, spacing, distance, elevation, azimuth) of two right single views.
const SPARSE_A: (u64, [f64; 5]) = (2013, [0.71, 2.05, 550.0, 46.0, 324.0]);
const SPARSE_B: (u64, [f64; 5]) = (1002, [0.76, 2.42, 394.0, 34.0, 47.0]);
