//! Stitching (METHOD.md §1): move each camera frame into the robot base frame with
//! [`transform::Transform`] (`base_T_flange(pose) * flange_T_camera`), refine it against its
//! neighbours with [`icp::Icp`], then fan in with [`crate::merge::Merge`].
//!
//! - [`transform`]: the `Transform` stage and rigid-matrix helpers.
//! - [`icp`]: the `Icp` stage and the [`icp::icp`] function.

pub mod icp;
pub mod transform;

/// Deterministic random numbers for tests (no `rand` dependency).
#[cfg(test)]
pub(crate) mod testing {
    use nalgebra::{Unit, Vector3};

    /// splitmix64: a tiny deterministic generator for test data.
    pub(crate) struct Rng(pub u64);

    impl Rng {
        pub(crate) fn next_u64(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        }
        /// Uniform in [lo, hi).
        pub(crate) fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
            lo + (hi - lo) * ((self.next_u64() >> 11) as f64 / (1u64 << 53) as f64)
        }
        /// Standard normal (Box–Muller).
        pub(crate) fn normal(&mut self) -> f64 {
            let u1 = self.uniform(f64::MIN_POSITIVE, 1.0);
            let u2 = self.uniform(0.0, 1.0);
            (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
        }
        pub(crate) fn unit_vector(&mut self) -> Unit<Vector3<f64>> {
            loop {
                let v = Vector3::new(self.normal(), self.normal(), self.normal());
                if v.norm() > 1e-3 {
                    return Unit::new_normalize(v);
                }
            }
        }
    }
}
