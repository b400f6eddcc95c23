//! The one seeded random-number kit every stage, test and example draws from, with no
//! dependency whose stream could change: the same seed gives the same RANSAC samples, synthetic
//! scans, evaluation points and test noise on every platform and build.
//!
//! - [`SplitMix64`] (Steele, Lea & Flood 2014): the sequential stream of RANSAC, evaluation
//!   sampling and tests, and the seeder of the others.
//! - [`Xoshiro256pp`] (Blackman & Vigna 2018): the synthetic scans' per-purpose streams
//!   ([`Xoshiro256pp::stream`]).
//! - [`hash3`], [`stream_seed`], [`unit_f64`], [`gaussian_from`]: counter-based draws, so a
//!   ray's noise is `hash(seed, view, pixel)` and does not depend on thread scheduling;
//!   [`fnv1a64`], the stable hash of names behind stream seeds and shard assignment.
//! - [`Random`]: the draws (uniform, ranges, integers, Gaussians, directions, rotations,
//!   subsets), written once over any `next_u64`.
//!
//! Both cores are kept because the shipped streams are part of the results: RANSAC has always
//! drawn from SplitMix64 and `seamflow synth` from xoshiro256++, and changing either would
//! change every seam.

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// The draws every generator offers, in terms of its raw 64-bit words.
pub trait Random {
    /// The next raw word of the stream.
    fn next_u64(&mut self) -> u64;

    /// Uniform in [0, 1) with 53 random bits.
    fn uniform(&mut self) -> f64 {
        unit_f64(self.next_u64())
    }

    /// Uniform in [lo, hi).
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Uniform integer in [0, n) (n > 0), by Lemire's multiply-shift (bias below 2⁻³² for
    /// n < 2³²).
    fn below(&mut self, n: usize) -> usize {
        ((u128::from(self.next_u64()) * n as u128) >> 64) as usize
    }

    /// A standard normal deviate from two words ([`gaussian_from`]).
    fn gaussian(&mut self) -> f64 {
        let x1 = self.next_u64();
        gaussian_from(x1, self.next_u64())
    }

    /// Three independent normals of standard deviation `sigma`.
    fn gaussian3(&mut self, sigma: f64) -> Vector3<f64> {
        let x = self.gaussian();
        let y = self.gaussian();
        Vector3::new(x, y, self.gaussian()) * sigma
    }

    /// A direction uniform on the unit sphere (Archimedes: z uniform in [-1, 1]).
    fn unit_vector(&mut self) -> Vector3<f64> {
        let z = self.range(-1.0, 1.0);
        let a = self.range(0.0, std::f64::consts::TAU);
        let s = (1.0 - z * z).max(0.0).sqrt();
        Vector3::new(s * a.cos(), s * a.sin(), z)
    }

    /// A rotation uniform on SO(3) (Shoemake 1992, "Uniform random rotations").
    fn rotation(&mut self) -> UnitQuaternion<f64> {
        let (u1, u2, u3) = (self.uniform(), self.uniform(), self.uniform());
        let tau = std::f64::consts::TAU;
        let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
        let q = Quaternion::new(
            b * (tau * u3).cos(),
            a * (tau * u2).sin(),
            a * (tau * u2).cos(),
            b * (tau * u3).sin(),
        );
        UnitQuaternion::new_normalize(q)
    }

    /// `k` distinct indices from [0, n) in increasing order (all of them when k ≥ n), by
    /// selection sampling (Knuth's algorithm S): one pass, deterministic.
    fn sample_indices(&mut self, n: usize, k: usize) -> Vec<usize> {
        if k >= n {
            return (0..n).collect();
        }
        let mut out = Vec::with_capacity(k);
        let mut need = k;
        for i in 0..n {
            if self.below(n - i) < need {
                out.push(i);
                need -= 1;
                if need == 0 {
                    break;
                }
            }
        }
        out
    }
}

/// SplitMix64: 64-bit state (the tuple field is the state word, so `SplitMix64(seed)` is the
/// generator seeded with `seed`), passes BigCrush, one multiply-xorshift chain per output.
#[derive(Debug, Clone)]
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }
}

impl Random for SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        mix64(self.0)
    }
}

/// The SplitMix64 finaliser: a bijective avalanche mix of one word.
pub fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Hash a seed and two counters into one well-mixed word.
pub fn hash3(seed: u64, a: u64, b: u64) -> u64 {
    mix64(mix64(mix64(seed ^ 0x243F_6A88_85A3_08D3).wrapping_add(a)).wrapping_add(b))
}

/// A sub-seed for the named purpose ("cameras", "noise", ...): streams for different purposes
/// are independent, so changing the noise level does not move the cameras.
pub fn stream_seed(seed: u64, name: &str) -> u64 {
    hash3(seed, fnv1a64(name.as_bytes()), 0)
}

/// FNV-1a, 64 bits: a stable hash of bytes (names of synth streams, case names of shards).
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xCBF2_9CE4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01B3);
    }
    h
}

