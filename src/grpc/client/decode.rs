//! The client's decoders: wire messages into the client's own views.

use super::views::{
    AngleRange, CalibrationInfo, GaitInfo, HeadingInfo, SessionInfo, SideGaitInfo, WatchEvent,
    WatchUpdateInfo,
};
use crate::grpc::api::convert;
use crate::grpc::pb;
use crate::kinematics::gait::SideEvents;
use crate::kinematics::heading::{HeadingModel, Undetermined};
use crate::kinematics::{KneeFit, Side, WalkingFit};
use crate::model::AngleSeries;

/// Angle frames from the wire as an angle series (time from `timestamp_us`):
/// the inverse of the server's `convert::angle_frame`.
pub fn angle_series(frames: &[pb::AngleFrame]) -> AngleSeries {
    AngleSeries {
        times: frames.iter().map(|f| f.timestamp_us as f64 / 1e6).collect(),
        frames: frames.iter().map(convert::wire_angles).collect(),
    }
}

/// A watcher's message as the client's view.
pub fn watch_event(m: pb::WatchSessionResponse) -> Option<WatchEvent> {
    Some(match m.msg? {
        pb::watch_session_response::Msg::Update(u) => WatchEvent::Update(WatchUpdateInfo {
            seqs: u.frames.iter().map(|f| f.seq).collect(),
            angles: angle_series(&u.frames),
            heading: u
                .heading
                .iter()
                .map(|h| HeadingInfo {
                    joint: h.joint.clone(),
                    state: h.state().as_str_name().to_owned(),
                    rating: h.rating,
                    offset_deg: h.offset_deg,
                })
                .collect(),
            frames_accepted: u.frames_accepted,
            frames_rejected: u.frames_rejected,
            frames_duplicate: u.frames_duplicate,
            frames_skipped: u.frames_skipped,
            status: convert::session_status(u.status).ok(),
        }),
        pb::watch_session_response::Msg::Summary(s) => {
            WatchEvent::Summary(Box::new(session_info(&s)))
        }
    })
}

/// A wire session summary as the client's view.
pub fn session_info(s: &pb::SessionSummary) -> SessionInfo {
    let side = |g: &Option<pb::SideGait>| {
        g.as_ref()
            .map_or_else(SideGaitInfo::default, |g| SideGaitInfo {
                strides: g.strides,
                stride_time_mean_s: g.stride_time_mean_s,
                stride_time_cv_pct: g.stride_time_cv_pct,
                stance_fraction: g.stance_fraction,
                events: SideEvents {
                    initial_contacts: g.initial_contacts_s.clone(),
                    toe_offs: g.toe_offs_s.clone(),
                    mid_swings: Vec::new(),
                },
            })
    };
    SessionInfo {
        session_id: s.session_id.clone(),
        patient_id: s.patient_id.clone(),
        calibration_id: s.calibration_id.clone(),
        label: s.label.clone(),
        status: convert::session_status(s.status).ok(),
        frames_accepted: s.frames_accepted,
        frames_rejected: s.frames_rejected,
        frames_duplicate: s.frames_duplicate,
        duration_s: s.duration_s,
        angles: s
            .angles
            .iter()
            .map(|a| AngleRange {
                angle: a.angle.clone(),
                min: a.min,
                max: a.max,
                mean: a.mean,
                range_of_motion: a.range_of_motion,
            })
            .collect(),
        gait: s.gait.as_ref().map(|g| GaitInfo {
            cadence_steps_per_min: g.cadence_steps_per_min,
            sides: [side(&g.left), side(&g.right)],
        }),
        repetitions: s.repetitions.as_ref().map(|r| (r.angle.clone(), r.count)),
    }
}

/// A wire walking fit back in the domain (a knee of an unknown side is
/// left out).
fn walking_fit(w: &pb::WalkingFit) -> WalkingFit {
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
    WalkingFit {
        knees: [knee(Side::Left), knee(Side::Right)],
        npose_frames: w.npose_frames as usize,
        movement_frames: w.movement_frames as usize,
        declared_axis_error_deg: w.declared_axis_error_deg,
        legs_linked: w.legs_linked,
        sensors_disagree: w.sensors_disagree,
        heading: HeadingModel {
            sensor_heading_rad: std::array::from_fn(|i| {
                w.sensor_heading_deg
                    .get(i)
                    .copied()
                    .unwrap_or(0.0)
                    .to_radians()
            }),
            // The anchors and the undetermined ankles' priors stay on the
            // server.
            anchor: [(0.0, 1.0); 6],
            undetermined: std::array::from_fn(|i| {
                let j = w.joints.get(i)?;
                (j.state == pb::HeadingState::Undetermined as i32)
                    .then_some(Undetermined { priors: None })
            }),
        },
    }
}

/// A wire calibration as the client's view.
pub fn calibration_info(c: &pb::Calibration) -> CalibrationInfo {
    CalibrationInfo {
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
            .map(|w| walking_fit(w).lines())
            .unwrap_or_default(),
        warnings: c.warnings.clone(),
    }
}
