//! Lines for the sector key points (paper §3.3): seeded RANSAC in a sector's mid-plane, a
//! least-squares refit with an in-sector angle term, and 3-D line intersection.
//!
//! **Coordinates.** A sector's points are rotated about the branch axis into the sector's
//! mid half-plane: each point becomes `x = (ρ, t)` (distance from the branch axis, position
//! along it) plus its angle offset ψ from the sector's middle. Without the rotation a sector
//! is a patch a few millimetres long along the seam and a few across, through which a "line"
//! has no preferred direction; rotated, each of the two surfaces is a thin 1-D profile — the
//! branch wall a vertical line ρ ≈ r, the main pipe a line that meets it at the seam.
//!
//! **In-sector angle term.** The seam climbs or falls across a sector (on a tee at r/R = 0.53
//! by up to 0.4 mm over 5°; far more at r → R). Rotated into one plane, the main-pipe profile
//! smears by that much. The refit therefore models each side as `n · (x − c − b ψ) = 0`: a
//! line at ψ = 0 (the sector's middle, where the key point is placed) whose offset along its
//! normal drifts linearly with ψ (see [`Line2::fit`]).

use nalgebra::{Matrix2, Point3, SymmetricEigen, Vector2, Vector3};

use seamflow_core::rng::{Random, SplitMix64};

use crate::ransac::{self, Budget, Model};

/// A point of a sector: mid-plane coordinates `(ρ, t)` and in-sector angle ψ (radians).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SectorPoint {
    pub x: Vector2<f64>,
    pub psi: f64,
}

/// A line of the mid-plane with a linear drift in ψ: points `c + s d + b ψ`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Line2 {
    /// A point of the line at ψ = 0.
    pub c: Vector2<f64>,
    /// Unit direction.
    pub d: Vector2<f64>,
    /// Drift per radian of ψ.
    pub b: Vector2<f64>,
}

impl Line2 {
    /// Unit normal (d rotated by +90°).
    pub fn normal(&self) -> Vector2<f64> {
        Vector2::new(-self.d.y, self.d.x)
    }

    /// Signed distance of `p` from the line at its ψ.
    pub fn residual(&self, p: &SectorPoint) -> f64 {
        self.normal().dot(&(p.x - self.c - self.b * p.psi))
    }

    /// The line through two points (no drift); `None` if they coincide.
    pub fn through(a: &Vector2<f64>, b: &Vector2<f64>) -> Option<Self> {
        let d = b - a;
        let len = d.norm();
        (len > 1e-12).then(|| Self {
            c: *a,
            d: d / len,
            b: Vector2::zeros(),
        })
    }

    /// Least-squares refit to `pts` (at least 2), starting from direction `init`: minimises
    /// Σ (n · (x − c) − k ψ)² over the unit normal n, the offset and the drift k by
    /// alternating a regression of the normal offsets on ψ with a total-least-squares
    /// direction of the de-trended points (each step lowers the sum). Only the drift *normal*
    /// to the line is modelled: points can spread along the line and in ψ in any correlated
    /// way without making the direction ambiguous. `None` if degenerate.
    pub fn fit(pts: &[SectorPoint], drift: bool, init: &Vector2<f64>) -> Option<Self> {
        let n = pts.len();
        if n < 2 {
            return None;
        }
        let nf = n as f64;
        let xm = pts.iter().map(|p| p.x).sum::<Vector2<f64>>() / nf;
        let pm = pts.iter().map(|p| p.psi).sum::<f64>() / nf;
        let spp: f64 = pts.iter().map(|p| (p.psi - pm).powi(2)).sum();
        let drift = drift && n >= 3 && spp > 1e-18;
        let mut d = init.try_normalize(1e-12).unwrap_or(Vector2::x());
        let mut k = 0.0;
        for _ in 0..if drift { 4 } else { 1 } {
            let nrm = Vector2::new(-d.y, d.x);
            k = if drift {
                pts.iter()
                    .map(|p| nrm.dot(&(p.x - xm)) * (p.psi - pm))
                    .sum::<f64>()
                    / spp
            } else {
                0.0
            };
            let mut cov = Matrix2::zeros();
            for p in pts {
                let y = p.x - xm - nrm * (k * (p.psi - pm));
                cov += y * y.transpose();
            }
            if cov.trace() <= 1e-18 {
                return None;
            }
            let e = SymmetricEigen::new(cov);
            let i = if e.eigenvalues[0] >= e.eigenvalues[1] {
                0
            } else {
                1
            };
            d = e.eigenvectors.column(i).into_owned().normalize();
        }
        let nrm = Vector2::new(-d.y, d.x);
        if drift {
            k = pts
                .iter()
                .map(|p| nrm.dot(&(p.x - xm)) * (p.psi - pm))
                .sum::<f64>()
                / spp;
        }
        let b = nrm * k;
        Some(Self {
            c: xm - b * pm,
            d,
            b,
        })
    }

