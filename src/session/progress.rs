//! A patient's progress over their sessions: each session's figures as a
//! row, each figure's trend over the weeks, and adherence (the calendar
//! days with a counted session in each 30-day period). Pure: the records
//! come from the store, the days from an IANA time zone.

use super::{SessionRecord, SessionStatus};
use crate::kinematics::gait::SessionFigures;
use crate::kinematics::heading::HeadingState;
use crate::kinematics::{AngleKind, Joint};
use jiff::Timestamp;
use jiff::civil::Date;
use jiff::tz::TimeZone;

/// An interrupted session counts for adherence with at least this much
/// of accepted frames.
pub const COUNTED_INTERRUPTED_S: f64 = 60.0;

/// Adherence is counted in periods of this many days from the range's
/// start (remote therapeutic monitoring bills 16 days with data in 30).
pub const PERIOD_DAYS: i32 = 30;

const WEEK_US: f64 = 7.0 * 86_400e6;

/// Whether a session counts for adherence and trends: completed, or
/// interrupted after at least a minute of accepted frames.
pub fn counted(s: &SessionRecord) -> bool {
    match s.status {
        SessionStatus::Completed => true,
        SessionStatus::Interrupted => s.state.duration_s() >= COUNTED_INTERRUPTED_S,
        SessionStatus::Open => false,
    }
}

/// Whether a walking calibration left `joint`'s heading UNDETERMINED at
/// the session's end: its angles are not to be trusted.
pub fn undetermined(s: &SessionRecord, joint: Joint) -> bool {
    s.state
        .heading
        .as_ref()
        .is_some_and(|h| h[joint.index()].state == HeadingState::Undetermined)
}

/// A session's figures, by name (`left_knee.flexion_range_of_motion`,
/// `range_of_motion.right.peak_flexion`, `cadence_steps_per_min`, …),
/// each only where the session has it and can trust it: an
/// [`undetermined`] joint's figures are left out (and so out of the
/// trends), not averaged in.
pub fn figures(s: &SessionRecord) -> Vec<(String, f64)> {
    let mut out = Vec::new();
    for j in Joint::ALL.into_iter().filter(|&j| !undetermined(s, j)) {
        if let Some(a) = s.state.stats.get(j.index(), AngleKind::Flexion.index()) {
            out.push((
                format!("{}.flexion_range_of_motion", j.name()),
                a.max - a.min,
            ));
            out.push((format!("{}.peak_flexion", j.name()), a.max));
        }
    }
    match &s.state.figures {
        Some(SessionFigures::Gait {
            cadence_steps_per_min,
            sides,
            ..
        }) => {
            out.push(("cadence_steps_per_min".into(), *cadence_steps_per_min));
            let n: usize = sides.iter().map(|s| s.strides).sum();
            if n > 0 {
                let total: f64 = sides
                    .iter()
                    .map(|s| s.stride_time_mean_s * s.strides as f64)
                    .sum();
                out.push(("stride_time_s".into(), total / n as f64));
            }
        }
        Some(SessionFigures::Repetitions { count, .. }) => {
            out.push(("repetitions".into(), *count as f64));
        }
        Some(SessionFigures::RangeOfMotion { kind, sides }) => {
            let mut count = 0;
            for side in sides.iter().flatten() {
                if undetermined(s, Joint::new(side.side, *kind)) {
                    continue;
                }
                let name = if side.side == crate::kinematics::Side::Left {
                    "left"
                } else {
                    "right"
                };
                count += side.repetitions.len();
                if let (Some(p), Some(e)) = (side.peak(), side.extension()) {
                    out.push((format!("range_of_motion.{name}.peak_flexion"), p.best));
                    out.push((format!("range_of_motion.{name}.extension"), e.best));
                }
            }
            out.push(("repetitions".into(), count as f64));
        }
        None => {}
    }
    out
}

/// How many joints a walking calibration left UNDETERMINED at the end.
pub fn undetermined_joints(s: &SessionRecord) -> u32 {
    s.state.heading.as_ref().map_or(0, |h| {
        h.iter()
            .filter(|j| j.state == HeadingState::Undetermined)
            .count() as u32
    })
}

/// One figure over the counted sessions.
#[derive(Clone, Debug, PartialEq)]
pub struct Trend {
    /// The sessions it is over: their exercise, or without one the
    /// movement detected ([`kind`]).
    pub kind: String,
    pub figure: String,
    pub sessions: usize,
    /// The least-squares slope against the sessions' start, per week;
    /// `None` with fewer than two sessions at different times.
    pub slope_per_week: Option<f64>,
    /// The first and the last session's value.
    pub first: f64,
    pub last: f64,
}

