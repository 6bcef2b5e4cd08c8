//! A patient's progress on the wire: rows, trends and adherence periods.

use crate::grpc::pb;
use crate::kinematics::gait::SessionFigures;
use crate::kinematics::{AngleKind, Joint};
use crate::session::SessionRecord;
use crate::session::progress::{self, Period, Trend, day_of};
use crate::storage::CalibrationQuality;
use crate::sys::clock::rfc3339;
use jiff::tz::TimeZone;

pub fn progress_row(s: &SessionRecord, q: &CalibrationQuality, tz: &TimeZone) -> pb::ProgressRow {
    let figures = progress::figures(s);
    let figure = |name: &str| figures.iter().find(|(n, _)| n == name).map(|(_, v)| *v);
    let rom = |i: usize| {
        let Some(SessionFigures::RangeOfMotion { kind, sides }) = &s.state.figures else {
            return None;
        };
        let side = sides[i].as_ref()?;
        Some(pb::RomBest {
            peak_flexion: side.peak()?.best,
            extension: side.extension()?.best,
            undetermined: progress::undetermined(s, Joint::new(side.side, *kind)),
        })
    };
    pb::ProgressRow {
        session_id: s.session_id.clone(),
        started_at: rfc3339(s.started_at_us),
        day: day_of(s.started_at_us, tz).to_string(),
        duration_s: s.state.duration_s(),
        exercise: s.state.exercise.map(|e| pb::Exercise::from(e) as i32),
        movement: match &s.state.figures {
            Some(SessionFigures::Gait { .. }) => "gait",
            Some(SessionFigures::Repetitions { .. }) => "repetitions",
            Some(SessionFigures::RangeOfMotion { .. }) => "range_of_motion",
            None => "",
        }
        .to_owned(),
        status: pb::SessionStatus::from(s.status) as i32,
        counted: progress::counted(s),
        joints: Joint::ALL
            .into_iter()
            .filter_map(|j| {
                let a = s.state.stats.get(j.index(), AngleKind::Flexion.index())?;
                Some(pb::JointProgress {
                    joint: j.name(),
                    flexion_range_of_motion: a.max - a.min,
                    peak_flexion: a.max,
                    undetermined: progress::undetermined(s, j),
                })
            })
            .collect(),
        range_of_motion_left: rom(0),
        range_of_motion_right: rom(1),
        cadence_steps_per_min: figure("cadence_steps_per_min"),
        stride_time_s: figure("stride_time_s"),
        repetitions: figure("repetitions").map(|v| v as u32),
        calibration_method: pb::CalibrationMethod::from(q.method) as i32,
        calibration_worst_stillness_deg: q.worst_stillness_deg,
        calibration_worst_jitter_deg: q.worst_jitter_deg,
        undetermined_joints: progress::undetermined_joints(s),
        exercise_mismatch: s.state.exercise_mismatch.clone(),
    }
}

pub fn figure_trend(t: &Trend) -> pb::FigureTrend {
    pb::FigureTrend {
        kind: t.kind.clone(),
        figure: t.figure.clone(),
        sessions: t.sessions as u32,
        slope_per_week: t.slope_per_week,
        first: t.first,
        last: t.last,
    }
}

pub fn adherence_period(p: &Period) -> pb::AdherencePeriod {
    pb::AdherencePeriod {
        first_day: p.start.to_string(),
        last_day: p.end.to_string(),
        days: p.days as u32,
        days_with_session: p.days_with_session as u32,
        meets_threshold: p.meets_threshold,
    }
}
