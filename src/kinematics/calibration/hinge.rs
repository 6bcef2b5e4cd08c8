//! Hinge fits for the walking calibration: a knee's axes in both sensors
//! (SVD), their sign from flexion, and a joint's heading offset between
//! its two sensors' global frames (`docs/CONVENTIONS.md`, "Walking
//! calibration").

use super::n_pose::StillWindow;
use crate::kinematics::Quat;
use crate::kinematics::angles::SensorFrame;
use crate::kinematics::heading::wrap_pi;
use crate::kinematics::joint_offset::{Offset, OffsetPriors, OffsetStats, Unobserved};
use crate::kinematics::rotation::{Axis, elementary, factor_zxy};
use crate::kinematics::skeleton::{Segment, Side};
use nalgebra::{Matrix3, Vector3};
use std::f64::consts::PI;

/// Below this excitation `(σ1 − σ2)/N` a knee has not flexed enough to
/// show its axis.
pub const MIN_EXCITATION: f64 = 0.01;
/// A flexion excursion counts as a movement cycle past this angle.
pub const CYCLE_FLEXION_DEG: f64 = 30.0;
/// Cycles a knee needs: three sit-to-stands, or a few strides.
pub const MIN_CYCLES: usize = 3;
/// How much a joint's hinge fit `σ1/N` must fall 20° either side of its
/// heading offset for the offset to count as observed (walking: about
/// 0.004; sit-to-stands: 0.00004).
pub const MIN_HEADING_CURVATURE: f64 = 5e-4;
/// One knee's fit over the movement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KneeFit {
    pub side: Side,
    /// `σ1/N`: 1 for a perfect hinge.
    pub hinge_fit: f64,
    /// `(σ1 − σ2)/N`: 0 when the knee does not flex.
    pub excitation: f64,
    /// Flexion excursions past [`CYCLE_FLEXION_DEG`].
    pub cycles: usize,
    /// The angle between the thigh's and the shank's axis headings at the
    /// N-pose, degrees (0 for a perfect hinge and a still N-pose).
    pub heading_agreement_deg: f64,
    /// Whether its axes set the heading.
    pub used: bool,
}

pub(super) fn leg(side: Side) -> [Segment; 3] {
    match side {
        Side::Left => [Segment::LeftThigh, Segment::LeftShank, Segment::LeftFoot],
        Side::Right => [Segment::RightThigh, Segment::RightShank, Segment::RightFoot],
    }
}

/// The orientations of `parent` and `child` in every frame that has both.
fn pairs(
    movement: &[SensorFrame],
    parent: Segment,
    child: Segment,
) -> impl Iterator<Item = (Quat, Quat)> + '_ {
    movement.iter().filter_map(move |f| {
        Some((
            f.orientations[parent.index()]?,
            f.orientations[child.index()]?,
        ))
    })
}

/// The heading offset `δ` that brings the child sensor's global frame into
/// the parent's (`q_z(δ) ⊗ q_GS,child`): the `δ` whose
/// `S(δ) = Σ R_pᵀ q_z(δ) R_c` has the largest top singular value (the
/// joint is most nearly one hinge, [`OffsetStats::best_hinge`]). `None`
/// when the movement does not show it: the fit must fall by
/// [`MIN_HEADING_CURVATURE`] 20° either side (planar movement such as
/// sit-to-stands, all about one horizontal axis, leaves the offset
/// unobservable), or the two never appear together.
pub(super) fn heading_offset(
    movement: &[SensorFrame],
    parent: Segment,
    child: Segment,
) -> Option<f64> {
    let mut stats = OffsetStats::default();
    for (qp, qc) in pairs(movement, parent, child) {
        stats.add(&qp, &qc);
    }
    let delta = stats.best_hinge()?;
    let side = 20f64.to_radians();
    let curvature = stats.hinge_fit(delta)
        - 0.5 * (stats.hinge_fit(delta - side) + stats.hinge_fit(delta + side));
    (curvature >= MIN_HEADING_CURVATURE).then_some(delta)
}

