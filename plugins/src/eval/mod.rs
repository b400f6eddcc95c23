//! Evaluation of an extracted seam against ground truth (paper §4.3, Table 1; METHOD.md §8).
//!
//! The paper's protocol: `samples` (300) random points on the extracted curve, uniform by arc
//! length and seeded; for each, the nearest point of the truth curve (exact point-to-segment
//! projection, [`index::CurveIndex`]); the error vector `e = seam point - truth point`; per axis
//! the maximum `|e|` (ME) and the RMSE. Per-axis figures alone reward a curve that covers only
//! part of the seam, so the report adds 3-D distance statistics, the coverage (share of the
//! truth curve's length within `coverage_tolerance_mm` of the seam) and the symmetric
//! Hausdorff distance between the two curves. Everything is in mm.
//!
//! A seam with a `segment` attribute ("observed only": the measured stretches) is evaluated as
//! that many open curves ([`index`]): no sample, length, coverage or nearest point on the
//! gaps between them; the report counts points, length and samples per segment.
//!
//! - [`evaluate`]: the protocol on two polylines; [`eval_files`]: the same on two CSV files
//!   (what `seamflow eval --truth T --seam S [--json]` calls).
//! - [`EvalReport`]: `table1()` for people, `serde` for `--json`, `to_metrics()` for reports.
//! - [`csv`]: the curve CSV format. [`stage`]: the `EvaluateAgainstTruth` stage.

pub mod csv;
pub mod index;
pub mod observed;
pub mod report;
pub mod stage;

use std::path::{Path, PathBuf};

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;
use seamflow_core::rng::{Random, SplitMix64};
use seamflow_core::value::Polyline;
use seamflow_core::value::attributes::SEGMENT;
use serde::{Deserialize, Serialize};

pub use csv::{ClosedMode, read_curve_csv, read_curve_csv_with, write_curve_csv};
pub use index::CurveIndex;
pub use observed::ObservedReport;
pub use stage::EvaluateAgainstTruth;

/// Why an evaluation could not be made.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}:{line}: {msg}", path.display())]
    Parse {
        path: PathBuf,
        line: usize,
        msg: String,
    },
    #[error("{}: {msg}", path.display())]
    File { path: PathBuf, msg: String },
    #[error("{which} curve: {msg}")]
    Curve { which: &'static str, msg: String },
    #[error("{0}")]
    Options(String),
}

impl EvalError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        EvalError::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// How to evaluate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalOptions {
    /// Random points on the extracted curve (the paper: 300).
    pub samples: usize,
    /// Seed of the sampling; the same seed gives the same report.
    pub seed: u64,
    /// Truth length within this distance of the seam counts as covered (mm).
    pub coverage_tolerance_mm: f64,
    /// Spacing of the dense samples for coverage and Hausdorff (mm); the Hausdorff distance
    /// is exact to within half of it.
    pub dense_step_mm: f64,
}

impl Default for EvalOptions {
    fn default() -> Self {
        Self {
            samples: 300,
            seed: 1,
            coverage_tolerance_mm: 1.0,
            dense_step_mm: 0.05,
        }
    }
}

impl EvalOptions {
    pub fn check(&self) -> Result<(), EvalError> {
        if self.samples == 0 {
            return Err(EvalError::Options("samples must be at least 1".into()));
        }
        if !(self.coverage_tolerance_mm.is_finite() && self.coverage_tolerance_mm > 0.0) {
            return Err(EvalError::Options(format!(
                "coverage tolerance must be > 0 mm (got {})",
                self.coverage_tolerance_mm
            )));
        }
        if !(self.dense_step_mm.is_finite() && self.dense_step_mm > 0.0) {
            return Err(EvalError::Options(format!(
                "dense step must be > 0 mm (got {})",
                self.dense_step_mm
            )));
        }
        Ok(())
    }
}

/// Per-axis values (mm).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Axes {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

impl From<Vector3<f64>> for Axes {
    fn from(v: Vector3<f64>) -> Self {
        Self {
            x: v.x,
            y: v.y,
            z: v.z,
        }
    }
}

