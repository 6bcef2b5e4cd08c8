//! The walking calibration's legs: each knee's and ankle's heading offset
//! and hinge axes from the movement ([`fit_legs`]), then the legs against
//! the pelvis sensor, trusted or linked through the hips ([`link_legs`]),
//! and when [`LegHeadings::Auto`](super::LegHeadings::Auto) links them ([`auto_legs`]).

use super::CalibrationError;
use super::body_frame;
use super::hinge::{KneeFit, ankle_offset, heading_offset, hip_offset, knee_fit, leg};
use super::n_pose::StillWindow;
use crate::kinematics::Quat;
use crate::kinematics::angles::SensorFrame;
use crate::kinematics::heading::wrap_pi;
use crate::kinematics::rotation::{Axis, elementary};
use crate::kinematics::skeleton::{Joint, JointKind, Segment, Side};
use nalgebra::Vector3;

/// A knee's or ankle's two sensors whose headings disagree by more than
/// this (degrees) show misled magnetometers: sensors that agree give
/// offsets within 0.7° in the simulator and 2.8° on the Xsens trial.
const WARN_DISAGREEMENT_DEG: f64 = 5.0;

/// The words of that warning.
const SENSORS_DISAGREE: &str = "sensors' headings disagree";

/// [`LegHeadings::Auto`](super::LegHeadings::Auto) links the legs through the hips when a knee's or
/// ankle's two sensors disagree by more than this (degrees): magnetometers
/// misled by ±10° each give up to 20°, 6-D fusion anything.
const AUTO_LINK_DEG: f64 = 30.0;

/// What the movement gives: `ψ0`, the knees' fits, and every sensor's
/// heading relative to the pelvis sensor's at calibration (`C`, radians).
pub(super) struct MovementFit {
    pub heading: f64,
    pub knees: [KneeFit; 2],
    pub sensor_heading: [f64; 7],
    pub warnings: Vec<String>,
    /// Whether the legs were linked to the pelvis through the hips.
    pub linked: bool,
    /// Whether a knee's or ankle's two sensors disagree by more than
    /// [`WARN_DISAGREEMENT_DEG`] while the legs' headings are trusted
    /// (a warning says so).
    pub sensors_disagree: bool,
    /// The knees and ankles whose heading offset the movement did not
    /// determine ([`Joint::ALL`] order).
    pub undetermined: [bool; 6],
}

/// [`LegHeadings::Auto`](super::LegHeadings::Auto) links the legs when a knee's or ankle's two
/// sensors disagree by more than [`WARN_DISAGREEMENT_DEG`] and linking
/// turns the legs apart by no more than this many times that
/// disagreement, plus [`AUTO_PLAUSIBLE_SLACK_DEG`]. Where each sensor's
/// heading is off by its own amount, the legs' thighs are as far apart as
/// two sensors of a knee (more than twice the largest of the four in
/// 1.3 % of ±20° fields, 0.3 % of ±10°); a patient's own hip motion in
/// the walk (the assumption's failure) turns them apart although the
/// sensors agree (23.7° on the Xsens trial, whose sensors agree within
/// 2.8°).
const AUTO_PLAUSIBLE_FACTOR: f64 = 2.0;

/// The slack of that bound (degrees): the hips' link itself scatters by
/// about a degree.
const AUTO_PLAUSIBLE_SLACK_DEG: f64 = 3.0;

