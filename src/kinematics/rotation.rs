//! Elementary rotations and the factorization of a rotation into three
//! rotations about principal axes (seed eqs. 1–8), for all 12 sequences.
//!
//! Convention: a sequence `(a, b, c)` with angles `[α, β, γ]` is the
//! *intrinsic* product `q = q_a(α) ⊗ q_b(β) ⊗ q_c(γ)` (rotate about `a`,
//! then about the new `b`, then about the newest `c`). `q_z(ψ) ⊗ q_y(θ) ⊗
//! q_x(φ)` is the seed's `a³ ⊗ b² ⊗ c¹`. Angles are radians, right-handed.
//!
//! Ranges of [`Sequence::factor`]: the first and third angles lie in
//! `(-π, π]`; the middle one in `[-π/2, π/2]` for Cardan (Tait–Bryan)
//! sequences and in `[0, π]` for proper Euler sequences. At gimbal lock
//! (middle angle at ±π/2, respectively 0 or π) the third angle is defined as
//! 0 and the first carries the whole rotation about the locked axis.

use super::Quat;
use nalgebra::{Quaternion, Vector3};
use std::f64::consts::{FRAC_1_SQRT_2, FRAC_PI_2, PI, TAU};

/// Why four numbers are not an orientation.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum QuaternionError {
    #[error("a component is not finite")]
    NotFinite,
    #[error("the quaternion is zero")]
    Zero,
    #[error("the norm is {norm:.4}, more than 1 % off unit")]
    NotUnit { norm: f64 },
}

/// How far from unit norm a quaternion may be and still be normalized.
pub const UNIT_NORM_TOLERANCE: f64 = 0.01;

/// An orientation from its components `(w, x, y, z)` (scalar first): finite,
/// non-zero and within 1 % of unit norm, then normalized.
///
/// ```
/// use gaitq::kinematics::rotation::{unit_quaternion, QuaternionError};
/// let q = unit_quaternion(1.005, 0.0, 0.0, 0.0).unwrap();
/// assert!((q.w - 1.0).abs() < 1e-15);
/// assert!(matches!(unit_quaternion(0.5, 0.0, 0.0, 0.0), Err(QuaternionError::NotUnit { .. })));
/// assert_eq!(unit_quaternion(0.0, 0.0, 0.0, 0.0), Err(QuaternionError::Zero));
/// assert_eq!(unit_quaternion(f64::NAN, 0.0, 0.0, 1.0), Err(QuaternionError::NotFinite));
/// ```
pub fn unit_quaternion(w: f64, x: f64, y: f64, z: f64) -> Result<Quat, QuaternionError> {
    if !(w.is_finite() && x.is_finite() && y.is_finite() && z.is_finite()) {
        return Err(QuaternionError::NotFinite);
    }
    let norm = (w * w + x * x + y * y + z * z).sqrt();
    if norm == 0.0 {
        return Err(QuaternionError::Zero);
    }
    if (norm - 1.0).abs() > UNIT_NORM_TOLERANCE {
        return Err(QuaternionError::NotUnit { norm });
    }
    Ok(Quat::new_unchecked(Quaternion::new(w, x, y, z) / norm))
}

/// A principal axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Axis {
    X,
    Y,
    Z,
}

impl Axis {
    /// Index of the axis in a vector (and of the matching quaternion
    /// component, offset by one for the scalar part).
    pub const fn index(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
            Axis::Z => 2,
        }
    }

    const fn from_index(i: usize) -> Axis {
        match i {
            0 => Axis::X,
            1 => Axis::Y,
            _ => Axis::Z,
        }
    }

    /// The unit vector of the axis.
    pub fn unit(self) -> Vector3<f64> {
        let mut v = Vector3::zeros();
        v[self.index()] = 1.0;
        v
    }
}

/// The rotation by `angle` radians about `axis` (right-handed).
///
/// ```
/// use gaitq::kinematics::{Axis, rotation::elementary};
/// use nalgebra::Vector3;
/// let q = elementary(Axis::X, std::f64::consts::FRAC_PI_2);
/// // qx(+90°) takes Y to Z: the seed's C, segment Y (superior) to global Z (up).
/// let v = q * Vector3::y();
/// assert!((v - Vector3::z()).norm() < 1e-12);
/// ```
#[inline]
pub fn elementary(axis: Axis, angle: f64) -> Quat {
    let (s, c) = (0.5 * angle).sin_cos();
    let mut v = [0.0; 3];
    v[axis.index()] = s;
    Quat::new_unchecked(Quaternion::new(c, v[0], v[1], v[2]))
}