    /// Standard error (mm) of the line's normal offset at `at` (ψ = 0), from the residuals of
    /// the points `pts` it was fitted to: s² (1/n + (u − ū)²/Σ(u − ū)² + ψ̄²/Σ(ψ − ψ̄)²), u the
    /// position along the line, s² the residual variance (n − 3 degrees of freedom). The key
    /// point sits at one end of each strip, so the extrapolation term is what dominates.
    pub fn offset_sigma(&self, pts: &[SectorPoint], at: &Vector2<f64>) -> f64 {
        let n = pts.len();
        if n < 4 {
            return f64::INFINITY;
        }
        let nf = n as f64;
        let u: Vec<f64> = pts.iter().map(|p| self.d.dot(&(p.x - self.c))).collect();
        let um = u.iter().sum::<f64>() / nf;
        let pm = pts.iter().map(|p| p.psi).sum::<f64>() / nf;
        let suu: f64 = u.iter().map(|x| (x - um).powi(2)).sum();
        let spp: f64 = pts.iter().map(|p| (p.psi - pm).powi(2)).sum();
        let s2 = pts.iter().map(|p| self.residual(p).powi(2)).sum::<f64>() / (nf - 3.0);
        let uq = self.d.dot(&(at - self.c));
        let mut lev = 1.0 / nf;
        if suu > 1e-18 {
            lev += (uq - um).powi(2) / suu;
        }
        if spp > 1e-18 {
            lev += pm * pm / spp;
        }
        (s2 * lev).sqrt()
    }

    /// Intersection with `other` at ψ = 0 (in the plane); `None` when parallel.
    pub fn intersect(&self, other: &Line2) -> Option<Vector2<f64>> {
        let m = Matrix2::from_columns(&[self.d, -other.d]);
        let st = m.try_inverse()? * (other.c - self.c);
        Some(self.c + self.d * st.x)
    }

    /// Angle between the two lines' directions, in [0, π/2].
    pub fn angle_to(&self, other: &Line2) -> f64 {
        self.d.dot(&other.d).abs().min(1.0).acos()
    }
}

/// RANSAC settings for [`ransac_line`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RansacLine {
    /// Inlier distance (mm).
    pub threshold: f64,
    pub iterations: usize,
    pub min_inliers: usize,
}

/// A fitted line and its inliers (indices into the given points).
#[derive(Debug, Clone, PartialEq)]
pub struct LineFit {
    pub line: Line2,
    pub inliers: Vec<usize>,
}

/// The best line through `pts` by MSAC (RANSAC scoring Σ min(r², thr²), Torr & Zisserman
/// 2000) over `iterations` random point pairs from `rng`, then three rounds of least-squares
/// refit (with the ψ drift) on the inliers. `None` if it has fewer than `min_inliers`.
pub fn ransac_line(pts: &[SectorPoint], s: &RansacLine, rng: &mut SplitMix64) -> Option<LineFit> {
    let n = pts.len();
    if n < s.min_inliers.max(2) {
        return None;
    }
    let model = LineModel {
        pts,
        t2: s.threshold * s.threshold,
    };
    let (_, mut line) =
        ransac::run(&model, rng, &Budget::draws(s.iterations, LINE_BATCH)).best()?;
    let mut inliers = inliers_of(pts, &line, s.threshold);
    for _ in 0..3 {
        if inliers.len() < s.min_inliers.max(2) {
            return None;
        }
        let sel: Vec<SectorPoint> = inliers.iter().map(|&i| pts[i]).collect();
        line = Line2::fit(&sel, true, &line.d)?;
        inliers = inliers_of(pts, &line, s.threshold);
    }
    (inliers.len() >= s.min_inliers.max(2)).then_some(LineFit { line, inliers })
}

/// Hypotheses per scoring batch of [`ransac_line`] (no adaptive rule: any size gives the
/// same line).
const LINE_BATCH: usize = 64;

/// The sector line as a RANSAC [`Model`]: two distinct points, scored by minus the MSAC cost
/// Σ min(r², thr²).
struct LineModel<'a> {
    pts: &'a [SectorPoint],
    t2: f64,
}

impl Model for LineModel<'_> {
    type Hypothesis = Line2;

    fn draw(&self, rng: &mut SplitMix64) -> Option<Line2> {
        let n = self.pts.len();
        let i = rng.below(n);
        let mut j = rng.below(n - 1);
        if j >= i {
            j += 1;
        }
        Line2::through(&self.pts[i].x, &self.pts[j].x)
    }

    fn score(&self, batch: &[Line2]) -> Vec<f64> {
        batch
            .iter()
            .map(|line| {
                let nrm = line.normal();
                let cost: f64 = self
                    .pts
                    .iter()
                    .map(|p| nrm.dot(&(p.x - line.c)).powi(2).min(self.t2))
                    .sum();
                -cost
            })
            .collect()
    }
}

