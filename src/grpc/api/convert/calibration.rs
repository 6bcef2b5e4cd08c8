//! Calibrations on the wire: the stored calibration as a message (with a
//! walking calibration's fit), and the declared reference pose from one.

use super::Invalid;
use super::frames::{joint_angles, quaternion};
use crate::grpc::pb;
use crate::kinematics::calibration::ReferencePose;
use crate::kinematics::{Joint, SEGMENTS};
use crate::storage::StoredCalibration;
use crate::sys::clock::rfc3339;

/// The declared reference pose; every angle must be finite.
pub fn reference_pose(p: &pb::ReferencePose) -> Result<ReferencePose, Invalid> {
    let joints = [
        &p.left_hip,
        &p.right_hip,
        &p.left_knee,
        &p.right_knee,
        &p.left_ankle,
        &p.right_ankle,
    ];
    let mut pose = ReferencePose::default();
    for (j, a) in Joint::ALL.into_iter().zip(joints) {
        if let Some(a) = a {
            let v = [a.flexion, a.adduction, a.internal_rotation];
            if let Some(bad) = v.iter().find(|x| !(x.is_finite() && x.abs() <= 180.0)) {
                return Err(Invalid {
                    field: format!("reference_pose.{j}"),
                    message: format!("{bad} is not an angle within ±180°"),
                });
            }
            pose.joints[j.index()] = v;
        }
    }
    Ok(pose)
}

fn pose_to_pb(p: &ReferencePose) -> pb::ReferencePose {
    let j = |i: usize| Some(joint_angles(&p.joints[i]));
    pb::ReferencePose {
        left_hip: j(0),
        right_hip: j(1),
        left_knee: j(2),
        right_knee: j(3),
        left_ankle: j(4),
        right_ankle: j(5),
    }
}

pub fn calibration(c: &StoredCalibration) -> pb::Calibration {
    let cal = &c.calibration;
    pb::Calibration {
        calibration_id: c.calibration_id.clone(),
        patient_id: c.patient_id.clone(),
        version: c.version as u32,
        created_at: rfc3339(c.created_at_us),
        method: pb::CalibrationMethod::from(cal.method) as i32,
        sensor_to_segment: SEGMENTS
            .iter()
            .map(|s| pb::SegmentRotation {
                segment: s.name().to_owned(),
                q_sb: Some(quaternion(&cal.sensor_to_segment[s.index()])),
            })
            .collect(),
        heading_deg: cal.heading_rad.to_degrees(),
        quality: SEGMENTS
            .iter()
            .map(|s| pb::SensorQuality {
                segment: s.name().to_owned(),
                stillness_deg: cal.quality[s.index()].stillness_deg,
                jitter_deg: cal.quality[s.index()].jitter_deg,
                samples: cal.quality[s.index()].samples as u32,
            })
            .collect(),
        warnings: cal.warnings.clone(),
        pelvis_forward_axis: cal.pelvis_forward_axis.to_string(),
        stillness_limit_deg: c.stillness_limit_deg,
        reference_pose: Some(pose_to_pb(&cal.reference_pose)),
        window_frames: cal.window_frames as u32,
        frames_rejected: c.frames_rejected,
        walking: cal.walking.as_ref().map(walking_fit),
    }
}

fn walking_fit(w: &crate::kinematics::WalkingFit) -> pb::WalkingFit {
    pb::WalkingFit {
        knees: w
            .knees
            .iter()
            .map(|k| pb::KneeFit {
                side: k.side.name().to_owned(),
                hinge_fit: k.hinge_fit,
                excitation: k.excitation,
                cycles: k.cycles as u32,
                heading_agreement_deg: k.heading_agreement_deg,
                used: k.used,
            })
            .collect(),
        npose_frames: w.npose_frames as u32,
        movement_frames: w.movement_frames as u32,
        declared_axis_error_deg: w.declared_axis_error_deg,
        legs_linked: w.legs_linked,
        sensors_disagree: w.sensors_disagree,
        sensor_heading_deg: w
            .heading
            .sensor_heading_rad
            .iter()
            .map(|c| crate::kinematics::heading::wrap_pi(*c).to_degrees())
            .collect(),
        joints: super::session::joint_headings(&w.heading.at_calibration()),
    }
}
