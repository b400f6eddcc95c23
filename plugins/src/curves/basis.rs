//! B-spline basis functions and allocation-free curve evaluation (Piegl & Tiller, *The NURBS
//! Book*, algorithms A2.1 `FindSpan`, A2.2 `BasisFuns`, A2.3 `DersBasisFuns`).
//!
//! [`seamflow_core::curve::BSpline::eval`] allocates per call; the fitters and the resampler
//! evaluate thousands of points and also need derivatives, so they use [`Evaluator`].

#![allow(clippy::needless_range_loop)] // index-heavy numeric kernels read best as loops

use nalgebra::{Point3, Vector3};
use seamflow_core::curve::BSpline;

use super::CurveError;

/// Highest degree the evaluator supports (fixed-size scratch arrays).
pub const MAX_DEGREE: usize = 7;
const W: usize = MAX_DEGREE + 1;

/// Check that `s` is a well-formed B-spline this module can evaluate: degree in
/// `1..=MAX_DEGREE`, `knots.len() == control.len() + degree + 1`, finite non-decreasing knots,
/// a non-empty domain, finite control points.
pub fn check(s: &BSpline) -> Result<(), CurveError> {
    let p = s.degree;
    if p == 0 || p > MAX_DEGREE {
        return Err(CurveError::BadSpline(format!(
            "degree {p} is not supported (1..={MAX_DEGREE})"
        )));
    }
    if s.control.len() < p + 1 {
        return Err(CurveError::BadSpline(format!(
            "{} control points are too few for degree {p}",
            s.control.len()
        )));
    }
    if s.knots.len() != s.control.len() + p + 1 {
        return Err(CurveError::BadSpline(format!(
            "{} knots for {} control points of degree {p} (expected {})",
            s.knots.len(),
            s.control.len(),
            s.control.len() + p + 1
        )));
    }
    if s.knots.iter().any(|k| !k.is_finite()) || s.knots.windows(2).any(|w| w[1] < w[0]) {
        return Err(CurveError::BadSpline(
            "knots must be finite and non-decreasing".into(),
        ));
    }
    let (lo, hi) = s.domain();
    if hi <= lo {
        return Err(CurveError::BadSpline(format!(
            "empty parameter domain [{lo}, {hi}]"
        )));
    }
    if let Some(i) = s
        .control
        .iter()
        .position(|c| !c.iter().all(|v| v.is_finite()))
    {
        return Err(CurveError::BadSpline(format!(
            "control point {i} is not finite"
        )));
    }
    Ok(())
}

/// The knot span `k` in `[p, n - 1]` with `knots[k] <= u < knots[k + 1]` (the last non-empty
/// span for `u` at or beyond the domain's end), as in [`BSpline::eval`].
pub fn find_span(knots: &[f64], n: usize, p: usize, u: f64) -> usize {
    if u >= knots[n] {
        // last span with knots[k] < knots[k + 1]
        let mut k = n - 1;
        while k > p && knots[k] >= knots[n] {
            k -= 1;
        }
        return k;
    }
    if u <= knots[p] {
        let mut k = p;
        while k + 1 < n && knots[k + 1] <= knots[p] {
            k += 1;
        }
        return k;
    }
    let (mut lo, mut hi) = (p, n);
    while hi - lo > 1 {
        let mid = (lo + hi) / 2;
        if u < knots[mid] { hi = mid } else { lo = mid }
    }
    lo
}

