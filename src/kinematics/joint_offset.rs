//! A joint's heading offset between its two sensors' global frames, from
//! sums over its movement that a calibration and a stream accumulate alike
//! (`docs/CONVENTIONS.md`, "Walking calibration").
//!
//! For a hinge the axis is one vector in G seen from both sensors,
//! `R_p j_p = q_z(δ) R_c j_c`. Its vertical part, `u_p·j_p = u_c·j_c` with
//! `u = Rᵀ e_z` each sensor's up direction, holds whatever the heading
//! offset `δ`: the axes come from gravity alone, as the null space of
//! `M = Σ v vᵀ`, `v = (u_p, −u_c)`. Their horizontal parts then give `δ`
//! in closed form. Both need only sums, kept per stretch ([`OffsetStats`])
//! so that a leave-one-stretch-out jackknife tells how well `δ` is
//! determined: no fixed eigenvalue ratio, which sensor noise breaks.
//!
//! Sensor noise (white, `σ` per axis) adds `σ² (I − u uᵀ)` per frame to
//! each side's block of `M` on average; [`OffsetStats::gravity`] takes
//! that share out before it looks for the null space, so that noise does
//! not turn the axes toward whatever it perturbs least.

use super::Quat;
use super::rotation::wrap_pi;
use nalgebra::{Matrix2, Matrix3, Matrix6, SymmetricEigen, Vector2, Vector3, Vector6};
use std::f64::consts::PI;

/// The sums of one stretch of a joint's movement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OffsetStats {
    /// `Σ v vᵀ`, `v = (u_p, −u_c)`.
    m: Matrix6<f64>,
    /// `Σ R_pᵀ K^i R_c` for `i` = 0, 1, 2, `K = [e_z]×`: `S(δ) = S0 +
    /// sin δ·S1 + (1 − cos δ)·S2` is the hinge fit's matrix for any `δ`,
    /// and `j_pᵀ S1 j_c`, `−j_pᵀ S2 j_c` the sums of the horizontal parts'
    /// cross and dot products for any pair of axes.
    s: [Matrix3<f64>; 3],
    /// `Σ u_p`, `Σ u_c`: how far each segment tilts.
    sum_up: Vector3<f64>,
    sum_uc: Vector3<f64>,
    n: usize,
}

impl Default for OffsetStats {
    fn default() -> Self {
        OffsetStats {
            m: Matrix6::zeros(),
            s: [Matrix3::zeros(); 3],
            sum_up: Vector3::zeros(),
            sum_uc: Vector3::zeros(),
            n: 0,
        }
    }
}

impl std::ops::AddAssign for OffsetStats {
    fn add_assign(&mut self, o: OffsetStats) {
        self.m += o.m;
        for (a, b) in self.s.iter_mut().zip(o.s) {
            *a += b;
        }
        self.sum_up += o.sum_up;
        self.sum_uc += o.sum_uc;
        self.n += o.n;
    }
}

impl std::ops::SubAssign for OffsetStats {
    fn sub_assign(&mut self, o: OffsetStats) {
        self.m -= o.m;
        for (a, b) in self.s.iter_mut().zip(o.s) {
            *a -= b;
        }
        self.sum_up -= o.sum_up;
        self.sum_uc -= o.sum_uc;
        self.n -= o.n;
    }
}

/// What stops [`OffsetStats::gravity`] from giving an offset.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Unobserved {
    /// A segment's up direction swung less than this RMS angle (degrees):
    /// its axis is free about the vertical (a foot flat on the floor).
    NoTilt { spread_deg: f64 },
    /// The axes are never horizontal enough to compare their headings.
    AxesVertical,
    /// The axis tilted out of the horizontal by only this RMS angle
    /// (degrees): it would fit as well with one side's sign flipped, that
    /// is with the offset half a turn away.
    AxisLevel { tilt_deg: f64 },
    /// The leave-one-stretch-out estimates scatter by this much (degrees,
    /// the jackknife's standard error): the movement does not pin the
    /// axes (the gravity constraint has more than one solution).
    Scattered { se_deg: f64 },
    /// The gravity constraint misses by this RMS angle (degrees): the
    /// joint moves too far from one hinge for its offset to be read from
    /// one.
    NotAHinge { residual_deg: f64 },
    /// Too few frames or stretches to tell.
    TooLittle,
}

