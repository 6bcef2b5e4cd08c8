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

pub use super::hinge::{
    CYCLE_FLEXION_DEG, KneeFit, MIN_CYCLES, MIN_EXCITATION, MIN_HEADING_CURVATURE,
};

use super::hinge::gravity_priors;
use super::legs::{MovementFit, auto_legs, fit_legs, link_legs};
use super::n_pose::{calibration, declared_heading, n_pose, still_means};
use super::{Calibration, CalibrationError, CalibrationMethod, CalibrationOptions, LegHeadings};
use crate::kinematics::angles::SensorFrame;
use crate::kinematics::heading::{HeadingModel, HeadingSettings, Undetermined, anchors, wrap_pi};
use crate::kinematics::rotation::{Axis, elementary, wrap};
use crate::kinematics::skeleton::{Joint, JointKind, SEGMENTS};

/// A declared pelvis axis further off than this is worth a warning.
const WARN_DECLARED_OFF_DEG: f64 = 10.0;

/// What a walking calibration found.
#[derive(Clone, Debug, PartialEq)]
pub struct WalkingFit {
    /// Left, then right.
    pub knees: [KneeFit; 2],
    pub npose_frames: usize,
    pub movement_frames: usize,
    /// The declared pelvis axis's heading minus the knees' heading,
    /// degrees; `None` when the declared axis points too near vertical to
    /// define one, or when the legs are linked through the hips, which
    /// takes the pelvis's heading from the declared axis (no check then).
    pub declared_axis_error_deg: Option<f64>,
    /// Whether the legs' headings were linked to the pelvis sensor's
    /// through the hips ([`LegHeadings`]) rather than trusted.
    pub legs_linked: bool,
    /// Whether a knee's or ankle's two sensors disagree by more than 5°
    /// while the legs' headings are trusted (a warning says so).
    pub sensors_disagree: bool,
    /// Every sensor's heading relative to the pelvis sensor's, and the
    /// per-joint anchors, for heading correction while streaming.
    pub heading: HeadingModel,
}

