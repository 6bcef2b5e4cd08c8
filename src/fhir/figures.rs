//! What a session measured, as figures: one per figure and side, each a
//! value with its unit, or the reason it has none. No FHIR here yet.

use crate::kinematics::gait::{BestMeanLast, RomSide, SessionFigures};
use crate::kinematics::heading::{HeadingState, JointHeading};
use crate::kinematics::stats::AngleStats;
use crate::kinematics::{AngleKind, Joint, JointKind, Side};

/// What the export is given of a session's results.
#[derive(Clone, Copy, Debug)]
pub struct Results<'a> {
    pub stats: &'a AngleStats,
    pub figures: Option<&'a SessionFigures>,
    /// Per joint, in `Joint::ALL` order: a walking calibration left its
    /// heading UNDETERMINED at the session's end.
    pub undetermined: [bool; 6],
    /// Why the figures are not what the session's exercise asked for.
    pub exercise_mismatch: Option<&'a str>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Unit {
    Degrees,
    PerMinute,
    Seconds,
    Percent,
}

/// Why a figure has no value: a FHIR `data-absent-reason` code and the
/// words a clinician reads.
#[derive(Clone, Debug, PartialEq)]
pub struct Absent {
    pub code: &'static str,
    pub text: String,
}

#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    Quantity(f64, Unit),
    Integer(i64),
    /// A curve in degrees: milliseconds between samples, and the samples
    /// separated by spaces (`E`: a sample without a value).
    Curve {
        period_ms: f64,
        data: String,
    },
    /// None of its own: its components carry the values.
    InComponents,
    Absent(Absent),
}

/// `exam` for joint angles, `activity` for the walk's timing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Category {
    Exam,
    Activity,
}

/// One figure of one side (or of both, `side: None`).
#[derive(Clone, Debug, PartialEq)]
pub struct Figure {
    /// gaitq's code, e.g. `knee-flexion-range`.
    pub code: String,
    pub side: Option<Side>,
    /// The joint the body site names; `None`: the side's lower limb.
    pub joint: Option<JointKind>,
    pub category: Category,
    pub value: Value,
    pub components: Vec<(String, Value)>,
    pub notes: Vec<String>,
}

pub(super) const UNDETERMINED: &str = "the walking calibration left this joint's heading UNDETERMINED: its angles are not to be trusted, so none is given";

/// Per joint (`Joint::ALL` order): whether a walking calibration's
/// heading correction left it UNDETERMINED.
pub fn undetermined(heading: Option<&[JointHeading; 6]>) -> [bool; 6] {
    heading.map_or([false; 6], |h| {
        h.map(|j| j.state == HeadingState::Undetermined)
    })
}

/// A joint kind's angle names as codes: `flexion`, `internal-rotation`, …
pub(super) fn angle_code(kind: JointKind, angle: AngleKind) -> String {
    kind.angle_names()[angle.index()].replace('_', "-")
}

fn absent(code: &'static str, text: impl Into<String>) -> Value {
    Value::Absent(Absent {
        code,
        text: text.into(),
    })
}

fn figure(code: String, joint: Joint, value: Value) -> Figure {
    Figure {
        code,
        side: Some(joint.side),
        joint: Some(joint.kind),
        category: Category::Exam,
        value,
        components: Vec::new(),
        notes: Vec::new(),
    }
}

/// Every figure the results hold, in a fixed order.
pub fn figures(r: &Results) -> Vec<Figure> {
    let mut out = Vec::new();
    for joint in Joint::ALL {
        let kind = joint.kind;
        for angle in AngleKind::ALL {
            let summary = r.stats.get(joint.index(), angle.index());
            let value = |v: fn(&crate::kinematics::stats::AngleSummary) -> f64| {
                if r.undetermined[joint.index()] {
                    absent("unknown", UNDETERMINED)
                } else {
                    summary.map_or_else(
                        || {
                            absent(
                                "not-performed",
                                "the joint's sensors gave no angle in this session",
                            )
                        },
                        |s| Value::Quantity(v(&s), Unit::Degrees),
                    )
                }
            };
            let name = angle_code(kind, angle);
            out.push(figure(
                format!("{}-{name}-range", kind.name()),
                joint,
                value(|s| s.range()),
            ));
            if angle == AngleKind::Flexion {
                out.push(figure(
                    format!("{}-{name}-peak", kind.name()),
                    joint,
                    value(|s| s.max),
                ));
            }
        }
    }
    let mut session = match r.figures {
        Some(SessionFigures::Gait {
            cadence_steps_per_min,
            sides,
            rom_symmetry_pct,
        }) => gait(r, *cadence_steps_per_min, sides, rom_symmetry_pct),
        Some(SessionFigures::Repetitions { joint, count }) => {
            let value = if r.undetermined[joint.index()] {
                absent("unknown", UNDETERMINED)
            } else {
                Value::Integer(*count as i64)
            };
            vec![figure("repetitions".into(), *joint, value)]
        }
        Some(SessionFigures::RangeOfMotion { kind, sides }) => sides
            .iter()
            .zip([Side::Left, Side::Right])
            .flat_map(|(s, side)| range_of_motion(r, Joint::new(side, *kind), s.as_ref()))
            .collect(),
        None => Vec::new(),
    };
    if let Some(m) = r.exercise_mismatch {
        for f in &mut session {
            f.notes
                .push(format!("not the exercise the session was started for: {m}"));
        }
    }
    out.extend(session);
    out
}

