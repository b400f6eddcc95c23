//! Parametric curves: the B-spline that the curve fitters produce and the resampler reads.

use nalgebra::Point3;
use serde::{Deserialize, Serialize};

/// A B-spline curve of `degree` with `control` points over the (non-decreasing) `knots`.
///
/// For an open curve, `knots.len() == control.len() + degree + 1` and the curve is defined on
/// `[knots[degree], knots[control.len()]]`. A closed (periodic) curve stores its control points
/// with the first `degree` repeated at the end, so the same evaluation applies.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BSpline {
    pub degree: usize,
    pub knots: Vec<f64>,
    pub control: Vec<Point3<f64>>,
    pub closed: bool,
}

impl BSpline {
    /// The parameter domain `[u_min, u_max]`.
    pub fn domain(&self) -> (f64, f64) {
        (self.knots[self.degree], self.knots[self.control.len()])
    }

    /// Point at parameter `u` (clamped to the domain), by de Boor's algorithm.
    pub fn eval(&self, u: f64) -> Point3<f64> {
        let p = self.degree;
        let n = self.control.len();
        let (lo, hi) = self.domain();
        let u = u.clamp(lo, hi);
        // span k with knots[k] <= u < knots[k+1], k in [p, n-1]
        let mut k = p;
        while k + 1 < n && self.knots[k + 1] <= u {
            k += 1;
        }
        let mut d: Vec<_> = (0..=p).map(|j| self.control[j + k - p].coords).collect();
        for r in 1..=p {
            for j in (r..=p).rev() {
                let i = j + k - p;
                let den = self.knots[i + p + 1 - r] - self.knots[i];
                let a = if den > 0.0 {
                    (u - self.knots[i]) / den
                } else {
                    0.0
                };
                d[j] = d[j - 1] * (1.0 - a) + d[j] * a;
            }
        }
        Point3::from(d[p])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clamped_cubic_hits_its_end_control_points_and_reproduces_a_line() {
        let control: Vec<_> = (0..5)
            .map(|i| Point3::new(i as f64, 2.0 * i as f64, 0.0))
            .collect();
        let knots = vec![0.0, 0.0, 0.0, 0.0, 0.5, 1.0, 1.0, 1.0, 1.0];
        let s = BSpline {
            degree: 3,
            knots,
            control,
            closed: false,
        };
        assert!((s.eval(0.0) - Point3::new(0.0, 0.0, 0.0)).norm() < 1e-12);
        assert!((s.eval(1.0) - Point3::new(4.0, 8.0, 0.0)).norm() < 1e-12);
        // collinear control points: every curve point lies on the line y = 2x
        for i in 0..=20 {
            let p = s.eval(i as f64 / 20.0);
            assert!((p.y - 2.0 * p.x).abs() < 1e-12);
        }
    }
}
