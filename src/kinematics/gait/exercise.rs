//! The exercise a session was started for, and the figures it is
//! summarised by. A session without one is summarised by what its movement
//! looks like; a session whose movement contradicts its exercise is
//! summarised as the exercise asks where it can be, and warned about.

use super::{RomSide, SessionFigures, analyze, range_of_motion, repetitions};
use crate::kinematics::{FrameAngles, JointKind, Quat};
use std::fmt;
use std::str::FromStr;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Exercise {
    Gait,
    SitToStand,
    StepUp,
    KneeFlexionRom,
    HipFlexionRom,
}

impl Exercise {
    pub const ALL: [Exercise; 5] = [
        Exercise::Gait,
        Exercise::SitToStand,
        Exercise::StepUp,
        Exercise::KneeFlexionRom,
        Exercise::HipFlexionRom,
    ];

    pub const fn name(self) -> &'static str {
        match self {
            Exercise::Gait => "gait",
            Exercise::SitToStand => "sit_to_stand",
            Exercise::StepUp => "step_up",
            Exercise::KneeFlexionRom => "knee_flexion_rom",
            Exercise::HipFlexionRom => "hip_flexion_rom",
        }
    }

    /// The joint a range-of-motion exercise is about.
    pub const fn rom_joint(self) -> Option<JointKind> {
        match self {
            Exercise::KneeFlexionRom => Some(JointKind::Knee),
            Exercise::HipFlexionRom => Some(JointKind::Hip),
            _ => None,
        }
    }
}

impl fmt::Display for Exercise {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Exercise {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Exercise::ALL
            .into_iter()
            .find(|e| e.name() == s || e.name().replace('_', "-") == s)
            .ok_or_else(|| {
                format!("unknown exercise `{s}` (gait, sit_to_stand, step_up, knee_flexion_rom, hip_flexion_rom)")
            })
    }
}

/// Range-of-motion repetitions come seconds apart; a side whose flexion
/// peaks more often than this (median) is walking: strides take 1–1.3 s.
const MIN_ROM_PERIOD_S: f64 = 1.8;

/// The median time between one side's successive peaks.
fn median_period_s(side: &RomSide) -> Option<f64> {
    let mut d: Vec<f64> = side
        .repetitions
        .windows(2)
        .map(|w| w[1].peak_at_s - w[0].peak_at_s)
        .collect();
    d.sort_by(f64::total_cmp);
    d.get(d.len() / 2).copied()
}

/// A session's figures, and why they are not what its exercise asked for.
#[derive(Clone, Debug, PartialEq)]
pub struct ExerciseFigures {
    pub figures: Option<SessionFigures>,
    /// Set when the movement contradicts the exercise.
    pub mismatch: Option<String>,
}

impl ExerciseFigures {
    /// The figures of a session of `exercise` (`None`: detect the movement).
    pub fn of(
        exercise: Option<Exercise>,
        times: &[f64],
        shanks: [&[Option<Quat>]; 2],
        angles: &[FrameAngles],
    ) -> ExerciseFigures {
        let detected = || SessionFigures::of(times, shanks, angles);
        let Some(exercise) = exercise else {
            return ExerciseFigures {
                figures: detected(),
                mismatch: None,
            };
        };
        let (figures, mismatch) = match (exercise, exercise.rom_joint()) {
            (_, Some(kind)) => {
                let name = kind.name();
                let sides = range_of_motion(times, angles, kind);
                let quickest = sides
                    .iter()
                    .flatten()
                    .filter_map(median_period_s)
                    .fold(f64::INFINITY, f64::min);
                if sides.iter().all(Option::is_none) {
                    let why = format!(
                        "no repetition of {name} flexion: the movement was not a {name} range-of-motion exercise"
                    );
                    (detected(), Some(why))
                } else if quickest < MIN_ROM_PERIOD_S {
                    let why = format!(
                        "{name} flexion peaks every {quickest:.1} s: the movement looks like walking, not a {name} range-of-motion exercise"
                    );
                    (detected(), Some(why))
                } else {
                    (Some(SessionFigures::RangeOfMotion { kind, sides }), None)
                }
            }
            // Walking looked for once; without it, what the detection
            // falls back to: the repetitions.
            (_, None) => {
                let reps = || {
                    repetitions(angles)
                        .map(|(joint, count)| SessionFigures::Repetitions { joint, count })
                };
                match (exercise, analyze(times, shanks, angles)) {
                    (Exercise::Gait, Some(g)) => (Some(SessionFigures::gait(&g)), None),
                    (Exercise::Gait, None) => (
                        reps(),
                        Some(
                            "fewer than two strides a side: the movement was not walking"
                                .to_owned(),
                        ),
                    ),
                    (_, Some(g)) => (
                        Some(SessionFigures::gait(&g)),
                        Some(format!("the movement looks like walking, not {exercise}")),
                    ),
                    (_, None) => (reps(), None),
                }
            }
        };
        ExerciseFigures { figures, mismatch }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_both_ways() {
        for e in Exercise::ALL {
            assert_eq!(e.name().parse::<Exercise>().unwrap(), e);
        }
        assert_eq!(
            "knee-flexion-rom".parse::<Exercise>().unwrap(),
            Exercise::KneeFlexionRom
        );
        assert!("squat".parse::<Exercise>().is_err());
    }
}
