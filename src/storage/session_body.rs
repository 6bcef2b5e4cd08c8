//! A session's JSON body: its running state and figures. The JSON is the
//! storage layer's own format; the domain types carry no serde derives.

use crate::kinematics::gait::{
    Exercise, RomRepetition, RomSide, SessionFigures, SideEvents, SideFigures,
};
use crate::kinematics::heading::{HeadingState, JointHeading};
use crate::kinematics::stats::AngleStats;
use crate::kinematics::{JointKind, Side};
use crate::session::{FrameGate, SeqSet, SessionState};
use serde::{Deserialize, Serialize};

/// Per joint: count, min, max, sum (absent when the joint was never seen,
/// because the JSON has no infinities).
type JointParts = Option<(u64, [f64; 3], [f64; 3], [f64; 3])>;

#[derive(Serialize, Deserialize)]
pub(super) struct SessionBody {
    seen: Vec<(u64, u64)>,
    first_timestamp_us: Option<i64>,
    last_timestamp_us: Option<i64>,
    stats: Vec<JointParts>,
    #[serde(default)]
    figures: Option<FiguresBody>,
    /// Per joint: state, rating, offset (degrees), re-anchors.
    #[serde(default)]
    heading: Option<Vec<(String, f64, f64, u32)>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    exercise: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    exercise_mismatch: Option<String>,
}

/// A repetition: when its peak was, the peak, the extension after it.
type RepetitionBody = (f64, f64, f64);

#[derive(Serialize, Deserialize)]
struct SideBody {
    strides: usize,
    stride_time_mean_s: f64,
    stride_time_cv_pct: f64,
    /// Absent when no toe-off fell inside a stride.
    stance_fraction: Option<f64>,
    initial_contacts_s: Vec<f64>,
    toe_offs_s: Vec<f64>,
    mid_swings_s: Vec<f64>,
}

// One per stored session; the size difference costs nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
enum FiguresBody {
    Gait {
        cadence_steps_per_min: f64,
        left: SideBody,
        right: SideBody,
        rom_symmetry_pct: [[f64; 3]; 3],
    },
    Repetitions {
        joint: String,
        count: usize,
    },
    RangeOfMotion {
        /// `hip` or `knee`.
        joint: String,
        left: Option<Vec<RepetitionBody>>,
        right: Option<Vec<RepetitionBody>>,
    },
}

impl FiguresBody {
    fn new(f: &SessionFigures) -> FiguresBody {
        let side = |s: &SideFigures| SideBody {
            strides: s.strides,
            stride_time_mean_s: s.stride_time_mean_s,
            stride_time_cv_pct: s.stride_time_cv_pct,
            stance_fraction: s.stance_fraction,
            initial_contacts_s: s.events.initial_contacts.clone(),
            toe_offs_s: s.events.toe_offs.clone(),
            mid_swings_s: s.events.mid_swings.clone(),
        };
        match f {
            SessionFigures::Gait {
                cadence_steps_per_min,
                sides,
                rom_symmetry_pct,
            } => FiguresBody::Gait {
                cadence_steps_per_min: *cadence_steps_per_min,
                left: side(&sides[0]),
                right: side(&sides[1]),
                rom_symmetry_pct: *rom_symmetry_pct,
            },
            SessionFigures::Repetitions { joint, count } => FiguresBody::Repetitions {
                joint: joint.to_string(),
                count: *count,
            },
            SessionFigures::RangeOfMotion { kind, sides } => {
                let side = |s: &Option<RomSide>| {
                    s.as_ref().map(|s| {
                        s.repetitions
                            .iter()
                            .map(|r| (r.peak_at_s, r.peak_flexion, r.extension))
                            .collect()
                    })
                };
                FiguresBody::RangeOfMotion {
                    joint: kind.name().to_owned(),
                    left: side(&sides[0]),
                    right: side(&sides[1]),
                }
            }
        }
    }

