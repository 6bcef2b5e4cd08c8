//! A patient's progress: 60 knee range-of-motion sessions over 12 weeks,
//! streamed on a clock the test moves, with a known weekly gain and known
//! days skipped; the trends and the adherence against what the schedule
//! says, on SQLite and PostgreSQL; and what a page costs in queries,
//! counted off sqlx's own statement log.

use common::app::{Backend, TestApp, spawn_app_with};
use common::both_backends;
use common::wire::{calibrate_on, imu_frames, run_session};
use gaitq::grpc::client::requests;
use gaitq::grpc::pb;
use gaitq::grpc::server::ServerConfig;
use gaitq::session::{SessionRecord, SessionState, SessionStatus};
use gaitq::sim::{Motion, RomDraw, SimOptions, simulate};
use gaitq::sys::clock::Clock;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, OnceLock};
use tonic::Code;

/// GetPatientProgress calls one at a time in this test binary: the query
/// count takes every statement run inside any such call as its own.
pub(crate) static CALLS: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

const DAY_US: i64 = 86_400_000_000;
/// Monday 7 September 2026, 00:00 UTC.
const DAY0_US: i64 = 1_788_739_200_000_000;
const WEEKLY_GAIN_DEG: f64 = 1.5;

/// The 12 weeks' schedule: every day but Sundays and the twelve days in
/// `SKIPPED`; 60 sessions.
const SKIPPED: [i64; 12] = [3, 9, 10, 17, 22, 31, 38, 44, 45, 59, 66, 80];

fn session_days() -> Vec<i64> {
    (0..84)
        .filter(|d| d % 7 != 6 && !SKIPPED.contains(d))
        .collect()
}

/// A session's start: 18:00 UTC on `day`.
fn start_of(day: i64) -> i64 {
    DAY0_US + day * DAY_US + 18 * 3_600_000_000
}

/// The knee's peak on `day`: 90° and a steady gain per week.
fn peak_on(day: i64) -> f64 {
    90.0 + WEEKLY_GAIN_DEG * (start_of(day) - start_of(0)) as f64 / (7.0 * DAY_US as f64)
}

fn exercise(day: i64) -> SimOptions {
    SimOptions {
        motion: Motion::KneeRom,
        // The N-pose, one cycle of both legs, a second's hold.
        duration_s: 2.0 + 8.0 + 1.0,
        rom: RomDraw {
            peak_deg: peak_on(day),
            lag_deg: 5.0,
            spread_deg: 0.0,
            seed: 1,
        },
        ..SimOptions::default()
    }
}

/// The app on a clock the test sets, and a patient with the first
/// `sessions` sessions of the schedule (and one interrupted too soon).
async fn patient_with_sessions(
    b: Backend,
    patient: &str,
    sessions: usize,
) -> Option<(TestApp, Clock)> {
    let clock = Clock::manual(start_of(0));
    let config = ServerConfig {
        clock: clock.clone(),
        ..ServerConfig::default()
    };
    let app = spawn_app_with(b, config).await?;
    calibrate_on(&app, patient, &simulate(&exercise(0)).recording).await;
    for day in session_days().into_iter().take(sessions) {
        clock.set(start_of(day));
        let rec = simulate(&exercise(day)).recording;
        let mut start = requests::session_start(patient, "knee ROM", None);
        if let Some(pb::joint_angles_request::Msg::Start(s)) = &mut start.msg {
            s.exercise = Some(pb::Exercise::KneeFlexionRom as i32);
        }
        let batches = vec![imu_frames(&rec, 0..rec.len())];
        run_session(&app, start, batches).await.expect("session");
    }
    // Interrupted after 30 s on day 9, a skipped day: it does not count.
    let short = SessionRecord {
        session_id: uuid::Uuid::new_v4().to_string(),
        patient_id: patient.into(),
        calibration_id: app.store.list_calibrations(patient, 1, None).await.unwrap()[0]
            .calibration_id
            .clone(),
        label: "cut short".into(),
        status: SessionStatus::Interrupted,
        started_at_us: start_of(9),
        ended_at_us: Some(start_of(9) + 30_000_000),
        lease_expires_us: 0,
        frames_expired_at_us: None,
        state: SessionState {
            first_timestamp_us: Some(0),
            last_timestamp_us: Some(30_000_000),
            ..SessionState::default()
        },
    };
    app.store.create_session(&short, None).await.unwrap();
    clock.set(start_of(84));
    Some((app, clock))
}

