//! Helpers for choosing the β threshold T: a quantile, and Otsu's rule on log β.
//!
//! The paper fixes T by hand. β grows with the normals' noise (a smooth surface's β is the
//! weighted angular variance of its normals), so automatic rules are offered. Otsu's rule
//! (Otsu 1979: the split of a histogram that maximises the between-class variance) is applied
//! to log₁₀ β, where the smooth surfaces (β ~ 10⁻⁴–10⁻³ rad²) and the seam band
//! (β ~ 10⁻¹ rad²) are separate modes. Measured on synthetic tees it is not a good default:
//! the band is 1–3 % of the points, and Otsu splits the smooth surfaces' own wide log
//! distribution instead (T ≈ 10⁻⁵ rad²). The detector's default is therefore a multiple of
//! the median (see `detector::MEDIAN_FACTOR`).

/// Bins of the Otsu histogram.
pub const OTSU_BINS: usize = 256;

/// β values below this (rad²) are clamped before taking logs (exact planes give β = 0).
pub const LOG_FLOOR: f32 = 1e-7;

/// Otsu's threshold of `values` on a log₁₀ scale (values ≤ 0 count as [`LOG_FLOOR`]);
/// `None` when fewer than two distinct values exist.
pub fn otsu_log(values: &[f32]) -> Option<f32> {
    let logs = values
        .iter()
        .filter(|v| v.is_finite())
        .map(|&v| v.max(LOG_FLOOR).log10());
    let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
    let mut n = 0usize;
    for l in logs.clone() {
        lo = lo.min(l);
        hi = hi.max(l);
        n += 1;
    }
    if n < 2 || hi - lo <= f32::EPSILON * hi.abs().max(1.0) {
        return None;
    }
    let width = (hi - lo) / OTSU_BINS as f32;
    let mut hist = [0u64; OTSU_BINS];
    for l in logs {
        let b = (((l - lo) / width) as usize).min(OTSU_BINS - 1);
        hist[b] += 1;
    }
    let centre = |b: usize| f64::from(lo) + (b as f64 + 0.5) * f64::from(width);
    let total = n as f64;
    let sum_all: f64 = (0..OTSU_BINS).map(|b| hist[b] as f64 * centre(b)).sum();
    let (mut w0, mut sum0) = (0.0, 0.0);
    // (first bin, last bin, variance) of the best split; empty bins between two modes give
    // equal variances, and the split is put in the middle of such a run
    let (mut first, mut last, mut best_var) = (0usize, 0usize, -1.0f64);
    for (b, &h) in hist.iter().enumerate().take(OTSU_BINS - 1) {
        w0 += h as f64;
        sum0 += h as f64 * centre(b);
        let w1 = total - w0;
        if w0 == 0.0 || w1 == 0.0 {
            continue;
        }
        let m0 = sum0 / w0;
        let m1 = (sum_all - sum0) / w1;
        let var = w0 * w1 * (m0 - m1) * (m0 - m1);
        if var > best_var * (1.0 + 1e-12) {
            (first, last, best_var) = (b, b, var);
        } else if var >= best_var * (1.0 - 1e-12) && b == last + 1 {
            last = b;
        }
    }
    // the split sits at the upper edge of the middle bin of the best run
    let edge = 0.5 * (first + last) as f32 + 1.0;
    Some(10f32.powf(lo + edge * width))
}

/// The `q`-quantile (0 ≤ q ≤ 1) of the finite `values` (nearest rank); `None` if there are none.
pub fn quantile(values: &[f32], q: f64) -> Option<f32> {
    let mut v: Vec<f32> = values.iter().copied().filter(|v| v.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    let k = ((q.clamp(0.0, 1.0) * (v.len() - 1) as f64).round() as usize).min(v.len() - 1);
    let (_, x, _) = v.select_nth_unstable_by(k, f32::total_cmp);
    Some(*x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn otsu_splits_two_log_modes_between_them() {
        // 9000 values around 1e-3, 1000 around 1e-1 (a decade-wide spread each)
        let mut v = Vec::new();
        for i in 0..9000 {
            v.push(1e-3 * 10f32.powf((i % 100) as f32 / 100.0 - 0.5));
        }
        for i in 0..1000 {
            v.push(1e-1 * 10f32.powf((i % 100) as f32 / 100.0 - 0.5));
        }
        let t = otsu_log(&v).unwrap();
        assert!(t > 10f32.powf(-2.5) && t < 10f32.powf(-1.5), "T = {t}");
        let above = v.iter().filter(|&&x| x >= t).count();
        assert_eq!(above, 1000);
    }

    #[test]
    fn otsu_needs_two_distinct_values_and_ignores_non_finite() {
        assert_eq!(otsu_log(&[0.5; 10]), None);
        assert_eq!(otsu_log(&[]), None);
        assert!(otsu_log(&[1e-3, 1e-1, f32::NAN, f32::INFINITY]).is_some());
    }

    #[test]
    fn quantile_is_nearest_rank() {
        let v: Vec<f32> = (0..=100).map(|i| i as f32).collect();
        assert_eq!(quantile(&v, 0.9), Some(90.0));
        assert_eq!(quantile(&v, 0.0), Some(0.0));
        assert_eq!(quantile(&v, 1.0), Some(100.0));
        assert_eq!(quantile(&[], 0.5), None);
    }
}
