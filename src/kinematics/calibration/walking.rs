//! The walking calibration: a still N-pose, then ordinary walking (or
//! sit-to-stands, knee swings), with the body's heading taken from the
//! knees instead of a declared pelvis axis (`docs/CONVENTIONS.md`,
//! "Walking calibration").
//!
//! - Each knee's hinge axis, in thigh and shank sensor coordinates, is the
//!   top singular vector pair of `S = Σ R_thighᵀ R_shank` over the
//!   movement (the hinge keeps one axis in G: `R_t j_t = R_s j_s`).
//! - The sign: knee flexion is `−θ` about the axis (ISB Z to the right),
//!   so both vectors flip when most of the movement has `θ > 0`.
//! - The heading: the four axes (two per knee) at the N-pose, made
//!   horizontal and summed, give the body's right axis `h`; `ψ0` is the
//!   heading with `q_z(ψ0) ⊗ C` mapping segment Z to `h`. Every segment
//!   then gets `q_SB` exactly as in the N-pose method, with this `ψ0`.
//! - The declared pelvis axis becomes a cross-check: how far it was off.

use super::n_pose::{StillWindow, calibration, declared_heading, n_pose, still_means};
use super::{Calibration, CalibrationError, CalibrationMethod, CalibrationOptions};
use crate::kinematics::Quat;
use crate::kinematics::angles::SensorFrame;
use crate::kinematics::heading::{HeadingModel, HeadingSettings, anchors, wrap_pi};
use crate::kinematics::rotation::{Axis, elementary, wrap};
use crate::kinematics::skeleton::{Joint, SEGMENTS, Segment, Side};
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
/// A declared pelvis axis further off than this is worth a warning.
const WARN_DECLARED_OFF_DEG: f64 = 10.0;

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

/// What a walking calibration found.
#[derive(Clone, Debug, PartialEq)]
pub struct WalkingFit {
    /// Left, then right.
    pub knees: [KneeFit; 2],
    pub npose_frames: usize,
    pub movement_frames: usize,
    /// The declared pelvis axis's heading minus the knees' heading,
    /// degrees; `None` when the declared axis points too near vertical to
    /// define one.
    pub declared_axis_error_deg: Option<f64>,
    /// Every sensor's heading relative to the pelvis sensor's, and the
    /// per-joint anchors, for heading correction while streaming.
    pub heading: HeadingModel,
}

impl WalkingFit {
    /// The fit as a clinician reads it, a line per figure.
    pub fn lines(&self) -> Vec<String> {
        let mut out = vec![format!(
            "walking: N-pose {} frames, movement {} frames; declared pelvis axis {}",
            self.npose_frames,
            self.movement_frames,
            match self.declared_axis_error_deg {
                Some(d) => format!("{d:+.1}° off the knees' heading"),
                None => "too near vertical to compare".into(),
            }
        )];
        let offsets: Vec<String> = SEGMENTS
            .iter()
            .skip(1)
            .map(|s| {
                format!(
                    "{} {:+.1}°",
                    s.name(),
                    wrap_pi(self.heading.sensor_heading_rad[s.index()]).to_degrees()
                )
            })
            .collect();
        out.push(format!(
            "sensor headings relative to the pelvis sensor's: {}",
            offsets.join(", ")
        ));
        for k in &self.knees {
            out.push(format!(
                "{} knee: hinge fit {:.4}, excitation {:.3}, {} cycles, axes agree within {:.1}°{}",
                k.side.name(),
                k.hinge_fit,
                k.excitation,
                k.cycles,
                k.heading_agreement_deg,
                if k.used { "" } else { " (not used)" }
            ));
        }
        out
    }
}

