//! Arc length of a B-spline and its inverse, `u(s)`.
//!
//! The length of each polynomial piece is integrated by adaptive 5-point Gauss–Legendre
//! quadrature of the speed `|C'(u)|` (exact for polynomials of degree 9; the speed is smooth
//! inside a piece), subdividing until two halves agree with the whole to `1e-12` of the curve's
//! size. `u(s)` is found by safeguarded Newton iteration on `s(u) - s = 0` inside the table
//! piece that holds `s` (`ds/du = |C'(u)|`), falling back to bisection where the speed vanishes.

use super::basis::Evaluator;

const GL_X: [f64; 5] = [
    -0.906_179_845_938_664,
    -0.538_469_310_105_683_1,
    0.0,
    0.538_469_310_105_683_1,
    0.906_179_845_938_664,
];
const GL_W: [f64; 5] = [
    0.236_926_885_056_189_1,
    0.478_628_670_499_366_5,
    0.568_888_888_888_888_9,
    0.478_628_670_499_366_5,
    0.236_926_885_056_189_1,
];

/// A table of cumulative arc length over the curve's domain.
#[derive(Debug, Clone)]
pub struct ArcLength<'a> {
    e: Evaluator<'a>,
    us: Vec<f64>,
    ss: Vec<f64>,
}

impl<'a> ArcLength<'a> {
    pub fn new(e: Evaluator<'a>) -> Self {
        let s = e.spline();
        let polygon: f64 = s.control.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
        let tol = 1e-12 * (1.0 + polygon);
        let breaks = e.breaks();
        let mut us = vec![breaks[0]];
        let mut ss = vec![0.0];
        for w in breaks.windows(2) {
            // at least 2 × 2 pieces per polynomial span, so a lucky agreement cannot stop early
            for q in 0..2 {
                let a = w[0] + (w[1] - w[0]) * q as f64 / 2.0;
                let b = w[0] + (w[1] - w[0]) * (q + 1) as f64 / 2.0;
                let whole = gauss(&e, a, b);
                adapt(&e, a, b, whole, tol, 0, &mut us, &mut ss);
            }
        }
        Self { e, us, ss }
    }

    /// Total length (one period of a closed curve).
    pub fn length(&self) -> f64 {
        self.ss[self.ss.len() - 1]
    }

    pub fn evaluator(&self) -> &Evaluator<'a> {
        &self.e
    }

    /// Arc length from the domain's start to `u` (clamped to the domain).
    pub fn s_at(&self, u: f64) -> f64 {
        let (lo, hi) = self.e.domain();
        let u = u.clamp(lo, hi);
        let i = match self.us.partition_point(|&x| x <= u) {
            0 => 0,
            k => (k - 1).min(self.us.len() - 2),
        };
        self.ss[i] + gauss(&self.e, self.us[i], u)
    }

    /// The parameter at arc length `s` from the start (clamped to `[0, length]`).
    pub fn u_at(&self, s: f64) -> f64 {
        let total = self.length();
        let s = if s.is_finite() {
            s.clamp(0.0, total)
        } else {
            0.0
        };
        let last = self.us.len() - 2;
        let i = match self.ss.partition_point(|&x| x <= s) {
            0 => 0,
            k => (k - 1).min(last),
        };
        let (mut a, mut b) = (self.us[i], self.us[i + 1]);
        let (s0, s1) = (self.ss[i], self.ss[i + 1]);
        if s1 <= s0 {
            return a;
        }
        let base = a;
        let target = s - s0;
        let tol = 1e-13 * (1.0 + total);
        let mut u = a + (b - a) * (target / (s1 - s0));
        for _ in 0..60 {
            let g = gauss(&self.e, base, u) - target;
            if g.abs() <= tol {
                return u;
            }
            if g > 0.0 {
                b = u
            } else {
                a = u
            }
            let speed = self.e.point_tangent(u).1.norm();
            let next = u - g / speed;
            u = if speed > 0.0 && next > a && next < b {
                next
            } else {
                0.5 * (a + b)
            };
            if b - a <= f64::EPSILON * (1.0 + u.abs()) {
                break;
            }
        }
        u
    }
}

fn gauss(e: &Evaluator<'_>, a: f64, b: f64) -> f64 {
    let (h, c) = (0.5 * (b - a), 0.5 * (a + b));
    let mut sum = 0.0;
    for (x, w) in GL_X.iter().zip(GL_W) {
        sum += w * e.point_tangent(c + h * x).1.norm();
    }
    sum * h
}

#[allow(clippy::too_many_arguments)]
fn adapt(
    e: &Evaluator<'_>,
    a: f64,
    b: f64,
    whole: f64,
    tol: f64,
    depth: u32,
    us: &mut Vec<f64>,
    ss: &mut Vec<f64>,
) {
    let m = 0.5 * (a + b);
    let (l, r) = (gauss(e, a, m), gauss(e, m, b));
    if (l + r - whole).abs() <= tol || depth >= 24 {
        let s0 = ss[ss.len() - 1];
        us.push(m);
        ss.push(s0 + l);
        us.push(b);
        ss.push(s0 + l + r);
    } else {
        adapt(e, a, m, l, tol, depth + 1, us, ss);
        adapt(e, m, b, r, tol, depth + 1, us, ss);
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::Point3;
    use seamflow_core::curve::BSpline;

    use super::*;

    #[test]
    fn length_of_a_line_and_of_a_quadratic_arc() {
        // straight line, non-uniform parametrisation (control points unevenly spaced)
        let line = BSpline {
            degree: 3,
            knots: vec![0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0],
            control: vec![
                Point3::new(0.0, 0.0, 0.0),
                Point3::new(1.0, 0.0, 0.0),
                Point3::new(7.0, 0.0, 0.0),
                Point3::new(10.0, 0.0, 0.0),
            ],
            closed: false,
        };
        let a = ArcLength::new(Evaluator::new(&line).unwrap());
        assert!((a.length() - 10.0).abs() < 1e-11);
        for s in [0.0, 0.5, 3.3, 9.99, 10.0] {
            let u = a.u_at(s);
            assert!((line.eval(u).x - s).abs() < 1e-10, "s = {s}");
            assert!((a.s_at(u) - s).abs() < 1e-10);
        }
        // the parabola y = x², x in [0, 1], as a quadratic Bézier: closed-form length
        let par = BSpline {
            degree: 2,
            knots: vec![0.0, 0.0, 0.0, 1.0, 1.0, 1.0],
            control: vec![
                Point3::new(0.0, 0.0, 0.0),
                Point3::new(0.5, 0.0, 0.0),
                Point3::new(1.0, 1.0, 0.0),
            ],
            closed: false,
        };
        let want = 5f64.sqrt() / 2.0 + (2.0 + 5f64.sqrt()).ln() / 4.0;
        let a = ArcLength::new(Evaluator::new(&par).unwrap());
        assert!(
            (a.length() - want).abs() < 1e-11,
            "{} vs {want}",
            a.length()
        );
    }
}
