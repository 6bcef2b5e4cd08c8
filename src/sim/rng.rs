//! A small deterministic generator (SplitMix64) so that a seed reproduces a
//! recording on every platform, without a dependency.

use crate::kinematics::Quat;
use nalgebra::{Quaternion, Vector3};
use std::f64::consts::PI;

#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(seed ^ 0x9E37_79B9_7F4A_7C15)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    /// Uniform in [−π, π).
    pub fn angle(&mut self) -> f64 {
        self.uniform(-PI, PI)
    }

    /// Standard normal (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u1 = 1.0 - self.unit();
        let u2 = self.unit();
        (-2.0 * u1.ln()).sqrt() * (2.0 * PI * u2).cos()
    }

    /// A rotation drawn uniformly over SO(3) (a normalized 4-D Gaussian).
    pub fn rotation(&mut self) -> Quat {
        loop {
            let q = Quaternion::new(self.normal(), self.normal(), self.normal(), self.normal());
            if q.norm() > 1e-6 {
                return Quat::new_normalize(q);
            }
        }
    }

    /// A small rotation whose rotation vector has `sigma` (radians) standard
    /// deviation on each axis.
    pub fn small_rotation(&mut self, sigma: f64) -> Quat {
        let v = Vector3::new(self.normal(), self.normal(), self.normal()) * sigma;
        Quat::from_scaled_axis(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn is_deterministic_and_roughly_normal() {
        let mut a = Rng::new(7);
        let mut b = Rng::new(7);
        assert_eq!(a.next_u64(), b.next_u64());
        let n = 20_000;
        let xs: Vec<f64> = (0..n).map(|_| a.normal()).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.03, "{mean}");
        assert!((var - 1.0).abs() < 0.05, "{var}");
    }

    #[test]
    fn small_rotation_has_the_stated_spread() {
        let mut r = Rng::new(3);
        let sigma = 0.5f64.to_radians();
        let n = 20_000;
        let mean_sq = (0..n)
            .map(|_| r.small_rotation(sigma).angle().powi(2))
            .sum::<f64>()
            / n as f64;
        // |v|² of a 3-D Gaussian has mean 3σ².
        assert!((mean_sq / (3.0 * sigma * sigma) - 1.0).abs() < 0.05);
    }
}