/// One segment of a segmented seam ([`EvalReport::segments`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SegmentReport {
    /// Its points (consecutive duplicates dropped), length (mm) and random samples.
    pub points: usize,
    pub length_mm: f64,
    pub samples: usize,
}

/// The result of [`evaluate`]; all lengths in mm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    pub samples: usize,
    pub seed: u64,
    /// Per axis, the largest `|seam - nearest truth|` over the samples (Table 1's ME).
    pub me_mm: Axes,
    /// Per axis, the RMS of `seam - nearest truth` over the samples (Table 1's RMSE).
    pub rmse_mm: Axes,
    /// 3-D distance from the samples to the truth curve: mean, RMS, max.
    pub mean_3d_mm: f64,
    pub rmse_3d_mm: f64,
    pub max_3d_mm: f64,
    /// Share (0..1) of the truth curve's length within `coverage_tolerance_mm` of the seam.
    pub coverage: f64,
    pub coverage_tolerance_mm: f64,
    /// Symmetric Hausdorff distance, and its two directed halves.
    pub hausdorff_mm: f64,
    pub hausdorff_seam_to_truth_mm: f64,
    pub hausdorff_truth_to_seam_mm: f64,
    /// The Hausdorff distances are exact to within this (half the dense step).
    pub hausdorff_resolution_mm: f64,
    pub truth_length_mm: f64,
    pub seam_length_mm: f64,
    pub truth_closed: bool,
    pub seam_closed: bool,
    /// Per segment of a seam with a `segment` attribute, in order; empty otherwise.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub segments: Vec<SegmentReport>,
    /// The observed seam against the visible truth, when the seam has `observed` and the
    /// truth `visible` flags ([`observed`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub observed: Option<ObservedReport>,
}

/// Evaluate `seam` against `truth` by the paper's protocol plus the 3-D, coverage and
/// Hausdorff figures (see the module doc).
pub fn evaluate(
    truth: &Polyline,
    seam: &Polyline,
    opts: &EvalOptions,
) -> Result<EvalReport, EvalError> {
    opts.check()?;
    let t = CurveIndex::new(truth).map_err(|msg| EvalError::Curve {
        which: "truth",
        msg,
    })?;
    let s = CurveIndex::new(seam).map_err(|msg| EvalError::Curve { which: "seam", msg })?;

    // the paper's protocol: random points on the extracted curve
    let mut rng = SplitMix64::new(opts.seed);
    let positions: Vec<f64> = (0..opts.samples)
        .map(|_| rng.uniform() * s.length())
        .collect();
    let errors: Vec<Vector3<f64>> = positions
        .par_iter()
        .map_init(Vec::new, |buf, &pos| {
            let p = s.point_at(pos);
            p - t.nearest(&p, buf).point
        })
        .collect();
    let n = errors.len() as f64;
    let me = errors.iter().fold(Vector3::zeros(), |m, e| m.sup(&e.abs()));
    let sq = errors
        .iter()
        .fold(Vector3::zeros(), |m, e| m + e.component_mul(e));
    let rmse = (sq / n).map(f64::sqrt);
    let d3: Vec<f64> = errors.iter().map(|e| e.norm()).collect();
    let mean_3d = d3.iter().sum::<f64>() / n;
    let rmse_3d = (d3.iter().map(|d| d * d).sum::<f64>() / n).sqrt();
    let max_3d = d3.iter().copied().fold(0.0, f64::max);
    let segments = segment_reports(seam, &s, &positions);

    // dense figures
    let step = opts.dense_step_mm;
    let index::Dense {
        ends: t_ends,
        mids: t_mids,
    } = t.dense(step);
    let s_ends = s.dense(step).ends;
    // summing the uncovered part makes a fully covered curve score exactly 1
    let uncovered: f64 = t_mids
        .par_iter()
        .map_init(Vec::new, |buf, (p, w)| {
            if s.nearest(p, buf).distance <= opts.coverage_tolerance_mm {
                0.0
            } else {
                *w
            }
        })
        .sum();
    let coverage = (1.0 - uncovered / t.length()).clamp(0.0, 1.0);
    let h_st = directed_hausdorff(&s, &s_ends, &t, step);
    let h_ts = directed_hausdorff(&t, &t_ends, &s, step);

    Ok(EvalReport {
        samples: opts.samples,
        seed: opts.seed,
        me_mm: me.into(),
        rmse_mm: rmse.into(),
        mean_3d_mm: mean_3d,
        rmse_3d_mm: rmse_3d,
        max_3d_mm: max_3d,
        coverage,
        coverage_tolerance_mm: opts.coverage_tolerance_mm,
        hausdorff_mm: h_st.max(h_ts),
        hausdorff_seam_to_truth_mm: h_st,
        hausdorff_truth_to_seam_mm: h_ts,
        hausdorff_resolution_mm: step / 2.0,
        truth_length_mm: t.length(),
        seam_length_mm: s.length(),
        truth_closed: t.closed(),
        seam_closed: s.closed(),
        segments,
        observed: observed::evaluate_observed(truth, seam, &t, &s, opts),
    })
}

