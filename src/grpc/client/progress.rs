//! A patient's progress (`GetPatientProgress`), every page of it, as the
//! client's own types.

use super::{Credentials, ReplayError, connect, status_name};
use crate::grpc::pb;

/// What to ask for: see `GetPatientProgressRequest`.
#[derive(Clone, Debug, Default)]
pub struct ProgressQuery {
    pub patient_id: String,
    pub since: Option<String>,
    pub until: Option<String>,
    pub time_zone: Option<String>,
    pub adherence_threshold_days: Option<u32>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct ProgressReport {
    pub since: String,
    pub until: String,
    pub time_zone: String,
    pub sessions: u32,
    pub counted_sessions: u32,
    pub rows: Vec<ProgressRowInfo>,
    pub trends: Vec<TrendInfo>,
    pub adherence: Vec<PeriodInfo>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct ProgressRowInfo {
    pub session_id: String,
    pub started_at: String,
    pub day: String,
    pub duration_s: f64,
    /// The exercise's name, or empty.
    pub exercise: String,
    pub movement: String,
    pub status: &'static str,
    pub counted: bool,
    /// Per joint: name, flexion's range of motion, peak flexion.
    pub joints: Vec<(String, f64, f64)>,
    /// A range-of-motion exercise, left and right: best peak, best extension.
    pub range_of_motion: [Option<(f64, f64)>; 2],
    pub cadence_steps_per_min: Option<f64>,
    pub stride_time_s: Option<f64>,
    pub repetitions: Option<u32>,
    pub calibration_method: &'static str,
    pub calibration_worst_stillness_deg: f64,
    pub undetermined_joints: u32,
    pub exercise_mismatch: Option<String>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct TrendInfo {
    pub kind: String,
    pub figure: String,
    pub sessions: u32,
    pub slope_per_week: Option<f64>,
    pub first: f64,
    pub last: f64,
}

#[derive(Clone, Debug, PartialEq)]
pub struct PeriodInfo {
    pub first_day: String,
    pub last_day: String,
    pub days: u32,
    pub days_with_session: u32,
    pub meets_threshold: bool,
}

/// Every page of the patient's progress.
pub async fn fetch_progress(
    server: &str,
    credentials: &Credentials,
    q: &ProgressQuery,
) -> Result<ProgressReport, ReplayError> {
    let mut client = connect(server, credentials).await?;
    let mut page_token = String::new();
    let mut rows = Vec::new();
    loop {
        let p = client
            .get_patient_progress(pb::GetPatientProgressRequest {
                patient_id: q.patient_id.clone(),
                since: q.since.clone(),
                until: q.until.clone(),
                time_zone: q.time_zone.clone(),
                page_size: 100,
                page_token,
                adherence_threshold_days: q.adherence_threshold_days,
            })
            .await?
            .into_inner();
        rows.extend(p.rows.iter().map(row));
        if p.next_page_token.is_empty() {
            return Ok(ProgressReport {
                since: p.since,
                until: p.until,
                time_zone: p.time_zone,
                sessions: p.sessions,
                counted_sessions: p.counted_sessions,
                rows,
                trends: p.trends.iter().map(trend).collect(),
                adherence: p.adherence.iter().map(period).collect(),
            });
        }
        page_token = p.next_page_token;
    }
}

fn row(r: &pb::ProgressRow) -> ProgressRowInfo {
    let rom = |b: &Option<pb::RomBest>| b.as_ref().map(|b| (b.peak_flexion, b.extension));
    ProgressRowInfo {
        session_id: r.session_id.clone(),
        started_at: r.started_at.clone(),
        day: r.day.clone(),
        duration_s: r.duration_s,
        exercise: r
            .exercise
            .and_then(|e| pb::Exercise::try_from(e).ok())
            .map(|e| e.as_str_name().to_ascii_lowercase())
            .unwrap_or_default(),
        movement: r.movement.clone(),
        status: status_name(crate::grpc::api::convert::session_status(r.status).ok()),
        counted: r.counted,
        joints: r
            .joints
            .iter()
            .map(|j| (j.joint.clone(), j.flexion_range_of_motion, j.peak_flexion))
            .collect(),
        range_of_motion: [rom(&r.range_of_motion_left), rom(&r.range_of_motion_right)],
        cadence_steps_per_min: r.cadence_steps_per_min,
        stride_time_s: r.stride_time_s,
        repetitions: r.repetitions,
        calibration_method: match pb::CalibrationMethod::try_from(r.calibration_method) {
            Ok(pb::CalibrationMethod::Walking) => "walking",
            _ => "n_pose",
        },
        calibration_worst_stillness_deg: r.calibration_worst_stillness_deg,
        undetermined_joints: r.undetermined_joints,
        exercise_mismatch: r.exercise_mismatch.clone(),
    }
}

fn trend(t: &pb::FigureTrend) -> TrendInfo {
    TrendInfo {
        kind: t.kind.clone(),
        figure: t.figure.clone(),
        sessions: t.sessions,
        slope_per_week: t.slope_per_week,
        first: t.first,
        last: t.last,
    }
}

fn period(p: &pb::AdherencePeriod) -> PeriodInfo {
    PeriodInfo {
        first_day: p.first_day.clone(),
        last_day: p.last_day.clone(),
        days: p.days,
        days_with_session: p.days_with_session,
        meets_threshold: p.meets_threshold,
    }
}