impl std::fmt::Display for Unobserved {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Unobserved::NoTilt { spread_deg } => write!(
                f,
                "a segment tilted only {spread_deg:.1}° RMS (at least {MIN_TILT_SPREAD_DEG}° needed)"
            ),
            Unobserved::AxesVertical => write!(f, "its axes are never horizontal enough"),
            Unobserved::AxisLevel { tilt_deg } => write!(
                f,
                "its axis tilted only {tilt_deg:.1}° RMS out of the horizontal (at least {MIN_AXIS_TILT_DEG}° needed)"
            ),
            Unobserved::Scattered { se_deg } => write!(
                f,
                "the estimate scatters by {se_deg:.1}° between stretches of the movement (at most {MAX_SE_DEG}°)"
            ),
            Unobserved::NotAHinge { residual_deg } => write!(
                f,
                "it moves too far from one hinge: the axes' tilts differ by {residual_deg:.1}° RMS (at most {MAX_RESIDUAL_DEG}°)"
            ),
            Unobserved::TooLittle => write!(f, "the movement is too short"),
        }
    }
}

/// How far (RMS, degrees) each segment's up direction must swing.
pub const MIN_TILT_SPREAD_DEG: f64 = 5.0;
/// How far (RMS, degrees) the two sides' axes may tilt apart: the
/// simulator's ankle, with 4° of inversion and 3° of rotation beside
/// dorsiflexion, misses by 3.1°; with 10° of inversion by 8°, which pulls
/// its offset 7° off.
pub const MAX_RESIDUAL_DEG: f64 = 5.0;
/// How far (RMS, degrees) the axis must tilt out of the horizontal.
pub const MIN_AXIS_TILT_DEG: f64 = 2.0;
/// The largest jackknife standard error (degrees) of a determined offset:
/// an ankle's offset 1.5° off turns its dorsiflexion (about 10° RMS in
/// gait) into the other two angles by about 0.3° RMS.
pub const MAX_SE_DEG: f64 = 1.5;
/// Stretches a jackknife needs.
pub const MIN_STRETCHES: usize = 6;

/// What [`OffsetStats::gravity`] needs besides the movement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OffsetPriors {
    /// The two sensors' up directions at the N-pose (sensor coordinates),
    /// where a knee's or ankle's axis is horizontal.
    pub npose_up: [Vector3<f64>; 2],
    /// Each sensor's noise variance per axis, rad² (0 for smooth fusion).
    pub noise: [f64; 2],
}

/// A determined offset.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Offset {
    /// `δ`: the turn `q_z(δ)` that brings the child sensor's global frame
    /// into the parent's, radians.
    pub delta: f64,
    /// The jackknife's standard error, degrees.
    pub se_deg: f64,
    /// The axes in each sensor's coordinates (unit).
    pub axes: [Vector3<f64>; 2],
    /// How far the hinge's gravity constraint misses, RMS over the
    /// movement, the noise's share taken out: the angle (degrees) by which
    /// `u_p·j_p` and `u_c·j_c` differ, 0 for an ideal hinge.
    pub residual_deg: f64,
}