/// Points, length and samples per segment of a seam with a `segment` attribute.
fn segment_reports(seam: &Polyline, s: &CurveIndex, positions: &[f64]) -> Vec<SegmentReport> {
    if seam.attrs.scalars(SEGMENT).is_none() {
        return Vec::new();
    }
    let mut out: Vec<SegmentReport> = (0..s.runs())
        .map(|k| SegmentReport {
            points: s.run_points(k),
            length_mm: s.run_length(k),
            samples: 0,
        })
        .collect();
    for &pos in positions {
        out[s.run_of(s.segment_at(pos))].samples += 1;
    }
    out
}

/// `sup_{a ∈ A} dist(a, B)` from dense samples of `A` (every vertex included), refined by a
/// golden-section search around the largest few. Distance to `B` is 1-Lipschitz along `A`, so
/// the sampled maximum is within `step / 2` of the supremum and never above it.
fn directed_hausdorff(
    a: &CurveIndex,
    samples: &[(f64, Point3<f64>)],
    b: &CurveIndex,
    step: f64,
) -> f64 {
    let d: Vec<f64> = samples
        .par_iter()
        .map_init(Vec::new, |buf, (_, p)| b.nearest(p, buf).distance)
        .collect();
    let mut order: Vec<usize> = (0..d.len()).collect();
    let top = order.len().min(8);
    order.select_nth_unstable_by(top.saturating_sub(1), |&i, &j| d[j].total_cmp(&d[i]));
    let mut best = d.iter().copied().fold(0.0, f64::max);
    let mut buf = Vec::new();
    let mut dist_at = |s: f64| b.nearest(&a.point_at(s), &mut buf).distance;
    const G: f64 = 0.618_033_988_749_894_9;
    for &i in &order[..top] {
        let s0 = samples[i].0;
        let (mut lo, mut hi) = (s0 - step, s0 + step);
        if !a.closed() {
            lo = lo.max(0.0);
            hi = hi.min(a.length());
        }
        let (mut x1, mut x2) = (hi - G * (hi - lo), lo + G * (hi - lo));
        let (mut f1, mut f2) = (dist_at(x1), dist_at(x2));
        for _ in 0..40 {
            if f1 < f2 {
                lo = x1;
                x1 = x2;
                f1 = f2;
                x2 = lo + G * (hi - lo);
                f2 = dist_at(x2);
            } else {
                hi = x2;
                x2 = x1;
                f2 = f1;
                x1 = hi - G * (hi - lo);
                f1 = dist_at(x1);
            }
        }
        best = best.max(f1).max(f2);
    }
    best
}

/// Read both curves from CSV and evaluate: the library half of `seamflow eval`.
pub fn eval_files(truth: &Path, seam: &Path, opts: &EvalOptions) -> Result<EvalReport, EvalError> {
    let t = read_curve_csv(truth)?;
    let s = read_curve_csv(seam)?;
    evaluate(&t, &s, opts)
}

#[cfg(test)]
mod tests {
    use std::f64::consts::TAU;

    use super::*;

