//! The seed's static N-pose calibration (§3.1, eqs. 9–10, as
//! `docs/METHOD.md` states them).
//!
//! The subject stands still; every segment frame is then assumed parallel to
//! one body frame `B0 = q_z(ψ0) ⊗ C`, where `ψ0` is the heading of the pelvis
//! sensor's forward axis and `C = q_x(+90°)` maps segment axes to G for a
//! subject facing +X. Each sensor's offset is `q_SB = q̄_GS* ⊗ q_GB(cal)`,
//! with `q_GB(cal) = B0` in the N-pose, or `B0 ⊗` the declared joint
//! rotations along the chain when the patient holds another reference pose.

use super::{Calibration, CalibrationError, CalibrationOptions, SensorQuality, body_frame};
use crate::kinematics::Quat;
use crate::kinematics::angles::SensorFrame;
use crate::kinematics::mean::markley_mean;
use crate::kinematics::skeleton::{Joint, SEGMENTS, Segment};

/// The forward axis must be at least this far from vertical.
const MIN_FORWARD_FROM_VERTICAL_DEG: f64 = 20.0;
/// Past this tilt from horizontal the heading is still defined, but worth a warning.
const WARN_FORWARD_TILT_DEG: f64 = 30.0;

/// Calibrates on a still window.
pub(super) fn n_pose(
    window: &[SensorFrame],
    options: &CalibrationOptions,
) -> Result<Calibration, CalibrationError> {
    let mut still = still_means(window, options)?;
    let heading = declared_heading(&still.means, options, &mut still.warnings)?;
    Ok(calibration(options, still, heading, window.len()))
}

/// Every sensor's mean orientation over a still window, with its quality
/// figures and warnings.
pub(super) struct StillWindow {
    pub means: [Quat; 7],
    pub quality: [SensorQuality; 7],
    pub warnings: Vec<String>,
}

/// Checks the options and the window's stillness, and averages it.
pub(super) fn still_means(
    window: &[SensorFrame],
    options: &CalibrationOptions,
) -> Result<StillWindow, CalibrationError> {
    let limit = options.stillness_limit_deg;
    if !(limit.is_finite() && limit > 0.0) {
        return Err(CalibrationError::InvalidOption {
            field: "stillness_limit_deg",
            reason: format!("must be a positive number of degrees, got {limit}"),
        });
    }
    if let Some((j, a)) = options
        .reference_pose
        .joints
        .iter()
        .enumerate()
        .flat_map(|(j, row)| row.iter().map(move |a| (j, *a)))
        .find(|(_, a)| !(a.is_finite() && a.abs() <= 180.0))
    {
        return Err(CalibrationError::InvalidOption {
            field: "reference_pose",
            reason: format!(
                "{} angle {a} is not a finite angle within ±180°",
                Joint::ALL[j]
            ),
        });
    }
    if window.is_empty() {
        return Err(CalibrationError::EmptyWindow);
    }

    let mut warnings = Vec::new();
    let mut means = [Quat::identity(); 7];
    let mut quality = [SensorQuality::default(); 7];
    for seg in SEGMENTS {
        let samples = window.iter().filter_map(|f| f.orientations[seg.index()]);
        let m = markley_mean(samples).ok_or(CalibrationError::NoSamples { segment: seg })?;
        if m.movement_deg > limit {
            return Err(CalibrationError::SensorMoved {
                segment: seg,
                angle_deg: m.movement_deg,
                jitter_deg: m.jitter_deg,
                limit_deg: limit,
            });
        }
        if m.movement_deg > 0.5 * limit {
            warnings.push(format!(
                "{seg} moved {:.2}° during calibration (limit {limit}°)",
                m.movement_deg
            ));
        }
        if m.samples < window.len() {
            warnings.push(format!(
                "{seg} is missing in {} of {} calibration frames",
                window.len() - m.samples,
                window.len()
            ));
        }
        means[seg.index()] = m.mean;
        quality[seg.index()] = SensorQuality {
            stillness_deg: m.movement_deg,
            jitter_deg: m.jitter_deg,
            samples: m.samples,
        };
    }
    if window.len() < 10 {
        warnings.push(format!(
            "only {} frames in the calibration window; a second or more is advised",
            window.len()
        ));
    }
    Ok(StillWindow {
        means,
        quality,
        warnings,
    })
}

/// `ψ0` from the declared pelvis forward axis.
pub(super) fn declared_heading(
    means: &[Quat; 7],
    options: &CalibrationOptions,
    warnings: &mut Vec<String>,
) -> Result<f64, CalibrationError> {
    let axis = options.pelvis_forward_axis;
    let forward_g = means[Segment::Pelvis.index()] * axis.vector();
    let from_vertical_deg = forward_g.z.clamp(-1.0, 1.0).acos().to_degrees();
    let from_vertical_deg = from_vertical_deg.min(180.0 - from_vertical_deg);
    if from_vertical_deg < MIN_FORWARD_FROM_VERTICAL_DEG {
        return Err(CalibrationError::ForwardAxisVertical {
            axis,
            from_vertical_deg,
        });
    }
    if 90.0 - from_vertical_deg > WARN_FORWARD_TILT_DEG {
        warnings.push(format!(
            "the pelvis forward axis {axis} is tilted {:.1}° from horizontal; check the declared axis",
            90.0 - from_vertical_deg
        ));
    }
    Ok(forward_g.y.atan2(forward_g.x))
}

/// The calibration that puts every segment at `B0 = q_z(ψ0) ⊗ C` (times
/// the declared reference pose) at the still window's mean.
pub(super) fn calibration(
    options: &CalibrationOptions,
    still: StillWindow,
    heading: f64,
    window_frames: usize,
) -> Calibration {
    let b0 = body_frame(heading);
    let offsets = options.reference_pose.segment_offsets();
    let means = still.means;
    let sensor_to_segment =
        SEGMENTS.map(|s| means[s.index()].conjugate() * b0 * offsets[s.index()]);
    Calibration {
        method: options.method,
        pelvis_forward_axis: options.pelvis_forward_axis,
        reference_pose: options.reference_pose,
        heading_rad: heading,
        sensor_to_segment,
        quality: still.quality,
        window_frames,
        warnings: still.warnings,
        walking: None,
    }
}
