//! The named benchmark cases: the geometry mix issue 4's targets ask for (tees, 45° and 60°
//! laterals, eccentric nozzles, r/R from 0.3 to 0.95, σ from 0.02 to 0.2 mm, tack welds, fit-up
//! gaps, ovality, random poses, a table, few views), and a smaller quick subset for
//! integration tests. Each case's seed is derived from the suite seed and the case's name, so a
//! case does not change when others are added.

use super::config::{PoseMode, SynthConfig};
use seamflow_core::rng::stream_seed;

/// DN100 (114.3 mm OD) main pipe radius.
const R100: f64 = 57.15;

fn case(seed: u64, name: &str, f: impl FnOnce(&mut SynthConfig)) -> (String, SynthConfig) {
    let mut c = SynthConfig {
        target_points: 400_000,
        seed: stream_seed(seed, name),
        ..SynthConfig::default()
    };
    f(&mut c);
    (name.to_string(), c)
}

/// The full suite (18 cases), deterministic per `seed`.
pub fn suite(seed: u64) -> Vec<(String, SynthConfig)> {
    vec![
        // DN100 × DN50 tee, the defaults.
        case(seed, "tee_r053", |_| {}),
        case(seed, "tee_r030_s002", |c| {
            c.branch_radius = 0.30 * R100;
            c.noise_sigma = 0.02;
            c.target_points = 300_000;
        }),
        case(seed, "tee_r080_s010", |c| {
            c.main_radius = 50.0;
            c.branch_radius = 40.0;
            c.noise_sigma = 0.10;
        }),
        case(seed, "tee_r095", |c| {
            c.branch_radius = 0.95 * R100;
            c.views = 6;
            c.view_elevation_deg = 45.0;
            c.target_points = 500_000;
        }),
        case(seed, "lateral45_r053", |c| {
            c.axis_angle_deg = 45.0;
            c.branch_length = 200.0;
        }),
        case(seed, "lateral45_r080_s015", |c| {
            c.axis_angle_deg = 45.0;
            c.branch_radius = 0.80 * R100;
            c.noise_sigma = 0.15;
            c.main_length = 400.0;
            c.branch_length = 220.0;
            c.views = 5;
        }),
        case(seed, "lateral60_r070_s010", |c| {
            c.axis_angle_deg = 60.0;
            c.branch_radius = 40.0;
            c.noise_sigma = 0.10;
        }),
        case(seed, "eccentric_tee", |c| {
            c.branch_radius = 25.0;
            c.axis_offset = 25.0;
        }),
        case(seed, "eccentric_lateral60", |c| {
            c.main_radius = 80.0;
            c.branch_radius = 30.0;
            c.axis_offset = -35.0;
            c.axis_angle_deg = 60.0;
            c.noise_sigma = 0.08;
            c.view_distance = 500.0;
        }),
        case(seed, "tee_tacks", |c| {
            c.tacks = 4;
        }),
        case(seed, "tee_gap10_s010", |c| {
            c.gap = 1.0;
            c.noise_sigma = 0.10;
        }),
        case(seed, "oval_tee_r070", |c| {
            c.branch_radius = 40.0;
            c.ovality = 0.015;
            c.ovality_angle_deg = 30.0;
        }),
        case(seed, "tee_r060_s020_outliers", |c| {
            c.branch_radius = 0.60 * R100;
            c.noise_sigma = 0.20;
            c.outlier_fraction = 0.01;
        }),
        case(seed, "tee_two_views", |c| {
            c.views = 2;
            c.view_azimuth_span_deg = 150.0;
            c.target_points = 250_000;
        }),
        case(seed, "tee_dn200_dn100", |c| {
            c.main_radius = 109.55;
            c.branch_radius = R100;
            c.main_length = 500.0;
            c.branch_length = 250.0;
            c.view_distance = 600.0;
            c.fov_deg = 35.0;
            c.target_points = 500_000;
        }),
        case(seed, "lateral60_defects", |c| {
            c.axis_angle_deg = 60.0;
            c.branch_radius = 35.0;
            c.axis_offset = 5.0;
            c.tacks = 3;
            c.gap = 0.5;
            c.ovality = 0.01;
            c.ovality_angle_deg = 75.0;
            c.noise_sigma = 0.15;
        }),
        case(seed, "tee_r095_tacks_gap", |c| {
            c.branch_radius = 0.95 * R100;
            c.tacks = 3;
            c.gap = 0.5;
            c.noise_sigma = 0.10;
            c.views = 6;
            c.view_elevation_deg = 45.0;
            c.target_points = 500_000;
        }),
        case(seed, "tee_identity_no_table", |c| {
            c.pose = PoseMode::Identity;
            c.table = false;
            c.outlier_fraction = 0.0;
        }),
    ]
}

/// Names of the [`suite`] cases in [`quick_suite`].
pub const QUICK: [&str; 5] = [
    "tee_r053",
    "lateral45_r053",
    "eccentric_tee",
    "tee_r095_tacks_gap",
    "oval_tee_r070",
];

/// A quick subset for integration tests: [`QUICK`]'s cases at about 120k points.
pub fn quick_suite(seed: u64) -> Vec<(String, SynthConfig)> {
    suite(seed)
        .into_iter()
        .filter(|(name, _)| QUICK.contains(&name.as_str()))
        .map(|(name, mut c)| {
            c.target_points = 120_000;
            (name, c)
        })
        .collect()
}
