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

use super::body_frame;
use super::hinge::{gravity_offset, heading_offset, hip_offset, knee_fit, leg};
use super::n_pose::{StillWindow, calibration, declared_heading, n_pose, still_means};
use super::{Calibration, CalibrationError, CalibrationMethod, CalibrationOptions, LegHeadings};
use crate::kinematics::Quat;
use crate::kinematics::angles::SensorFrame;
use crate::kinematics::heading::{HeadingModel, HeadingSettings, anchors, wrap_pi};
use crate::kinematics::rotation::{Axis, elementary, wrap};
use crate::kinematics::skeleton::{Joint, SEGMENTS, Segment, Side};
use nalgebra::Vector3;

/// A declared pelvis axis further off than this is worth a warning.
const WARN_DECLARED_OFF_DEG: f64 = 10.0;

/// A knee's or ankle's two sensors whose headings disagree by more than
/// this (degrees) show misled magnetometers: sensors that agree give
/// offsets within 0.7° in the simulator and 2.8° on the Xsens trial.
const WARN_DISAGREEMENT_DEG: f64 = 5.0;

/// The words by which that warning is recognised
/// ([`Calibration::warns_sensors_disagree`]).
const SENSORS_DISAGREE: &str = "sensors' headings disagree";

/// [`LegHeadings::Auto`] links the legs through the hips when a knee's or
/// ankle's two sensors disagree by more than this (degrees): magnetometers
/// misled by ±10° each give up to 20°, 6-D fusion anything.
const AUTO_LINK_DEG: f64 = 30.0;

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
        self.warnings.iter().any(|w| w.contains(SENSORS_DISAGREE))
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
    let fit = match options.leg_headings {
        LegHeadings::Trusted => fit_movement(&window, movement, None, &offsets),
        LegHeadings::Independent => match &declared {
            Ok(d) => fit_movement(&window, movement, Some(*d), &offsets),
            Err(e) => return Err(e.clone()),
        },
        LegHeadings::Auto => auto_linked(&window, movement, &declared, &offsets),
    };
    match fit {
        Ok(MovementFit {
            heading,
            knees,
            sensor_heading,
            warnings,
            linked,
            ..
        }) => {
            window.warnings.extend(warnings);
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
                legs_linked: linked,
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
    /// Whether the legs were linked to the pelvis through the hips.
    linked: bool,
    /// The knee or ankle whose two sensors disagree most: the side, the
    /// joint and the offset, degrees.
    worst: Option<(Side, &'static str, f64)>,
}

/// [`LegHeadings::Auto`]: the legs' headings trusted, unless a knee's or
/// ankle's two sensors disagree by more than [`AUTO_LINK_DEG`], which
/// magnetometers that are used at all do not: then they are linked
/// through the hips, as with [`LegHeadings::Independent`].
fn auto_linked(
    window: &StillWindow,
    movement: &[SensorFrame],
    declared: &Result<f64, CalibrationError>,
    offsets: &[Quat; 7],
) -> Result<MovementFit, CalibrationError> {
    let mut trusted = fit_movement(window, movement, None, offsets)?;
    let Some((side, joint, off)) = trusted.worst.filter(|w| w.2.abs() > AUTO_LINK_DEG) else {
        return Ok(trusted);
    };
    let why = format!(
        "the {} {joint}'s two sensors' headings are {off:+.1}° apart, more than {AUTO_LINK_DEG}° (6-D fusion or a badly disturbed field)",
        side.name()
    );
    match declared {
        Ok(d) => {
            let mut linked = fit_movement(window, movement, Some(*d), offsets)?;
            linked.warnings.insert(0, format!(
                "{why}: the legs are linked to the pelvis through the hips, assuming hip adduction does not follow flexion in the walk, with the pelvis's heading from the declared axis (leg_headings TRUSTED trusts the magnetometers instead)"
            ));
            Ok(linked)
        }
        Err(e) => {
            trusted.warnings.push(format!(
                "{why}, but the legs cannot be linked through the hips ({e}): the legs' headings against the pelvis sensor's are trusted"
            ));
            Ok(trusted)
        }
    }
}

/// Each knee's heading offset (thigh to shank sensor) and hinge axes come
/// from the movement, the ankle's offset from its gravity-only axes
/// ([`gravity_offset`]), and `ψ0` from the four knee axes summed, where
/// the mirror-image biases of the two knees' secondary motions cancel.
///
/// The legs' frames against the pelvis sensor's are trusted, unless
/// `declared` (the declared pelvis heading) is given: then each leg is
/// linked to the pelvis through its hip ([`hip_offset`]: adduction must
/// not follow flexion; [`LegHeadings`] says when). Movement about one axis
/// only (sit-to-stands) shows none of the offsets: the sensors' headings
/// are then trusted. Drift is tracked from here on
/// ([`crate::kinematics::heading`]).
fn fit_movement(
    window: &StillWindow,
    movement: &[SensorFrame],
    declared: Option<f64>,
    offsets: &[Quat; 7],
) -> Result<MovementFit, CalibrationError> {
    let mut sensor_heading = [0.0; 7];
    let mut warnings = Vec::new();
    let mut legs = Vec::new();
    let mut worst = None;
    let knees = [Side::Left, Side::Right].map(|side| {
        let [thigh, shank, foot] = leg(side);
        let observed = heading_offset(movement, thigh, shank);
        if observed.is_none() {
            warnings.push(format!(
                "the movement does not show the {} leg's heading offsets (walk, rather than only sit and stand, to correct them): its sensors' headings are trusted at calibration",
                side.name()
            ));
        }
        let knee = observed.unwrap_or(0.0);
        let (fit, axes) = knee_fit(window, movement, side, knee);
        // The ankle's offset from its gravity-only axes, where the movement
        // shows the knee's (planar movement shows neither).
        let ankle = observed
            .and_then(|_| gravity_offset(window, movement, shank, foot))
            .unwrap_or(0.0);
        sensor_heading[shank.index()] = knee;
        sensor_heading[foot.index()] = knee + ankle;
        for (joint, off) in [("knee", knee), ("ankle", ankle)] {
            let off = wrap_pi(off).to_degrees();
            if worst.is_none_or(|w: (Side, &str, f64)| off.abs() > w.2.abs()) {
                worst = Some((side, joint, off));
            }
        }
        if declared.is_none() {
            for (joint, off) in [("knee", knee), ("ankle", ankle)] {
                let off = wrap_pi(off).to_degrees();
                if off.abs() > WARN_DISAGREEMENT_DEG {
                    warnings.push(format!(
                        "the {} {joint}'s two {SENSORS_DISAGREE} by {off:+.1}° (misled magnetometers or 6-D fusion): the legs' headings against the pelvis sensor's are trusted and may be as far off; beyond 30° or with leg_headings INDEPENDENT they are linked through the hips instead, with the limits docs/CONVENTIONS.md gives",
                        side.name()
                    ));
                }
            }
        }
        if fit.used {
            legs.push((side, axes[0] + axes[1], observed.is_some()));
        }
        fit
    });
    // The legs' sum in their own frames: the body's right where the
    // sensors' headings agree, the guess for the pelvis otherwise.
    let own: Vector3<f64> = legs.iter().map(|l| l.1).sum();
    if legs.is_empty() || own.norm() < 1e-9 {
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
    // The pelvis at the N-pose for that heading, and each segment there.
    let b0 = body_frame(declared.unwrap_or_else(|| az(&own)));
    let mut h = Vector3::zeros();
    for (side, leg_h, shows_offsets) in legs {
        let [thigh, shank, foot] = leg(side);
        // Independent headings start from the turn that points the leg's
        // knees where the declared axis says.
        let start = declared.map_or(0.0, |d| wrap_pi(d - az(&leg_h)));
        let frames = [Segment::Pelvis, thigh].map(|s| b0 * offsets[s.index()]);
        let linked = declared.is_some() && shows_offsets;
        let hip = linked
            .then(|| hip_offset(window, movement, thigh, frames, start))
            .flatten();
        if linked && hip.is_none() {
            warnings.push(format!(
                "the {} hip flexed too little to show the leg's heading relative to the pelvis sensor's: the declared pelvis axis sets it",
                side.name()
            ));
        }
        let turn = hip.unwrap_or(start);
        for s in [thigh, shank, foot] {
            sensor_heading[s.index()] += turn;
        }
        h += elementary(Axis::Z, turn) * leg_h;
    }
    Ok(MovementFit {
        heading: az(&h),
        knees,
        sensor_heading,
        warnings,
        linked: declared.is_some(),
        worst,
    })
}

/// The heading `ψ0` whose segment Z is along `h` (horizontal, in G):
/// segment Z for `ψ0` is `q_z(ψ0)·(−e_y) = (sin ψ0, −cos ψ0, 0)`.
fn az(h: &Vector3<f64>) -> f64 {
    h.x.atan2(-h.y)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::calibration::body_frame;
    use crate::kinematics::rotation::elementary;
    use crate::kinematics::{Axis, Quat, SEGMENTS, Segment};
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
        use crate::kinematics::calibration::hinge::{gravity_offset, heading_offset};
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
            let gravity =
                gravity_offset(&window, movement, Segment::RightThigh, Segment::RightShank)
                    .unwrap();
            for (name, d) in [("svd", svd), ("gravity", gravity)] {
                assert!(wrap(d + offset).abs() < 1e-6, "{name}: {d} for {offset}");
            }
        }
    }

    /// `Auto` trusts a knee whose sensors disagree by 20° (and warns),
    /// links the legs through the hips at 40°, and keeps trusting them,
    /// saying why, where the declared axis cannot give the pelvis a heading.
    #[test]
    fn auto_leg_headings_link_the_legs_only_past_30_degrees() {
        let (frames, mounts) = ideal_hinges(0.9, 12);
        let shank_off = |deg: f64| {
            let mut frames = frames.clone();
            for f in &mut frames {
                for s in [Segment::LeftShank, Segment::LeftFoot] {
                    let q = &mut f.orientations[s.index()];
                    *q = q.map(|q| elementary(Axis::Z, deg.to_radians()) * q);
                }
            }
            frames
        };
        let auto = CalibrationOptions {
            pelvis_forward_axis: true_forward_axis(&mounts),
            ..options()
        };
        let cal = Calibration::compute(&shank_off(20.0), &auto).unwrap();
        let fit = cal.walking.as_ref().unwrap();
        assert!(
            !fit.legs_linked && cal.warns_sensors_disagree(),
            "{:?}",
            cal.warnings
        );
        assert!(fit.declared_axis_error_deg.is_some());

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
