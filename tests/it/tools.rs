//! The tools around the service: report, replay (with a cut connection),
//! and the demo.

use crate::process::{gaitq, tmp};
use common::app::*;
use common::proxy::Proxy;
use common::wire::*;
use gaitq::grpc::client::{ReplayOptions, replay};
use gaitq::session::SessionStatus;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

#[test]
fn the_report_has_its_sections_and_charts() {
    let (rec, truth) = (tmp("rep.csv"), tmp("rep-truth.csv"));
    assert!(
        gaitq(&[
            "simulate",
            "--duration",
            "20",
            "--noise-deg",
            "0.2",
            "-o",
            rec.to_str().unwrap(),
            "--truth",
            truth.to_str().unwrap()
        ])
        .status
        .success()
    );
    let html_path = tmp("rep.html");
    let o = gaitq(&[
        "report",
        rec.to_str().unwrap(),
        "-o",
        html_path.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let html = std::fs::read_to_string(&html_path).unwrap();
    assert!(html.starts_with("<!DOCTYPE html>") && html.trim_end().ends_with("</html>"));
    for section in [
        "<h2>Summary</h2>",
        "<h2>Range of motion</h2>",
        "<h2>Gait cycle",
        "<h2>Angles over time</h2>",
        "<h2>Calibration</h2>",
    ] {
        assert!(html.contains(section), "missing {section}");
    }
    assert_eq!(
        html.matches("<svg class=\"chart\"").count(),
        18,
        "9 gait-cycle and 9 time charts"
    );
    assert_eq!(
        html.matches("fill-opacity=\"0.18\"").count(),
        18,
        "an SD band per side in each cycle chart"
    );
    assert!(html.contains("cadence (steps/min)"));
    // The simulator walks 109.1 steps/min.
    let cadence: f64 = html
        .split("<b>")
        .nth(1)
        .unwrap()
        .split("</b>")
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!((cadence - 109.09).abs() < 1.1, "{cadence}");
    assert_eq!(
        html.matches("<tr><td>").count(),
        9 + 7,
        "9 ROM rows and 7 sensors"
    );
    assert!(
        !html.contains("http://") && !html.contains("https://"),
        "self-contained"
    );

    // An angles file: no gait cycles, but the time curves.
    let o = gaitq(&[
        "report",
        truth.to_str().unwrap(),
        "-o",
        html_path.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    let html = std::fs::read_to_string(&html_path).unwrap();
    assert_eq!(html.matches("<svg class=\"chart\"").count(), 9);
    assert!(!html.contains("<h2>Gait cycle"));
}

async fn replay_survives_a_cut_connection_with_every_frame_once(b: Backend) {
    let Some(app) = spawn_app(b).await else {
        return;
    };
    let rec = fixture("synthetic/gait_noisefree.csv");
    let proxy = Proxy::start(app.addr).await;
    let opt = ReplayOptions {
        label: "cut".into(),
        batch: 20,
        speed: 4.0,
        max_retries: 8,
        ..common::wire::gateway(format!("http://{}", proxy.addr), "p-replay", &rec)
    };
    let acked = Arc::new(AtomicU64::new(0));
    let seen = acked.clone();
    let rec2 = rec.clone();
    let task = tokio::spawn(async move {
        replay(&opt, &rec2, move |n| seen.store(n, Ordering::Relaxed)).await
    });
    // Cut the network twice while frames flow.
    for mark in [200, 450] {
        eventually("frames to flow", || {
            let a = acked.clone();
            async move { a.load(Ordering::Relaxed) >= mark }
        })
        .await;
        proxy.cut();
    }
    let outcome = task.await.unwrap().expect("replay");
    assert!(outcome.reconnects >= 2, "{}", outcome.reconnects);
    let s = outcome.summary.unwrap();
    assert_eq!(s.status, Some(SessionStatus::Completed));
    assert_eq!(
        (s.frames_accepted, s.frames_rejected),
        (720, 0),
        "every frame exactly once"
    );
    let stored = app.store.get_session(&s.session_id).await.unwrap().unwrap();
    assert_eq!(stored.status, SessionStatus::Completed);
    assert_eq!(stored.state.accepted, 720);
    assert_eq!(stored.state.gate.seen().ranges(), &[(1, 720)]);
    assert_eq!(
        app.store
            .list_sessions("p-replay", 10, None)
            .await
            .unwrap()
            .len(),
        1,
        "one session, resumed"
    );
    app.finish().await;
}

common::both_backends!(replay_survives_a_cut_connection_with_every_frame_once);

#[test]
fn the_demo_runs_and_writes_its_report() {
    let out = tmp("demo.html");
    let o = gaitq(&["demo", "-o", out.to_str().unwrap()]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        stdout.contains("frames accepted 2505, rejected 0, duplicate 0"),
        "{stdout}"
    );
    assert!(stdout.contains("(COMPLETED)"));
    let html = std::fs::read_to_string(&out).unwrap();
    assert!(html.contains("<h2>Gait cycle"), "the real trial is walking");
    assert!(html.contains("<h2>Calibration</h2>"));
    assert_eq!(html.matches("<svg class=\"chart\"").count(), 18);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_report_of_a_stored_session_has_its_curves_and_gait_cycles() {
    let app = spawn_app(Backend::Sqlite).await.unwrap();
    let sim = gaitq::sim::simulate(&gaitq::sim::SimOptions {
        duration_s: 16.0,
        ..Default::default()
    });
    let opt = ReplayOptions {
        label: "walk".into(),
        batch: 100,
        max_retries: 1,
        ..common::wire::gateway(format!("http://{}", app.addr), "p-report", &sim.recording)
    };
    let outcome = replay(&opt, &sim.recording, |_| {}).await.unwrap();
    let id = outcome.summary.unwrap().session_id;
    let out = tmp("session.html");
    let args = vec![
        "report".to_owned(),
        "--server".to_owned(),
        format!("http://{}", app.addr),
        "--session".to_owned(),
        id,
        "-o".to_owned(),
        out.to_str().unwrap().to_owned(),
    ];
    let o = tokio::task::spawn_blocking(move || {
        crate::process::command().args(&args).output().unwrap()
    })
    .await
    .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let html = std::fs::read_to_string(&out).unwrap();
    assert!(
        html.contains("<h2>Gait cycle"),
        "events from the stored summary"
    );
    assert_eq!(html.matches("<svg class=\"chart\"").count(), 18);
    assert!(html.contains("960 frames accepted"), "16 s at 60 Hz");
    assert!(
        html.contains("<h2>Calibration</h2>") && html.contains("version 1"),
        "the stored calibration's quality"
    );
    assert_eq!(
        html.matches("<tr><td>").count(),
        9 + 7,
        "9 ROM rows and 7 sensors"
    );
    app.finish().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_load_generator_runs_bounded_and_reports() {
    let app = spawn_app(Backend::Sqlite).await.unwrap();
    let server = format!("http://{}", app.addr);
    let timeline = tmp("timeline.csv");
    let timeline_arg = timeline.to_str().unwrap().to_owned();
    let o = tokio::task::spawn_blocking(move || {
        crate::process::command()
            .args([
                "load",
                "--server",
                &server,
                "--streams",
                "3",
                "--rate",
                "100",
                "--batch",
                "5",
                "--duration",
                "1",
                "--timeline",
                &timeline_arg,
                "--watchers-per-stream",
                "2",
                "--watch-rate-hz",
                "60",
            ])
            .output()
            .unwrap()
    })
    .await
    .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{out}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let frames: u64 = out
        .lines()
        .find(|l| l.contains("frames answered"))
        .unwrap()
        .split_whitespace()
        .last()
        .unwrap()
        .parse()
        .unwrap();
    // 3 streams × 20 or 21 ticks (one when its session is open, then every
    // 50 ms up to 1 s after that) × 5 frames.
    assert!((300..=315).contains(&frames), "{out}");
    assert!(out.contains("errors               0"), "{out}");
    assert!(out.contains("p99"), "{out}");
    assert!(out.contains("(3 sessions;"), "{out}");
    // Two watchers a stream, at the frames' own rate (their time stamps
    // are 60 Hz apart), opened on the session's first answer, which a
    // watch without from_seq starts with (its last 2 s): every frame twice.
    assert!(
        out.contains(&format!(
            "watchers             6: {} frames, 0 skipped, 0 ended without the summary",
            2 * frames
        )),
        "{out}"
    );
    assert!(out.contains("watch latency (ms)   p50"), "{out}");
    // The load generator's own CPU, which it spent sending and reading.
    let client_cpu: f64 = out
        .lines()
        .find(|l| l.starts_with("  client ") && l.contains("% of one core"))
        .and_then(|l| l.split_whitespace().nth(2)?.parse().ok())
        .unwrap_or_else(|| panic!("no client CPU line: {out}"));
    // (In clock ticks of 10 ms: a run this light may read 0.)
    assert!((0.0..10.0).contains(&client_cpu), "{out}");
    // The timeline holds every answered message, by second of send time.
    let csv = std::fs::read_to_string(&timeline).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("second,messages,p50_ms,p99_ms,max_ms"));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert!((1..=2).contains(&rows.len()), "{csv}");
    let messages: f64 = rows.iter().map(|r| r[1]).sum();
    assert_eq!(messages as u64 * 5, frames, "{csv}");
    for r in &rows {
        assert!(r[2] <= r[3] && r[3] <= r[4] && r[2] > 0.0, "{csv}");
    }
    // Loopback only.
    let o = crate::process::command()
        .args(["load", "--server", "http://10.0.0.1:50051"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("loopback"));
    app.finish().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_health_command_says_whether_a_server_serves() {
    let mut app = spawn_app(Backend::Sqlite).await.unwrap();
    let server = format!("http://{}", app.addr);
    let ask = |server: String| {
        tokio::task::spawn_blocking(move || {
            crate::process::command()
                .args(["health", "--server", &server])
                .output()
                .unwrap()
        })
    };
    let up = ask(server.clone()).await.unwrap();
    assert!(up.status.success(), "{up:?}");
    assert_eq!(String::from_utf8_lossy(&up.stdout).trim(), "SERVING");
    app.shut_down().await;
    let down = ask(server).await.unwrap();
    assert!(!down.status.success());
}