/// Calibrates on an N-pose (`options.npose_frames` frames) followed by
/// movement.
pub(super) fn walking(
    frames: &[SensorFrame],
    options: &CalibrationOptions,
) -> Result<Calibration, CalibrationError> {
    let npose = options.npose_frames;
    if npose == 0 || npose >= frames.len() {
        return Err(CalibrationError::InvalidOption {
            field: "npose_frames",
            reason: format!(
                "the N-pose must be at least one frame and leave movement after it ({npose} of {} frames)",
                frames.len()
            ),
        });
    }
    if !(options.rate_hz.is_finite() && options.rate_hz > 0.0) {
        return Err(CalibrationError::InvalidOption {
            field: "rate_hz",
            reason: format!("must be a positive frame rate, got {}", options.rate_hz),
        });
    }
    let (still, movement) = frames.split_at(npose);
    let mut window = still_means(still, options)?;
    match fit_movement(&window, movement) {
        Ok(MovementFit {
            heading,
            knees,
            sensor_heading,
            warnings,
        }) => {
            window.warnings.extend(warnings);
            let declared_axis_error_deg = declared_heading(&window.means, options, &mut Vec::new())
                .ok()
                .map(|d| wrap(d - heading).to_degrees());
            if let Some(off) = declared_axis_error_deg.filter(|d| d.abs() > WARN_DECLARED_OFF_DEG) {
                window.warnings.push(format!(
                    "the declared pelvis forward axis {} is {off:.1}° off the heading from the knees; the knees' heading is used",
                    options.pelvis_forward_axis
                ));
            }
            for k in knees.iter().filter(|k| !k.used) {
                window.warnings.push(format!(
                    "the {} knee moved too little to calibrate from ({} cycles past {CYCLE_FLEXION_DEG}°, excitation {:.3}); the heading comes from the other knee",
                    k.side.name(), k.cycles, k.excitation
                ));
            }
            // Every sensor in the pelvis sensor's global frame, then the
            // N-pose method's q_SB with the knees' heading.
            for s in SEGMENTS {
                window.means[s.index()] =
                    elementary(Axis::Z, sensor_heading[s.index()]) * window.means[s.index()];
            }
            let mut cal = calibration(options, window, heading, frames.len());
            let settings = HeadingSettings::default();
            let found = anchors(movement, options.rate_hz, &cal.sensor_to_segment, &settings);
            let mut anchor = [(0.0, 1.0); 6];
            for j in Joint::ALL {
                match found[j.index()] {
                    Some(a) => anchor[j.index()] = a,
                    None => cal.warnings.push(format!(
                        "the {j} did not move during the calibration: its heading is not tracked until it does"
                    )),
                }
            }
            cal.walking = Some(WalkingFit {
                knees,
                npose_frames: npose,
                movement_frames: movement.len(),
                declared_axis_error_deg,
                heading: HeadingModel {
                    sensor_heading_rad: sensor_heading,
                    anchor,
                },
            });
            Ok(cal)
        }
        Err(e) if options.fallback_to_static => {
            let mut cal = n_pose(
                still,
                &CalibrationOptions {
                    method: CalibrationMethod::NPose,
                    ..*options
                },
            )?;
            cal.warnings.push(format!(
                "walking calibration not possible ({e}); fell back to the static N-pose method with the declared pelvis axis {}",
                options.pelvis_forward_axis
            ));
            Ok(cal)
        }
        Err(e) => Err(e),
    }
}

/// What the movement gives: `ψ0`, the knees' fits, and every sensor's
/// heading relative to the pelvis sensor's at calibration (`C`, radians).
struct MovementFit {
    heading: f64,
    knees: [KneeFit; 2],
    sensor_heading: [f64; 7],
    warnings: Vec<String>,
}

/// Each knee's heading offset (thigh to shank sensor) and hinge axes from
/// the movement, and `ψ0` from the four axes with the shanks turned into
/// their thighs' frames. The offsets of the thighs to the pelvis and of
/// the feet to the shanks are not taken from the calibration: from
/// orientations alone the hip's is not observable, and the ankle's
/// secondary motions bias its hinge fit by degrees; both joints are
/// tracked from here on for drift ([`crate::kinematics::heading`]).
fn fit_movement(
    window: &StillWindow,
    movement: &[SensorFrame],
) -> Result<MovementFit, CalibrationError> {
    let mut sensor_heading = [0.0; 7];
    let mut h = Vector3::zeros();
    let mut warnings = Vec::new();
    let knees = [Side::Left, Side::Right].map(|side| {
        let [thigh, shank, foot] = leg(side);
        let knee = heading_offset(movement, thigh, shank).unwrap_or_else(|| {
            warnings.push(format!(
                "the movement does not show the {} knee's heading offset (walk, rather than only sit and stand, to correct it): its sensors' headings are trusted at calibration",
                side.name()
            ));
            0.0
        });
        let (fit, axes) = knee_fit(window, movement, side, knee);
        if fit.used {
            sensor_heading[shank.index()] = knee;
            sensor_heading[foot.index()] = knee;
            h += axes[0] + axes[1];
        }
        fit
    });
    if knees.iter().all(|k| !k.used) || h.norm() < 1e-9 {
        let best = knees
            .iter()
            .max_by(|a, b| a.cycles.cmp(&b.cycles))
            .copied()
            .unwrap_or(knees[0]);
        return Err(CalibrationError::NotEnoughMovement {
            cycles: best.cycles,
            excitation: best.excitation,
        });
    }
    // Segment Z in G for heading ψ0 is q_z(ψ0)·(−e_y) = (sin ψ0, −cos ψ0, 0).
    Ok(MovementFit {
        heading: h.x.atan2(-h.y),
        knees,
        sensor_heading,
        warnings,
    })
}

