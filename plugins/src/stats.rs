//! Order statistics the stages share.

/// The upper median of `v` (the element at `len/2` in sorted order, by a selection in place:
/// O(n), reorders `v`); `None` when `v` is empty.
pub fn median(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let mid = v.len() / 2;
    let (_, m, _) = v.select_nth_unstable_by(mid, f64::total_cmp);
    Some(*m)
}

/// The median of `v` with the mean of the middle two for an even length (sorts `v`); `None`
/// when `v` is empty.
pub fn median_mean(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    Some(if v.len() % 2 == 1 {
        v[m]
    } else {
        0.5 * (v[m - 1] + v[m])
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn upper_and_mean_medians() {
        assert_eq!(median(&mut []), None);
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), Some(3.0));
        assert_eq!(median_mean(&mut [4.0, 1.0, 3.0, 2.0]), Some(2.5));
        assert_eq!(median_mean(&mut [5.0]), Some(5.0));
        assert_eq!(median_mean(&mut []), None);
    }
}
