//! A small, self-contained, seedable PRNG, so a synthetic case is a pure function of its seed
//! (no dependency whose stream could change between versions).
//!
//! - [`SplitMix64`] (Steele, Lea & Flood 2014) seeds the others and hashes counters: a ray's
//!   noise comes from `hash(seed, view, pixel)`, so it does not depend on thread scheduling.
//! - [`Rng`] is xoshiro256++ (Blackman & Vigna 2018) for sequential draws.
//! - Gaussians by Box–Muller; uniform rotations by Shoemake's unit-quaternion method (1992).

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

pub use crate::rng::{SplitMix64, mix64};

/// Hash a seed and two counters into one well-mixed word.
pub fn hash3(seed: u64, a: u64, b: u64) -> u64 {
    mix64(mix64(mix64(seed ^ 0x243F_6A88_85A3_08D3).wrapping_add(a)).wrapping_add(b))
}

/// A sub-seed for the named purpose ("cameras", "noise", ...): streams for different purposes
/// are independent, so changing the noise level does not move the cameras.
pub fn stream_seed(seed: u64, name: &str) -> u64 {
    // FNV-1a of the name, then mixed with the seed.
    let mut h: u64 = 0xCBF2_9CE4_8422_2325;
    for b in name.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01B3);
    }
    hash3(seed, h, 0)
}

/// Uniform in [0, 1) from the top 53 bits of a word.
pub fn unit_f64(x: u64) -> f64 {
    (x >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// One standard normal from two words (Box–Muller, the cosine branch).
pub fn gaussian_from(x1: u64, x2: u64) -> f64 {
    let u1 = 1.0 - unit_f64(x1); // (0, 1]: ln is finite
    let u2 = unit_f64(x2);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// xoshiro256++.
#[derive(Debug, Clone)]
pub struct Rng {
    s: [u64; 4],
    spare: Option<f64>,
}

impl Rng {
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

    pub fn next_u64(&mut self) -> u64 {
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

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        unit_f64(self.next_u64())
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Uniform integer in [0, n) (n > 0), by Lemire's multiply-shift (bias below 2^-32 here).
    pub fn below(&mut self, n: usize) -> usize {
        ((u128::from(self.next_u64()) * n as u128) >> 64) as usize
    }

    /// A standard normal (Box–Muller, both branches used).
    pub fn gaussian(&mut self) -> f64 {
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

    /// A direction uniform on the unit sphere (Archimedes: z uniform in [-1, 1]).
    pub fn unit_vector(&mut self) -> Vector3<f64> {
        let z = self.range(-1.0, 1.0);
        let a = self.range(0.0, std::f64::consts::TAU);
        let s = (1.0 - z * z).max(0.0).sqrt();
        Vector3::new(s * a.cos(), s * a.sin(), z)
    }

    /// A rotation uniform on SO(3) (Shoemake 1992, "Uniform random rotations").
    pub fn rotation(&mut self) -> UnitQuaternion<f64> {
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
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splitmix_reference_values() {
        // First outputs of SplitMix64 seeded with 0 (Vigna's reference implementation).
        let mut s = SplitMix64::new(0);
        assert_eq!(s.next_u64(), 0xE220_A839_7B1D_CDAF);
        assert_eq!(s.next_u64(), 0x6E78_9E6A_A1B9_65F4);
    }

    #[test]
    fn gaussian_moments() {
        let mut r = Rng::new(7);
        let n = 200_000;
        let xs: Vec<f64> = (0..n).map(|_| r.gaussian()).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0).abs() < 0.015, "var {var}");
        // The counter-hashed variant, as used per ray.
        let ys: Vec<f64> = (0..n as u64)
            .map(|i| gaussian_from(hash3(3, i, 0), hash3(3, i, 1)))
            .collect();
        let m2 = ys.iter().sum::<f64>() / n as f64;
        let v2 = ys.iter().map(|x| (x - m2).powi(2)).sum::<f64>() / n as f64;
        assert!(m2.abs() < 0.01 && (v2 - 1.0).abs() < 0.015, "{m2} {v2}");
    }

    #[test]
    fn streams_are_distinct_and_repeatable() {
        let a: Vec<u64> = (0..4).map(|_| Rng::stream(5, "a").next_u64()).collect();
        assert!(a.windows(2).all(|w| w[0] == w[1]));
        assert_ne!(
            Rng::stream(5, "a").next_u64(),
            Rng::stream(5, "b").next_u64()
        );
        assert_ne!(
            Rng::stream(5, "a").next_u64(),
            Rng::stream(6, "a").next_u64()
        );
    }

    #[test]
    fn rotations_are_uniform_enough() {
        // The mean of R·e over uniform rotations is 0.
        let mut r = Rng::new(11);
        let n = 20_000;
        let mut acc = Vector3::zeros();
        for _ in 0..n {
            acc += r.rotation() * Vector3::x();
        }
        assert!((acc / n as f64).norm() < 0.03);
    }
}
