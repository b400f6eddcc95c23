//! [`EvalReport`] for people (`table1`, laid out as the paper's Table 1) and for run reports
//! (`to_metrics`).
//!
//! Metric names (unit in brackets):
//!
//! | name | meaning |
//! |---|---|
//! | `me_x_mm`, `me_y_mm`, `me_z_mm` [mm] | per-axis max \|error\| over the samples (Table 1 ME) |
//! | `rmse_x_mm`, `rmse_y_mm`, `rmse_z_mm` [mm] | per-axis RMSE over the samples (Table 1 RMSE) |
//! | `mean_3d_mm`, `rmse_3d_mm`, `max_3d_mm` [mm] | 3-D distance of the samples to the truth |
//! | `coverage` [] | share of the truth length within `coverage_tolerance_mm` of the seam |
//! | `coverage_tolerance_mm` [mm] | that tolerance |
//! | `hausdorff_mm` [mm] | symmetric Hausdorff distance |
//! | `hausdorff_seam_to_truth_mm`, `hausdorff_truth_to_seam_mm` [mm] | its directed halves |
//! | `truth_length_mm`, `seam_length_mm` [mm] | curve lengths |
//! | `samples` [] | number of random samples |
//! | `seam_segments` [] | segments of a seam with a `segment` column (only then) |

use std::fmt;

use seamflow_core::value::Metrics;

use super::EvalReport;

impl EvalReport {
    /// Every figure as a named metric (names in the module doc).
    pub fn to_metrics(&self) -> Metrics {
        let mut m = Metrics::default();
        let mm = [
            ("me_x_mm", self.me_mm.x),
            ("me_y_mm", self.me_mm.y),
            ("me_z_mm", self.me_mm.z),
            ("rmse_x_mm", self.rmse_mm.x),
            ("rmse_y_mm", self.rmse_mm.y),
            ("rmse_z_mm", self.rmse_mm.z),
            ("mean_3d_mm", self.mean_3d_mm),
            ("rmse_3d_mm", self.rmse_3d_mm),
            ("max_3d_mm", self.max_3d_mm),
            ("coverage_tolerance_mm", self.coverage_tolerance_mm),
            ("hausdorff_mm", self.hausdorff_mm),
            (
                "hausdorff_seam_to_truth_mm",
                self.hausdorff_seam_to_truth_mm,
            ),
            (
                "hausdorff_truth_to_seam_mm",
                self.hausdorff_truth_to_seam_mm,
            ),
            ("truth_length_mm", self.truth_length_mm),
            ("seam_length_mm", self.seam_length_mm),
        ];
        for (name, v) in mm {
            m.insert(name, v, "mm");
        }
        m.insert("coverage", self.coverage, "");
        m.insert("samples", self.samples as f64, "");
        if !self.segments.is_empty() {
            m.insert("seam_segments", self.segments.len() as f64, "");
        }
        if let Some(o) = &self.observed {
            for (name, v) in [
                ("observed_me_x_mm", o.me_mm.x),
                ("observed_me_y_mm", o.me_mm.y),
                ("observed_me_z_mm", o.me_mm.z),
                ("observed_rmse_x_mm", o.rmse_mm.x),
                ("observed_rmse_y_mm", o.rmse_mm.y),
                ("observed_rmse_z_mm", o.rmse_mm.z),
                ("observed_max_3d_mm", o.max_3d_mm),
            ] {
                m.insert(name, v, "mm");
            }
            m.insert("observed_fraction", o.observed_fraction, "");
            m.insert("visible_fraction", o.visible_fraction, "");
            m.insert("observed_coverage_of_visible", o.coverage_of_visible, "");
            m.insert("observed_not_visible", o.observed_not_visible, "");
        }
        m
    }