/// An axis sequence: three axes, consecutive ones different.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Sequence {
    axes: [Axis; 3],
}

impl Sequence {
    /// Z-Y-X, the seed's `a³b²c¹` (heading, pitch, roll).
    pub const ZYX: Sequence = Sequence::unchecked(Axis::Z, Axis::Y, Axis::X);
    /// Z-X-Y: the ISB / Grood–Suntay joint sequence in ISB axes (the seed's
    /// `a¹b³c²` in its own axes): flexion, ab/adduction, axial rotation.
    pub const ZXY: Sequence = Sequence::unchecked(Axis::Z, Axis::X, Axis::Y);

    /// All 12 sequences: the 6 Cardan ones, then the 6 proper Euler ones.
    pub const ALL: [Sequence; 12] = {
        use Axis::*;
        [
            Sequence::unchecked(X, Y, Z),
            Sequence::unchecked(X, Z, Y),
            Sequence::unchecked(Y, X, Z),
            Sequence::unchecked(Y, Z, X),
            Sequence::unchecked(Z, X, Y),
            Sequence::unchecked(Z, Y, X),
            Sequence::unchecked(X, Y, X),
            Sequence::unchecked(X, Z, X),
            Sequence::unchecked(Y, X, Y),
            Sequence::unchecked(Y, Z, Y),
            Sequence::unchecked(Z, X, Z),
            Sequence::unchecked(Z, Y, Z),
        ]
    };

    const fn unchecked(a: Axis, b: Axis, c: Axis) -> Sequence {
        Sequence { axes: [a, b, c] }
    }

    /// A sequence, or `None` when two consecutive axes are equal.
    pub fn new(a: Axis, b: Axis, c: Axis) -> Option<Sequence> {
        (a != b && b != c).then_some(Sequence { axes: [a, b, c] })
    }

    /// The three axes, in order of application.
    pub fn axes(self) -> [Axis; 3] {
        self.axes
    }

    /// A proper Euler sequence repeats its first axis (Z-X-Z, …).
    pub fn is_proper_euler(self) -> bool {
        self.axes[0] == self.axes[2]
    }

    /// `q_a(α) ⊗ q_b(β) ⊗ q_c(γ)`.
    #[inline]
    pub fn compose(self, angles: [f64; 3]) -> Quat {
        let [a, b, c] = self.axes;
        elementary(a, angles[0]) * elementary(b, angles[1]) * elementary(c, angles[2])
    }

    /// Splits `q` into the three angles of this sequence (radians), so that
    /// `self.compose(self.factor(q))` is `q` (or `−q`, the same rotation).
    ///
    /// `q` and `−q` give the same angles. The derivation (from the closed
    /// form of a proper Euler product, with Cardan sequences reduced to proper
    /// ones by a quarter turn about the middle axis) is in `docs/CONVENTIONS.md`.
    ///
    /// ```
    /// use gaitq::kinematics::Sequence;
    /// let angles = [0.3, -0.4, 1.2];
    /// let q = Sequence::ZXY.compose(angles);
    /// let back = Sequence::ZXY.factor(&q);
    /// for (a, b) in angles.iter().zip(back) {
    ///     assert!((a - b).abs() < 1e-12);
    /// }
    /// ```
    #[inline]
    pub fn factor(self, q: &Quat) -> [f64; 3] {
        let [a0, b0, c0] = self.axes;
        let i = a0.index();
        let j = b0.index();
        let proper = a0 == c0;
        // Third axis index and the sign of the permutation (i, j, k).
        let k = 3 - i - j;
        let eps = if (i + 1) % 3 == j { 1.0 } else { -1.0 };
        let v = [q.i, q.j, q.k];
        let (w, qi, qj, qk) = (q.w, v[i], v[j], v[Axis::from_index(k).index()]);

        // Proper Euler i-j-i: q = [cβ cos σ, cβ sin σ (u_i), sβ cos δ (u_j),
        // ε sβ sin δ (u_k)] with σ = (α+γ)/2, δ = (α−γ)/2, cβ = cos(β/2).
        // Cardan i-j-k: q ⊗ q_j(π/2) is the proper i-j-i product with
        // β' = β + π/2 and γ' = −ε γ.
        let (a, b, c, d) = if proper {
            (w, qi, qj, eps * qk)
        } else {
            let s = FRAC_1_SQRT_2;
            (
                s * (w - qj),
                s * (qi - eps * qk),
                s * (w + qj),
                s * (eps * qk + qi),
            )
        };
        let ab = (a * a + b * b).sqrt();
        let cd = (c * c + d * d).sqrt();
        let middle = 2.0 * cd.atan2(ab);
        let sigma = b.atan2(a);
        let delta = d.atan2(c);
        // Gimbal lock: β' = 0 leaves only α+γ defined, β' = π only α−γ.
        const LOCK: f64 = 1e-12;
        let (first, third) = if cd <= LOCK * ab {
            (2.0 * sigma, 0.0)
        } else if ab <= LOCK * cd {
            (2.0 * delta, 0.0)
        } else {
            (sigma + delta, sigma - delta)
        };
        if proper {
            [wrap(first), middle, wrap(third)]
        } else {
            [wrap(first), middle - FRAC_PI_2, wrap(-eps * third)]
        }
    }
}

