//! `gaitq progress`: a patient's sessions as a table, each figure's trend
//! per week, and adherence per 30-day period; `--json` prints the answer.

use super::args::ClientArgs;
use anyhow::{Context, Result};
use clap::Args;
use gaitq::grpc::client::{ProgressQuery, ProgressReport, fetch_progress};
use serde_json::json;

#[derive(Debug, Args)]
pub struct ProgressArgs {
    /// The server.
    #[arg(long, default_value = "http://127.0.0.1:50051")]
    pub server: String,
    /// The patient.
    #[arg(long)]
    pub patient: String,
    /// From this date (YYYY-MM-DD, in --time-zone) or RFC 3339 time; default: the first session.
    #[arg(long)]
    pub since: Option<String>,
    /// Until this date (through its end) or RFC 3339 time (exclusive); default: now.
    #[arg(long)]
    pub until: Option<String>,
    /// The IANA time zone days are counted in (default: UTC).
    #[arg(long)]
    pub time_zone: Option<String>,
    /// Days with a session a 30-day period needs (default: 16).
    #[arg(long, value_name = "DAYS")]
    pub adherence_days: Option<u32>,
    /// Print the answer as JSON.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub client: ClientArgs,
}

pub fn progress(a: ProgressArgs) -> Result<()> {
    let credentials = a.client.credentials()?;
    let query = ProgressQuery {
        patient_id: a.patient.clone(),
        since: a.since,
        until: a.until,
        time_zone: a.time_zone,
        adherence_threshold_days: a.adherence_days,
    };
    let report = gaitq::sys::runtime()?
        .block_on(fetch_progress(&a.server, &credentials, &query))
        .with_context(|| format!("the progress of patient {} on {}", a.patient, a.server))?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&as_json(&report))?);
    } else {
        print!("{}", table(&report));
    }
    Ok(())
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |v| format!("{v:.digits$}"))
}

/// The sessions, the trends and the adherence as text.
fn table(r: &ProgressReport) -> String {
    let mut out = format!(
        "{} sessions ({} counted) from {} until {} ({})\n\n",
        r.sessions, r.counted_sessions, r.since, r.until, r.time_zone
    );
    out += "day         status       movement         s     knee L/R peak   ROM peak L/R    cadence  reps\n";
    for row in &r.rows {
        let knee = |name: &str| row.joints.iter().find(|j| j.0 == name).map(|j| j.2);
        let rom = |i: usize| opt(row.range_of_motion[i].map(|r| r.0), 1);
        let flag = if row.counted { "" } else { " (not counted)" };
        out += &format!(
            "{:<11} {:<12} {:<15} {:>5.0}  {:>6}/{:<6}  {:>6}/{:<6}  {:>7}  {:>4}{flag}\n",
            row.day,
            row.status.to_ascii_lowercase(),
            if row.exercise.is_empty() {
                &row.movement
            } else {
                &row.exercise
            },
            row.duration_s,
            opt(knee("left_knee"), 1),
            opt(knee("right_knee"), 1),
            rom(0),
            rom(1),
            opt(row.cadence_steps_per_min, 1),
            row.repetitions.map_or("-".into(), |n| n.to_string()),
        );
    }
    out += "\ntrend of                                                     sessions  per week     first      last\n";
    for t in &r.trends {
        out += &format!(
            "{:<60} {:>7}  {:>8}  {:>8.2}  {:>8.2}\n",
            format!("{} {}", t.kind, t.figure),
            t.sessions,
            opt(t.slope_per_week, 2),
            t.first,
            t.last
        );
    }
    out += "\nadherence (days with a counted session)\n";
    for p in &r.adherence {
        out += &format!(
            "{} .. {}  {:>2} of {:>2} days  {}\n",
            p.first_day,
            p.last_day,
            p.days_with_session,
            p.days,
            if p.meets_threshold { "meets" } else { "short" }
        );
    }
    out
}

fn as_json(r: &ProgressReport) -> serde_json::Value {
    json!({
        "since": r.since, "until": r.until, "time_zone": r.time_zone,
        "sessions": r.sessions, "counted_sessions": r.counted_sessions,
        "rows": r.rows.iter().map(|row| json!({
            "session_id": row.session_id, "started_at": row.started_at, "day": row.day,
            "duration_s": row.duration_s, "exercise": row.exercise, "movement": row.movement,
            "status": row.status, "counted": row.counted,
            "joints": row.joints.iter().map(|(j, rom, peak)| json!({
                "joint": j, "flexion_range_of_motion": rom, "peak_flexion": peak,
            })).collect::<Vec<_>>(),
            "range_of_motion": row.range_of_motion.iter().zip(["left", "right"]).map(|(r, side)| json!({
                "side": side, "peak_flexion": r.map(|r| r.0), "extension": r.map(|r| r.1),
            })).collect::<Vec<_>>(),
            "cadence_steps_per_min": row.cadence_steps_per_min, "stride_time_s": row.stride_time_s,
            "repetitions": row.repetitions, "calibration_method": row.calibration_method,
            "calibration_worst_stillness_deg": row.calibration_worst_stillness_deg,
            "undetermined_joints": row.undetermined_joints, "exercise_mismatch": row.exercise_mismatch,
        })).collect::<Vec<_>>(),
        "trends": r.trends.iter().map(|t| json!({
            "kind": t.kind, "figure": t.figure, "sessions": t.sessions, "slope_per_week": t.slope_per_week,
            "first": t.first, "last": t.last,
        })).collect::<Vec<_>>(),
        "adherence": r.adherence.iter().map(|p| json!({
            "first_day": p.first_day, "last_day": p.last_day, "days": p.days,
            "days_with_session": p.days_with_session, "meets_threshold": p.meets_threshold,
        })).collect::<Vec<_>>(),
    })
}