/// Indices of the points within `threshold` of `line`.
pub fn inliers_of(pts: &[SectorPoint], line: &Line2, threshold: f64) -> Vec<usize> {
    (0..pts.len())
        .filter(|&i| line.residual(&pts[i]).abs() <= threshold)
        .collect()
}

/// The shortest segment between two 3-D lines `p + s u` and `q + t v` (u, v unit): its
/// midpoint and length. `None` when the lines are parallel (within 1e-9 rad).
pub fn closest_midpoint(
    p: &Point3<f64>,
    u: &Vector3<f64>,
    q: &Point3<f64>,
    v: &Vector3<f64>,
) -> Option<(Point3<f64>, f64)> {
    let w = p - q;
    let (a, b, c) = (u.dot(u), u.dot(v), v.dot(v));
    let (d, e) = (u.dot(&w), v.dot(&w));
    let den = a * c - b * b;
    if den <= 1e-18 * a * c {
        return None;
    }
    let s = (b * e - c * d) / den;
    let t = (a * e - b * d) / den;
    let x = p + u * s;
    let y = q + v * t;
    Some((Point3::from((x.coords + y.coords) * 0.5), (x - y).norm()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sp(rho: f64, t: f64, psi: f64) -> SectorPoint {
        SectorPoint {
            x: Vector2::new(rho, t),
            psi,
        }
    }

    #[test]
    fn skew_lines_meet_at_the_midpoint_of_their_common_perpendicular() {
        // x axis at z = 0 and the y direction at z = 2 through (3, 0, 2)
        let (m, gap) = closest_midpoint(
            &Point3::new(-5.0, 0.0, 0.0),
            &Vector3::x(),
            &Point3::new(3.0, 7.0, 2.0),
            &Vector3::y(),
        )
        .unwrap();
        assert!((m - Point3::new(3.0, 0.0, 1.0)).norm() < 1e-12);
        assert!((gap - 2.0).abs() < 1e-12);
        assert!(
            closest_midpoint(
                &Point3::origin(),
                &Vector3::x(),
                &Point3::new(0.0, 1.0, 0.0),
                &Vector3::x()
            )
            .is_none()
        );
    }

    #[test]
    fn ransac_finds_two_lines_of_an_l_profile_with_drift_and_outliers() {
        // branch wall ρ = 30 (t from 40 to 43), main surface t = 40 − 0.3 (ρ − 30) + 4 ψ,
        // ψ uniform in ±0.04 rad (±2.3°)
        let mut g = SplitMix64(3);
        let mut psi = || g.uniform() * 0.08 - 0.04;
        let mut pts = Vec::new();
        for i in 0..30 {
            let s = i as f64 * 0.1;
            pts.push(sp(30.0, 40.0 + s, psi()));
            let p = psi();
            pts.push(sp(30.0 + s, 40.0 - 0.3 * s + 4.0 * p, p));
        }
        pts.push(sp(31.5, 42.5, 0.0));
        pts.push(sp(32.0, 41.7, 0.01));
        let s = RansacLine {
            threshold: 0.05,
            iterations: 200,
            min_inliers: 5,
        };
        let mut rng = SplitMix64(7);
        let a = ransac_line(&pts, &s, &mut rng).unwrap();
        let rest: Vec<SectorPoint> = (0..pts.len())
            .filter(|i| !a.inliers.contains(i))
            .map(|i| pts[i])
            .collect();
        let b = ransac_line(&rest, &s, &mut rng).unwrap();
        let q = a.line.intersect(&b.line).unwrap();
        assert!((q - Vector2::new(30.0, 40.0)).norm() < 1e-9, "{q:?}");
        assert!(a.inliers.len() >= 29 && b.inliers.len() >= 29);
        let angle = a.line.angle_to(&b.line).to_degrees();
        let want = 90.0 - 0.3f64.atan().to_degrees();
        assert!((angle - want).abs() < 1e-6, "{angle}");
    }

    #[test]
    fn degenerate_inputs_give_none() {
        let s = RansacLine {
            threshold: 0.1,
            iterations: 10,
            min_inliers: 3,
        };
        let mut rng = SplitMix64(1);
        assert!(ransac_line(&[sp(1.0, 1.0, 0.0); 5], &s, &mut rng).is_none());
        assert!(ransac_line(&[sp(1.0, 1.0, 0.0)], &s, &mut rng).is_none());
        let l = Line2::through(&Vector2::new(0.0, 0.0), &Vector2::new(1.0, 0.0)).unwrap();
        let m = Line2::through(&Vector2::new(0.0, 1.0), &Vector2::new(2.0, 1.0)).unwrap();
        assert!(l.intersect(&m).is_none());
    }
}
