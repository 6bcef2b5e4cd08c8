//! The wire requests a client sends, built in one place for the gateway
//! client, the load generator and the tests.

use super::convert;
use super::pb;
use crate::model::Recording;

/// Frames `range` of a recording as wire frames (`seq` = index + 1).
pub fn recording_frames(rec: &Recording, range: std::ops::Range<usize>) -> Vec<pb::ImuFrame> {
    range.map(|i| convert::imu_frame(rec, i)).collect()
}

/// An N-pose calibration start for `patient_id`; an empty axis is `+z`.
pub fn calibration_start(patient_id: &str, pelvis_forward_axis: &str) -> pb::CalibrationStart {
    pb::CalibrationStart {
        patient_id: patient_id.to_owned(),
        method: pb::CalibrationMethod::NPose as i32,
        pelvis_forward_axis: pelvis_forward_axis.to_owned(),
        ..Default::default()
    }
}

/// How a client asks to calibrate.
#[derive(Clone, Debug, PartialEq)]
pub struct CalibrationRequest {
    pub method: crate::kinematics::CalibrationMethod,
    /// The declared pelvis forward axis (`+z`, `-x`, … or `x,y,z`).
    pub pelvis_forward_axis: String,
    /// Walking: the N-pose at the start of the frames, seconds.
    pub npose_seconds: f64,
    /// Walking: use the N-pose method when the movement cannot calibrate.
    pub fallback_to_static: bool,
    /// Walking: how the legs' headings are tied to the pelvis sensor's.
    pub leg_headings: crate::kinematics::LegHeadings,
}

impl Default for CalibrationRequest {
    fn default() -> Self {
        CalibrationRequest {
            method: Default::default(),
            pelvis_forward_axis: "+z".into(),
            npose_seconds: 2.0,
            fallback_to_static: false,
            leg_headings: Default::default(),
        }
    }
}

/// The calibration start a client's request asks for.
pub fn calibration_start_for(
    patient_id: &str,
    request: &CalibrationRequest,
) -> pb::CalibrationStart {
    use crate::kinematics::{CalibrationMethod, LegHeadings};
    let method = match request.method {
        CalibrationMethod::NPose => pb::CalibrationMethod::NPose,
        CalibrationMethod::Walking => pb::CalibrationMethod::Walking,
    };
    pb::CalibrationStart {
        method: method as i32,
        npose_seconds: match request.method {
            CalibrationMethod::Walking => request.npose_seconds,
            CalibrationMethod::NPose => 0.0,
        },
        fallback_to_static: request.fallback_to_static,
        leg_headings: match request.leg_headings {
            LegHeadings::Auto => pb::LegHeadings::Auto,
            LegHeadings::Independent => pb::LegHeadings::Independent,
            LegHeadings::Trusted => pb::LegHeadings::Trusted,
        } as i32,
        ..calibration_start(patient_id, &request.pelvis_forward_axis)
    }
}

/// A whole calibration stream: the start, then `frames` in messages of
/// `batch` frames.
pub fn calibrate_requests(
    start: pb::CalibrationStart,
    frames: &[pb::ImuFrame],
    batch: usize,
) -> Vec<pb::CalibrateRequest> {
    use pb::calibrate_request::Msg;
    let mut v = vec![pb::CalibrateRequest {
        msg: Some(Msg::Start(start)),
    }];
    v.extend(frames.chunks(batch.max(1)).map(|c| pb::CalibrateRequest {
        msg: Some(Msg::Frames(pb::FrameBatch { frames: c.to_vec() })),
    }));
    v
}

/// A joint-angle session start: a new session, or `resume` an interrupted one.
pub fn session_start(
    patient_id: &str,
    label: &str,
    resume: Option<String>,
) -> pb::JointAnglesRequest {
    pb::JointAnglesRequest {
        msg: Some(pb::joint_angles_request::Msg::Start(pb::SessionStart {
            patient_id: patient_id.to_owned(),
            label: label.to_owned(),
            resume_session_id: resume,
            ..Default::default()
        })),
    }
}

/// One batch of frames of a joint-angle session.
pub fn session_frames(frames: Vec<pb::ImuFrame>) -> pb::JointAnglesRequest {
    pb::JointAnglesRequest {
        msg: Some(pb::joint_angles_request::Msg::Frames(pb::FrameBatch {
            frames,
        })),
    }
}

/// The simulated gait every load stream sends: the calibration's frames (the
/// 2-s N-pose, and for walking 20 s of gait after it), and the motion
/// after the N-pose.
pub fn load_frames(walking: bool) -> (Vec<pb::ImuFrame>, Vec<pb::ImuFrame>) {
    let sim = crate::sim::simulate(&crate::sim::SimOptions {
        duration_s: if walking { 32.0 } else { 12.0 },
        noise_deg: 0.5,
        turn_deg_per_s: 10.0,
        ..Default::default()
    });
    let frames = recording_frames(&sim.recording, 0..sim.recording.len());
    let calibration = frames[..if walking { 22 * 60 } else { 120 }].to_vec();
    (calibration, frames[120..].to_vec())
}