/// Uniform in [0, 1) from the top 53 bits of a word.
pub fn unit_f64(x: u64) -> f64 {
    (x >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// One standard normal from two words (Box–Muller, the cosine branch; u1 in (0, 1], so the
/// logarithm is finite).
pub fn gaussian_from(x1: u64, x2: u64) -> f64 {
    let u1 = 1.0 - unit_f64(x1);
    let u2 = unit_f64(x2);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// xoshiro256++, seeded by four SplitMix64 words. Its Gaussians use both Box–Muller branches
/// (the sine one is kept for the next call), which the synthetic scans' streams rely on.
#[derive(Debug, Clone)]
pub struct Xoshiro256pp {
    s: [u64; 4],
    spare: Option<f64>,
}

impl Xoshiro256pp {
    pub fn new(seed: u64) -> Self {
        let mut sm = SplitMix64::new(seed);
        Self {
            s: [sm.next_u64(), sm.next_u64(), sm.next_u64(), sm.next_u64()],
            spare: None,
        }
    }

    /// The generator for the named purpose under `seed` (see [`stream_seed`]).
    pub fn stream(seed: u64, name: &str) -> Self {
        Self::new(stream_seed(seed, name))
    }
}

impl Random for Xoshiro256pp {
    fn next_u64(&mut self) -> u64 {
        let s = &mut self.s;
        let result = s[0].wrapping_add(s[3]).rotate_left(23).wrapping_add(s[0]);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        result
    }

    fn gaussian(&mut self) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        let u1 = 1.0 - self.uniform();
        let u2 = self.uniform();
        let rho = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (std::f64::consts::TAU * u2).sin_cos();
        self.spare = Some(rho * s);
        rho * c
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn moments(xs: &[f64]) -> (f64, f64) {
        let m = xs.iter().sum::<f64>() / xs.len() as f64;
        let v = xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / xs.len() as f64;
        (m, v)
    }

    #[test]
    fn splitmix_reference_values() {
        // First outputs of SplitMix64 seeded with 0 (Vigna's reference implementation).
        let mut s = SplitMix64::new(0);
        assert_eq!(s.next_u64(), 0xE220_A839_7B1D_CDAF);
        assert_eq!(s.next_u64(), 0x6E78_9E6A_A1B9_65F4);
    }

    #[test]
    fn xoshiro_reference_values() {
        // xoshiro256++ from the state [1, 2, 3, 4] (Vigna's reference implementation).
        let mut x = Xoshiro256pp {
            s: [1, 2, 3, 4],
            spare: None,
        };
        let first: Vec<u64> = (0..3).map(|_| x.next_u64()).collect();
        assert_eq!(first, [41_943_041, 58_720_359, 3_588_806_011_781_223]);
    }

    #[test]
    fn reproducible_and_roughly_uniform() {
        let xs: Vec<u64> = (0..10).map(|i| SplitMix64(i).next_u64()).collect();
        let ys: Vec<u64> = (0..10).map(|i| SplitMix64(i).next_u64()).collect();
        assert_eq!(xs, ys);
        let mut r = SplitMix64::new(1);
        let u: Vec<f64> = (0..20_000).map(|_| r.uniform()).collect();
        assert!((moments(&u).0 - 0.5).abs() < 0.01, "{:?}", moments(&u));
        assert!(u.iter().all(|x| (0.0..1.0).contains(x)));
        let b: Vec<usize> = (0..20_000).map(|_| r.below(10)).collect();
        assert!(b.iter().all(|&k| k < 10));
        assert!((0..10).all(|k| b.iter().filter(|&&x| x == k).count() > 1800));
    }

    #[test]
    fn gaussian_moments_for_every_generator() {
        let n = 200_000;
        let mut s = SplitMix64::new(7);
        let mut x = Xoshiro256pp::new(7);
        for xs in [
            (0..n).map(|_| s.gaussian()).collect::<Vec<_>>(),
            (0..n).map(|_| x.gaussian()).collect(),
            (0..n as u64)
                .map(|i| gaussian_from(hash3(3, i, 0), hash3(3, i, 1)))
                .collect(),
        ] {
            let (m, v) = moments(&xs);
            assert!(
                m.abs() < 0.01 && (v - 1.0).abs() < 0.015,
                "mean {m} var {v}"
            );
        }
    }

    #[test]
    fn selection_sampling_gives_k_distinct_sorted_indices() {
        let mut r = SplitMix64::new(3);
        let s = r.sample_indices(1000, 100);
        assert_eq!(s.len(), 100);
        assert!(s.windows(2).all(|w| w[0] < w[1]));
        assert!(*s.last().unwrap() < 1000);
        assert_eq!(r.sample_indices(5, 10), vec![0, 1, 2, 3, 4]);
    }

    #[test]
    fn streams_are_distinct_and_repeatable() {
        let a: Vec<u64> = (0..4)
            .map(|_| Xoshiro256pp::stream(5, "a").next_u64())
            .collect();
        assert!(a.windows(2).all(|w| w[0] == w[1]));
        assert_ne!(
            Xoshiro256pp::stream(5, "a").next_u64(),
            Xoshiro256pp::stream(5, "b").next_u64()
        );
        assert_ne!(
            Xoshiro256pp::stream(5, "a").next_u64(),
            Xoshiro256pp::stream(6, "a").next_u64()
        );
    }

    #[test]
    fn directions_and_rotations_are_uniform_enough() {
        // The mean of a uniform direction, and of R·e over uniform rotations, is 0.
        let mut r = Xoshiro256pp::new(11);
        let n = 20_000;
        let mut acc = Vector3::zeros();
        let mut dirs = Vector3::zeros();
        for _ in 0..n {
            acc += r.rotation() * Vector3::x();
            let d = r.unit_vector();
            assert!((d.norm() - 1.0).abs() < 1e-12);
            dirs += d;
        }
        assert!((acc / n as f64).norm() < 0.03);
        assert!((dirs / n as f64).norm() < 0.03);
    }
}