/// A leg's heading offset to the pelvis sensor's global frame: the turn
/// `δ` of the thigh sensor's frame (`q_z(δ) ⊗ q_GS,thigh`) for which the
/// hip's adduction does not follow its flexion over the movement (their
/// regression slope is zero). A wrong `δ` tilts the hip's flexion axis
/// about the vertical, so that adduction follows flexion by about `δ`
/// per radian. The hip's own rotation does not enter, as it does into a
/// fit from gravity alone (a thigh rotating as it flexes moves its up
/// direction sideways). `frames` are the pelvis's and the thigh's `q_GB`
/// at the N-pose in the pelvis sensor's frame; `start` is a first guess,
/// within about 45° (the slope also vanishes half a turn away).
/// `None` when the hip flexes too little to tell.
pub(super) fn hip_offset(
    window: &StillWindow,
    movement: &[SensorFrame],
    thigh: Segment,
    [pelvis_b, thigh_b]: [Quat; 2],
    start: f64,
) -> Option<f64> {
    let p_sb = window.means[Segment::Pelvis.index()].inverse() * pelvis_b;
    let t_npose = window.means[thigh.index()].inverse();
    // Per frame the pelvis segment's inverse and the thigh sensor's turn
    // since the N-pose, which no candidate turn changes.
    let frames: Vec<(Quat, Quat)> = pairs(movement, Segment::Pelvis, thigh)
        .map(|(qp, qt)| ((qp * p_sb).inverse(), qt * t_npose))
        .collect();
    // The slope of adduction on flexion with the thigh's frame turned `d`.
    let slope = |d: f64| -> Option<f64> {
        let (turn, back) = (elementary(Axis::Z, d), elementary(Axis::Z, -d));
        let to_thigh = back * thigh_b;
        let (mut n, mut sf, mut sa, mut sff, mut sfa) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for (pelvis_inv, since) in &frames {
            let [flex, add, _] = factor_zxy(&(pelvis_inv * turn * since * to_thigh));
            n += 1.0;
            sf += flex;
            sa += add;
            sff += flex * flex;
            sfa += flex * add;
        }
        let var = sff / n - (sf / n).powi(2);
        (n > 0.0 && var >= MIN_HIP_FLEXION_SPREAD.powi(2))
            .then(|| (sfa / n - sf * sa / (n * n)) / var)
    };
    // Secant steps: the slope is nearly linear in `d`.
    let (mut d0, mut d1) = (start, start + 1f64.to_radians());
    let (mut s0, mut s1) = (slope(d0)?, slope(d1)?);
    for _ in 0..8 {
        if (s1 - s0).abs() < 1e-12 {
            break;
        }
        let d2 = d1 - s1 * (d1 - d0) / (s1 - s0);
        (d0, s0) = (d1, s1);
        d1 = d2;
        s1 = slope(d1)?;
        if (d1 - d0).abs() < 1e-7 {
            break;
        }
    }
    Some(wrap_pi(d1))
}

/// The RMS spread of hip flexion (radians) [`hip_offset`] needs.
const MIN_HIP_FLEXION_SPREAD: f64 = 5.0 * PI / 180.0;

