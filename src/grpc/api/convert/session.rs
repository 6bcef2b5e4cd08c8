//! A session's summary on the wire: its counts, every angle's range,
//! the gait figures or repetitions, and the heading states.

use crate::grpc::pb;
use crate::kinematics::gait::{BestMeanLast, RomSide, SessionFigures, SideFigures};
use crate::kinematics::heading::{HeadingState, JointHeading};
use crate::kinematics::{AngleKind, Joint};
use crate::session::{SessionRecord, SessionState};
use crate::sys::clock::rfc3339;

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
        status: pb::SessionStatus::from(s.status) as i32,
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
        undetermined_joints: s.state.heading.as_ref().map_or(0, |h| {
            h.iter()
                .filter(|j| j.state == HeadingState::Undetermined)
                .count() as u32
        }),
        exercise: s.state.exercise.map(|e| pb::Exercise::from(e) as i32),
        range_of_motion: match &s.state.figures {
            Some(SessionFigures::RangeOfMotion { kind, sides }) => {
                let side = |r: &Option<RomSide>| {
                    let r = r.as_ref()?;
                    let undetermined = s.state.heading.as_ref().is_some_and(|h| {
                        h[Joint::new(r.side, *kind).index()].state == HeadingState::Undetermined
                    });
                    Some(rom_side(r, undetermined))
                };
                Some(pb::RangeOfMotion {
                    joint: kind.name().to_owned(),
                    left: side(&sides[0]),
                    right: side(&sides[1]),
                })
            }
            _ => None,
        },
        exercise_mismatch: s.state.exercise_mismatch.clone(),
    }
}

fn rom_side(r: &RomSide, undetermined: bool) -> pb::RomSide {
    let bml = |b: Option<BestMeanLast>| {
        b.map(|b| pb::BestMeanLast {
            best: b.best,
            mean: b.mean,
            last: b.last,
        })
    };
    pb::RomSide {
        repetitions: r
            .repetitions
            .iter()
            .map(|x| pb::RomRepetition {
                peak_at_s: x.peak_at_s,
                peak_flexion: x.peak_flexion,
                extension: x.extension,
            })
            .collect(),
        peak_flexion: bml(r.peak()),
        extension: bml(r.extension()),
        undetermined,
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

/// Every joint's heading correction on the wire.
pub fn joint_headings(h: &[JointHeading; 6]) -> Vec<pb::JointHeading> {
    Joint::ALL
        .iter()
        .zip(h)
        .map(|(j, h)| pb::JointHeading {
            joint: j.name(),
            state: pb::HeadingState::from(h.state) as i32,
            rating: h.rating,
            offset_deg: h.offset_deg,
            reanchors: h.reanchors,
        })
        .collect()
}

/// A watcher's update on the wire.
pub fn watch_update(u: &crate::live::watch::Update) -> pb::WatchUpdate {
    pb::WatchUpdate {
        frames: u.frames.iter().map(super::stored_angle_frame).collect(),
        heading: u.heading.as_ref().map(joint_headings).unwrap_or_default(),
        frames_accepted: u.counts.accepted,
        frames_rejected: u.counts.rejected,
        frames_duplicate: u.counts.duplicate,
        frames_skipped: u.skipped,
        status: pb::SessionStatus::from(u.status) as i32,
        durable_seq: u.durable_seq,
    }
}

/// A relayed watcher's update, as this server's tap takes it: its frames
/// (without the shanks, which watchers are not sent), counts, headings
/// and how far the session is stored. An unknown heading state is `Err`
/// with its number.
pub fn relayed_update(u: &pb::WatchUpdate) -> Result<RelayedUpdate, i32> {
    let heading = match u.heading.as_slice() {
        [] => None,
        h if h.len() == 6 => {
            let mut out = [JointHeading::default(); 6];
            for (o, w) in out.iter_mut().zip(h) {
                *o = JointHeading {
                    state: super::heading_state(w.state)?,
                    rating: w.rating,
                    offset_deg: w.offset_deg,
                    reanchors: w.reanchors,
                };
            }
            Some(out)
        }
        h => return Err(h.len() as i32),
    };
    Ok(RelayedUpdate {
        frames: u.frames.iter().map(super::stored_from_wire).collect(),
        counts: crate::live::tap::Counts {
            accepted: u.frames_accepted,
            rejected: u.frames_rejected,
            duplicate: u.frames_duplicate,
        },
        heading,
        durable_seq: u.durable_seq,
    })
}

/// See [`relayed_update`].
#[derive(Clone, Debug)]
pub struct RelayedUpdate {
    pub frames: Vec<crate::storage::StoredFrame>,
    pub counts: crate::live::tap::Counts,
    pub heading: Option<[JointHeading; 6]>,
    pub durable_seq: u64,
}