fn gait(
    r: &Results,
    cadence: f64,
    sides: &[crate::kinematics::gait::SideFigures; 2],
    symmetry: &[[f64; 3]; 3],
) -> Vec<Figure> {
    let timing = |code: &str, side: Option<Side>, value: Value| Figure {
        code: code.into(),
        side,
        joint: None,
        category: Category::Activity,
        value,
        components: Vec::new(),
        notes: Vec::new(),
    };
    let mut out = vec![timing(
        "cadence",
        None,
        Value::Quantity(cadence, Unit::PerMinute),
    )];
    for (s, side) in sides.iter().zip([Side::Left, Side::Right]) {
        let side = Some(side);
        out.push(timing(
            "stride-count",
            side,
            Value::Integer(s.strides as i64),
        ));
        out.push(timing(
            "stride-time",
            side,
            Value::Quantity(s.stride_time_mean_s, Unit::Seconds),
        ));
        out.push(timing(
            "stride-time-cv",
            side,
            Value::Quantity(s.stride_time_cv_pct, Unit::Percent),
        ));
        out.push(timing(
            "stance-fraction",
            side,
            s.stance_fraction.map_or_else(
                || absent("unknown", "no stride had a toe-off inside it"),
                |f| Value::Quantity(100.0 * f, Unit::Percent),
            ),
        ));
    }
    for (j, kind) in [JointKind::Hip, JointKind::Knee, JointKind::Ankle]
        .into_iter()
        .enumerate()
    {
        let undetermined = [Side::Left, Side::Right]
            .iter()
            .any(|&s| r.undetermined[Joint::new(s, kind).index()]);
        for angle in AngleKind::ALL {
            let value = if undetermined {
                absent("unknown", UNDETERMINED)
            } else {
                Value::Quantity(symmetry[j][angle.index()], Unit::Percent)
            };
            out.push(Figure {
                code: format!("{}-{}-range-symmetry", kind.name(), angle_code(kind, angle)),
                side: None,
                joint: Some(kind),
                category: Category::Activity,
                value,
                components: Vec::new(),
                notes: Vec::new(),
            });
        }
    }
    out
}

/// A side of a range-of-motion exercise: the highest peak of flexion,
/// and the best extension (degrees past the calibrated neutral: a knee
/// 5° short of straight is −5, the goniometric convention), each with
/// the mean and the last repetition as components.
fn range_of_motion(r: &Results, joint: Joint, side: Option<&RomSide>) -> [Figure; 2] {
    let kind = joint.kind.name();
    let (flexion, extension) = (
        format!("{kind}-flexion-rom"),
        format!("{kind}-extension-rom"),
    );
    let with = |code: String, value: Value, parts: Option<(BestMeanLast, usize)>, note: &str| {
        let mut f = figure(code, joint, value);
        if let Some((b, n)) = parts {
            f.components = vec![
                ("rom-mean".into(), Value::Quantity(b.mean, Unit::Degrees)),
                ("rom-last".into(), Value::Quantity(b.last, Unit::Degrees)),
                ("rom-repetitions".into(), Value::Integer(n as i64)),
            ];
        }
        if !note.is_empty() {
            f.notes.push(note.into());
        }
        f
    };
    let none = |text: &str| {
        [
            with(flexion.clone(), absent("unknown", text), None, ""),
            with(extension.clone(), absent("unknown", text), None, ""),
        ]
    };
    if r.undetermined[joint.index()] {
        return none(UNDETERMINED);
    }
    let Some(s) = side else {
        return none("this side's flexion did not move: no repetition");
    };
    let (Some(peak), Some(ext)) = (s.peak(), s.extension()) else {
        return none("no repetition");
    };
    let n = s.repetitions.len();
    // Extension past neutral is the flexion left, negated: the best is the
    // least flexion.
    let past_neutral = BestMeanLast {
        best: -ext.best,
        mean: -ext.mean,
        last: -ext.last,
    };
    [
        with(
            flexion,
            Value::Quantity(peak.best, Unit::Degrees),
            Some((peak, n)),
            "the highest peak of flexion over the exercise's repetitions",
        ),
        with(
            extension,
            Value::Quantity(past_neutral.best, Unit::Degrees),
            Some((past_neutral, n)),
            "degrees of extension past the calibrated neutral, the best over the repetitions: negative when the joint stops short of it (-5: 5 degrees short)",
        ),
    ]
}
