//! The wire requests a client sends, built in one place for the gateway,
//! the load generator and the tests.

use crate::grpc::api::convert::quaternion;
use crate::grpc::pb;
use crate::kinematics::{CalibrationMethod, LegHeadings};
use crate::model::Recording;

/// Frames `range` of a recording as wire frames (`seq` = index + 1).
pub fn recording_frames(rec: &Recording, range: std::ops::Range<usize>) -> Vec<pb::ImuFrame> {
    range.map(|i| imu_frame(rec, i)).collect()
}

/// Frame `i` of a recording on the wire (what a gateway sends): `seq = i + 1`.
pub fn imu_frame(rec: &Recording, i: usize) -> pb::ImuFrame {
    let o = &rec.frames[i].orientations;
    let q = |k: usize| o[k].as_ref().map(quaternion);
    pb::ImuFrame {
        seq: i as u64 + 1,
        timestamp_us: (rec.times[i] * 1e6).round() as i64,
        pelvis: q(0),
        left_thigh: q(1),
        right_thigh: q(2),
        left_shank: q(3),
        right_shank: q(4),
        left_foot: q(5),
        right_foot: q(6),
    }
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
    pub method: CalibrationMethod,
    /// The declared pelvis forward axis (`+z`, `-x`, … or `x,y,z`).
    pub pelvis_forward_axis: String,
    /// Walking: the N-pose at the start of the frames, seconds.
    pub npose_seconds: f64,
    /// Walking: use the N-pose method when the movement cannot calibrate.
    pub fallback_to_static: bool,
    /// Walking: how the legs' headings are tied to the pelvis sensor's.
    pub leg_headings: LegHeadings,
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
    pb::CalibrationStart {
        method: pb::CalibrationMethod::from(request.method) as i32,
        npose_seconds: match request.method {
            CalibrationMethod::Walking => request.npose_seconds,
            CalibrationMethod::NPose => 0.0,
        },
        fallback_to_static: request.fallback_to_static,
        leg_headings: pb::LegHeadings::from(request.leg_headings) as i32,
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