/// [`LegHeadings::Auto`](super::LegHeadings::Auto): the legs' headings trusted while every
/// knee's and ankle's two sensors agree within [`WARN_DISAGREEMENT_DEG`].
/// Beyond [`AUTO_LINK_DEG`] (magnetometers that are used at all do not
/// disagree so far) they are linked through the hips, as with
/// [`LegHeadings::Independent`](super::LegHeadings::Independent); in between, linked if linking turns the
/// legs apart by no more than misled magnetometers might
/// ([`AUTO_PLAUSIBLE_FACTOR`]), trusted otherwise. The first warning says
/// which and why.
pub(super) fn auto_legs(
    legs: LegsFit,
    window: &StillWindow,
    movement: &[SensorFrame],
    declared: &Result<f64, CalibrationError>,
    offsets: &[Quat; 7],
) -> MovementFit {
    let worst = legs
        .offsets_deg
        .iter()
        .copied()
        .max_by(|a, b| a.2.abs().total_cmp(&b.2.abs()));
    let Some((side, joint, off)) = worst.filter(|w| w.2.abs() > WARN_DISAGREEMENT_DEG) else {
        return link_legs(legs, window, movement, None, offsets);
    };
    let why = format!(
        "the {} {joint}'s two sensors' headings are {off:+.1}° apart",
        side.name()
    );
    let d = match declared {
        Ok(d) => *d,
        Err(e) => {
            let mut fit = link_legs(legs, window, movement, None, offsets);
            fit.warnings.push(format!(
                "{why}, but the legs cannot be linked through the hips ({e}): the legs' headings against the pelvis sensor's are trusted"
            ));
            return fit;
        }
    };
    let linked_how = "the legs are linked to the pelvis through the hips, assuming hip adduction does not follow flexion in the walk, with the pelvis's heading from the declared axis (leg_headings TRUSTED trusts the magnetometers instead)";
    if off.abs() > AUTO_LINK_DEG {
        let mut fit = link_legs(legs, window, movement, Some(d), offsets);
        fit.warnings.insert(0, format!(
            "{why}, more than {AUTO_LINK_DEG}° (6-D fusion or a badly disturbed field): {linked_how}"
        ));
        return fit;
    }
    let both = legs.legs.len() == 2;
    let bound = AUTO_PLAUSIBLE_FACTOR * off.abs() + AUTO_PLAUSIBLE_SLACK_DEG;
    let mut fit = link_legs(legs.clone(), window, movement, Some(d), offsets);
    let [left, right] = [Side::Left, Side::Right].map(|s| fit.sensor_heading[leg(s)[0].index()]);
    // Rounded as printed, without a "-0.0".
    let apart = (wrap_pi(left - right).to_degrees() * 10.0).round() / 10.0 + 0.0;
    if both && apart.abs() <= bound {
        fit.warnings.insert(0, format!(
            "{why} (misled magnetometers): {linked_how}; that turns the legs {apart:+.1}° apart, no more than such sensors may be"
        ));
        return fit;
    }
    let mut fit = link_legs(legs, window, movement, None, offsets);
    fit.warnings.push(if both {
        format!(
            "{why}, but linking the legs through the hips would turn them {apart:+.1}° apart, more than {bound:.1}° ({AUTO_PLAUSIBLE_FACTOR} times that plus {AUTO_PLAUSIBLE_SLACK_DEG}°), more than misled magnetometers would: the hips' own motion in the walk, so the legs' headings are trusted (leg_headings INDEPENDENT links them)"
        )
    } else {
        format!("{why}, but with one knee only the legs' link cannot be checked: the legs' headings are trusted")
    });
    fit
}

