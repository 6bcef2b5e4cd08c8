//! Hinge fits for the walking calibration: a knee's axes in both sensors
//! (SVD), their sign from flexion, and a joint's heading offset between
//! its two sensors' global frames (`docs/CONVENTIONS.md`, "Walking
//! calibration").

use super::n_pose::StillWindow;
use crate::kinematics::Quat;
use crate::kinematics::angles::SensorFrame;
use crate::kinematics::heading::{constraint, wrap_pi};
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
/// `S(δ) = Σ R_pᵀ q_z(δ) R_c = S0 + sin δ·S1 + (1 − cos δ)·S2` has the
/// largest top singular value (the joint is most nearly one hinge), by a
/// 1° grid and a golden-section search. `None` when the movement does not
/// show it: the fit must fall by [`MIN_HEADING_CURVATURE`] 20° either side
/// (planar movement such as sit-to-stands, all about one horizontal axis,
/// leaves the offset unobservable), or the two never appear together.
pub(super) fn heading_offset(
    movement: &[SensorFrame],
    parent: Segment,
    child: Segment,
) -> Option<f64> {
    let k = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    let k2 = k * k;
    let (mut s0, mut s1, mut s2) = (Matrix3::zeros(), Matrix3::zeros(), Matrix3::zeros());
    let mut n = 0;
    for (qp, qc) in pairs(movement, parent, child) {
        let rp = qp.to_rotation_matrix().matrix().transpose();
        let rc = *qc.to_rotation_matrix().matrix();
        s0 += rp * rc;
        s1 += rp * k * rc;
        s2 += rp * k2 * rc;
        n += 1;
    }
    if n == 0 {
        return None;
    }
    let fit = |d: f64| {
        (s0 + d.sin() * s1 + (1.0 - d.cos()) * s2)
            .singular_values()
            .max()
            / n as f64
    };
    let best = (0..360)
        .map(|i| (i as f64).to_radians() - PI)
        .max_by(|a, b| fit(*a).total_cmp(&fit(*b)))
        .unwrap_or(0.0);
    // Golden section on [best − 1°, best + 1°].
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let (mut lo, mut hi) = (best - 1f64.to_radians(), best + 1f64.to_radians());
    for _ in 0..40 {
        let (a, b) = (hi - g * (hi - lo), lo + g * (hi - lo));
        if fit(a) > fit(b) {
            hi = b;
        } else {
            lo = a;
        }
    }
    let delta = 0.5 * (lo + hi);
    let side = 20f64.to_radians();
    let curvature = fit(delta) - 0.5 * (fit(delta - side) + fit(delta + side));
    (curvature >= MIN_HEADING_CURVATURE).then(|| wrap_pi(delta))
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

/// How far (RMS, radians) a segment's up direction must swing over the
/// movement for its gravity-only axis to be found.
const MIN_TILT_SPREAD: f64 = 5.0 * PI / 180.0;

/// A joint's heading offset: the heading `δ` that brings the child
/// sensor's global frame into the parent's (`q_z(δ) ⊗ q_GS,child`), from
/// one axis seen from both sides (`parent_axis`, `child_axis` in the
/// sensors' coordinates) by the closed-form 1-D estimate
/// `atan2(Σ w sin d, Σ w cos d)` over the movement. `None` when the axes
/// are never horizontal enough to compare.
fn axis_offset(
    movement: &[SensorFrame],
    parent: Segment,
    parent_axis: &Vector3<f64>,
    child: Segment,
    child_axis: &Vector3<f64>,
) -> Option<f64> {
    let (mut s, mut c, mut n) = (0.0, 0.0, 0usize);
    for (qp, qc) in pairs(movement, parent, child) {
        let (ws, wc) = constraint(&qp, parent_axis, &qc, child_axis);
        s += ws;
        c += wc;
        n += 1;
    }
    (n > 0 && s.hypot(c) / (n as f64) > 0.5).then(|| s.atan2(c))
}

/// A joint's heading offset from its gravity-only hinge axes: the pair
/// `(j_p, j_c)` that best keeps `u_p·j_p = u_c·j_c` (`u` the up direction in
/// each sensor, which no heading error touches) over the movement, then
/// the heading that makes the two axes agree in G over the movement
/// ([`axis_offset`]; at one instant, the N-pose say, the secondary
/// motions of a joint that is not quite a hinge turn them apart by
/// degrees). `None` when the pair is not well determined (neither the
/// smallest eigenvalue alone nor the smallest two clearly below the rest)
/// or the axes are never horizontal enough.
pub(super) fn gravity_offset(
    window: &StillWindow,
    movement: &[SensorFrame],
    parent: Segment,
    child: Segment,
) -> Option<f64> {
    use nalgebra::{Matrix6, SymmetricEigen, Vector6};
    let mut m = Matrix6::<f64>::zeros();
    // Each segment must tilt: a segment whose up direction stays put (a
    // foot flat on the floor through sit-to-stands) leaves its axis free.
    let (mut sum_p, mut sum_c, mut n) = (Vector3::zeros(), Vector3::zeros(), 0usize);
    for (qp, qc) in pairs(movement, parent, child) {
        let (up, uc) = (qp.inverse() * Vector3::z(), qc.inverse() * Vector3::z());
        let v = Vector6::new(up.x, up.y, up.z, -uc.x, -uc.y, -uc.z);
        m += v * v.transpose();
        sum_p += up;
        sum_c += uc;
        n += 1;
    }
    // |mean of unit vectors| = 1 − (spread²)/2 for small spreads.
    let tilted = |sum: Vector3<f64>| n > 0 && sum.norm() / (n as f64) < MIN_TILT_SPREAD.cos();
    if !(tilted(sum_p) && tilted(sum_c)) {
        return None;
    }
    let e = SymmetricEigen::new(m);
    let mut order = [0usize, 1, 2, 3, 4, 5];
    order.sort_by(|&a, &b| e.eigenvalues[a].total_cmp(&e.eigenvalues[b]));
    // Two near solutions: the hinge axis, and both segments' long axes
    // (up in a near-upright pose keeps u·j near 1 on both sides). Of their
    // span, take the pair most horizontal at the N-pose, as a knee's or an
    // ankle's axis is.
    let l = order.map(|i| e.eigenvalues[i].max(1e-12));
    // The hinge alone near zero, or with the long axes' pair, and clear of
    // the rest.
    if !(l[1] >= 10.0 * l[0] || l[2] >= 10.0 * l[1]) {
        return None;
    }
    let basis = [order[0], order[1]].map(|i| e.eigenvectors.column(i).into_owned());
    let (np, nc) = (
        window.means[parent.index()].inverse() * Vector3::z(),
        window.means[child.index()].inverse() * Vector3::z(),
    );
    let vertical = |x: &Vector6<f64>| {
        nalgebra::Vector2::new(
            np.dot(&Vector3::new(x[0], x[1], x[2])),
            nc.dot(&Vector3::new(x[3], x[4], x[5])),
        )
    };
    let a = nalgebra::Matrix2::from_columns(&[vertical(&basis[0]), vertical(&basis[1])]);
    let small = SymmetricEigen::new(a.transpose() * a);
    let c = small
        .eigenvectors
        .column(small.eigenvalues.imin())
        .into_owned();
    let x = basis[0] * c[0] + basis[1] * c[1];
    let jp = Vector3::new(x[0], x[1], x[2]).try_normalize(1e-9)?;
    let jc = Vector3::new(x[3], x[4], x[5]).try_normalize(1e-9)?;
    axis_offset(movement, parent, &jp, child, &jc)
}