/// Values and derivatives up to order `nd` (<= 2) of the `p + 1` basis functions that are
/// non-zero in span `k` at `u` (A2.3): `ders[d][j]` is the `d`-th derivative of
/// `N_{k-p+j}(u)`.
pub fn basis_ders(knots: &[f64], k: usize, u: f64, p: usize, nd: usize) -> [[f64; W]; 3] {
    let nd = nd.min(2).min(p);
    let mut ndu = [[0.0f64; W]; W];
    let mut left = [0.0f64; W];
    let mut right = [0.0f64; W];
    ndu[0][0] = 1.0;
    for j in 1..=p {
        left[j] = u - knots[k + 1 - j];
        right[j] = knots[k + j] - u;
        let mut saved = 0.0;
        for r in 0..j {
            ndu[j][r] = right[r + 1] + left[j - r];
            let temp = if ndu[j][r] != 0.0 {
                ndu[r][j - 1] / ndu[j][r]
            } else {
                0.0
            };
            ndu[r][j] = saved + right[r + 1] * temp;
            saved = left[j - r] * temp;
        }
        ndu[j][j] = saved;
    }
    let mut ders = [[0.0f64; W]; 3];
    for j in 0..=p {
        ders[0][j] = ndu[j][p];
    }
    let div = |a: f64, b: f64| if b != 0.0 { a / b } else { 0.0 };
    let (p_i, nd_i) = (p as isize, nd as isize);
    for r in 0..=p_i {
        let mut a = [[0.0f64; W]; 2];
        let (mut s1, mut s2) = (0usize, 1usize);
        a[0][0] = 1.0;
        for kk in 1..=nd_i {
            let mut d = 0.0;
            let rk = r - kk;
            let pk = p_i - kk;
            if r >= kk {
                a[s2][0] = div(a[s1][0], ndu[(pk + 1) as usize][rk as usize]);
                d = a[s2][0] * ndu[rk as usize][pk as usize];
            }
            let j1 = if rk >= -1 { 1 } else { -rk };
            let j2 = if r - 1 <= pk { kk - 1 } else { p_i - r };
            for j in j1..=j2 {
                let (ju, rkj) = (j as usize, (rk + j) as usize);
                a[s2][ju] = div(a[s1][ju] - a[s1][ju - 1], ndu[(pk + 1) as usize][rkj]);
                d += a[s2][ju] * ndu[rkj][pk as usize];
            }
            if r <= pk {
                let ku = kk as usize;
                a[s2][ku] = div(-a[s1][ku - 1], ndu[(pk + 1) as usize][r as usize]);
                d += a[s2][ku] * ndu[r as usize][pk as usize];
            }
            ders[kk as usize][r as usize] = d;
            std::mem::swap(&mut s1, &mut s2);
        }
    }
    let mut f = p as f64;
    for (kk, row) in ders.iter_mut().enumerate().take(nd + 1).skip(1) {
        for v in row.iter_mut().take(p + 1) {
            *v *= f;
        }
        f *= (p - kk) as f64;
    }
    ders
}

/// de Boor's algorithm on `p + 1` coefficients already gathered for span `k`.
fn de_boor(knots: &[f64], p: usize, k: usize, u: f64, d: &mut [Vector3<f64>; W]) -> Vector3<f64> {
    for r in 1..=p {
        for j in (r..=p).rev() {
            let i = j + k - p;
            let den = knots[i + p + 1 - r] - knots[i];
            let a = if den > 0.0 { (u - knots[i]) / den } else { 0.0 };
            d[j] = d[j - 1] * (1.0 - a) + d[j] * a;
        }
    }
    d[p]
}

/// Point and derivatives of a checked B-spline; evaluation does not allocate.
///
/// Points and tangents (the hot path of arc length and resampling) go through de Boor's
/// algorithm on the curve and on its derivative curve (degree `p - 1`, control points
/// `p (P_{i+1} - P_i) / (u_{i+p+1} - u_{i+1})`, built once); second derivatives through A2.3.
#[derive(Debug, Clone)]
pub struct Evaluator<'a> {
    s: &'a BSpline,
    lo: f64,
    hi: f64,
    d1: Vec<Vector3<f64>>,
}

impl<'a> Evaluator<'a> {
    /// Wrap `s` after [`check`]ing it.
    pub fn new(s: &'a BSpline) -> Result<Self, CurveError> {
        check(s)?;
        let (lo, hi) = s.domain();
        let p = s.degree;
        let d1 = s
            .control
            .windows(2)
            .enumerate()
            .map(|(i, w)| {
                let den = s.knots[i + p + 1] - s.knots[i + 1];
                if den > 0.0 {
                    (w[1] - w[0]) * (p as f64 / den)
                } else {
                    Vector3::zeros()
                }
            })
            .collect();
        Ok(Self { s, lo, hi, d1 })
    }