impl OffsetStats {
    /// Adds one frame: the parent's and the child's `q_GS`.
    pub fn add(&mut self, qp: &Quat, qc: &Quat) {
        let (rp, rc) = (qp.to_rotation_matrix(), qc.to_rotation_matrix());
        let (rp, rc) = (rp.matrix(), rc.matrix());
        let (up, uc) = (rp.row(2).transpose(), rc.row(2).transpose());
        let v = Vector6::new(up.x, up.y, up.z, -uc.x, -uc.y, -uc.z);
        self.m += v * v.transpose();
        // K R_c and K² R_c without the products: K maps (x, y, z) to
        // (−y, x, 0).
        let (r0, r1) = (rc.row(0).into_owned(), rc.row(1).into_owned());
        let zero = nalgebra::RowVector3::zeros();
        let k_rc = Matrix3::from_rows(&[-r1, r0, zero]);
        let k2_rc = Matrix3::from_rows(&[-r0, -r1, zero]);
        let rp_t = rp.transpose();
        self.s[0] += rp_t * rc;
        self.s[1] += rp_t * k_rc;
        self.s[2] += rp_t * k2_rc;
        self.sum_up += up;
        self.sum_uc += uc;
        self.n += 1;
    }

    pub fn frames(&self) -> usize {
        self.n
    }

    /// `δ` for given axes: `atan2(Σ w sin d, Σ w cos d)`, the headings of
    /// `R_p j_p` and `R_c j_c` compared, weighted by their horizontal
    /// lengths; `None` when those are short on average.
    pub fn delta_for(&self, jp: &Vector3<f64>, jc: &Vector3<f64>) -> Option<f64> {
        let (s, c) = self.constraint_mean(jp, jc);
        (self.n > 0 && s.hypot(c) > 0.5).then(|| s.atan2(c))
    }

    /// The mean `(w sin d, w cos d)` of the horizontal parts of
    /// `R_p j_p` and `R_c j_c` (see [`crate::kinematics::heading`]).
    pub fn constraint_mean(&self, jp: &Vector3<f64>, jc: &Vector3<f64>) -> (f64, f64) {
        let n = self.n.max(1) as f64;
        (
            jp.dot(&(self.s[1] * jc)) / n,
            -jp.dot(&(self.s[2] * jc)) / n,
        )
    }

    /// The hinge fit `σ1(S(δ))/N` (1 for a perfect hinge at this `δ`).
    pub fn hinge_fit(&self, delta: f64) -> f64 {
        let [s0, s1, s2] = self.s;
        (s0 + delta.sin() * s1 + (1.0 - delta.cos()) * s2)
            .singular_values()
            .max()
            / self.n.max(1) as f64
    }

    /// The `δ` whose `S(δ)` has the largest top singular value (the joint
    /// is most nearly one hinge), by a 1° grid and a golden-section
    /// search; `None` without frames.
    pub fn best_hinge(&self) -> Option<f64> {
        if self.n == 0 {
            return None;
        }
        let best = (0..360)
            .map(|i| (i as f64).to_radians() - PI)
            .max_by(|a, b| self.hinge_fit(*a).total_cmp(&self.hinge_fit(*b)))?;
        let g = (5f64.sqrt() - 1.0) / 2.0;
        let (mut lo, mut hi) = (best - 1f64.to_radians(), best + 1f64.to_radians());
        for _ in 0..40 {
            let (a, b) = (hi - g * (hi - lo), lo + g * (hi - lo));
            if self.hinge_fit(a) > self.hinge_fit(b) {
                hi = b;
            } else {
                lo = a;
            }
        }
        Some(wrap_pi(0.5 * (lo + hi)))
    }

    /// The RMS angle (degrees) each segment's up direction swings by.
    fn tilt_deg(&self) -> f64 {
        let spread = |sum: &Vector3<f64>| {
            // |mean of unit vectors| = cos(spread) for small spreads.
            (sum.norm() / self.n as f64)
                .clamp(-1.0, 1.0)
                .acos()
                .to_degrees()
        };
        spread(&self.sum_up).min(spread(&self.sum_uc))
    }