/// [`Sequence::ZXY`]`.factor`, the joint-angle sequence, from the rotation
/// matrix of `q` directly: two `atan2` and one `asin` instead of three
/// `atan2` and two square roots. `R = R_z(α) R_x(β) R_y(γ)` has
/// `R₂₁ = sin β`, `R₀₁ = −sin α cos β`, `R₁₁ = cos α cos β`,
/// `R₂₀ = −cos β sin γ`, `R₂₂ = cos β cos γ`. Near gimbal lock
/// (|sin β| > 0.9, where `asin` loses digits) it defers to the general method.
#[inline]
pub fn factor_zxy(q: &Quat) -> [f64; 3] {
    let (w, x, y, z) = (q.w, q.i, q.j, q.k);
    let sin_b = 2.0 * (w * x + y * z);
    if sin_b.abs() > 0.9 {
        return Sequence::ZXY.factor(q);
    }
    let alpha = (2.0 * (w * z - x * y)).atan2(1.0 - 2.0 * (x * x + z * z));
    let gamma = (2.0 * (w * y - x * z)).atan2(1.0 - 2.0 * (x * x + y * y));
    [alpha, sin_b.asin(), gamma]
}

/// The seed's own factorization of `q = a³ ⊗ b² ⊗ c¹` (Z-Y-X), eqs. 6–8 as
/// `docs/METHOD.md` corrects them: `φ` from eq. 6 with the signs fixed, then
/// `p = q ⊗ (c¹)*`, `θ` and `ψ` from the half-angle ratios of `p`, with the
/// sign of `q` and the `p0 = p2 = 0` branch handled. Returns `[ψ, θ, φ]`.
///
/// It agrees with [`Sequence::ZYX`]`.factor`; it is kept as the
/// transcription of the paper that the tests check the general method against.
pub fn seed_factor_zyx(q: &Quat) -> [f64; 3] {
    let (q0, q1, q2, q3) = (q.w, q.i, q.j, q.k);
    let phi = (2.0 * (q0 * q1 + q2 * q3)).atan2(q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3);
    let p = q.quaternion() * elementary(Axis::X, phi).conjugate().quaternion();
    // p = a³ ⊗ b² = [a0 b0, −a3 b2, a0 b2, a3 b0]. Choose the sign of p
    // (q and −q are one rotation) that makes a0 b0 ≥ 0.
    let sign = if p.w < 0.0 { -1.0 } else { 1.0 };
    let (p0, p1, p2, p3) = (sign * p.w, sign * p.i, sign * p.j, sign * p.k);
    let (theta, psi) = if p0.abs() < 1e-12 && p2.abs() < 1e-12 {
        // ψ = ±180°: a0 = 0, so p1 = −a3 b2 and p3 = a3 b0, a3 = ±1.
        // Take a3 = 1 (ψ = 180°, inside (-π, π]).
        (2.0 * (-p1).atan2(p3), PI)
    } else {
        (2.0 * p2.atan2(p0), 2.0 * p3.atan2(p0))
    };
    [wrap(psi), wrap(theta), wrap(phi)]
}

/// Wraps an angle to `(-π, π]`.
#[inline]
pub fn wrap(angle: f64) -> f64 {
    if angle > PI {
        angle - 2.0 * PI
    } else if angle <= -PI {
        angle + 2.0 * PI
    } else {
        angle
    }
}

