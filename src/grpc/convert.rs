//! Wire types to domain types and back.

use super::pb;
use crate::kinematics::gait::{SessionFigures, SideFigures};
use crate::kinematics::{AngleKind, FrameAngles, Joint, JointAngles, Quat};
use crate::model::{AngleSeries, Recording};
use crate::session::{RawFrame, SessionRecord, SessionState, SessionStatus};
use crate::storage::StoredFrame;
use crate::sys::clock::rfc3339;

fn components(q: &Option<pb::Quaternion>) -> Option<[f64; 4]> {
    q.as_ref().map(|q| {
        [
            f64::from(q.w),
            f64::from(q.x),
            f64::from(q.y),
            f64::from(q.z),
        ]
    })
}

impl From<&pb::ImuFrame> for RawFrame {
    fn from(f: &pb::ImuFrame) -> RawFrame {
        RawFrame {
            seq: f.seq,
            timestamp_us: f.timestamp_us,
            quaternions: [
                components(&f.pelvis),
                components(&f.left_thigh),
                components(&f.right_thigh),
                components(&f.left_shank),
                components(&f.right_shank),
                components(&f.left_foot),
                components(&f.right_foot),
            ],
        }
    }
}

pub fn quaternion(q: &Quat) -> pb::Quaternion {
    pb::Quaternion {
        w: q.w as f32,
        x: q.i as f32,
        y: q.j as f32,
        z: q.k as f32,
    }
}

pub fn joint_angles(a: &JointAngles) -> pb::JointAngles {
    pb::JointAngles {
        flexion: a[0],
        adduction: a[1],
        internal_rotation: a[2],
    }
}

pub fn angle_frame(raw: &RawFrame, a: &FrameAngles) -> pb::AngleFrame {
    let j = |i: usize| a.joints[i].as_ref().map(joint_angles);
    pb::AngleFrame {
        seq: raw.seq,
        timestamp_us: raw.timestamp_us,
        left_hip: j(0),
        right_hip: j(1),
        left_knee: j(2),
        right_knee: j(3),
        left_ankle: j(4),
        right_ankle: j(5),
    }
}

pub fn aligned_frame(raw: &RawFrame, q: &[Option<Quat>; 7]) -> pb::AlignedFrame {
    let s = |i: usize| q[i].as_ref().map(quaternion);
    pb::AlignedFrame {
        seq: raw.seq,
        timestamp_us: raw.timestamp_us,
        pelvis: s(0),
        left_thigh: s(1),
        right_thigh: s(2),
        left_shank: s(3),
        right_shank: s(4),
        left_foot: s(5),
        right_foot: s(6),
    }
}

fn status(s: SessionStatus) -> pb::SessionStatus {
    match s {
        SessionStatus::Open => pb::SessionStatus::Open,
        SessionStatus::Completed => pb::SessionStatus::Completed,
        SessionStatus::Interrupted => pb::SessionStatus::Interrupted,
    }
}

fn angle_summaries(state: &SessionState) -> Vec<pb::AngleSummary> {
    let mut out = Vec::with_capacity(18);
    for j in Joint::ALL {
        for k in AngleKind::ALL {
            if let Some(s) = state.stats.get(j.index(), k.index()) {
                out.push(pb::AngleSummary {
                    angle: j.angle_column(k),
                    min: s.min,
                    max: s.max,
                    mean: s.mean,
                    range_of_motion: s.range(),
                });
            }
        }
    }
    out
}

pub fn session_summary(s: &SessionRecord) -> pb::SessionSummary {
    pb::SessionSummary {
        session_id: s.session_id.clone(),
        patient_id: s.patient_id.clone(),
        calibration_id: s.calibration_id.clone(),
        status: status(s.status) as i32,
        frames_accepted: s.state.accepted,
        frames_rejected: s.state.rejected,
        frames_duplicate: s.state.duplicate,
        duration_s: s.state.duration_s(),
        angles: angle_summaries(&s.state),
        label: s.label.clone(),
        started_at: rfc3339(s.started_at_us),
        ended_at: s.ended_at_us.map(rfc3339).unwrap_or_default(),
        gait: match &s.state.figures {
            Some(SessionFigures::Gait {
                cadence_steps_per_min,
                sides,
                rom_symmetry_pct,
            }) => Some(pb::GaitSummary {
                cadence_steps_per_min: *cadence_steps_per_min,
                left: Some(side_gait(&sides[0])),
                right: Some(side_gait(&sides[1])),
                rom_symmetry_pct: rom_symmetry_pct.iter().flatten().copied().collect(),
            }),
            _ => None,
        },
        repetitions: match &s.state.figures {
            Some(SessionFigures::Repetitions { joint, count }) => Some(pb::Repetitions {
                angle: joint.angle_column(AngleKind::Flexion),
                count: *count as u32,
            }),
            _ => None,
        },
        heading: s
            .state
            .heading
            .as_ref()
            .map(joint_headings)
            .unwrap_or_default(),
    }
}