    fn circle(n: usize, r: f64, z: f64) -> Polyline {
        let pts = (0..n)
            .map(|i| {
                let a = TAU * i as f64 / n as f64;
                Point3::new(r * a.cos(), r * a.sin(), z)
            })
            .collect();
        Polyline::new(pts, true)
    }

    #[test]
    fn identical_curves_score_zero_and_full_coverage() {
        let c = circle(720, 50.0, 3.0);
        let r = evaluate(&c, &c, &EvalOptions::default()).unwrap();
        assert!(r.max_3d_mm < 1e-12 && r.hausdorff_mm < 1e-12);
        assert!(r.me_mm.x < 1e-12 && r.me_mm.y < 1e-12 && r.me_mm.z < 1e-12);
        assert!(r.rmse_mm.x < 1e-12 && r.rmse_3d_mm < 1e-12);
        assert_eq!(r.coverage, 1.0);
        assert_eq!(r.samples, 300);
        assert!(r.truth_closed && r.seam_closed);
    }

    #[test]
    fn concentric_circles_are_0_2_mm_apart() {
        // truth R = 50, seam R = 50.2, coplanar; polygons of 3600 vertices at equal angles,
        // so every distance lies in [0.2 cos(π/3600), 0.2] = 0.2 - [0, 7.6e-8]
        let truth = circle(3600, 50.0, 0.0);
        let seam = circle(3600, 50.2, 0.0);
        let r = evaluate(&truth, &seam, &EvalOptions::default()).unwrap();
        for v in [r.mean_3d_mm, r.rmse_3d_mm, r.max_3d_mm, r.hausdorff_mm] {
            assert!((v - 0.2).abs() < 1e-6, "{r:#?}");
        }
        assert!((r.hausdorff_seam_to_truth_mm - 0.2).abs() < 1e-6);
        assert!((r.hausdorff_truth_to_seam_mm - 0.2).abs() < 1e-6);
        // the error is radial: in-plane axes share it, z has none
        assert!(r.me_mm.z < 1e-12 && r.rmse_mm.z < 1e-12);
        assert!(r.me_mm.x <= 0.2 + 1e-9 && r.me_mm.x > 0.199);
        let inplane = (r.rmse_mm.x.powi(2) + r.rmse_mm.y.powi(2)).sqrt();
        assert!((inplane - r.rmse_3d_mm).abs() < 1e-9);
        assert_eq!(r.coverage, 1.0);
    }

    #[test]
    fn translated_line_gives_per_axis_errors() {
        // truth along x; the seam shifted by (0, 0.3, -0.4): the nearest truth point is the
        // foot of the perpendicular, so e = (0, 0.3, -0.4) at every sample
        let truth = Polyline::new(
            (0..=100).map(|i| Point3::new(i as f64, 0.0, 0.0)).collect(),
            false,
        );
        let seam = Polyline::new(
            (0..=20)
                .map(|i| Point3::new(5.0 * i as f64, 0.3, -0.4))
                .collect(),
            false,
        );
        let r = evaluate(&truth, &seam, &EvalOptions::default()).unwrap();
        assert!(r.me_mm.x < 1e-12);
        assert!((r.me_mm.y - 0.3).abs() < 1e-12 && (r.me_mm.z - 0.4).abs() < 1e-12);
        assert!((r.rmse_mm.y - 0.3).abs() < 1e-12 && (r.rmse_mm.z - 0.4).abs() < 1e-12);
        assert!((r.mean_3d_mm - 0.5).abs() < 1e-12 && (r.hausdorff_mm - 0.5).abs() < 1e-9);
        // and a circle lifted out of its plane by 0.25: pure z error
        let r = evaluate(
            &circle(1000, 40.0, 0.0),
            &circle(1000, 40.0, 0.25),
            &EvalOptions::default(),
        )
        .unwrap();
        assert!(r.me_mm.x < 1e-9 && r.me_mm.y < 1e-9);
        assert!((r.me_mm.z - 0.25).abs() < 1e-12 && (r.rmse_mm.z - 0.25).abs() < 1e-12);
    }

