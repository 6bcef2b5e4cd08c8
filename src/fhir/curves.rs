//! The angle curves of `--curves`, as sampled data: each joint's three
//! angles on a uniform grid at the stream's own rate, to 0.01°. A session
//! whose curves would not fit the export's budget is cut to its gait
//! cycles' mean curves (or, not walking, to every k-th sample), and says
//! so.

use super::figures::{Absent, Category, Figure, UNDETERMINED, Value, angle_code};
use crate::kinematics::gait::{SessionFigures, from_events};
use crate::kinematics::{AngleKind, Joint, JointKind};
use crate::model::AngleSeries;

/// Bytes the curves of one export may take: the answer (its other
/// resources included) stays under 4 MB, the gRPC message limit.
pub const BUDGET_BYTES: usize = 3_500_000;

/// One joint's curves: per angle the data (`None`: not to be given).
#[derive(Clone, Debug, PartialEq)]
pub struct JointCurves {
    pub joint: Joint,
    /// Milliseconds between samples.
    pub period_ms: f64,
    pub data: [Option<String>; 3],
    pub notes: Vec<String>,
}

impl JointCurves {
    /// As a figure: an Observation of the joint and side whose components
    /// are its angles' curves (or why there is none).
    pub fn figure(&self) -> Figure {
        let kind = self.joint.kind;
        Figure {
            code: format!("{}-angle-curves", kind.name()),
            side: Some(self.joint.side),
            joint: Some(kind),
            category: Category::Exam,
            value: Value::InComponents,
            components: AngleKind::ALL
                .iter()
                .zip(&self.data)
                .map(|(a, data)| {
                    let value = match data {
                        Some(d) => Value::Curve {
                            period_ms: self.period_ms,
                            data: d.clone(),
                        },
                        None => Value::Absent(Absent {
                            code: "unknown",
                            text: UNDETERMINED.into(),
                        }),
                    };
                    (
                        format!("{}-{}-curve", kind.name(), angle_code(kind, *a)),
                        value,
                    )
                })
                .collect(),
            notes: self.notes.clone(),
        }
    }
}

/// The curves of every joint that has angles; `undetermined` joints
/// carry no data, only the reason.
pub fn curves(
    angles: &AngleSeries,
    figures: Option<&SessionFigures>,
    undetermined: [bool; 6],
    budget: usize,
) -> Vec<JointCurves> {
    let Some(period) = median_step(&angles.times) else {
        return Vec::new();
    };
    let n = ((angles.times[angles.len() - 1] - angles.times[0]) / period).round() as usize + 1;
    let given = Joint::ALL
        .iter()
        .filter(|j| !undetermined[j.index()] && angles.frames.iter().any(|f| f.get(**j).is_some()))
        .count();
    // "-123.45 " is the widest value: at most 8 bytes.
    let whole = n * given * 3 * 8 <= budget;
    let cycles = match figures {
        Some(SessionFigures::Gait { sides, .. }) if !whole => from_events(
            &angles.times,
            &angles.frames,
            sides[0].events.clone(),
            sides[1].events.clone(),
        ),
        _ => None,
    };
    let step = if whole || cycles.is_some() {
        1
    } else {
        (n * given * 3 * 8).div_ceil(budget)
    };
    let mut out = Vec::new();
    for joint in Joint::ALL {
        if !angles.frames.iter().any(|f| f.get(joint).is_some()) {
            continue;
        }
        if undetermined[joint.index()] {
            out.push(JointCurves {
                joint,
                period_ms: 1000.0 * period,
                data: [None, None, None],
                notes: vec![UNDETERMINED.into()],
            });
            continue;
        }
        out.push(match &cycles {
            Some(g) => {
                let side = if joint.side == crate::kinematics::Side::Left {
                    &g.left
                } else {
                    &g.right
                };
                let jk = [JointKind::Hip, JointKind::Knee, JointKind::Ankle]
                    .iter()
                    .position(|&k| k == joint.kind)
                    .unwrap_or(0);
                JointCurves {
                    joint,
                    period_ms: 1000.0 * side.stride_time_mean_s / 100.0,
                    data: AngleKind::ALL
                        .map(|a| Some(format_values(side.cycle_mean[jk][a.index()].map(Some)))),
                    notes: vec![format!(
                        "the session's {} frames are more than the export carries: these are the mean curves of the side's {} gait cycles, 101 samples from initial contact (0 %) to the next (100 %); the period is 1 % of the mean stride",
                        angles.len(),
                        side.strides
                    )],
                }
            }
            None => JointCurves {
                joint,
                period_ms: 1000.0 * period * step as f64,
                data: AngleKind::ALL.map(|a| {
                    Some(format_values(
                        resample(angles, joint, a, period, n).step_by(step),
                    ))
                }),
                notes: if step > 1 {
                    vec![format!(
                        "the session's {} frames are more than the export carries: one sample in {step} is given",
                        angles.len()
                    )]
                } else {
                    Vec::new()
                },
            },
        });
    }
    out
}