fn side_gait(s: &SideFigures) -> pb::SideGait {
    pb::SideGait {
        strides: s.strides as u32,
        stride_time_mean_s: s.stride_time_mean_s,
        stride_time_cv_pct: s.stride_time_cv_pct,
        stance_fraction: s.stance_fraction,
        initial_contacts_s: s.events.initial_contacts.clone(),
        toe_offs_s: s.events.toe_offs.clone(),
    }
}

/// A stored frame as the wire's angle frame.
pub fn stored_angle_frame(f: &StoredFrame) -> pb::AngleFrame {
    let raw = RawFrame {
        seq: f.seq,
        timestamp_us: f.timestamp_us,
        quaternions: [None; 7],
    };
    angle_frame(&raw, &f.angles())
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

/// Angle frames from the wire as an angle series (time from `timestamp_us`):
/// the inverse of [`angle_frame`].
pub fn angle_series(frames: &[pb::AngleFrame]) -> AngleSeries {
    let j = |a: &Option<pb::JointAngles>| {
        a.as_ref()
            .map(|a| [a.flexion, a.adduction, a.internal_rotation])
    };
    AngleSeries {
        times: frames.iter().map(|f| f.timestamp_us as f64 / 1e6).collect(),
        frames: frames
            .iter()
            .map(|f| FrameAngles {
                joints: [
                    j(&f.left_hip),
                    j(&f.right_hip),
                    j(&f.left_knee),
                    j(&f.right_knee),
                    j(&f.left_ankle),
                    j(&f.right_ankle),
                ],
            })
            .collect(),
    }
}

/// A wire session summary as the client's view.
pub fn session_info(s: &pb::SessionSummary) -> super::client::SessionInfo {
    use super::client::{AngleRange, GaitInfo, SessionInfo, SideGaitInfo};
    let side = |g: &Option<pb::SideGait>| {
        g.as_ref()
            .map_or_else(SideGaitInfo::default, |g| SideGaitInfo {
                strides: g.strides,
                stride_time_mean_s: g.stride_time_mean_s,
                stride_time_cv_pct: g.stride_time_cv_pct,
                stance_fraction: g.stance_fraction,
                events: crate::kinematics::gait::SideEvents {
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
        status: match pb::SessionStatus::try_from(s.status) {
            Ok(pb::SessionStatus::Open) => Some(SessionStatus::Open),
            Ok(pb::SessionStatus::Completed) => Some(SessionStatus::Completed),
            Ok(pb::SessionStatus::Interrupted) => Some(SessionStatus::Interrupted),
            _ => None,
        },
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

/// An audit row on the wire.
pub fn audit_event(e: &crate::storage::AuditEvent) -> pb::AuditEvent {
    pb::AuditEvent {
        event_id: e.event_id.clone(),
        recorded_at: rfc3339(e.recorded_at_us),
        actor_kind: e.actor_kind.clone(),
        actor_id: e.actor_id.clone(),
        client_addr: e.client_addr.clone(),
        rpc: e.rpc.clone(),
        action: e.action.as_str().to_owned(),
        patient_id: e.patient_id.clone(),
        session_id: e.session_id.clone(),
        calibration_id: e.calibration_id.clone(),
        outcome: e.outcome,
        reason: e.reason.clone(),
    }
}

/// Every joint's heading correction on the wire.
pub fn joint_headings(h: &[crate::kinematics::heading::JointHeading; 6]) -> Vec<pb::JointHeading> {
    use crate::kinematics::heading::HeadingState;
    crate::kinematics::Joint::ALL
        .iter()
        .zip(h)
        .map(|(j, h)| pb::JointHeading {
            joint: j.name(),
            state: match h.state {
                HeadingState::Startup => pb::HeadingState::Startup,
                HeadingState::Tracking => pb::HeadingState::Tracking,
                HeadingState::Frozen => pb::HeadingState::Frozen,
            } as i32,
            rating: h.rating,
            offset_deg: h.offset_deg,
            reanchors: h.reanchors,
        })
        .collect()
}