/// One knee's hinge axes (SVD), sign, cycles, and its two axes at the
/// N-pose, horizontal and of unit length, in G.
pub(super) fn knee_fit(
    window: &StillWindow,
    movement: &[SensorFrame],
    side: Side,
    delta: f64,
) -> (KneeFit, [Vector3<f64>; 2]) {
    // The shank in the thigh sensor's global frame.
    let turn = elementary(Axis::Z, delta);
    let (thigh, shank) = match side {
        Side::Left => (Segment::LeftThigh, Segment::LeftShank),
        Side::Right => (Segment::RightThigh, Segment::RightShank),
    };
    let both = || pairs(movement, thigh, shank).map(move |(qt, qs)| (qt, turn * qs));
    let mut s = Matrix3::zeros();
    let mut n = 0usize;
    for (qt, qs) in both() {
        s += qt.to_rotation_matrix().matrix().transpose() * qs.to_rotation_matrix().matrix();
        n += 1;
    }
    let mut fit = KneeFit {
        side,
        hinge_fit: 0.0,
        excitation: 0.0,
        cycles: 0,
        heading_agreement_deg: 0.0,
        used: false,
    };
    if n < 2 {
        return (fit, [Vector3::zeros(); 2]);
    }
    let svd = s.svd(true, true);
    let (u, v_t) = (svd.u.expect("u"), svd.v_t.expect("v_t"));
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| svd.singular_values[b].total_cmp(&svd.singular_values[a]));
    let sv = order.map(|i| svd.singular_values[i]);
    let mut j_t: Vector3<f64> = u.column(order[0]).into_owned();
    let mut j_s: Vector3<f64> = v_t.row(order[0]).transpose().into_owned();
    fit.hinge_fit = sv[0] / n as f64;
    fit.excitation = (sv[0] - sv[1]) / n as f64;

    // The sign: flexion is −θ, the twist about j_t of the knee's rotation
    // since the N-pose, in thigh sensor coordinates.
    let shank_npose = turn * window.means[shank.index()];
    let rel_npose = window.means[thigh.index()].conjugate() * shank_npose;
    let twist = |qt: Quat, qs: Quat, j: &Vector3<f64>| {
        let d = (qt.conjugate() * qs) * rel_npose.conjugate();
        // q and −q are one rotation: take the one with w ≥ 0.
        let sign = if d.w < 0.0 { -1.0 } else { 1.0 };
        2.0 * (sign * d.imag().dot(j)).atan2(sign * d.w)
    };
    let positive = both().filter(|&(qt, qs)| twist(qt, qs, &j_t) > 0.0).count();
    if 2 * positive > n {
        j_t = -j_t;
        j_s = -j_s;
    }
    // Cycles: flexion rising past the threshold, re-armed below half of it.
    let (up, down) = (
        CYCLE_FLEXION_DEG.to_radians(),
        0.5 * CYCLE_FLEXION_DEG.to_radians(),
    );
    let mut armed = true;
    for (qt, qs) in both() {
        let flexion = -twist(qt, qs, &j_t);
        if armed && flexion > up {
            fit.cycles += 1;
            armed = false;
        } else if flexion < down {
            armed = true;
        }
    }
    let horizontal = |q: &Quat, j: &Vector3<f64>| {
        let a = q * j;
        Vector3::new(a.x, a.y, 0.0).try_normalize(1e-6)
    };
    let (Some(a_t), Some(a_s)) = (
        horizontal(&window.means[thigh.index()], &j_t),
        horizontal(&shank_npose, &j_s),
    ) else {
        return (fit, [Vector3::zeros(); 2]);
    };
    fit.heading_agreement_deg = a_t.angle(&a_s).to_degrees();
    fit.used = fit.excitation >= MIN_EXCITATION && fit.cycles >= MIN_CYCLES;
    (fit, [a_t, a_s])
}

/// Stretches the calibration's movement is cut into for the jackknife of
/// [`OffsetStats::gravity`], at most; each holds at least
/// [`MIN_STRETCH_S`] of movement (a stride or two), so that a short walk
/// gives too few to tell rather than stretches that are not independent.
const STRETCHES: usize = 10;
/// The shortest stretch, seconds.
const MIN_STRETCH_S: f64 = 2.0;

/// The sums of a joint's movement (frames at `rate_hz`) in stretches of
/// equal length.
pub(super) fn stretches(
    movement: &[SensorFrame],
    parent: Segment,
    child: Segment,
    rate_hz: f64,
) -> Vec<OffsetStats> {
    let longest = (movement.len() as f64 / (MIN_STRETCH_S * rate_hz)).floor() as usize;
    let count = longest.clamp(1, STRETCHES);
    let mut out = vec![OffsetStats::default(); count];
    let len = movement.len().div_ceil(count).max(1);
    for (i, f) in movement.iter().enumerate() {
        if let (Some(qp), Some(qc)) = (
            f.orientations[parent.index()],
            f.orientations[child.index()],
        ) {
            out[i / len].add(&qp, &qc);
        }
    }
    out
}

/// What [`OffsetStats::gravity`] needs of the N-pose besides the
/// movement: the two sensors' up directions there and their noise.
pub(super) fn gravity_priors(
    window: &StillWindow,
    parent: Segment,
    child: Segment,
) -> OffsetPriors {
    OffsetPriors {
        npose_up: [parent, child].map(|s| window.means[s.index()].inverse() * Vector3::z()),
        // The N-pose's jitter is the RMS angle of the noise: per axis, a
        // third of its square.
        noise: [parent, child]
            .map(|s| window.quality[s.index()].jitter_deg.to_radians().powi(2) / 3.0),
    }
}

/// An ankle's heading offset from its gravity-only hinge axes
/// ([`OffsetStats::gravity`]) over `movement` (frames at `rate_hz`), or
/// why the movement does not determine it.
pub(super) fn ankle_offset(
    window: &StillWindow,
    movement: &[SensorFrame],
    shank: Segment,
    foot: Segment,
    rate_hz: f64,
) -> Result<Offset, Unobserved> {
    OffsetStats::gravity(
        &stretches(movement, shank, foot, rate_hz),
        &gravity_priors(window, shank, foot),
    )
}