fn request(patient: &str) -> pb::GetPatientProgressRequest {
    pb::GetPatientProgressRequest {
        patient_id: patient.into(),
        time_zone: Some("Europe/Berlin".into()),
        ..Default::default()
    }
}

async fn progress(
    app: &TestApp,
    r: pb::GetPatientProgressRequest,
) -> Result<pb::PatientProgress, tonic::Status> {
    let _one_at_a_time = CALLS.lock().await;
    app.client
        .clone()
        .get_patient_progress(r)
        .await
        .map(|r| r.into_inner())
}

async fn twelve_weeks_give_the_gain_per_week_and_the_adherence(b: Backend) {
    let Some((app, _clock)) = patient_with_sessions(b, "p-progress", 60).await else {
        return;
    };
    // Every page, 25 rows at a time.
    let mut rows = Vec::new();
    let mut token = String::new();
    let p = loop {
        let p = progress(
            &app,
            pb::GetPatientProgressRequest {
                page_size: 25,
                page_token: token,
                ..request("p-progress")
            },
        )
        .await
        .unwrap();
        rows.extend(p.rows.clone());
        if p.next_page_token.is_empty() {
            break p;
        }
        token = p.next_page_token.clone();
    };
    assert_eq!((p.sessions, p.counted_sessions), (61, 60));
    assert_eq!(rows.len(), 61);
    let days = session_days();
    let counted: Vec<&pb::ProgressRow> = rows.iter().filter(|r| r.counted).collect();
    for (row, day) in counted.iter().zip(&days) {
        // 18:00 UTC is 19:00 or 20:00 in Berlin: the same day.
        let date = jiff::Timestamp::from_microsecond(start_of(*day))
            .unwrap()
            .to_zoned(jiff::tz::TimeZone::UTC)
            .date()
            .to_string();
        assert_eq!(row.day, date);
        assert_eq!(row.exercise, Some(pb::Exercise::KneeFlexionRom as i32));
        assert_eq!(row.movement, "range_of_motion");
        let right = row.range_of_motion_right.as_ref().unwrap();
        assert!((right.peak_flexion - peak_on(*day)).abs() < 0.1, "{row:?}");
        assert!((right.extension - 5.0).abs() < 0.2, "{row:?}");
        assert_eq!(row.repetitions, Some(2));
    }
    let cut = rows.iter().find(|r| !r.counted).unwrap();
    assert_eq!(cut.status, pb::SessionStatus::Interrupted as i32);
    // The gain per week, off every counted session, whatever page.
    for figure in [
        "range_of_motion.left.peak_flexion",
        "range_of_motion.right.peak_flexion",
        "right_knee.peak_flexion",
    ] {
        let t = p
            .trends
            .iter()
            .find(|t| t.figure == figure && t.kind == "knee_flexion_rom")
            .unwrap();
        assert_eq!(t.sessions, 60, "{figure}");
        let slope = t.slope_per_week.unwrap();
        assert!(
            (slope - WEEKLY_GAIN_DEG).abs() < 0.1,
            "{figure}: {slope} per week"
        );
        assert!((t.last - t.first - (peak_on(82) - peak_on(0))).abs() < 0.2);
    }
    // Adherence: the days of the schedule in each 30 days from the first,
    // up to now (day 84, without a session).
    assert_eq!(p.adherence.len(), 3);
    for (k, period) in p.adherence.iter().enumerate() {
        let (a, z) = (30 * k as i64, (30 * k as i64 + 30).min(85));
        let expected = days.iter().filter(|d| (a..z).contains(*d)).count() as u32;
        assert_eq!(period.days, (z - a) as u32);
        assert_eq!(period.days_with_session, expected, "period {k}");
        assert_eq!(period.meets_threshold, expected >= 16, "period {k}");
    }
    // With 21 days asked for: the two full periods have 21 days each, the
    // last 18 of 25 (4 Sundays, 2 days skipped, and today, day 84).
    let strict = progress(
        &app,
        pb::GetPatientProgressRequest {
            adherence_threshold_days: Some(21),
            ..request("p-progress")
        },
    )
    .await
    .unwrap();
    let met: Vec<(u32, bool)> = strict
        .adherence
        .iter()
        .map(|p| (p.days_with_session, p.meets_threshold))
        .collect();
    assert_eq!(met, [(21, true), (21, true), (18, false)]);
    // A range: weeks 4 to 8 only, by dates.
    let part = progress(
        &app,
        pb::GetPatientProgressRequest {
            since: Some("2026-10-05".into()),
            until: Some("2026-11-01".into()),
            ..request("p-progress")
        },
    )
    .await
    .unwrap();
    let in_range = days.iter().filter(|d| (28..56).contains(*d)).count() as u32;
    assert_eq!(part.sessions, in_range);
    assert_eq!(part.adherence[0].days, 28);
    // `gaitq progress`: the answer as JSON, and as a table.
    let server = format!("http://{}", app.addr);
    let run = |json: bool| {
        let server = server.clone();
        tokio::task::spawn_blocking(move || {
            let mut args = vec!["progress", "--server", &server, "--patient", "p-progress"];
            args.extend(["--time-zone", "Europe/Berlin"]);
            if json {
                args.push("--json");
            }
            crate::process::gaitq(&args)
        })
    };
    let _one_at_a_time = CALLS.lock().await;
    let o = run(true).await.unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let answer: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(answer["sessions"], 61);
    assert_eq!(answer["rows"].as_array().unwrap().len(), 61, "every page");
    let adherence: Vec<u64> = answer["adherence"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["days_with_session"].as_u64().unwrap())
        .collect();
    assert_eq!(adherence, [21, 21, 18]);
    let o = run(false).await.unwrap();
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success() && table.contains("61 sessions (60 counted)"),
        "{table}"
    );
    let trend = table
        .lines()
        .find(|l| l.starts_with("knee_flexion_rom range_of_motion.right.peak_flexion"))
        .unwrap_or_else(|| panic!("{table}"));
    assert!(trend.contains(" 1.50 "), "{trend}");
    app.finish().await;
}