/// What a session is, for its trends: its exercise (`knee_flexion_rom`,
/// …), or without one the movement its figures show (`gait`,
/// `repetitions`, `range_of_motion`, or empty). A knee's peak on a walk and
/// in a range-of-motion exercise are different figures.
pub fn kind(s: &SessionRecord) -> String {
    match (s.state.exercise, &s.state.figures) {
        (Some(e), _) => e.name(),
        (None, Some(SessionFigures::Gait { .. })) => "gait",
        (None, Some(SessionFigures::Repetitions { .. })) => "repetitions",
        (None, Some(SessionFigures::RangeOfMotion { .. })) => "range_of_motion",
        (None, None) => "",
    }
    .to_owned()
}

/// Each figure's trend over `sessions` (counted ones only) of one kind,
/// by kind and figure name.
pub fn trends(sessions: &[SessionRecord]) -> Vec<Trend> {
    type Key = (String, String);
    let mut by_figure: std::collections::BTreeMap<Key, Vec<(f64, f64)>> = Default::default();
    let mut ordered: Vec<&SessionRecord> = sessions.iter().filter(|s| counted(s)).collect();
    ordered.sort_by_key(|s| (s.started_at_us, s.session_id.clone()));
    for s in ordered {
        let k = kind(s);
        for (name, v) in figures(s) {
            by_figure
                .entry((k.clone(), name))
                .or_default()
                .push((s.started_at_us as f64 / WEEK_US, v));
        }
    }
    by_figure
        .into_iter()
        .filter_map(|((kind, figure), points)| {
            let (first, last) = (points.first()?.1, points.last()?.1);
            Some(Trend {
                kind,
                figure,
                sessions: points.len(),
                slope_per_week: slope(&points),
                first,
                last,
            })
        })
        .collect()
}

/// The least-squares slope of `(x, y)`; `None` when the x do not vary.
fn slope(points: &[(f64, f64)]) -> Option<f64> {
    let n = points.len() as f64;
    let mx = points.iter().map(|p| p.0).sum::<f64>() / n;
    let my = points.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = points.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = points.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    (sxx > 1e-18).then(|| sxy / sxx)
}

/// One 30-day period of adherence.
#[derive(Clone, Debug, PartialEq)]
pub struct Period {
    pub start: Date,
    /// Its last day (the range's last day for a period the range cuts).
    pub end: Date,
    /// Its days in the range: 30 but for the last.
    pub days: i32,
    pub days_with_session: usize,
    pub meets_threshold: bool,
}

/// The calendar day of `us` in `tz`.
pub fn day_of(us: i64, tz: &TimeZone) -> Date {
    Timestamp::from_microsecond(us)
        .unwrap_or(Timestamp::UNIX_EPOCH)
        .to_zoned(tz.clone())
        .date()
}

