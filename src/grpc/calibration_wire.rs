//! Calibrations on the wire: the stored calibration as a message (with a
//! walking calibration's fit), the declared reference pose from one, and
//! the client's view of it.

use super::convert::{joint_angles, quaternion};
use super::error::ServiceError;
use super::pb;
use crate::kinematics::calibration::ReferencePose;
use crate::kinematics::{Joint, SEGMENTS};
use crate::storage::StoredCalibration;
use crate::sys::clock::rfc3339;

/// The declared reference pose; every angle must be finite.
pub fn reference_pose(p: &pb::ReferencePose) -> Result<ReferencePose, ServiceError> {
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
                return Err(ServiceError::invalid(
                    format!("start.reference_pose.{j}"),
                    format!("{bad} is not an angle within ±180°"),
                ));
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
        method: match cal.method {
            crate::kinematics::CalibrationMethod::NPose => pb::CalibrationMethod::NPose as i32,
            crate::kinematics::CalibrationMethod::Walking => pb::CalibrationMethod::Walking as i32,
        },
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

/// A wire walking fit back in the domain (a knee of an unknown side is
/// left out).
fn walking_fit_from_pb(w: &pb::WalkingFit) -> crate::kinematics::WalkingFit {
    use crate::kinematics::{KneeFit, Side};
    let knee = |side: Side| {
        let k = w.knees.iter().find(|k| k.side == side.name());
        KneeFit {
            side,
            hinge_fit: k.map_or(0.0, |k| k.hinge_fit),
            excitation: k.map_or(0.0, |k| k.excitation),
            cycles: k.map_or(0, |k| k.cycles as usize),
            heading_agreement_deg: k.map_or(0.0, |k| k.heading_agreement_deg),
            used: k.is_some_and(|k| k.used),
        }
    };
    crate::kinematics::WalkingFit {
        knees: [knee(Side::Left), knee(Side::Right)],
        npose_frames: w.npose_frames as usize,
        movement_frames: w.movement_frames as usize,
        declared_axis_error_deg: w.declared_axis_error_deg,
        legs_linked: w.legs_linked,
        heading: crate::kinematics::heading::HeadingModel {
            sensor_heading_rad: std::array::from_fn(|i| {
                w.sensor_heading_deg
                    .get(i)
                    .copied()
                    .unwrap_or(0.0)
                    .to_radians()
            }),
            // The anchors stay on the server.
            anchor: [(0.0, 1.0); 6],
        },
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
        sensor_heading_deg: w
            .heading
            .sensor_heading_rad
            .iter()
            .map(|c| crate::kinematics::heading::wrap_pi(*c).to_degrees())
            .collect(),
    }
}

/// A wire calibration as the client's view.
pub fn calibration_info(c: &pb::Calibration) -> super::client::CalibrationInfo {
    super::client::CalibrationInfo {
        calibration_id: c.calibration_id.clone(),
        patient_id: c.patient_id.clone(),
        version: c.version,
        method: pb::CalibrationMethod::try_from(c.method)
            .map_or("?", |m| m.as_str_name())
            .to_owned(),
        heading_deg: c.heading_deg,
        window_frames: c.window_frames,
        pelvis_forward_axis: c.pelvis_forward_axis.clone(),
        created_at: c.created_at.clone(),
        sensors: c
            .quality
            .iter()
            .map(|q| (q.segment.clone(), q.stillness_deg, q.samples as usize))
            .collect(),
        fit: c
            .walking
            .as_ref()
            .map(|w| walking_fit_from_pb(w).lines())
            .unwrap_or_default(),
        warnings: c.warnings.clone(),
    }
}
