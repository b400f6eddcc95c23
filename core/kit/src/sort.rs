//! Sorting of (key, index) pairs by small integer keys: an LSD radix sort, for the grid
//! builders (k-NN cells, voxels), where a comparison sort of a million pairs costs more than
//! every other step of the build together.

use rayon::prelude::*;

/// Sort `v` by key, and by index among equal keys, given that every key is below `2^key_bits`.
///
/// When the keys fit in 32 bits (and the indices always do), each pair is packed into one
/// `u64` (key high, index low) and sorted by a stable LSD radix sort over the key's bits only
/// (passes of at most 12 bits, so the counts stay in L1); the pairs come in index order from
/// the callers, so the result is the (key, index) order of a comparison sort. Wider keys fall
/// back to rayon's parallel unstable sort, which gives the same order since the pairs are
/// distinct.
pub fn sort_keyed(v: &mut Vec<(u64, u32)>, key_bits: u32) {
    let sorted_by_index = v.windows(2).all(|w| w[0].1 < w[1].1);
    if key_bits > 32 || !sorted_by_index || v.len() < 2 {
        v.par_sort_unstable();
        return;
    }
    let mut packed: Vec<u64> = v
        .par_iter()
        .map(|&(k, i)| (k << 32) | u64::from(i))
        .collect();
    radix_sort_by_high_bits(&mut packed, 32, key_bits);
    v.par_iter_mut()
        .zip(packed.par_iter())
        .for_each(|(out, &p)| *out = (p >> 32, p as u32));
}

/// Stable LSD radix sort of `v` by the bits `shift .. shift + bits` (the other bits must
/// already be in the wanted order among equal keys). Digits of at most 12 bits: a 23-bit
/// key (a 1 mm voxel grid over a 300 × 130 × 190 mm part) takes two passes, not three.
///
/// The counts of every digit are taken in one read of `v` (not one per pass), and a pass
/// whose digit is the same for every element is skipped (it would not move anything).
pub fn radix_sort_by_high_bits(v: &mut Vec<u64>, shift: u32, bits: u32) {
    if bits == 0 || v.len() < 2 {
        return;
    }
    let passes = bits.div_ceil(12) as usize;
    let width = bits.div_ceil(passes as u32);
    let (mask, buckets) = ((1u64 << width) - 1, 1usize << width);
    let shifts: Vec<u32> = (0..passes as u32).map(|p| shift + p * width).collect();
    let mut counts = vec![0usize; passes * buckets];
    for &x in v.iter() {
        for (p, &s) in shifts.iter().enumerate() {
            counts[p * buckets + ((x >> s) & mask) as usize] += 1;
        }
    }
    let mut tmp: Vec<u64> = Vec::new();
    for (count, &s) in counts.chunks_exact_mut(buckets).zip(&shifts) {
        if count.contains(&v.len()) {
            continue;
        }
        let mut sum = 0;
        for c in count.iter_mut() {
            (*c, sum) = (sum, sum + *c);
        }
        if tmp.is_empty() {
            tmp = vec![0u64; v.len()];
        }
        for &x in v.iter() {
            let d = ((x >> s) & mask) as usize;
            tmp[count[d]] = x;
            count[d] += 1;
        }
        std::mem::swap(v, &mut tmp);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn radix_and_comparison_sorts_agree() {
        use crate::rng::{Random, SplitMix64};
        let mut g = SplitMix64(7);
        let mut next = move || g.next_u64() >> 33;
        for bits in [1u32, 5, 11, 12, 23, 32] {
            let v: Vec<(u64, u32)> = (0..5000u32)
                .map(|i| (next() & ((1 << bits) - 1), i))
                .collect();
            let mut a = v.clone();
            sort_keyed(&mut a, bits);
            let mut b = v.clone();
            b.sort_unstable();
            assert_eq!(a, b, "{bits} bits");
        }
        // Wide keys take the comparison sort.
        let mut w = vec![(u64::MAX - 1, 0u32), (3, 1), (u64::MAX - 1, 2), (0, 3)];
        sort_keyed(&mut w, 64);
        assert_eq!(
            w,
            vec![(0, 3), (3, 1), (u64::MAX - 1, 0), (u64::MAX - 1, 2)]
        );
    }
}
