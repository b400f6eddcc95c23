//! Small statistics for comparing variants case by case: Student's t distribution (CDF via the
//! regularised incomplete beta function, quantile by bisection) and the paired mean
//! difference with its t confidence interval — what R's `t.test(b, a, paired = TRUE)` reports.

use serde::Serialize;

/// `ln Γ(x)` for `x > 0`: the Lanczos approximation (g = 7, 9 terms; relative error ~1e-15),
/// with the reflection formula below 1/2.
pub fn ln_gamma(x: f64) -> f64 {
    const G: f64 = 7.0;
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Γ(x) Γ(1 - x) = π / sin(πx)
        let s = (std::f64::consts::PI * x).sin().abs();
        return std::f64::consts::PI.ln() - s.ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = C[0];
    let t = x + G + 0.5;
    for (i, c) in C.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// The regularised incomplete beta function `I_x(a, b)`, by its continued fraction
/// (modified Lentz), using the symmetry `I_x(a, b) = 1 - I_{1-x}(b, a)` where the fraction
/// converges slowly.
pub fn reg_inc_beta(a: f64, b: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let ln_front = ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (1.0 - x).ln();
    let front = ln_front.exp();
    if x < (a + 1.0) / (a + b + 2.0) {
        front * beta_fraction(a, b, x) / a
    } else {
        1.0 - front * beta_fraction(b, a, 1.0 - x) / b
    }
}

fn beta_fraction(a: f64, b: f64, x: f64) -> f64 {
    const TINY: f64 = 1e-300;
    const EPS: f64 = 1e-15;
    let guard = |v: f64| if v.abs() < TINY { TINY } else { v };
    let (qab, qap, qam) = (a + b, a + 1.0, a - 1.0);
    let mut c = 1.0;
    let mut d = 1.0 / guard(1.0 - qab * x / qap);
    let mut h = d;
    for m in 1..=500 {
        let m = m as f64;
        let m2 = 2.0 * m;
        let even = m * (b - m) * x / ((qam + m2) * (a + m2));
        d = 1.0 / guard(1.0 + even * d);
        c = guard(1.0 + even / c);
        h *= d * c;
        let odd = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2));
        d = 1.0 / guard(1.0 + odd * d);
        c = guard(1.0 + odd / c);
        let step = d * c;
        h *= step;
        if (step - 1.0).abs() < EPS {
            break;
        }
    }
    h
}

/// `P(T ≤ t)` for Student's t with `df` degrees of freedom (`df > 0`).
pub fn student_t_cdf(t: f64, df: f64) -> f64 {
    if t.is_nan() || df.is_nan() || df <= 0.0 {
        return f64::NAN;
    }
    if t.is_infinite() {
        return if t > 0.0 { 1.0 } else { 0.0 };
    }
    let tail = 0.5 * reg_inc_beta(df / 2.0, 0.5, df / (df + t * t));
    if t >= 0.0 { 1.0 - tail } else { tail }
}

/// The `p` quantile of Student's t with `df` degrees of freedom: the `t` with
/// `P(T ≤ t) = p`, found by bisection on the CDF to ~1e-12 relative. NaN outside
/// `0 < p < 1` or for `df ≤ 0`.
pub fn student_t_quantile(p: f64, df: f64) -> f64 {
    if !(p > 0.0 && p < 1.0) || df.is_nan() || df <= 0.0 {
        return f64::NAN;
    }
    if p < 0.5 {
        return -student_t_quantile(1.0 - p, df);
    }
    if p == 0.5 {
        return 0.0;
    }
    let mut hi = 1.0;
    while student_t_cdf(hi, df) < p {
        hi *= 2.0;
        if !hi.is_finite() {
            return f64::INFINITY;
        }
    }
    let mut lo = 0.0;
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if student_t_cdf(mid, df) < p {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-13 * hi.max(1.0) {
            break;
        }
    }
    0.5 * (lo + hi)
}

/// The mean of paired differences `d_i = b_i - a_i` with Student's t confidence interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PairedDiff {
    /// Pairs used (both values finite).
    pub n: usize,
    pub mean: f64,
    /// Sample standard deviation of the differences (n - 1 in the denominator).
    pub sd: f64,
    /// The confidence level of `ci`, e.g. 0.95.
    pub level: f64,
    /// `mean ± t_{(1+level)/2, n-1} · sd / √n`; `None` with fewer than two pairs.
    pub ci: Option<[f64; 2]>,
}

