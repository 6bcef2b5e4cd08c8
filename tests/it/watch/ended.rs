//! Watching a session that has ended, or was interrupted: its stored
//! frames and summary; an interrupted one waits for a resume.
use super::*;
use common::proxy::Proxy;

async fn an_ended_session_sends_its_frames_then_the_summary(b: Backend) {
    let Some(app) = spawn_app(b).await else {
        return;
    };
    let rec = fixture(FIXTURE);
    calibrate_on(&app, "p-ended", &rec).await;
    let batches: Vec<_> = imu_frames(&rec, 0..rec.len())
        .chunks(100)
        .map(<[_]>::to_vec)
        .collect();
    let (out, summary) = run_session(&app, session_start("p-ended"), batches)
        .await
        .unwrap();
    let id = summary.session_id.clone();
    let mut w = watch(&app, &id, Some(RATE_HZ), None).await.unwrap();
    let all = read_watch(&mut w, |_| false).await;
    assert_eq!(all.seqs, answered(&out), "from the first frame");
    assert_eq!(all.summary.as_ref(), Some(&summary));
    assert!(
        all.updates
            .iter()
            .all(|u| u.status == pb::SessionStatus::Completed as i32)
    );
    // The frames are the ones the gateway got.
    let sent: Vec<_> = out.iter().flat_map(|b| b.frames.clone()).collect();
    let got: Vec<_> = all.updates.iter().flat_map(|u| u.frames.clone()).collect();
    for (a, z) in sent.iter().zip(&got) {
        assert_eq!(a.seq, z.seq);
        let (a, z) = (angles_of(a), angles_of(z));
        for (x, y) in a.iter().zip(&z) {
            let (x, y) = (x.unwrap(), y.unwrap());
            assert!(x.iter().zip(&y).all(|(p, q)| (p - q).abs() < 1e-4));
        }
    }
    let mut tail = watch(&app, &id, Some(RATE_HZ), Some(700)).await.unwrap();
    let tail = read_watch(&mut tail, |_| false).await;
    assert_eq!(tail.seqs, (700..=720).collect::<Vec<_>>());
    app.finish().await;
}

/// A session cut off after `n` frames; its id.
async fn interrupted_after(app: &TestApp, patient: &str, frames: &[pb::ImuFrame]) -> String {
    let proxy = Proxy::start(app.addr).await;
    let (tx, mut stream) = open_stream_on(proxy.client().await, session_start(patient)).await;
    tx.send(frames_request(frames.to_vec())).await.unwrap();
    let id = next_batch(&mut stream).await.session_id;
    proxy.cut();
    drop((tx, stream));
    until_interrupted(&app.store, &id).await;
    id
}

async fn a_watch_waits_for_an_interrupted_session_to_resume(b: Backend) {
    let config = ServerConfig {
        watch_resume_wait: Duration::from_secs(30),
        ..ServerConfig::default()
    };
    let Some(app) = spawn_app_with(b, config).await else {
        return;
    };
    let rec = fixture(FIXTURE);
    calibrate_on(&app, "p-wait", &rec).await;
    let f = imu_frames(&rec, 0..rec.len());
    let id = interrupted_after(&app, "p-wait", &f[..200]).await;
    let mut w = watch(&app, &id, Some(RATE_HZ), None).await.unwrap();
    let first = read_watch(&mut w, |s| s.seqs.len() >= 200).await;
    assert_eq!(first.seqs, (1..=200).collect::<Vec<_>>());
    assert!(
        first
            .updates
            .iter()
            .all(|u| u.status == pb::SessionStatus::Interrupted as i32)
    );
    // The gateway comes back and resends from a little before the cut.
    let mut start = session_start("p-wait");
    if let Some(pb::joint_angles_request::Msg::Start(s)) = &mut start.msg {
        s.resume_session_id = Some(id.clone());
    }
    let batches: Vec<_> = f[150..].chunks(50).map(<[_]>::to_vec).collect();
    let (_, summary) = run_session(&app, start, batches).await.unwrap();
    let rest = read_watch(&mut w, |_| false).await;
    assert_eq!(
        rest.seqs,
        (201..=720).collect::<Vec<_>>(),
        "no gap, no duplicate"
    );
    assert!(
        rest.updates
            .iter()
            .any(|u| u.status == pb::SessionStatus::Open as i32)
    );
    assert_eq!(rest.summary, Some(summary));
    app.finish().await;
}

async fn a_session_not_resumed_in_time_ends_the_watch_as_interrupted(b: Backend) {
    let config = ServerConfig {
        watch_resume_wait: Duration::from_millis(500),
        ..ServerConfig::default()
    };
    let Some(app) = spawn_app_with(b, config).await else {
        return;
    };
    let rec = fixture(FIXTURE);
    calibrate_on(&app, "p-gone-for-good", &rec).await;
    let f = imu_frames(&rec, 0..300);
    let id = interrupted_after(&app, "p-gone-for-good", &f).await;
    let mut w = watch(&app, &id, Some(RATE_HZ), Some(250)).await.unwrap();
    let seen = read_watch(&mut w, |_| false).await;
    assert_eq!(seen.seqs, (250..=300).collect::<Vec<_>>());
    let s = seen.summary.expect("the summary after the wait");
    assert_eq!(s.status, pb::SessionStatus::Interrupted as i32);
    assert_eq!(s.frames_accepted, 300);
    app.finish().await;
}

both_backends!(
    an_ended_session_sends_its_frames_then_the_summary,
    a_watch_waits_for_an_interrupted_session_to_resume,
    a_session_not_resumed_in_time_ends_the_watch_as_interrupted,
);

/// `gaitq watch` on a live session: it draws the view, then prints the
/// summary and exits 0 when the session ends.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn gaitq_watch_follows_a_session_to_its_summary() {
    let app = spawn_app(Backend::Sqlite).await.unwrap();
    let rec = fixture(FIXTURE);
    calibrate_on(&app, "p-cli-watch", &rec).await;
    let f = imu_frames(&rec, 0..rec.len());
    let (tx, mut stream, first) = open_with(&app, "p-cli-watch", &f[..60]).await;
    let server = format!("http://{}", app.addr);
    let id = first.session_id.clone();
    let cli = tokio::task::spawn_blocking(move || {
        crate::process::command()
            .args(["watch", "--server", &server, "--session", &id])
            .args(["--max-rate-hz", "60"])
            .output()
            .unwrap()
    });
    // The rest of the session, slowly enough for the watch to see it live.
    let (_, summary) = stream_rest(tx, &mut stream, &f[60..], 60, Duration::from_millis(100)).await;
    let o = cli.await.unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{out}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(out.contains("right_knee"), "{out}");
    assert!(out.contains("status OPEN"), "{out}");
    let last = out.lines().last().unwrap();
    assert_eq!(
        last,
        format!(
            "session {} COMPLETED: 720 frames accepted, 0 rejected, 0 duplicate, {:.1} s; cadence {:.1} steps/min",
            summary.session_id,
            summary.duration_s,
            summary.gait.unwrap().cadence_steps_per_min
        )
    );
    app.finish().await;
}