async fn bad_ranges_zones_and_patients_are_refused_with_their_field(b: Backend) {
    let Some(app) = spawn_app_with(b, ServerConfig::default()).await else {
        return;
    };
    calibrate_on(&app, "p-bad", &simulate(&exercise(0)).recording).await;
    // The field at fault, as the error info's metadata names it.
    let field = |e: &tonic::Status| {
        use tonic_types::StatusExt;
        e.get_details_error_info()
            .and_then(|i| i.metadata.get("field").cloned())
            .unwrap_or_default()
    };
    for (r, code, at) in [
        (
            pb::GetPatientProgressRequest {
                since: Some("2026-10-05".into()),
                until: Some("2026-10-01".into()),
                ..request("p-bad")
            },
            Code::InvalidArgument,
            "until",
        ),
        (
            pb::GetPatientProgressRequest {
                time_zone: Some("Mars/Olympus_Mons".into()),
                ..request("p-bad")
            },
            Code::InvalidArgument,
            "time_zone",
        ),
        (
            pb::GetPatientProgressRequest {
                since: Some("last tuesday".into()),
                ..request("p-bad")
            },
            Code::InvalidArgument,
            "since",
        ),
        (
            pb::GetPatientProgressRequest {
                adherence_threshold_days: Some(31),
                ..request("p-bad")
            },
            Code::InvalidArgument,
            "adherence_threshold_days",
        ),
        (request("p-nobody"), Code::NotFound, "patient_id"),
    ] {
        let e = progress(&app, r).await.unwrap_err();
        assert_eq!((e.code(), field(&e).as_str()), (code, at), "{e:?}");
    }
    // A patient without sessions: no rows, no periods.
    let empty = progress(&app, request("p-bad")).await.unwrap();
    assert_eq!(
        (empty.sessions, empty.rows.len(), empty.adherence.len()),
        (0, 0, 0)
    );
    // Every call is in the audit log, refusals with their code.
    let rows = app
        .store
        .list_audit(&Default::default(), 100, None)
        .await
        .unwrap();
    let calls: Vec<(i32, &str)> = rows
        .iter()
        .filter(|r| r.rpc == "GetPatientProgress")
        .map(|r| (r.outcome, r.patient_id.as_str()))
        .collect();
    assert_eq!(calls.len(), 6, "{calls:?}");
    assert_eq!(calls[0], (Code::Ok as i32, "p-bad"), "newest first");
    assert_eq!(calls[1], (Code::NotFound as i32, "p-nobody"));
    app.finish().await;
}