/// The paired mean difference `b - a` over the pairs where both values are finite, with its
/// `level` confidence interval. `None` when no pair is usable.
pub fn paired_diff(a: &[f64], b: &[f64], level: f64) -> Option<PairedDiff> {
    let d: Vec<f64> = a
        .iter()
        .zip(b)
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .map(|(x, y)| y - x)
        .collect();
    if d.is_empty() {
        return None;
    }
    let n = d.len();
    let mean = d.iter().sum::<f64>() / n as f64;
    let (sd, ci) = if n >= 2 {
        let var = d.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
        let sd = var.sqrt();
        let t = student_t_quantile(0.5 + level / 2.0, (n - 1) as f64);
        let half = t * sd / (n as f64).sqrt();
        (sd, Some([mean - half, mean + half]))
    } else {
        (f64::NAN, None)
    };
    Some(PairedDiff {
        n,
        mean,
        sd,
        level,
        ci,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ln_gamma_matches_factorials_and_sqrt_pi() {
        let mut f = 1.0f64;
        for n in 1..20 {
            // Γ(n) = (n - 1)!
            assert!((ln_gamma(n as f64) - f.ln()).abs() < 1e-12, "n = {n}");
            f *= n as f64;
        }
        let half = std::f64::consts::PI.sqrt().ln();
        assert!((ln_gamma(0.5) - half).abs() < 1e-13);
        // Γ(0.25) = 3.625609908221908...
        assert!((ln_gamma(0.25) - 3.625_609_908_221_908_f64.ln()).abs() < 1e-12);
    }

    #[test]
    fn t_cdf_closed_forms() {
        // df = 1 is Cauchy: F(t) = 1/2 + atan(t)/π; df = 2: F(t) = 1/2 + t / (2 √(2 + t²))
        for t in [-30.0, -3.0, -0.7, 0.0, 0.4, 1.0, 2.5, 12.0, 400.0] {
            let cauchy = 0.5 + f64::atan(t) / std::f64::consts::PI;
            assert!((student_t_cdf(t, 1.0) - cauchy).abs() < 1e-13, "t = {t}");
            let two = 0.5 + t / (2.0 * (2.0 + t * t).sqrt());
            assert!((student_t_cdf(t, 2.0) - two).abs() < 1e-13, "t = {t}");
        }
        assert!(student_t_cdf(1.0, 0.0).is_nan() && student_t_cdf(f64::NAN, 3.0).is_nan());
    }

    #[test]
    fn t_quantiles_match_closed_forms_and_tables() {
        for p in [0.6, 0.9, 0.975, 0.995, 0.9995] {
            let cauchy = (std::f64::consts::PI * (p - 0.5)).tan();
            let q = student_t_quantile(p, 1.0);
            assert!(
                (q - cauchy).abs() < 1e-9 * cauchy.max(1.0),
                "p {p}: {q} vs {cauchy}"
            );
            let two = (2.0 * p - 1.0) / (2.0 * p * (1.0 - p)).sqrt();
            assert!((student_t_quantile(p, 2.0) - two).abs() < 1e-9 * two.max(1.0));
            assert!((student_t_quantile(1.0 - p, 2.0) + two).abs() < 1e-9 * two.max(1.0));
        }
        // two-sided 95 % critical values from any t table (3 decimals)
        for (df, want) in [
            (4.0, 2.776),
            (9.0, 2.262),
            (17.0, 2.110),
            (30.0, 2.042),
            (120.0, 1.980),
        ] {
            let q = student_t_quantile(0.975, df);
            assert!((q - want).abs() < 6e-4, "df {df}: {q}");
        }
        // the normal limit, 1.959964
        assert!((student_t_quantile(0.975, 1e7) - 1.959_964).abs() < 1e-5);
        assert!(student_t_quantile(0.5, 5.0) == 0.0);
        assert!(student_t_quantile(1.0, 5.0).is_nan() && student_t_quantile(0.9, -1.0).is_nan());
    }

    #[test]
    fn paired_difference_of_students_sleep_data() {
        // Cushny & Peebles (1905) as in Student (1908) and R's `sleep` data set: extra hours
        // of sleep with two drugs for the same ten patients. R:
        //   t.test(extra[group == 2], extra[group == 1], paired = TRUE)
        //   mean difference 1.58, 95 % CI 0.7001142 to 2.4598858
        let g1 = [0.7, -1.6, -0.2, -1.2, -0.1, 3.4, 3.7, 0.8, 0.0, 2.0];
        let g2 = [1.9, 0.8, 1.1, 0.1, -0.1, 4.4, 5.5, 1.6, 4.6, 3.4];
        let d = paired_diff(&g1, &g2, 0.95).unwrap();
        assert_eq!(d.n, 10);
        assert!((d.mean - 1.58).abs() < 1e-12);
        let [lo, hi] = d.ci.unwrap();
        assert!((lo - 0.700_114_2).abs() < 1e-6, "{lo}");
        assert!((hi - 2.459_885_8).abs() < 1e-6, "{hi}");
        // the other way round flips the sign
        let r = paired_diff(&g2, &g1, 0.95).unwrap();
        assert!((r.mean + 1.58).abs() < 1e-12);
        assert!((r.ci.unwrap()[0] + hi).abs() < 1e-12);
    }

    #[test]
    fn paired_difference_skips_non_finite_pairs_and_needs_two_for_an_interval() {
        let a = [1.0, f64::NAN, 2.0, 4.0];
        let b = [2.0, 5.0, f64::INFINITY, 7.0];
        let d = paired_diff(&a, &b, 0.95).unwrap();
        assert_eq!(d.n, 2);
        assert!((d.mean - 2.0).abs() < 1e-12);
        // d = [1, 3]: sd = √2, t(0.975, 1) = 12.7062
        let half = 12.706_204_736 * 2f64.sqrt() / 2f64.sqrt();
        assert!((d.ci.unwrap()[1] - (2.0 + half)).abs() < 1e-6);
        let one = paired_diff(&[1.0], &[3.0], 0.95).unwrap();
        assert_eq!(one.n, 1);
        assert!(one.ci.is_none());
        assert!(paired_diff(&[f64::NAN], &[1.0], 0.95).is_none());
    }
}