    /// The report as text: Table 1's row (ME and RMSE per axis, mm), then the 3-D figures,
    /// coverage and Hausdorff distance.
    pub fn table1(&self) -> String {
        let mut s = String::new();
        s.push_str(&format!(
            "Seam vs. ground truth: {} random points on the seam (seed {}), errors in mm\n",
            self.samples, self.seed
        ));
        s.push_str("   ME x    ME y    ME z  RMSE x  RMSE y  RMSE z\n");
        s.push_str(&format!(
            "{:7.3} {:7.3} {:7.3} {:7.3} {:7.3} {:7.3}\n",
            self.me_mm.x,
            self.me_mm.y,
            self.me_mm.z,
            self.rmse_mm.x,
            self.rmse_mm.y,
            self.rmse_mm.z
        ));
        s.push_str(&format!(
            "3-D distance: mean {:.3} mm, RMSE {:.3} mm, max {:.3} mm\n",
            self.mean_3d_mm, self.rmse_3d_mm, self.max_3d_mm
        ));
        s.push_str(&format!(
            "Coverage: {:.1} % of the truth curve ({:.1} mm{}) within {} mm of the seam ({:.1} mm{})\n",
            100.0 * self.coverage,
            self.truth_length_mm,
            if self.truth_closed { ", closed" } else { ", open" },
            self.coverage_tolerance_mm,
            self.seam_length_mm,
            if self.seam_closed { ", closed" } else { ", open" },
        ));
        s.push_str(&format!(
            "Hausdorff distance: {:.3} mm (seam→truth {:.3} mm, truth→seam {:.3} mm; ±{} mm)\n",
            self.hausdorff_mm,
            self.hausdorff_seam_to_truth_mm,
            self.hausdorff_truth_to_seam_mm,
            self.hausdorff_resolution_mm
        ));
        if !self.segments.is_empty() {
            let parts: Vec<String> = self
                .segments
                .iter()
                .enumerate()
                .map(|(k, g)| {
                    format!(
                        "#{k} {} points, {:.1} mm, {} samples",
                        g.points, g.length_mm, g.samples
                    )
                })
                .collect();
            s.push_str(&format!(
                "Segments: {}, each its own curve (the gaps between them not sampled): {}\n",
                self.segments.len(),
                parts.join("; ")
            ));
        }
        if let Some(o) = &self.observed {
            s.push_str(&format!(
                "Observed: {:.1} % of the seam marked observed, {:.1} % of the truth visible; \
                 observed points ME {:.3} / {:.3} / {:.3} mm, RMSE {:.3} / {:.3} / {:.3} mm \
                 (x / y / z), max {:.3} mm\n",
                100.0 * o.observed_fraction,
                100.0 * o.visible_fraction,
                o.me_mm.x,
                o.me_mm.y,
                o.me_mm.z,
                o.rmse_mm.x,
                o.rmse_mm.y,
                o.rmse_mm.z,
                o.max_3d_mm
            ));
            s.push_str(&format!(
                "Observed coverage: {:.1} % of the visible truth within {} mm of an observed \
                 point; {:.1} % of the observed seam lies over {} mm from any visible truth\n",
                100.0 * o.coverage_of_visible,
                self.coverage_tolerance_mm,
                100.0 * o.observed_not_visible,
                self.coverage_tolerance_mm + o.slack_mm
            ));
        }
        s
    }
}

impl fmt::Display for EvalReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.table1())
    }
}

#[cfg(test)]
mod tests {
    use super::super::Axes;
    use super::*;

    fn report() -> EvalReport {
        EvalReport {
            samples: 300,
            seed: 1,
            me_mm: Axes {
                x: 0.46,
                y: 0.49,
                z: 0.56,
            },
            rmse_mm: Axes {
                x: 0.18,
                y: 0.23,
                z: 0.21,
            },
            mean_3d_mm: 0.3,
            rmse_3d_mm: 0.35,
            max_3d_mm: 0.7,
            coverage: 0.987,
            coverage_tolerance_mm: 1.0,
            hausdorff_mm: 1.25,
            hausdorff_seam_to_truth_mm: 0.7,
            hausdorff_truth_to_seam_mm: 1.25,
            hausdorff_resolution_mm: 0.025,
            truth_length_mm: 612.3,
            seam_length_mm: 600.0,
            truth_closed: true,
            seam_closed: true,
            segments: Vec::new(),
            observed: None,
        }
    }

    #[test]
    fn table1_lays_out_the_papers_columns() {
        let t = report().table1();
        let lines: Vec<&str> = t.lines().collect();
        assert_eq!(
            lines[1]
                .split_whitespace()
                .collect::<Vec<_>>()
                .chunks(2)
                .count(),
            6
        );
        assert_eq!(lines[2], "  0.460   0.490   0.560   0.180   0.230   0.210");
        assert!(t.contains("98.7 % of the truth curve (612.3 mm, closed)"));
        assert!(t.contains("Hausdorff distance: 1.250 mm"));
    }

    #[test]
    fn metrics_have_names_and_units() {
        let m = report().to_metrics();
        assert_eq!(m.get("me_y_mm"), Some(0.49));
        assert_eq!(m.get("rmse_z_mm"), Some(0.21));
        assert_eq!(m.values["coverage"].unit, "");
        assert_eq!(m.values["hausdorff_mm"].unit, "mm");
        assert_eq!(m.values.len(), 17);
    }
}