    pub fn spline(&self) -> &'a BSpline {
        self.s
    }

    pub fn domain(&self) -> (f64, f64) {
        (self.lo, self.hi)
    }

    /// Map `u` into the domain: wrapped for a closed curve, clamped for an open one.
    pub fn normalize(&self, u: f64) -> f64 {
        if self.s.closed {
            let period = self.hi - self.lo;
            let w = self.lo + (u - self.lo).rem_euclid(period);
            if w >= self.hi { self.lo } else { w }
        } else {
            u.clamp(self.lo, self.hi)
        }
    }

    fn span(&self, u: f64) -> (f64, usize) {
        let u = self.normalize(u);
        (
            u,
            find_span(&self.s.knots, self.s.control.len(), self.s.degree, u),
        )
    }

    /// Point and the first `nd` (<= 2) derivatives with respect to `u` at `u` (normalised).
    pub fn ders(&self, u: f64, nd: usize) -> [Vector3<f64>; 3] {
        let s = self.s;
        let p = s.degree;
        let (u, k) = self.span(u);
        let b = basis_ders(&s.knots, k, u, p, nd);
        let mut out = [Vector3::zeros(); 3];
        for (d, o) in out.iter_mut().enumerate().take(nd.min(2) + 1) {
            for j in 0..=p {
                *o += s.control[k - p + j].coords * b[d][j];
            }
        }
        out
    }

    pub fn point(&self, u: f64) -> Point3<f64> {
        let s = self.s;
        let p = s.degree;
        let (u, k) = self.span(u);
        let mut d = [Vector3::zeros(); W];
        for j in 0..=p {
            d[j] = s.control[j + k - p].coords;
        }
        Point3::from(de_boor(&s.knots, p, k, u, &mut d))
    }

    /// Point and first derivative.
    pub fn point_tangent(&self, u: f64) -> (Point3<f64>, Vector3<f64>) {
        let s = self.s;
        let p = s.degree;
        let (u, k) = self.span(u);
        let mut d = [Vector3::zeros(); W];
        for j in 0..=p {
            d[j] = s.control[j + k - p].coords;
        }
        let point = Point3::from(de_boor(&s.knots, p, k, u, &mut d));
        // the derivative curve: degree p - 1 over knots[1..], span k - 1
        for j in 0..p {
            d[j] = self.d1[j + k - p];
        }
        let tangent = de_boor(&s.knots[1..], p - 1, k - 1, u, &mut d);
        (point, tangent)
    }

    /// The distinct knot values inside the domain, in order: the break points between the
    /// polynomial pieces (both domain ends included).
    pub fn breaks(&self) -> Vec<f64> {
        let mut v: Vec<f64> = self
            .s
            .knots
            .iter()
            .copied()
            .filter(|&k| k >= self.lo && k <= self.hi)
            .collect();
        v.dedup();
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> BSpline {
        BSpline {
            degree: 3,
            knots: vec![0.0, 0.0, 0.0, 0.0, 0.3, 0.5, 1.0, 1.0, 1.0, 1.0],
            control: vec![
                Point3::new(0.0, 0.0, 0.0),
                Point3::new(1.0, 2.0, 0.5),
                Point3::new(3.0, 3.0, -1.0),
                Point3::new(4.0, 0.0, 2.0),
                Point3::new(6.0, 1.0, 0.0),
                Point3::new(7.0, 3.0, 1.0),
            ],
            closed: false,
        }
    }

    #[test]
    fn matches_core_de_boor_and_basis_is_a_partition_of_unity() {
        let s = sample();
        let e = Evaluator::new(&s).unwrap();
        for i in 0..=100 {
            let u = i as f64 / 100.0;
            assert!((e.point(u) - s.eval(u)).norm() < 1e-12, "u = {u}");
            let (p, t) = e.point_tangent(u);
            let d = e.ders(u, 1);
            assert!(
                (p.coords - d[0]).norm() < 1e-12 && (t - d[1]).norm() < 1e-9,
                "u = {u}"
            );
            let k = find_span(&s.knots, s.control.len(), 3, u);
            let b = basis_ders(&s.knots, k, u, 3, 2);
            assert!((b[0][..4].iter().sum::<f64>() - 1.0).abs() < 1e-12);
            assert!(b[1][..4].iter().sum::<f64>().abs() < 1e-9);
            assert!(b[2][..4].iter().sum::<f64>().abs() < 1e-7);
        }
    }

    #[test]
    fn derivatives_match_central_differences() {
        let s = sample();
        let e = Evaluator::new(&s).unwrap();
        let h = 1e-5;
        for &u in &[0.1, 0.29, 0.31, 0.45, 0.77] {
            let d = e.ders(u, 2);
            let fd1 = (e.point(u + h) - e.point(u - h)) / (2.0 * h);
            let fd2 =
                (e.point(u + h).coords - 2.0 * e.point(u).coords + e.point(u - h).coords) / (h * h);
            assert!((d[1] - fd1).norm() < 1e-6 * (1.0 + fd1.norm()), "u = {u}");
            assert!((d[2] - fd2).norm() < 1e-3 * (1.0 + fd2.norm()), "u = {u}");
        }
    }

    #[test]
    fn malformed_splines_are_refused() {
        let mut s = sample();
        s.knots.pop();
        assert!(Evaluator::new(&s).is_err());
        let mut s = sample();
        s.knots[5] = 0.1;
        assert!(Evaluator::new(&s).is_err());
        let mut s = sample();
        s.control[2].x = f64::NAN;
        assert!(Evaluator::new(&s).is_err());
        let mut s = sample();
        s.degree = 9;
        assert!(Evaluator::new(&s).is_err());
    }
}