/// Adherence from `first` to `last` (days, both in): the days with a
/// counted session among `sessions`, per period of [`PERIOD_DAYS`].
pub fn adherence(
    sessions: &[SessionRecord],
    tz: &TimeZone,
    first: Date,
    last: Date,
    threshold: usize,
) -> Vec<Period> {
    let mut days: Vec<Date> = sessions
        .iter()
        .filter(|s| counted(s))
        .map(|s| day_of(s.started_at_us, tz))
        .filter(|d| (first..=last).contains(d))
        .collect();
    days.sort();
    days.dedup();
    let mut out = Vec::new();
    let mut start = first;
    while start <= last {
        let full_end = start
            .checked_add(jiff::Span::new().days(PERIOD_DAYS - 1))
            .unwrap_or(Date::MAX);
        let end = full_end.min(last);
        let n = days.iter().filter(|d| (start..=end).contains(d)).count();
        let length = (end - start).get_days() + 1;
        out.push(Period {
            start,
            end,
            days: length,
            days_with_session: n,
            meets_threshold: n >= threshold,
        });
        match full_end.tomorrow() {
            Ok(next) => start = next,
            Err(_) => break,
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::session::SessionState;

    fn session(
        id: &str,
        started_at_us: i64,
        status: SessionStatus,
        length_s: f64,
    ) -> SessionRecord {
        SessionRecord {
            session_id: id.into(),
            patient_id: "p".into(),
            calibration_id: "c".into(),
            label: String::new(),
            status,
            started_at_us,
            ended_at_us: Some(started_at_us),
            lease_expires_us: 0,
            frames_expired_at_us: None,
            state: SessionState {
                first_timestamp_us: Some(0),
                last_timestamp_us: Some((length_s * 1e6) as i64),
                ..SessionState::default()
            },
        }
    }

    /// Unix microseconds of a UTC date and time.
    fn at(date: &str, hh_mm: &str) -> i64 {
        let t: Timestamp = format!("{date}T{hh_mm}:00Z").parse().unwrap();
        t.as_microsecond()
    }

    #[test]
    fn days_are_counted_in_the_patients_time_zone() {
        let s = [
            session(
                "a",
                at("2026-03-01", "00:30"),
                SessionStatus::Completed,
                300.0,
            ),
            session(
                "b",
                at("2026-03-01", "23:30"),
                SessionStatus::Completed,
                300.0,
            ),
            // Too short an interruption, and a session still open: not counted.
            session(
                "c",
                at("2026-03-05", "12:00"),
                SessionStatus::Interrupted,
                59.0,
            ),
            session("d", at("2026-03-06", "12:00"), SessionStatus::Open, 600.0),
            session(
                "e",
                at("2026-03-07", "12:00"),
                SessionStatus::Interrupted,
                61.0,
            ),
        ];
        let utc = TimeZone::UTC;
        let first: Date = "2026-03-01".parse().unwrap();
        let last: Date = "2026-04-14".parse().unwrap();
        let p = adherence(&s, &utc, first, last, 2);
        assert_eq!(p.len(), 2);
        assert_eq!((p[0].days, p[0].days_with_session), (30, 2));
        assert_eq!(p[0].end, "2026-03-30".parse::<Date>().unwrap());
        assert!(p[0].meets_threshold);
        assert_eq!((p[1].days, p[1].days_with_session), (15, 0));
        // New York is five hours behind: the first session falls on
        // 28 February (outside the range), the second on 1 March.
        let ny = jiff::tz::db().get("America/New_York").unwrap();
        let p = adherence(&s, &ny, first, last, 2);
        assert_eq!(p[0].days_with_session, 2, "1 March and 7 March");
        // Tokyo is nine hours ahead: 1 and 2 March, and 7 March.
        let tokyo = jiff::tz::db().get("Asia/Tokyo").unwrap();
        assert_eq!(
            adherence(&s, &tokyo, first, last, 2)[0].days_with_session,
            3
        );
    }

    /// A knee whose heading a walking calibration left undetermined has
    /// no figures for the trends; the other joints keep theirs.
    #[test]
    fn an_undetermined_joint_is_left_out_of_the_figures() {
        use crate::kinematics::heading::JointHeading;
        let mut s = session("u", 0, SessionStatus::Completed, 300.0);
        for j in Joint::ALL {
            // Two frames: flexion 10° and 30°.
            let parts = (2, [10.0, 0.0, 0.0], [30.0, 0.0, 0.0], [40.0, 0.0, 0.0]);
            s.state.stats.set_joint_parts(j.index(), parts);
        }
        let mut heading = [JointHeading::default(); 6];
        heading[3].state = HeadingState::Undetermined;
        s.state.heading = Some(heading);
        let names: Vec<String> = figures(&s).into_iter().map(|(n, _)| n).collect();
        assert!(
            names.contains(&"left_knee.peak_flexion".to_owned()),
            "{names:?}"
        );
        assert!(
            !names.iter().any(|n| n.starts_with("right_knee")),
            "{names:?}"
        );
        assert_eq!(undetermined_joints(&s), 1);
    }

    #[test]
    fn a_slope_per_week_from_sessions_over_weeks() {
        let week = WEEK_US as i64;
        let mut s: Vec<SessionRecord> = (0..6)
            .map(|i| session(&format!("s{i}"), i * week, SessionStatus::Completed, 300.0))
            .collect();
        for (i, r) in s.iter_mut().enumerate() {
            r.state.figures = Some(SessionFigures::Repetitions {
                joint: Joint::ALL[3],
                count: 10 + 2 * i,
            });
        }
        // A session of another kind (a walk) is a trend of its own.
        let mut walk = session("w", 2 * week, SessionStatus::Completed, 300.0);
        walk.state.exercise = Some(crate::kinematics::gait::Exercise::Gait);
        walk.state.figures = Some(SessionFigures::Repetitions {
            joint: Joint::ALL[3],
            count: 99,
        });
        s.push(walk);
        let t = trends(&s);
        let reps = t
            .iter()
            .find(|t| t.figure == "repetitions" && t.kind == "repetitions")
            .unwrap();
        assert_eq!((reps.sessions, reps.first, reps.last), (6, 10.0, 20.0));
        assert!((reps.slope_per_week.unwrap() - 2.0).abs() < 1e-9);
        let walks: Vec<&Trend> = t.iter().filter(|t| t.kind == "gait").collect();
        assert_eq!(
            (walks.len(), walks[0].sessions, walks[0].slope_per_week),
            (1, 1, None)
        );
        assert_eq!(slope(&[(1.0, 3.0), (1.0, 5.0)]), None);
    }
}