impl WalkingFit {
    /// The fit as a clinician reads it, a line per figure.
    pub fn lines(&self) -> Vec<String> {
        let mut out = vec![format!(
            "walking: N-pose {} frames, movement {} frames; declared pelvis axis {}; legs' headings {}",
            self.npose_frames,
            self.movement_frames,
            match (self.declared_axis_error_deg, self.legs_linked) {
                (Some(d), _) => format!("{d:+.1}° off the knees' heading"),
                (None, true) => "not checked (the legs are linked to it)".into(),
                (None, false) => "too near vertical to compare".into(),
            },
            if self.legs_linked {
                "linked through the hips"
            } else {
                "trusted"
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
        let undetermined: Vec<String> = Joint::ALL
            .iter()
            .filter(|j| self.heading.undetermined[j.index()].is_some())
            .map(|j| j.name())
            .collect();
        if !undetermined.is_empty() {
            out.push(format!(
                "heading offsets UNDETERMINED (rated 0 until the stream finds them): {}",
                undetermined.join(", ")
            ));
        }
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

impl Calibration {
    /// Whether the calibration warned that a knee's or ankle's two sensors
    /// disagree in heading (trusted headings only).
    pub fn warns_sensors_disagree(&self) -> bool {
        self.walking.as_ref().is_some_and(|w| w.sensors_disagree)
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
    let declared = declared_heading(&window.means, options, &mut Vec::new());
    let offsets = options.reference_pose.segment_offsets();
    if let (LegHeadings::Independent, Err(e)) = (options.leg_headings, &declared) {
        return Err(e.clone());
    }
    let fit = fit_legs(&window, movement, options.rate_hz).map(|legs| match options.leg_headings {
        LegHeadings::Trusted => link_legs(legs, &window, movement, None, &offsets),
        LegHeadings::Independent => {
            link_legs(legs, &window, movement, declared.clone().ok(), &offsets)
        }
        LegHeadings::Auto => auto_legs(legs, &window, movement, &declared, &offsets),
    });
    match fit {
        Ok(MovementFit {
            heading,
            knees,
            sensor_heading,
            warnings,
            linked,
            sensors_disagree,
            undetermined,
            ..
        }) => {
            window.warnings.extend(warnings);
            let priors = Joint::ALL.map(|j| gravity_priors(&window, j.parent(), j.child()));
            // Linked legs take the pelvis's heading from the declared axis.
            let declared_axis_error_deg = declared
                .ok()
                .filter(|_| !linked)
                .map(|d| wrap(d - heading).to_degrees());
            if let Some(off) = declared_axis_error_deg.filter(|d| d.abs() > WARN_DECLARED_OFF_DEG) {
                window.warnings.push(format!(
                    "the declared pelvis forward axis {} is {off:.1}° off the heading from the knees; the knees' heading is used",
                    options.pelvis_forward_axis
                ));
            }
            for k in knees.iter().filter(|k| !k.used) {
                window.warnings.push(format!(
                    "the {} knee moved too little to calibrate from ({} cycles past {CYCLE_FLEXION_DEG}°, excitation {:.3}); the heading comes from the other knee, and its heading offset is UNDETERMINED",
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
                legs_linked: linked,
                sensors_disagree,
                heading: HeadingModel {
                    sensor_heading_rad: sensor_heading,
                    anchor,
                    undetermined: Joint::ALL.map(|j| {
                        undetermined[j.index()].then(|| Undetermined {
                            priors: (j.kind == JointKind::Ankle).then_some(priors[j.index()]),
                        })
                    }),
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::calibration::body_frame;
    use crate::kinematics::calibration::hinge::knee_fit;
    use crate::kinematics::rotation::elementary;
    use crate::kinematics::skeleton::Side;
    use crate::kinematics::{Axis, Quat, SEGMENTS, Segment};
    use crate::sim::Rng;
    use nalgebra::Vector3;

    /// Seven sensors on random mounts; every joint a pure hinge about
    /// segment Z, knees flexing (`q_z(−flexion)`), the subject turning and
    /// tilting at random between an N-pose at heading `heading`.
    fn ideal_hinges(heading: f64, seed: u64) -> (Vec<SensorFrame>, [Quat; 7]) {
        let mut rng = Rng::new(seed);
        let mounts = SEGMENTS.map(|_| rng.rotation());
        let mut frames = Vec::new();
        for i in 0..1000 {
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

    /// The pelvis sensor's true forward axis, as a declared one.
    fn true_forward_axis(mounts: &[Quat; 7]) -> crate::kinematics::ForwardAxis {
        let forward = mounts[Segment::Pelvis.index()] * Vector3::x();
        crate::kinematics::ForwardAxis::from_vector(forward).unwrap()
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
    fn an_ideal_hinge_gives_a_heading_offset_exactly() {
        use crate::kinematics::calibration::hinge::{ankle_offset, heading_offset};
        for (seed, offset) in [(6, 0.4), (7, -2.5), (8, 3.0)] {
            let (mut frames, _) = ideal_hinges(0.7, seed);
            // The right shank sensor's fusion believes north is elsewhere.
            for f in &mut frames {
                let q = &mut f.orientations[Segment::RightShank.index()];
                *q = q.map(|q| elementary(Axis::Z, offset) * q);
            }
            let window = still_means(&frames[..100], &options()).unwrap();
            let movement = &frames[100..];
            let svd = heading_offset(movement, Segment::RightThigh, Segment::RightShank).unwrap();
            let gravity = ankle_offset(
                &window,
                movement,
                Segment::RightThigh,
                Segment::RightShank,
                60.0,
            )
            .unwrap()
            .delta;
            for (name, d) in [("svd", svd), ("gravity", gravity)] {
                assert!(wrap(d + offset).abs() < 1e-6, "{name}: {d} for {offset}");
            }
        }
    }

    /// `Auto` trusts a knee whose sensors disagree by 20° (and warns),
    /// links the legs through the hips at 40°, and keeps trusting them,
    /// saying why, where the declared axis cannot give the pelvis a heading.
    #[test]
    fn auto_leg_headings_link_the_legs_where_misled_magnetometers_explain_it() {
        let (frames, mounts) = ideal_hinges(0.9, 12);
        // The left leg's sensors from `from` on turned by `deg`.
        let turned = |frames: &[SensorFrame], from: usize, deg: f64| {
            let mut frames = frames.to_vec();
            for f in &mut frames {
                for s in [Segment::LeftThigh, Segment::LeftShank, Segment::LeftFoot]
                    .iter()
                    .skip(from)
                {
                    let q = &mut f.orientations[s.index()];
                    *q = q.map(|q| elementary(Axis::Z, deg.to_radians()) * q);
                }
            }
            frames
        };
        let shank_off = |deg: f64| turned(&frames, 1, deg);
        let auto = CalibrationOptions {
            pelvis_forward_axis: true_forward_axis(&mounts),
            ..options()
        };
        // Sensors that agree within 5° are trusted, without a warning.
        let cal = Calibration::compute(&shank_off(4.0), &auto).unwrap();
        let fit = cal.walking.as_ref().unwrap();
        assert!(
            !fit.legs_linked && !cal.warns_sensors_disagree(),
            "{:?}",
            cal.warnings
        );
        assert!(fit.declared_axis_error_deg.is_some());
        // 20° apart with the legs where the hips put them: linked.
        let cal = Calibration::compute(&shank_off(20.0), &auto).unwrap();
        assert!(
            cal.walking.as_ref().unwrap().legs_linked,
            "{:?}",
            cal.warnings
        );
        assert!(
            cal.warnings[0].contains("-20.0° apart (misled magnetometers)")
                && cal.warnings[0].contains("+0.0° apart, no more than"),
            "{:?}",
            cal.warnings
        );
        // A knee 10° apart, but the hips would turn the legs 40° apart:
        // more than 2 × 10° + 3°, so the legs' headings are trusted.
        let cal = Calibration::compute(&turned(&shank_off(10.0), 0, 40.0), &auto).unwrap();
        assert!(
            !cal.walking.as_ref().unwrap().legs_linked,
            "{:?}",
            cal.warnings
        );
        assert!(
            cal.warns_sensors_disagree()
                && cal
                    .warnings
                    .iter()
                    .any(|w| w.contains("turn them -40.0° apart, more than 23.0°")),
            "{:?}",
            cal.warnings
        );

        let cal = Calibration::compute(&shank_off(40.0), &auto).unwrap();
        let fit = cal.walking.as_ref().unwrap();
        assert!(fit.legs_linked, "{:?}", cal.warnings);
        assert!(
            cal.warnings[0].contains("-40.0° apart"),
            "{:?}",
            cal.warnings
        );
        assert_eq!(fit.declared_axis_error_deg, None);
        // Linked, with the declared axis right, every segment's frame is
        // its mount again.
        for s in SEGMENTS {
            let got = cal.sensor_to_segment[s.index()];
            assert!(got.angle_to(&mounts[s.index()]) < 1e-6, "{s}");
        }

        let up = mounts[Segment::Pelvis.index()] * Vector3::y();
        let vertical = CalibrationOptions {
            pelvis_forward_axis: crate::kinematics::ForwardAxis::from_vector(up).unwrap(),
            ..options()
        };
        let cal = Calibration::compute(&shank_off(40.0), &vertical).unwrap();
        assert!(!cal.walking.as_ref().unwrap().legs_linked);
        assert!(
            cal.warnings.iter().any(|w| w.contains("cannot be linked")),
            "{:?}",
            cal.warnings
        );
    }

    #[test]
    fn a_legs_heading_offset_to_the_pelvis_is_found_exactly() {
        use crate::kinematics::calibration::hinge::hip_offset;
        for (seed, offset) in [(9, 0.3), (10, -1.2), (11, 2.9)] {
            let (mut frames, mounts) = ideal_hinges(-0.4, seed);
            // The left leg's three sensors believe north is elsewhere.
            for f in &mut frames {
                for s in [Segment::LeftThigh, Segment::LeftShank, Segment::LeftFoot] {
                    let q = &mut f.orientations[s.index()];
                    *q = q.map(|q| elementary(Axis::Z, offset) * q);
                }
            }
            let window = still_means(&frames[..100], &options()).unwrap();
            let b0 = body_frame(-0.4);
            // From a first guess 10° off.
            let start = -offset + 10f64.to_radians();
            let d =
                hip_offset(&window, &frames[100..], Segment::LeftThigh, [b0, b0], start).unwrap();
            assert!(wrap(d + offset).abs() < 1e-6, "{d} for {offset}");
            // The calibration puts the two legs in one frame: the left's
            // sensors turn by the offset against the right's, up to the
            // second order of the pelvis's tilt (0.1 rad) times the error
            // of the pelvis's heading, taken half-way between the legs'
            // (offset/2): 0.1² × 0.15 rad is 1.5e-3 rad. (Offsets as large
            // as a magnetometer's disagreement, not 6-D fusion's.)
            // With independent headings the calibration links the legs
            // through the hips, and with the declared pelvis axis right
            // every segment's frame is its mount.
            let declared = CalibrationOptions {
                leg_headings: LegHeadings::Independent,
                pelvis_forward_axis: true_forward_axis(&mounts),
                ..options()
            };
            let cal = Calibration::compute(&frames, &declared).unwrap();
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
        let fallback = CalibrationOptions {
            fallback_to_static: true,
            pelvis_forward_axis: true_forward_axis(&mounts),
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