    fn into_domain(self) -> Result<SessionFigures, String> {
        let side = |s: SideBody| SideFigures {
            strides: s.strides,
            stride_time_mean_s: s.stride_time_mean_s,
            stride_time_cv_pct: s.stride_time_cv_pct,
            stance_fraction: s.stance_fraction,
            events: SideEvents {
                initial_contacts: s.initial_contacts_s,
                toe_offs: s.toe_offs_s,
                mid_swings: s.mid_swings_s,
            },
        };
        Ok(match self {
            FiguresBody::Gait {
                cadence_steps_per_min,
                left,
                right,
                rom_symmetry_pct,
            } => SessionFigures::Gait {
                cadence_steps_per_min,
                sides: [side(left), side(right)],
                rom_symmetry_pct,
            },
            FiguresBody::Repetitions { joint, count } => SessionFigures::Repetitions {
                joint: joint.parse().map_err(|e| format!("{e}"))?,
                count,
            },
            FiguresBody::RangeOfMotion { joint, left, right } => {
                let kind = [JointKind::Hip, JointKind::Knee]
                    .into_iter()
                    .find(|k| k.name() == joint)
                    .ok_or_else(|| format!("range of motion of an unknown joint `{joint}`"))?;
                let side = |side: Side, reps: Option<Vec<RepetitionBody>>| {
                    reps.map(|r| RomSide {
                        side,
                        repetitions: r
                            .into_iter()
                            .map(|(peak_at_s, peak_flexion, extension)| RomRepetition {
                                peak_at_s,
                                peak_flexion,
                                extension,
                            })
                            .collect(),
                    })
                };
                SessionFigures::RangeOfMotion {
                    kind,
                    sides: [side(Side::Left, left), side(Side::Right, right)],
                }
            }
        })
    }
}

impl SessionBody {
    pub(super) fn new(s: &SessionState) -> SessionBody {
        SessionBody {
            seen: s.gate.seen().ranges(),
            first_timestamp_us: s.first_timestamp_us,
            last_timestamp_us: s.last_timestamp_us,
            stats: (0..6)
                .map(|j| {
                    let p = s.stats.joint_parts(j);
                    (p.0 > 0).then_some(p)
                })
                .collect(),
            figures: s.figures.as_ref().map(FiguresBody::new),
            exercise: s.exercise.map(|e| e.name().to_owned()),
            exercise_mismatch: s.exercise_mismatch.clone(),
            heading: s.heading.map(|h| {
                h.iter()
                    .map(|j| {
                        (
                            j.state.name().to_owned(),
                            j.rating,
                            j.offset_deg,
                            j.reanchors,
                        )
                    })
                    .collect()
            }),
        }
    }

    pub(super) fn into_state(
        self,
        accepted: u64,
        rejected: u64,
        duplicate: u64,
    ) -> Result<SessionState, String> {
        if self.stats.len() != 6 {
            return Err(format!(
                "{} joints of statistics, expected 6",
                self.stats.len()
            ));
        }
        let mut stats = AngleStats::default();
        for (j, p) in self.stats.into_iter().enumerate() {
            if let Some(p) = p {
                stats.set_joint_parts(j, p);
            }
        }
        Ok(SessionState {
            gate: FrameGate::resume(SeqSet::from_ranges(self.seen)),
            accepted,
            rejected,
            duplicate,
            first_timestamp_us: self.first_timestamp_us,
            last_timestamp_us: self.last_timestamp_us,
            stats,
            figures: self.figures.map(FiguresBody::into_domain).transpose()?,
            heading: match self.heading {
                None => None,
                Some(h) => Some(heading_from_body(&h)?),
            },
            exercise: self.exercise.map(|e| e.parse::<Exercise>()).transpose()?,
            exercise_mismatch: self.exercise_mismatch,
        })
    }
}

fn heading_from_body(h: &[(String, f64, f64, u32)]) -> Result<[JointHeading; 6], String> {
    if h.len() != 6 {
        return Err(format!("{} joints' headings, not 6", h.len()));
    }
    let mut out = [JointHeading::default(); 6];
    for (o, (state, rating, offset_deg, reanchors)) in out.iter_mut().zip(h) {
        *o = JointHeading {
            state: HeadingState::parse(state)
                .ok_or_else(|| format!("unknown heading state `{state}`"))?,
            rating: *rating,
            offset_deg: *offset_deg,
            reanchors: *reanchors,
        };
    }
    Ok(out)
}