both_backends!(
    twelve_weeks_give_the_gain_per_week_and_the_adherence,
    bad_ranges_zones_and_patients_are_refused_with_their_field,
);

/// Counts sqlx's statement events inside a GetPatientProgress call, by
/// their first word.
#[derive(Default)]
struct Statements {
    select: AtomicUsize,
    other: AtomicUsize,
}

struct CountStatements(Arc<Statements>);

impl<S> tracing_subscriber::Layer<S> for CountStatements
where
    S: tracing::Subscriber + for<'a> tracing_subscriber::registry::LookupSpan<'a>,
{
    fn on_event(&self, event: &tracing::Event<'_>, ctx: tracing_subscriber::layer::Context<'_, S>) {
        if event.metadata().target() != "sqlx::query" {
            return;
        }
        let inside = ctx
            .event_scope(event)
            .is_some_and(|mut s| s.any(|span| span.name() == "get_patient_progress"));
        if !inside {
            return;
        }
        let mut first = FirstWord(String::new());
        event.record(&mut first);
        if first.0.eq_ignore_ascii_case("select") {
            self.0.select.fetch_add(1, Ordering::SeqCst);
        } else {
            self.0.other.fetch_add(1, Ordering::SeqCst);
        }
    }
}

/// The first word of an event's `summary` field (the statement's start).
struct FirstWord(String);

impl tracing::field::Visit for FirstWord {
    fn record_str(&mut self, field: &tracing::field::Field, value: &str) {
        if field.name() == "summary" {
            self.0 = value.split_whitespace().next().unwrap_or("").to_owned();
        }
    }
    fn record_debug(&mut self, field: &tracing::field::Field, value: &dyn std::fmt::Debug) {
        if field.name() == "summary" {
            let text = format!("{value:?}");
            self.0 = text
                .trim_matches('"')
                .split_whitespace()
                .next()
                .unwrap_or("")
                .to_owned();
        }
    }
}

/// The process's statement counter (a global subscriber: sqlx logs from
/// its SQLite worker threads, inside the caller's span).
fn statements() -> Arc<Statements> {
    static COUNTER: OnceLock<Arc<Statements>> = OnceLock::new();
    COUNTER
        .get_or_init(|| {
            use tracing_subscriber::filter::Targets;
            use tracing_subscriber::prelude::*;
            let counter = Arc::new(Statements::default());
            let only = Targets::new()
                .with_target("sqlx::query", tracing::Level::DEBUG)
                .with_target("gaitq::grpc::server::rpc::progress", tracing::Level::INFO);
            tracing_subscriber::registry()
                .with(CountStatements(counter.clone()).with_filter(only))
                .try_init()
                .expect("no other global subscriber in this test binary");
            counter
        })
        .clone()
}

/// One page of progress is two SELECTs (the page, and the range's
/// sessions for the trends and adherence) and the audit row's INSERT,
/// whatever the page and however many sessions.
async fn a_page_costs_two_selects(b: Backend) {
    let counter = statements();
    let Some((app, _clock)) = patient_with_sessions(b, "p-queries", 25).await else {
        return;
    };
    let mut token = String::new();
    // 26 sessions, 10 a page.
    for page in 0..3 {
        let _one_at_a_time = CALLS.lock().await;
        let (s0, o0) = (
            counter.select.load(Ordering::SeqCst),
            counter.other.load(Ordering::SeqCst),
        );
        let p = app
            .client
            .clone()
            .get_patient_progress(pb::GetPatientProgressRequest {
                page_size: 10,
                page_token: token.clone(),
                ..request("p-queries")
            })
            .await
            .unwrap()
            .into_inner();
        let selects = counter.select.load(Ordering::SeqCst) - s0;
        let others = counter.other.load(Ordering::SeqCst) - o0;
        assert_eq!((selects, others), (2, 1), "page {page}");
        token = p.next_page_token;
        assert_eq!(token.is_empty(), page == 2);
    }
    app.finish().await;
}

both_backends!(a_page_costs_two_selects);