    #[test]
    fn half_covered_seam() {
        // the seam is the exact upper half of the truth circle
        let truth = circle(3600, 50.0, 0.0);
        let half = Polyline::new(truth.points[..=1800].to_vec(), false);
        let r = evaluate(&truth, &half, &EvalOptions::default()).unwrap();
        // the truth within 1 mm of the half-circle: the half plus ~1 mm past each end
        let want = 0.5 + 2.0 * 1.0 / (TAU * 50.0);
        assert!((r.coverage - want).abs() < 1e-3, "coverage {}", r.coverage);
        // the per-axis errors see nothing wrong: that is why coverage is reported
        assert!(r.max_3d_mm < 1e-9);
        // truth → seam: the truth point farthest from the upper half is (0, -50), 50√2 from
        // both ends of the half
        assert!((r.hausdorff_truth_to_seam_mm - 50.0 * 2f64.sqrt()).abs() < 1e-3);
        assert!(r.hausdorff_seam_to_truth_mm < 1e-9);
    }

    #[test]
    fn deterministic_per_seed() {
        let truth = circle(500, 30.0, 0.0);
        let pts: Vec<Point3<f64>> = (0..97)
            .map(|i| {
                let a = TAU * i as f64 / 97.0;
                let r = 30.0 + 0.3 * (5.0 * a).sin();
                Point3::new(r * a.cos(), r * a.sin(), 0.2 * (3.0 * a).cos())
            })
            .collect();
        let seam = Polyline::new(pts, true);
        let o = |seed| EvalOptions {
            seed,
            ..EvalOptions::default()
        };
        let a = evaluate(&truth, &seam, &o(7)).unwrap();
        let b = evaluate(&truth, &seam, &o(7)).unwrap();
        let c = evaluate(&truth, &seam, &o(8)).unwrap();
        assert_eq!(a, b);
        assert_ne!(a.rmse_mm, c.rmse_mm);
        // seed-independent figures agree
        assert_eq!(a.coverage, c.coverage);
        assert_eq!(a.hausdorff_mm, c.hausdorff_mm);
    }

    #[test]
    fn bad_inputs_are_errors() {
        let c = circle(10, 1.0, 0.0);
        let one = Polyline::new(vec![Point3::origin()], false);
        let e = evaluate(&one, &c, &EvalOptions::default()).unwrap_err();
        assert!(e.to_string().starts_with("truth curve:"), "{e}");
        let e = evaluate(&c, &one, &EvalOptions::default()).unwrap_err();
        assert!(e.to_string().starts_with("seam curve:"), "{e}");
        let bad = EvalOptions {
            samples: 0,
            ..EvalOptions::default()
        };
        assert!(evaluate(&c, &c, &bad).is_err());
        let bad = EvalOptions {
            coverage_tolerance_mm: f64::NAN,
            ..EvalOptions::default()
        };
        assert!(evaluate(&c, &c, &bad).is_err());
    }

    #[test]
    fn eval_files_reads_both_csvs() {
        let dir = tempfile::tempdir().unwrap();
        let (tp, sp) = (dir.path().join("truth.csv"), dir.path().join("seam.csv"));
        write_curve_csv(&tp, &circle(400, 20.0, 0.0)).unwrap();
        write_curve_csv(&sp, &circle(400, 20.1, 0.0)).unwrap();
        let r = eval_files(&tp, &sp, &EvalOptions::default()).unwrap();
        assert!((r.max_3d_mm - 0.1).abs() < 1e-4 && r.seam_closed);
        let json = serde_json::to_value(&r).unwrap();
        assert!(json["me_mm"]["x"].is_number() && json["coverage"] == 1.0);
        let e = eval_files(&dir.path().join("nope.csv"), &sp, &EvalOptions::default());
        assert!(e.unwrap_err().to_string().contains("nope.csv"));
    }