fn leg(side: Side) -> [Segment; 3] {
    match side {
        Side::Left => [Segment::LeftThigh, Segment::LeftShank, Segment::LeftFoot],
        Side::Right => [Segment::RightThigh, Segment::RightShank, Segment::RightFoot],
    }
}

/// The heading offset `δ` that brings the child sensor's global frame into
/// the parent's (`q_z(δ) ⊗ q_GS,child`): the `δ` whose
/// `S(δ) = Σ R_pᵀ q_z(δ) R_c = S0 + sin δ·S1 + (1 − cos δ)·S2` has the
/// largest top singular value (the joint is most nearly one hinge), by a
/// 1° grid and a golden-section search. `None` when the movement does not
/// show it: the fit must fall by [`MIN_HEADING_CURVATURE`] 20° either side
/// (planar movement such as sit-to-stands, all about one horizontal axis,
/// leaves the offset unobservable), or the two never appear together.
fn heading_offset(movement: &[SensorFrame], parent: Segment, child: Segment) -> Option<f64> {
    let k = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    let k2 = k * k;
    let (mut s0, mut s1, mut s2) = (Matrix3::zeros(), Matrix3::zeros(), Matrix3::zeros());
    let mut n = 0;
    for f in movement {
        let (Some(qp), Some(qc)) = (
            f.orientations[parent.index()],
            f.orientations[child.index()],
        ) else {
            continue;
        };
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

/// One knee's hinge axes (SVD), sign, cycles, and its two axes at the
/// N-pose, horizontal and of unit length, in G.
fn knee_fit(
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
    let pairs = || {
        movement.iter().filter_map(move |f| {
            Some((
                f.orientations[thigh.index()]?,
                turn * f.orientations[shank.index()]?,
            ))
        })
    };
    let mut s = Matrix3::zeros();
    let mut n = 0usize;
    for (qt, qs) in pairs() {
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
    let positive = pairs()
        .filter(|&(qt, qs)| twist(qt, qs, &j_t) > 0.0)
        .count();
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
    for (qt, qs) in pairs() {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::calibration::body_frame;
    use crate::kinematics::rotation::elementary;
    use crate::kinematics::{Axis, SEGMENTS};
    use crate::sim::Rng;

    /// Seven sensors on random mounts; every joint a pure hinge about
    /// segment Z, knees flexing (`q_z(−flexion)`), the subject turning and
    /// tilting at random between an N-pose at heading `heading`.
    fn ideal_hinges(heading: f64, seed: u64) -> (Vec<SensorFrame>, [Quat; 7]) {
        let mut rng = Rng::new(seed);
        let mounts = SEGMENTS.map(|_| rng.rotation());
        let mut frames = Vec::new();
        for i in 0..400 {
            let t = i as f64 / 60.0;
            let moving = i >= 100;
            let flex = |phase: f64| {
                if moving {
                    (35.0 + 30.0 * (t * 5.0 + phase).sin()).to_radians()
                } else {
                    0.0
                }
            };
            let pelvis = if moving {
                elementary(Axis::Z, 0.3 * (t * 0.7).sin())
                    * body_frame(heading)
                    * elementary(Axis::X, 0.1 * (t * 3.0).sin())
            } else {
                body_frame(heading)
            };
            let mut segs = [pelvis; 7];
            for (side, phase) in [(Side::Left, 0.0), (Side::Right, 2.0)] {
                let (th, sh, ft) = match side {
                    Side::Left => (Segment::LeftThigh, Segment::LeftShank, Segment::LeftFoot),
                    Side::Right => (Segment::RightThigh, Segment::RightShank, Segment::RightFoot),
                };
                let hip = if moving {
                    (30.0 * (t * 5.0 + phase).cos()).to_radians()
                } else {
                    0.0
                };
                segs[th.index()] = pelvis * elementary(Axis::Z, hip);
                segs[sh.index()] = segs[th.index()] * elementary(Axis::Z, -flex(phase));
                segs[ft.index()] = segs[sh.index()];
            }
            let mut f = SensorFrame::default();
            for s in SEGMENTS {
                f.orientations[s.index()] = Some(segs[s.index()] * mounts[s.index()].inverse());
            }
            frames.push(f);
        }
        (frames, mounts)
    }

    fn options() -> CalibrationOptions {
        CalibrationOptions {
            method: CalibrationMethod::Walking,
            npose_frames: 100,
            ..CalibrationOptions::default()
        }
    }

    #[test]
    fn an_ideal_hinge_gives_its_axis_and_the_heading_exactly() {
        for (seed, heading) in [(1, 0.3), (2, -2.0), (3, 3.1)] {
            let (frames, mounts) = ideal_hinges(heading, seed);
            let window = still_means(&frames[..100], &options()).unwrap();
            for side in [Side::Left, Side::Right] {
                let (fit, _) = knee_fit(&window, &frames[100..], side, 0.0);
                assert!(fit.used && fit.cycles >= 3, "{fit:?}");
                assert!((fit.hinge_fit - 1.0).abs() < 1e-9, "{fit:?}");
                assert!(fit.heading_agreement_deg < 1e-6, "{fit:?}");
            }
            let cal = Calibration::compute(&frames, &options()).unwrap();
            assert!(
                wrap(cal.heading_rad - heading).abs() < 1e-6,
                "{}",
                cal.heading_rad
            );
            // Every segment's frame is its mount: the axis (segment Z in
            // sensor coordinates) exact to 1e-6 rad, with the right sign.
            for s in SEGMENTS {
                let got = cal.sensor_to_segment[s.index()];
                assert!(got.angle_to(&mounts[s.index()]) < 1e-6, "{s}");
            }
        }
    }

    #[test]
    fn a_stiff_knee_is_refused_or_falls_back() {
        let (mut frames, mounts) = ideal_hinges(0.5, 4);
        // Both shank sensors turn rigidly with their thighs, as they sat
        // in the N-pose: no flexion.
        let npose = frames[0];
        for f in &mut frames[100..] {
            for (th, sh) in [
                (Segment::LeftThigh, Segment::LeftShank),
                (Segment::RightThigh, Segment::RightShank),
            ] {
                let rel = npose.orientations[th.index()].unwrap().inverse()
                    * npose.orientations[sh.index()].unwrap();
                f.orientations[sh.index()] = f.orientations[th.index()].map(|q| q * rel);
            }
        }
        let err = Calibration::compute(&frames, &options()).unwrap_err();
        assert!(
            matches!(err, CalibrationError::NotEnoughMovement { cycles: 0, .. }),
            "{err}"
        );
        assert!(
            err.to_string().contains("walk at least five strides"),
            "{err}"
        );
        // The fallback: the N-pose method on the still part, with the
        // declared axis (here the true one), and a warning that says so.
        let forward = mounts[Segment::Pelvis.index()] * Vector3::x();
        let fallback = CalibrationOptions {
            fallback_to_static: true,
            pelvis_forward_axis: crate::kinematics::ForwardAxis::from_vector(forward).unwrap(),
            ..options()
        };
        let cal = Calibration::compute(&frames, &fallback).unwrap();
        assert_eq!(cal.method, CalibrationMethod::NPose);
        assert!(cal.walking.is_none());
        assert!(wrap(cal.heading_rad - 0.5).abs() < 1e-9);
        assert_eq!(cal.window_frames, 100);
        assert!(
            cal.warnings.iter().any(|w| w.contains("fell back")),
            "{:?}",
            cal.warnings
        );
    }

    #[test]
    fn no_movement_is_an_invalid_option() {
        let (frames, _) = ideal_hinges(0.0, 5);
        let err = Calibration::compute(&frames[..100], &options()).unwrap_err();
        assert!(
            matches!(
                err,
                CalibrationError::InvalidOption {
                    field: "npose_frames",
                    ..
                }
            ),
            "{err}"
        );
    }
}