/// The median time between frames, seconds; `None` for fewer than two
/// frames or times that do not increase.
fn median_step(times: &[f64]) -> Option<f64> {
    let mut d: Vec<f64> = times.windows(2).map(|w| w[1] - w[0]).collect();
    if d.is_empty() || d.iter().any(|x| x.is_nan() || *x <= 0.0) {
        return None;
    }
    d.sort_by(f64::total_cmp);
    Some(d[d.len() / 2])
}

/// One angle on the grid `t0 + i·period`: interpolated between the frames
/// around each point, `None` where the joint is missing on either side or
/// the frames around it are more than 1.5 periods apart (a gap).
fn resample(
    angles: &AngleSeries,
    joint: Joint,
    angle: AngleKind,
    period: f64,
    n: usize,
) -> impl Iterator<Item = Option<f64>> + '_ {
    let t = &angles.times;
    let value = move |i: usize| angles.frames[i].get(joint).map(|a| a[angle.index()]);
    let mut k = 0;
    (0..n).map(move |i| {
        let at = t[0] + i as f64 * period;
        while k + 1 < t.len() && t[k + 1] <= at {
            k += 1;
        }
        if (t[k] - at).abs() < 1e-9 * period.max(1.0) || k + 1 == t.len() {
            return if (t[k] - at).abs() <= 0.5 * period {
                value(k)
            } else {
                None
            };
        }
        if t[k + 1] - t[k] > 1.5 * period {
            return None;
        }
        let (a, b) = (value(k)?, value(k + 1)?);
        let w = (at - t[k]) / (t[k + 1] - t[k]);
        Some(a + w * (b - a))
    })
}

/// SampledData's `data`: decimals to 0.01 separated by single spaces,
/// `E` for a sample without a value.
fn format_values(values: impl IntoIterator<Item = Option<f64>>) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    for v in values {
        if !s.is_empty() {
            s.push(' ');
        }
        match v {
            // -0.00 is not a FHIR decimal's spelling problem, but it reads
            // oddly; 0.00 is the same value.
            Some(x) if x.abs() < 0.005 => s.push_str("0.00"),
            Some(x) => {
                let _ = write!(s, "{x:.2}");
            }
            None => s.push('E'),
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::FrameAngles;

    fn series(n: usize, rate: f64, gap: Option<std::ops::Range<usize>>) -> AngleSeries {
        let mut times = Vec::new();
        let mut frames = Vec::new();
        for i in 0..n {
            if gap.as_ref().is_some_and(|g| g.contains(&i)) {
                continue;
            }
            let t = i as f64 / rate;
            times.push(t);
            let mut f = FrameAngles::default();
            f.joints[Joint::ALL[2].index()] = Some([10.0 * t, -1.0, 0.0]);
            frames.push(f);
        }
        AngleSeries { times, frames }
    }

    #[test]
    fn a_short_session_is_given_whole_and_a_gap_as_e() {
        let c = curves(
            &series(121, 60.0, Some(30..33)),
            None,
            [false; 6],
            BUDGET_BYTES,
        );
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].joint, Joint::ALL[2]);
        assert!((c[0].period_ms - 1000.0 / 60.0).abs() < 1e-9);
        let flexion: Vec<&str> = c[0].data[0].as_ref().unwrap().split(' ').collect();
        assert_eq!(flexion.len(), 121);
        // 10°/s at 60 Hz: frame 6 is at 0.1 s, 1.00°.
        assert_eq!(flexion[6], "1.00");
        assert_eq!(flexion[29], format!("{:.2}", 10.0 * 29.0 / 60.0));
        assert_eq!(&flexion[30..33], ["E", "E", "E"]);
        assert_eq!(flexion[120], "20.00");
        assert!(c[0].data[1].as_ref().unwrap().starts_with("-1.00 -1.00"));
        assert!(c[0].notes.is_empty());
    }

    #[test]
    fn a_long_session_that_is_not_walking_is_thinned_and_says_so() {
        let s = series(6000, 100.0, None);
        let c = curves(&s, None, [false; 6], 60_000);
        // 6000 samples × 3 angles × 8 bytes against 60 kB: every 3rd.
        let flexion: Vec<&str> = c[0].data[0].as_ref().unwrap().split(' ').collect();
        assert_eq!(flexion.len(), 2000);
        assert!((c[0].period_ms - 30.0).abs() < 1e-9);
        assert!(
            c[0].notes[0].contains("one sample in 3"),
            "{:?}",
            c[0].notes
        );
        let bytes: usize = c[0].data.iter().flatten().map(String::len).sum();
        assert!(bytes <= 60_000, "{bytes}");
    }

    #[test]
    fn an_undetermined_joint_has_no_curve() {
        let mut undetermined = [false; 6];
        undetermined[Joint::ALL[2].index()] = true;
        let c = curves(&series(100, 60.0, None), None, undetermined, BUDGET_BYTES);
        assert_eq!(c[0].data, [None, None, None]);
        assert!(c[0].notes[0].contains("UNDETERMINED"));
    }
}