    #[test]
    fn saddle_key_points_through_spline_and_resampling() {
        // the tee's seam: main pipe y² + z² = R², branch x² + y² = r²
        let (big, small) = (50.0, 30.0);
        let saddle = |a: f64| {
            let (x, y) = (small * a.cos(), small * a.sin());
            Point3::new(x, y, (big * big - y * y).sqrt())
        };
        let truth = Polyline::new(
            (0..36000)
                .map(|i| saddle(TAU * i as f64 / 36000.0))
                .collect(),
            true,
        );
        // measured (0.1 mm resampling, so the polyline's own chord error is ~4e-5 mm):
        // 12 key points → max 0.040 mm, 18 → 0.017 mm, 36 → 0.001 mm. At a 1 mm step the
        // chords alone cost s²κ/8 ≈ 0.004 mm on this r = 30 branch.
        for (keys, lo, hi) in [(12, 0.02, 0.06), (36, 0.0, 0.002)] {
            let kp: Vec<_> = (0..keys)
                .map(|i| saddle(TAU * i as f64 / keys as f64))
                .collect();
            let fit = crate::curves::interpolate_closed(&kp).unwrap();
            let seam = crate::curves::resample(&fit.spline, 0.1, None)
                .unwrap()
                .polyline;
            let r = evaluate(&truth, &seam, &EvalOptions::default()).unwrap();
            assert!(r.max_3d_mm > lo && r.max_3d_mm < hi, "{keys} keys: {r:#?}");
            assert!(r.hausdorff_mm < hi + 0.001, "{keys} keys: {r:#?}");
            assert_eq!(r.coverage, 1.0);
            // lengths agree to about the error (12 keys: 0.047 mm of 193.6 mm)
            let dl = (r.seam_length_mm - r.truth_length_mm).abs();
            assert!(dl < 1.5 * hi, "{keys} keys: length differs by {dl}");
        }
    }

    /// `seam` with `segment` values `ids` per point.
    fn segmented(points: Vec<Point3<f64>>, ids: &[f64]) -> Polyline {
        let mut p = Polyline::new(points, false);
        p.attrs.set_scalars(SEGMENT, ids.to_vec());
        p
    }

    #[test]
    fn segments_are_separate_open_curves_not_joined_across_the_gap() {
        // truth: the x axis 0..100 mm; the seam: [0, 30] and [70, 100] on it, two segments.
        // Joined, the jump from 30 to 70 would lie on the truth: coverage 1 and length 100.
        let truth = Polyline::new(
            (0..=100).map(|i| Point3::new(i as f64, 0.0, 0.0)).collect(),
            false,
        );
        let pts: Vec<Point3<f64>> = (0..=30)
            .chain(70..=100)
            .map(|i| Point3::new(i as f64, 0.0, 0.0))
            .collect();
        let ids: Vec<f64> = (0..62).map(|i| if i <= 30 { 0.0 } else { 1.0 }).collect();
        let seam = segmented(pts, &ids);
        let r = evaluate(&truth, &seam, &EvalOptions::default()).unwrap();
        assert!(
            (r.seam_length_mm - 60.0).abs() < 1e-12,
            "{}",
            r.seam_length_mm
        );
        // covered within 1 mm: [0, 31] and [69, 100] of 100 mm (dense pieces of 0.05 mm)
        assert!((r.coverage - 0.62).abs() < 1e-3, "coverage {}", r.coverage);
        // the truth point farthest from the seam: x = 50, 20 mm from either end
        assert!((r.hausdorff_truth_to_seam_mm - 20.0).abs() < 1e-6, "{r:#?}");
        assert!(!r.seam_closed);
        assert_eq!(r.segments.len(), 2);
        assert_eq!((r.segments[0].points, r.segments[1].points), (31, 31));
        assert!((r.segments[0].length_mm - 30.0).abs() < 1e-12);
        assert!((r.segments[1].length_mm - 30.0).abs() < 1e-12);
        assert_eq!(r.segments[0].samples + r.segments[1].samples, 300);
        // the samples are uniform by arc length over the two equal stretches: about half each
        assert!(r.segments[0].samples.abs_diff(150) < 40, "{:?}", r.segments);
        assert_eq!(r.to_metrics().get("seam_segments"), Some(2.0));
        assert!(r.table1().contains("Segments: 2"));
        // the same points read as one curve: the joined (wrong) figures
        let joined = evaluate(
            &truth,
            &Polyline::new(seam.points.clone(), false),
            &EvalOptions::default(),
        )
        .unwrap();
        assert!((joined.seam_length_mm - 100.0).abs() < 1e-12 && joined.coverage == 1.0);
        assert!(joined.segments.is_empty());
    }