    /// The axes from gravity alone and the `δ` they give, without a
    /// verdict on how well they are determined. `noise` is each sensor's
    /// noise variance per axis (rad²); `npose_up` the up directions of the
    /// two sensors at the N-pose, where the axis is horizontal.
    fn gravity_axes(&self, priors: &OffsetPriors) -> Option<Offset> {
        let OffsetPriors { npose_up, noise } = priors;
        if self.n == 0 {
            return None;
        }
        let mut m = self.m;
        for (side, var) in noise.iter().enumerate() {
            let block = m.fixed_view::<3, 3>(3 * side, 3 * side).into_owned();
            let expected = (Matrix3::identity() * self.n as f64 - block) * *var;
            let mut view = m.fixed_view_mut::<3, 3>(3 * side, 3 * side);
            view -= expected;
        }
        let e = SymmetricEigen::new(m);
        let mut order = [0usize, 1, 2, 3, 4, 5];
        order.sort_by(|&a, &b| e.eigenvalues[a].total_cmp(&e.eigenvalues[b]));
        // Two near solutions: the hinge axis, and both segments' long
        // axes (up in a near-upright pose keeps u·j near 1 on both sides).
        // Of their span, the pair most horizontal at the N-pose.
        let basis = [order[0], order[1]].map(|i| e.eigenvectors.column(i).into_owned());
        let vertical = |x: &Vector6<f64>| {
            Vector2::new(
                npose_up[0].dot(&x.fixed_rows::<3>(0)),
                npose_up[1].dot(&x.fixed_rows::<3>(3)),
            )
        };
        let a = Matrix2::from_columns(&[vertical(&basis[0]), vertical(&basis[1])]);
        let small = SymmetricEigen::new(a.transpose() * a);
        let c = small.eigenvectors.column(small.eigenvalues.imin());
        let x = basis[0] * c[0] + basis[1] * c[1];
        let jp = x.fixed_rows::<3>(0).into_owned().try_normalize(1e-9)?;
        let jc = x.fixed_rows::<3>(3).into_owned().try_normalize(1e-9)?;
        let delta = self.delta_for(&jp, &jc)?;
        Some(Offset {
            delta,
            se_deg: 0.0,
            axes: [jp, jc],
            residual_deg: self.residual_deg(&[jp, jc], noise),
        })
    }

    /// How far (RMS, degrees) `u_p·j_p` and `u_c·j_c` differ over these
    /// frames for the axes `j`, the noise's share taken out.
    pub fn residual_deg(&self, axes: &[Vector3<f64>; 2], noise: &[f64; 2]) -> f64 {
        let [jp, jc] = axes;
        let x = Vector6::new(jp.x, jp.y, jp.z, jc.x, jc.y, jc.z);
        let n = self.n.max(1) as f64;
        let mut r = x.dot(&(self.m * x)) / n;
        // Noise adds σ²(1 − (u·j)²) per side on average.
        for (side, j) in axes.iter().enumerate() {
            let block = self.m.fixed_view::<3, 3>(3 * side, 3 * side);
            r -= noise[side] * (1.0 - j.dot(&(block * j)) / n);
        }
        r.max(0.0).sqrt().min(1.0).asin().to_degrees()
    }