/// An angle in (−π, π].
pub fn wrap_pi(a: f64) -> f64 {
    let w = (a + PI).rem_euclid(TAU) - PI;
    if w == -PI { PI } else { w }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn same_rotation(a: &Quat, b: &Quat) -> f64 {
        a.angle_to(b)
    }

    fn angles_for(seq: Sequence) -> impl Strategy<Value = [f64; 3]> {
        let middle = if seq.is_proper_euler() {
            0.0..PI
        } else {
            -FRAC_PI_2..FRAC_PI_2
        };
        (-PI..PI, middle, -PI..PI).prop_map(|(a, b, c)| [a, b, c])
    }

    #[test]
    fn twelve_distinct_sequences() {
        let mut seen = std::collections::HashSet::new();
        for s in Sequence::ALL {
            assert!(Sequence::new(s.axes[0], s.axes[1], s.axes[2]).is_some());
            assert!(seen.insert(s));
        }
        assert_eq!(
            Sequence::ALL.iter().filter(|s| s.is_proper_euler()).count(),
            6
        );
        assert!(Sequence::new(Axis::X, Axis::X, Axis::Y).is_none());
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]

        /// compose → factor → compose gives the same rotation for any
        /// angles in every sequence, gimbal lock included.
        #[test]
        fn round_trip_every_sequence(
            (seq_i, angles) in (0usize..12).prop_flat_map(|i| (Just(i), angles_for(Sequence::ALL[i]))),
        ) {
            let seq = Sequence::ALL[seq_i];
            let q = seq.compose(angles);
            let back = seq.factor(&q);
            prop_assert!(same_rotation(&q, &seq.compose(back)) < 1e-9, "{seq:?} {angles:?} -> {back:?}");
        }

        /// factor → compose reproduces any unit quaternion.
        #[test]
        fn any_rotation_factors(seq_i in 0usize..12, w in -1f64..1.0, x in -1f64..1.0, y in -1f64..1.0, z in -1f64..1.0) {
            prop_assume!(w * w + x * x + y * y + z * z > 1e-3);
            let q = Quat::new_normalize(Quaternion::new(w, x, y, z));
            let seq = Sequence::ALL[seq_i];
            let f = seq.factor(&q);
            prop_assert!(same_rotation(&q, &seq.compose(f)) < 1e-9);
            let middle_ok = if seq.is_proper_euler() { (0.0..=PI).contains(&f[1]) } else { (-FRAC_PI_2..=FRAC_PI_2).contains(&f[1]) };
            prop_assert!(middle_ok && f[0] > -PI && f[0] <= PI && f[2] > -PI && f[2] <= PI, "{f:?}");
        }

        #[test]
        fn angles_recovered_away_from_lock(
            seq_i in 0usize..12,
            a in -3.1f64..3.1, b01 in 0.02f64..0.98, c in -3.1f64..3.1,
        ) {
            let seq = Sequence::ALL[seq_i];
            let b = if seq.is_proper_euler() { b01 * PI } else { (b01 - 0.5) * PI };
            let q = seq.compose([a, b, c]);
            let back = seq.factor(&q);
            prop_assert!((back[0] - a).abs() < 1e-9, "{seq:?} first {a} vs {}", back[0]);
            prop_assert!((back[1] - b).abs() < 1e-9, "{seq:?} middle {b} vs {}", back[1]);
            prop_assert!((back[2] - c).abs() < 1e-9, "{seq:?} third {c} vs {}", back[2]);
        }

        #[test]
        fn sign_of_q_does_not_matter(
            seq_i in 0usize..12,
            a in -3.1f64..3.1, b01 in 0.02f64..0.98, c in -3.1f64..3.1,
        ) {
            let seq = Sequence::ALL[seq_i];
            let b = if seq.is_proper_euler() { b01 * PI } else { (b01 - 0.5) * PI };
            let q = seq.compose([a, b, c]);
            let neg = Quat::new_unchecked(-q.into_inner());
            let x = seq.factor(&q);
            let y = seq.factor(&neg);
            for n in 0..3 {
                prop_assert!((wrap(x[n] - y[n])).abs() < 1e-9);
            }
        }

        /// The fast joint-angle path agrees with the general method on any
        /// rotation, the sign of q included.
        #[test]
        fn fast_zxy_agrees_with_the_general_method(w in -1f64..1.0, x in -1f64..1.0, y in -1f64..1.0, z in -1f64..1.0) {
            prop_assume!(w * w + x * x + y * y + z * z > 1e-3);
            let q = Quat::new_normalize(Quaternion::new(w, x, y, z));
            let (fast, general) = (factor_zxy(&q), Sequence::ZXY.factor(&q));
            for n in 0..3 {
                prop_assert!(wrap(fast[n] - general[n]).abs() < 1e-9, "{fast:?} vs {general:?}");
            }
        }

        #[test]
        fn zyx_agrees_with_nalgebra(a in -3.1f64..3.1, b in -1.55f64..1.55, c in -3.1f64..3.1) {
            let q = Sequence::ZYX.compose([a, b, c]);
            let (roll, pitch, yaw) = q.euler_angles();
            let f = Sequence::ZYX.factor(&q);
            prop_assert!((f[0] - yaw).abs() < 1e-9);
            prop_assert!((f[1] - pitch).abs() < 1e-9);
            prop_assert!((f[2] - roll).abs() < 1e-9);
        }

        #[test]
        fn seed_transcription_agrees(a in -3.1f64..3.1, b in -1.55f64..1.55, c in -3.1f64..3.1) {
            let q = Sequence::ZYX.compose([a, b, c]);
            let f = Sequence::ZYX.factor(&q);
            let s = seed_factor_zyx(&q);
            for n in 0..3 {
                prop_assert!((wrap(f[n] - s[n])).abs() < 1e-9, "{f:?} vs {s:?}");
            }
        }
    }

    #[test]
    fn gimbal_lock_has_a_defined_answer() {
        for seq in Sequence::ALL {
            let locks: &[f64] = if seq.is_proper_euler() {
                &[0.0, PI]
            } else {
                &[FRAC_PI_2, -FRAC_PI_2]
            };
            for &m in locks {
                let q = seq.compose([0.7, m, -0.4]);
                let f = seq.factor(&q);
                assert!(f.iter().all(|x| x.is_finite()));
                assert_eq!(
                    f[2], 0.0,
                    "{seq:?} at lock {m}: third angle is defined as 0"
                );
                assert!((f[1] - m).abs() < 1e-6, "{seq:?} middle {m} vs {}", f[1]);
                assert!(same_rotation(&q, &seq.compose(f)) < 1e-6, "{seq:?} {f:?}");
            }
        }
    }

    #[test]
    fn seed_zyx_branch_at_180_degrees() {
        // ψ = 180°, θ = 30°, φ = 0: p0 = p2 = 0 exactly.
        let q = Sequence::ZYX.compose([PI, 30f64.to_radians(), 0.0]);
        let s = seed_factor_zyx(&q);
        assert!(
            same_rotation(&q, &Sequence::ZYX.compose(s)) < 1e-12,
            "{s:?}"
        );
        assert!((s[1] - 30f64.to_radians()).abs() < 1e-12);
        assert!((s[0].abs() - PI).abs() < 1e-12);
    }

    #[test]
    fn hand_computed_vector() {
        // qz(90°) ⊗ qx(90°): w = 1/2, x = 1/2, y = 1/2, z = 1/2 (by hand:
        // (c + s k)(c + s i) = c² + cs i + cs k + s² j, c = s = 1/√2).
        let q = Sequence::ZXY.compose([FRAC_PI_2, FRAC_PI_2 * 0.5, 0.0]);
        let h = elementary(Axis::Z, FRAC_PI_2) * elementary(Axis::X, FRAC_PI_2);
        assert!((h.w - 0.5).abs() < 1e-15 && (h.i - 0.5).abs() < 1e-15);
        assert!((h.j - 0.5).abs() < 1e-15 && (h.k - 0.5).abs() < 1e-15);
        let f = Sequence::ZXY.factor(&h);
        assert!((f[0] - FRAC_PI_2).abs() < 1e-12 && (f[1] - FRAC_PI_2).abs() < 1e-6);
        let f2 = Sequence::ZXY.factor(&q);
        assert!((f2[0] - FRAC_PI_2).abs() < 1e-12);
        assert!((f2[1] - FRAC_PI_2 * 0.5).abs() < 1e-12);
        assert!(f2[2].abs() < 1e-12);
    }
}