    #[test]
    fn errors_of_a_segmented_arc_seam_are_the_arcs_own() {
        // truth: circle R 50; seam: the arcs 0..90° and 180..270° of it exactly (same
        // vertices), two segments. Joined, the chord from 90° to 180° would be sampled: it
        // lies up to 50 (1 − cos 45°) = 14.64 mm inside the circle.
        let truth = circle(3600, 50.0, 0.0);
        let pts: Vec<Point3<f64>> = truth.points[..=900]
            .iter()
            .chain(&truth.points[1800..=2700])
            .copied()
            .collect();
        let ids: Vec<f64> = (0..pts.len())
            .map(|i| if i <= 900 { 0.0 } else { 1.0 })
            .collect();
        let seam = segmented(pts, &ids);
        let r = evaluate(&truth, &seam, &EvalOptions::default()).unwrap();
        assert!(r.max_3d_mm < 1e-9 && r.rmse_3d_mm < 1e-9, "{r:#?}");
        assert!(r.me_mm.x < 1e-9 && r.me_mm.y < 1e-9 && r.hausdorff_seam_to_truth_mm < 1e-9);
        // each arc a 900-gon quarter of the 3600-gon circle
        let quarter = 900.0 * 2.0 * 50.0 * (std::f64::consts::PI / 3600.0).sin();
        assert!((r.seam_length_mm - 2.0 * quarter).abs() < 1e-9);
        // half the loop plus 1 mm beyond each of the four ends
        let want = 0.5 + 4.0 * 1.0 / (TAU * 50.0);
        assert!((r.coverage - want).abs() < 1e-3, "coverage {}", r.coverage);
        let joined = evaluate(
            &truth,
            &Polyline::new(seam.points.clone(), false),
            &EvalOptions::default(),
        )
        .unwrap();
        assert!(joined.max_3d_mm > 14.0, "{}", joined.max_3d_mm);
        // through the CSV files, `segment` column and all
        let dir = tempfile::tempdir().unwrap();
        let (tp, sp) = (dir.path().join("truth.csv"), dir.path().join("seam.csv"));
        write_curve_csv(&tp, &truth).unwrap();
        write_curve_csv(&sp, &seam).unwrap();
        let f = eval_files(&tp, &sp, &EvalOptions::default()).unwrap();
        assert_eq!(f, r);
    }

    #[test]
    fn bad_segments_are_refused() {
        let p = |n: usize| {
            (0..n)
                .map(|i| Point3::new(i as f64, 0.0, 0.0))
                .collect::<Vec<_>>()
        };
        let truth = Polyline::new(p(10), false);
        // a segment of one point has no length to sample
        let lone = segmented(p(4), &[0.0, 0.0, 0.0, 1.0]);
        let e = evaluate(&truth, &lone, &EvalOptions::default())
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("seam curve:") && e.contains("segment 1"),
            "{e}"
        );
        let down = segmented(p(4), &[0.0, 1.0, 1.0, 0.0]);
        let e = evaluate(&truth, &down, &EvalOptions::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("must not decrease"), "{e}");
        let mut closed = segmented(p(4), &[0.0, 0.0, 1.0, 1.0]);
        closed.closed = true;
        let e = evaluate(&truth, &closed, &EvalOptions::default())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("closed curve is one piece") && e.contains("2 segments"),
            "{e}"
        );
        // one segment may be a closed loop
        let mut c = circle(100, 10.0, 0.0);
        c.attrs.set_scalars(SEGMENT, vec![0.0; 100]);
        let r = evaluate(&c, &c, &EvalOptions::default()).unwrap();
        assert!(r.seam_closed && r.segments.len() == 1 && r.coverage == 1.0);
        assert!((r.segments[0].length_mm - r.seam_length_mm).abs() < 1e-12);
    }
}