    /// How far (RMS, degrees) the axes `j` tilt out of the horizontal over
    /// the movement, the noise's share taken out; the less of the two
    /// sides. An axis that stays horizontal keeps `u·j = 0` on both sides
    /// whatever the sign of each: the offset and the offset + 180° then
    /// fit alike, and the tilt is what tells them apart.
    fn axis_tilt_deg(&self, axes: &[Vector3<f64>; 2], noise: &[f64; 2]) -> f64 {
        let n = self.n.max(1) as f64;
        (0..2)
            .map(|side| {
                let block = self.m.fixed_view::<3, 3>(3 * side, 3 * side);
                let j = &axes[side];
                let measured = j.dot(&(block * j)) / n;
                // Noise adds σ²(1 − (u·j)²) per frame on average.
                let var = noise[side];
                ((measured - var) / (1.0 - var))
                    .max(0.0)
                    .sqrt()
                    .asin()
                    .to_degrees()
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// The offset from gravity-only axes over all of `stretches`, with the
    /// jackknife's standard error over them, or why it is not determined.
    pub fn gravity(stretches: &[OffsetStats], priors: &OffsetPriors) -> Result<Offset, Unobserved> {
        let mut all = OffsetStats::default();
        for s in stretches {
            all += *s;
        }
        let used = stretches.iter().filter(|s| s.n > 0).count();
        if used < MIN_STRETCHES {
            return Err(Unobserved::TooLittle);
        }
        let tilt = all.tilt_deg();
        if tilt < MIN_TILT_SPREAD_DEG {
            return Err(Unobserved::NoTilt { spread_deg: tilt });
        }
        let mut best = all.gravity_axes(priors).ok_or(Unobserved::AxesVertical)?;
        if best.residual_deg > MAX_RESIDUAL_DEG {
            return Err(Unobserved::NotAHinge {
                residual_deg: best.residual_deg,
            });
        }
        let axis_tilt = all.axis_tilt_deg(&best.axes, &priors.noise);
        if axis_tilt < MIN_AXIS_TILT_DEG {
            return Err(Unobserved::AxisLevel {
                tilt_deg: axis_tilt,
            });
        }
        // Leave one stretch out at a time.
        let mut sum_sq = 0.0;
        for s in stretches.iter().filter(|s| s.n > 0) {
            let mut rest = all;
            rest -= *s;
            let Some(d) = rest.gravity_axes(priors) else {
                return Err(Unobserved::AxesVertical);
            };
            sum_sq += wrap_pi(d.delta - best.delta).powi(2);
        }
        let k = used as f64;
        let se_deg = ((k - 1.0) / k * sum_sq).sqrt().to_degrees();
        if se_deg > MAX_SE_DEG {
            return Err(Unobserved::Scattered { se_deg });
        }
        best.se_deg = se_deg;
        Ok(best)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::rotation::{Axis, elementary};
    use crate::sim::Rng;

    /// An ideal hinge about `axis` (child coordinates = parent's at zero
    /// flexion), both segments tilting as a shank and foot do in gait,
    /// the child sensor's global frame turned `offset`, random mounts, and
    /// white noise of `rms_deg` (RMS angle) on every sample, the child
    /// turning `wobble` (radians) about its forward axis besides; in stretches
    /// of 5 s over a minute (the calibration's longest movement); the
    /// parent rolls by `roll_amplitude` (radians) about its
    /// forward axis, which tilts the hinge. Returns the stretches, the true axes in each
    /// sensor's coordinates, and the priors (the N-pose up directions and
    /// the noise).
    fn hinge(
        offset: f64,
        rms_deg: f64,
        roll_amplitude: f64,
        wobble: f64,
        seed: u64,
    ) -> (Vec<OffsetStats>, [Vector3<f64>; 2], OffsetPriors) {
        let mut rng = Rng::new(seed);
        let (mp, mc) = (rng.rotation(), rng.rotation());
        let sigma = rms_deg.to_radians() / 3f64.sqrt();
        let heading = rng.angle();
        // Segment axes: Z to the right (the hinge), Y up at the N-pose.
        let b0 = elementary(Axis::Z, heading) * elementary(Axis::X, std::f64::consts::FRAC_PI_2);
        let mut stretches = vec![OffsetStats::default(); 12];
        for i in 0..3600 {
            let t = i as f64 / 60.0;
            let pitch = 0.35 * (t * 6.0).sin();
            let flex = 0.25 * (t * 6.0 + 1.3).sin() + 0.1 * (t * 12.0).sin();
            let turn = 0.4 * (t * 0.3).sin();
            let roll = roll_amplitude * (t * 6.0 + 0.4).sin();
            let parent = elementary(Axis::Z, turn)
                * b0
                * elementary(Axis::X, roll)
                * elementary(Axis::Z, pitch);
            let child = parent
                * elementary(Axis::Z, flex)
                * elementary(Axis::X, wobble * (t * 6.0 + 2.0).sin());
            let qp = parent * mp.inverse() * rng.small_rotation(sigma);
            let qc =
                elementary(Axis::Z, -offset) * child * mc.inverse() * rng.small_rotation(sigma);
            stretches[i / 300].add(&qp, &qc);
        }
        let up = |m: &Quat| (b0 * m.inverse()).inverse() * Vector3::z();
        let priors = OffsetPriors {
            npose_up: [up(&mp), up(&mc)],
            noise: [rms_deg.to_radians().powi(2) / 3.0; 2],
        };
        (stretches, [mp * Vector3::z(), mc * Vector3::z()], priors)
    }

    #[test]
    fn an_ideal_hinge_gives_its_offset_at_any_heading_and_noise() {
        for seed in 1..=8u64 {
            let offset = wrap_pi(seed as f64 * 0.83 - 3.0);
            for rms in [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0] {
                // Gait tilts a shank's axis by about 10° either side.
                let (stretches, axes, priors) = hinge(offset, rms, 0.25, 0.0, seed);
                let got = OffsetStats::gravity(&stretches, &priors)
                    .unwrap_or_else(|e| panic!("seed {seed}, {rms}°: {e}"));
                let err = wrap_pi(got.delta - offset).to_degrees().abs();
                // The axis may come out negated on both sides: the same
                // hinge.
                let along = got.axes[0]
                    .dot(&axes[0])
                    .abs()
                    .min(got.axes[1].dot(&axes[1]).abs());
                assert!(along > 0.999, "seed {seed}, {rms}°: axes {along}");
                if rms == 0.0 {
                    assert!(err < 1e-6, "seed {seed}: {err}°");
                }
                // Within three of its own standard errors.
                assert!(
                    err <= 3.0 * got.se_deg + 0.05,
                    "seed {seed}, {rms}°: {err}° (se {})",
                    got.se_deg
                );
            }
        }
    }

    #[test]
    fn a_hinge_that_never_tilts_leaves_the_offset_undetermined() {
        // Flexion about a horizontal axis that stays horizontal keeps
        // u·j = 0 on both sides for either sign of each axis: the offset
        // and the offset + 180° fit alike.
        for seed in 1..=4 {
            let (stretches, _, priors) = hinge(1.0, 1.0, 0.0, 0.0, seed);
            let got = OffsetStats::gravity(&stretches, &priors);
            assert!(
                matches!(got, Err(Unobserved::AxisLevel { .. })),
                "seed {seed}: {got:?}"
            );
        }
    }

    #[test]
    fn a_joint_far_from_a_hinge_is_refused() {
        // The child also turns ±12° about its forward axis, out of phase
        // with flexion: no hinge fits.
        for seed in 1..=4 {
            let (stretches, _, priors) = hinge(1.0, 1.0, 0.25, 0.21, seed);
            let got = OffsetStats::gravity(&stretches, &priors);
            assert!(
                matches!(got, Err(Unobserved::NotAHinge { residual_deg }) if residual_deg > MAX_RESIDUAL_DEG),
                "seed {seed}: {got:?}"
            );
        }
    }

    #[test]
    fn a_segment_that_does_not_tilt_is_unobserved() {
        let mut stretches = vec![OffsetStats::default(); 8];
        for i in 0..800 {
            let t = i as f64 / 60.0;
            let qp = elementary(Axis::Z, t);
            let qc = elementary(Axis::Z, 0.5 * t) * elementary(Axis::X, 0.3 * t.sin());
            stretches[i / 100].add(&qp, &qc);
        }
        let up = [Vector3::z(), Vector3::z()];
        let got = OffsetStats::gravity(
            &stretches,
            &OffsetPriors {
                npose_up: up,
                noise: [0.0; 2],
            },
        );
        assert!(matches!(got, Err(Unobserved::NoTilt { .. })), "{got:?}");
    }
}