/// What the movement shows of each leg, whether or not the legs are then
/// linked through the hips.
#[derive(Clone)]
pub(super) struct LegsFit {
    knees: [KneeFit; 2],
    /// The shanks' and feet's headings against their thighs' (radians).
    sensor_heading: [f64; 7],
    /// Each used knee's side, its two axes summed, and whether the
    /// movement showed the leg's offsets.
    legs: Vec<(Side, Vector3<f64>, bool)>,
    /// Each warning, and whether it holds only if the legs are trusted.
    warnings: Vec<(bool, String)>,
    /// The used knees' axes summed in their own frames: the body's right
    /// where the sensors' headings agree, the guess for the pelvis otherwise.
    own: Vector3<f64>,
    /// Each knee's and ankle's offset between its two sensors (degrees),
    /// where the movement determined it.
    offsets_deg: Vec<(Side, &'static str, f64)>,
    /// The knees and ankles whose offset it did not ([`Joint::ALL`] order).
    undetermined: [bool; 6],
}

/// Each knee's heading offset (thigh to shank sensor) and hinge axes come
/// from the movement, the ankle's offset from its gravity-only axes
/// ([`ankle_offset`]). Movement about one axis only (sit-to-stands)
/// shows none of the offsets: the sensors' headings are then trusted. A
/// knee or ankle whose offset the movement does not determine keeps its
/// sensors' headings, is named in a warning and marked undetermined (its
/// stream rates it so until the heading tracker finds it), never given an
/// offset of 0 in silence.
pub(super) fn fit_legs(
    window: &StillWindow,
    movement: &[SensorFrame],
    rate_hz: f64,
) -> Result<LegsFit, CalibrationError> {
    let mut sensor_heading = [0.0; 7];
    let mut warnings = Vec::new();
    let mut legs = Vec::new();
    let mut offsets_deg = Vec::new();
    let mut undetermined = [false; 6];
    let knees = [Side::Left, Side::Right].map(|side| {
        let [thigh, shank, foot] = leg(side);
        let observed = heading_offset(movement, thigh, shank);
        let (knee_joint, ankle_joint) = (
            Joint::new(side, JointKind::Knee),
            Joint::new(side, JointKind::Ankle),
        );
        if observed.is_none() {
            warnings.push((false, format!(
                "the movement does not show the {} leg's heading offsets (walk, rather than only sit and stand, to correct them): the {knee_joint} and {ankle_joint} are UNDETERMINED, their sensors' headings trusted",
                side.name()
            )));
            undetermined[knee_joint.index()] = true;
            undetermined[ankle_joint.index()] = true;
        }
        let knee = observed.unwrap_or(0.0);
        let (fit, axes) = knee_fit(window, movement, side, knee);
        // The ankle's offset, where the movement shows the knee's (planar
        // movement shows neither).
        let ankle = match observed.map(|_| ankle_offset(window, movement, shank, foot, rate_hz)) {
            Some(Ok(found)) => Some(found.delta),
            Some(Err(why)) => {
                warnings.push((false, format!(
                    "the {ankle_joint}'s heading offset is UNDETERMINED: the movement does not show it ({why}); its foot sensor's heading is taken as the shank's until the stream's heading tracker finds it, and its angles are rated so"
                )));
                undetermined[ankle_joint.index()] = true;
                None
            }
            None => None,
        };
        sensor_heading[shank.index()] = knee;
        sensor_heading[foot.index()] = knee + ankle.unwrap_or(0.0);
        for (joint, off) in [("knee", observed), ("ankle", ankle)] {
            let Some(off) = off else { continue };
            let off = wrap_pi(off).to_degrees();
            offsets_deg.push((side, joint, off));
            if off.abs() > WARN_DISAGREEMENT_DEG {
                warnings.push((true, format!(
                    "the {} {joint}'s two {SENSORS_DISAGREE} by {off:+.1}° (misled magnetometers or 6-D fusion): the legs' headings against the pelvis sensor's are trusted and may be as far off (leg_headings INDEPENDENT links them through the hips instead, with the limits docs/CONVENTIONS.md gives)",
                    side.name()
                )));
            }
        }
        if fit.used {
            legs.push((side, axes[0] + axes[1], observed.is_some()));
        } else if observed.is_some() {
            // Too few cycles to trust its fit: its offset is not known
            // either (walking.rs's warning names the knee).
            undetermined[knee_joint.index()] = true;
        }
        fit
    });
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
    Ok(LegsFit {
        knees,
        sensor_heading,
        legs,
        warnings,
        own,
        offsets_deg,
        undetermined,
    })
}

/// `ψ0` from the four knee axes summed, where the mirror-image biases of
/// the two knees' secondary motions cancel. The legs' frames against the
/// pelvis sensor's are trusted, unless `declared` (the declared pelvis
/// heading) is given: then each leg is linked to the pelvis through its
/// hip ([`hip_offset`]: adduction must not follow flexion; [`LegHeadings`](super::LegHeadings)
/// says when). Drift is tracked from here on ([`crate::kinematics::heading`]).
pub(super) fn link_legs(
    fit: LegsFit,
    window: &StillWindow,
    movement: &[SensorFrame],
    declared: Option<f64>,
    offsets: &[Quat; 7],
) -> MovementFit {
    let LegsFit {
        knees,
        mut sensor_heading,
        legs,
        warnings,
        own,
        undetermined,
        offsets_deg,
    } = fit;
    let sensors_disagree = declared.is_none()
        && offsets_deg
            .iter()
            .any(|o| o.2.abs() > WARN_DISAGREEMENT_DEG);
    let mut warnings: Vec<String> = warnings
        .into_iter()
        .filter(|(trusted_only, _)| declared.is_none() || !trusted_only)
        .map(|(_, w)| w)
        .collect();
    // The pelvis at the N-pose for that heading, and each segment there.
    let b0 = body_frame(declared.unwrap_or_else(|| az(&own)));
    let mut undetermined = undetermined;
    if declared.is_some() {
        // A leg whose knee is not used cannot be linked through its hip:
        // its heading against the pelvis sensor's is not known.
        for side in [Side::Left, Side::Right] {
            if !legs.iter().any(|l| l.0 == side) {
                let hip = Joint::new(side, JointKind::Hip);
                undetermined[hip.index()] = true;
                warnings.push(format!(
                    "the {} leg cannot be linked to the pelvis (its knee is not used): the {hip}'s heading offset is UNDETERMINED, its sensors' headings trusted",
                    side.name()
                ));
            }
        }
    }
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
    MovementFit {
        heading: az(&h),
        knees,
        sensor_heading,
        warnings,
        linked: declared.is_some(),
        sensors_disagree,
        undetermined,
    }
}

/// The heading `ψ0` whose segment Z is along `h` (horizontal, in G):
/// segment Z for `ψ0` is `q_z(ψ0)·(−e_y) = (sin ψ0, −cos ψ0, 0)`.
fn az(h: &Vector3<f64>) -> f64 {
    h.x.atan2(-h.y)
}
