//! `WatchSession` on one server: every answered frame at the stream's
//! rate, resumed watches without gap or duplicate, a watcher that never
//! reads, ended and interrupted sessions, bad input and the audit row.

mod cluster;
mod ended;
mod slow;

use common::app::*;
use common::both_backends;
use common::wire::*;
use gaitq::grpc::api::Reason;
use gaitq::grpc::pb::{self, joint_angles_response::Msg as Out, watch_session_response::Msg};
use gaitq::grpc::server::ServerConfig;
use gaitq::model::Recording;
use std::time::Duration;
use tokio_stream::StreamExt;
use tonic::Code;

const FIXTURE: &str = "synthetic/gait_noisefree.csv";
/// The fixture's frame rate.
const RATE_HZ: u32 = 60;

/// `n` frames of the fixture played again and again (seq from 1, time
/// going on).
fn looped(rec: &Recording, n: usize) -> Vec<pb::ImuFrame> {
    let one = imu_frames(rec, 0..rec.len());
    let period_us = (rec.len() as f64 * 1e6 / f64::from(RATE_HZ)).round() as i64;
    (0..n)
        .map(|i| {
            let mut f = one[i % one.len()];
            f.seq = i as u64 + 1;
            f.timestamp_us += (i / one.len()) as i64 * period_us;
            f
        })
        .collect()
}

/// What one watcher saw: the seqs of its frames in order, its updates,
/// and how it ended.
#[derive(Debug, Default)]
struct Seen {
    seqs: Vec<u64>,
    updates: Vec<pb::WatchUpdate>,
    summary: Option<pb::SessionSummary>,
    error: Option<tonic::Status>,
}

async fn watch(
    app: &TestApp,
    id: &str,
    max_rate_hz: Option<u32>,
    from_seq: Option<u64>,
) -> Result<tonic::Streaming<pb::WatchSessionResponse>, tonic::Status> {
    app.client
        .clone()
        .watch_session(pb::WatchSessionRequest {
            session_id: id.to_owned(),
            max_rate_hz,
            from_seq,
        })
        .await
        .map(tonic::Response::into_inner)
}

/// Reads a watch to its end (or until `stop` says so after an update).
async fn read_watch(
    stream: &mut tonic::Streaming<pb::WatchSessionResponse>,
    mut stop: impl FnMut(&Seen) -> bool,
) -> Seen {
    let mut seen = Seen::default();
    let deadline = tokio::time::Instant::now() + Duration::from_secs(60);
    loop {
        let next = tokio::time::timeout_at(deadline, stream.next())
            .await
            .expect("the watch goes on or ends within a minute");
        match next {
            None => return seen,
            Some(Err(s)) => {
                seen.error = Some(s);
                return seen;
            }
            Some(Ok(m)) => match m.msg.expect("a message carries something") {
                Msg::Update(u) => {
                    seen.seqs.extend(u.frames.iter().map(|f| f.seq));
                    seen.updates.push(u);
                    if stop(&seen) {
                        return seen;
                    }
                }
                Msg::Summary(s) => {
                    assert!(seen.summary.is_none(), "one summary");
                    seen.summary = Some(s);
                }
            },
        }
    }
}

/// The seqs the gateway was answered for, from its angle batches.
fn answered(batches: &[pb::AngleBatch]) -> Vec<u64> {
    batches
        .iter()
        .flat_map(|b| b.frames.iter().map(|f| f.seq))
        .collect()
}

/// Opens a session of `patient` with its first frames; the open stream
/// and the first answer.
async fn open_with(
    app: &TestApp,
    patient: &str,
    frames: &[pb::ImuFrame],
) -> (
    tokio::sync::mpsc::Sender<pb::JointAnglesRequest>,
    tonic::Streaming<pb::JointAnglesResponse>,
    pb::AngleBatch,
) {
    let (tx, mut stream) = open_stream_on(app.client.clone(), session_start(patient)).await;
    tx.send(frames_request(frames.to_vec())).await.unwrap();
    let first = next_batch(&mut stream).await;
    (tx, stream, first)
}

/// Streams `frames` in batches of `batch` on an open session, a pause
/// between batches; returns the answers and the summary.
async fn stream_rest(
    tx: tokio::sync::mpsc::Sender<pb::JointAnglesRequest>,
    stream: &mut tonic::Streaming<pb::JointAnglesResponse>,
    frames: &[pb::ImuFrame],
    batch: usize,
    pause: Duration,
) -> (Vec<pb::AngleBatch>, pb::SessionSummary) {
    let mut out = Vec::new();
    for c in frames.chunks(batch) {
        tx.send(frames_request(c.to_vec())).await.unwrap();
        out.push(next_batch(stream).await);
        tokio::time::sleep(pause).await;
    }
    drop(tx);
    match stream.next().await.unwrap().unwrap().msg {
        Some(Out::Summary(s)) => (out, *s),
        other => panic!("expected the summary, got {other:?}"),
    }
}

async fn a_watcher_at_the_streams_rate_sees_every_answered_frame(b: Backend) {
    let Some(app) = spawn_app(b).await else {
        return;
    };
    let rec = fixture(FIXTURE);
    calibrate_on(&app, "p-watch", &rec).await;
    let frames = looped(&rec, 1500);
    let (tx, mut stream, first) = open_with(&app, "p-watch", &frames[..10]).await;
    let id = first.session_id.clone();
    // One watcher from the first seq at the stream's rate, one at the
    // default rate from the last 2 s, one that asks for 15 Hz.
    let mut all = watch(&app, &id, Some(RATE_HZ), Some(1)).await.unwrap();
    let mut live = watch(&app, &id, None, None).await.unwrap();
    let mut slow = watch(&app, &id, Some(15), Some(1)).await.unwrap();
    let readers = tokio::spawn(async move {
        (
            read_watch(&mut all, |_| false).await,
            read_watch(&mut live, |_| false).await,
            read_watch(&mut slow, |_| false).await,
        )
    });
    let (mut batches, summary) =
        stream_rest(tx, &mut stream, &frames[10..], 20, Duration::from_millis(5)).await;
    batches.insert(0, first);
    let sent = answered(&batches);
    assert_eq!(sent.len(), 1500);
    let (all, live, slow) = readers.await.unwrap();
    assert_eq!(all.seqs, sent, "every answered frame, in order, once");
    assert!(all.error.is_none(), "{:?}", all.error);
    assert_eq!(all.updates.iter().map(|u| u.frames_skipped).max(), Some(0));
    let got = all.summary.expect("the summary at the end");
    assert_eq!(got, summary, "the gateway's summary");
    assert_eq!(got.status, pb::SessionStatus::Completed as i32);
    // No update spans 100 ms of frame time or more.
    for u in &all.updates {
        if let (Some(a), Some(z)) = (u.frames.first(), u.frames.last()) {
            assert!(z.timestamp_us - a.timestamp_us < 100_000);
        }
    }
    // From the last 2 s on: a run of seqs without a gap to the end.
    let (first_live, last_live) = (live.seqs[0], *live.seqs.last().unwrap());
    // (At 30 Hz the last frame sent is the last or the one before.)
    assert!(last_live >= 1499, "{last_live}");
    assert!(
        first_live <= 10 + 1,
        "started within the first batches: {first_live}"
    );
    // At 30 Hz of a 60 Hz stream: every other frame.
    assert!(
        live.seqs.windows(2).all(|w| w[1] - w[0] == 2),
        "{:?}",
        &live.seqs[..10]
    );
    assert_eq!(live.summary.as_ref(), Some(&summary));
    // 15 Hz: every fourth frame of the 25 s.
    assert!(
        (375..=376).contains(&slow.seqs.len()),
        "{}",
        slow.seqs.len()
    );
    assert!(slow.seqs.windows(2).all(|w| w[1] - w[0] == 4));
    app.finish().await;
}

async fn a_watch_resumed_from_seq_has_no_gap_and_no_duplicate(b: Backend) {
    // Checkpoints every 50 frames: the resumed watch reads stored frames,
    // then the unsaved ones, then live ones.
    let config = ServerConfig {
        checkpoint_frames: 50,
        ..ServerConfig::default()
    };
    let Some(app) = spawn_app_with(b, config).await else {
        return;
    };
    let rec = fixture(FIXTURE);
    calibrate_on(&app, "p-rewatch", &rec).await;
    let frames = looped(&rec, 1200);
    let (tx, mut stream, first) = open_with(&app, "p-rewatch", &frames[..10]).await;
    let id = first.session_id.clone();
    let mut c = app.client.clone();
    let watcher = tokio::spawn({
        let id = id.clone();
        async move {
            let (mut seqs, mut summary) = (Vec::new(), None);
            let mut from = Some(1);
            // Three watches one after the other, each dropped after a few
            // updates and the next from the seq after the last seen; the
            // fourth to the end.
            for round in 0..4 {
                let mut w = c
                    .watch_session(pb::WatchSessionRequest {
                        session_id: id.clone(),
                        max_rate_hz: Some(RATE_HZ),
                        from_seq: from,
                    })
                    .await
                    .unwrap()
                    .into_inner();
                let seen = read_watch(&mut w, |s| round < 3 && s.updates.len() >= 15).await;
                seqs.extend(seen.seqs.iter().copied());
                from = seqs.last().map(|l| l + 1);
                summary = seen.summary;
                tokio::time::sleep(Duration::from_millis(300)).await;
            }
            (seqs, summary)
        }
    });
    let (mut batches, summary) = stream_rest(
        tx,
        &mut stream,
        &frames[10..],
        10,
        Duration::from_millis(10),
    )
    .await;
    batches.insert(0, first);
    let (seqs, end) = watcher.await.unwrap();
    assert_eq!(seqs, answered(&batches), "no gap and no duplicate");
    assert_eq!(end, Some(summary));
    app.finish().await;
}

async fn bad_watches_name_their_field(b: Backend) {
    let Some(app) = spawn_app(b).await else {
        return;
    };
    let rec = fixture(FIXTURE);
    calibrate_on(&app, "p-badwatch", &rec).await;
    let batches: Vec<_> = imu_frames(&rec, 0..100)
        .chunks(50)
        .map(<[_]>::to_vec)
        .collect();
    let (_, summary) = run_session(&app, session_start("p-badwatch"), batches)
        .await
        .unwrap();
    let id = summary.session_id;
    let field = |s: &tonic::Status| {
        use tonic_types::StatusExt;
        s.get_details_error_info()
            .and_then(|i| i.metadata.get("field").cloned())
    };
    for rate in [0, 1001] {
        let e = watch(&app, &id, Some(rate), None).await.unwrap_err();
        assert_eq!(e.code(), Code::InvalidArgument, "{rate}");
        assert_eq!(field(&e).as_deref(), Some("max_rate_hz"));
    }
    let e = watch(&app, "", None, None).await.unwrap_err();
    assert_eq!(
        (e.code(), field(&e).as_deref()),
        (Code::InvalidArgument, Some("session_id"))
    );
    // 100 frames: from_seq 101 is the end, 102 beyond it.
    let e = watch(&app, &id, None, Some(102)).await.unwrap_err();
    assert_eq!(e.code(), Code::OutOfRange);
    assert_eq!(Reason::of(&e), Some(Reason::SeqOutOfRange));
    assert_eq!(field(&e).as_deref(), Some("from_seq"));
    let mut end = watch(&app, &id, None, Some(101)).await.unwrap();
    let seen = read_watch(&mut end, |_| false).await;
    assert!(seen.seqs.is_empty());
    assert_eq!(seen.summary.map(|s| s.frames_accepted), Some(100));
    // A missing session, and the audit log: one row per watch.
    let missing = watch(&app, "no-such-session", None, None)
        .await
        .unwrap_err();
    assert_eq!(missing.code(), Code::NotFound);
    assert_eq!(Reason::of(&missing), Some(Reason::SessionNotFound));
    let audit = app
        .client
        .clone()
        .list_audit_events(pb::ListAuditEventsRequest {
            page_size: 100,
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner();
    let watches: Vec<_> = audit
        .events
        .iter()
        .filter(|e| e.rpc == "WatchSession")
        .collect();
    // 0, 1001, "", 102, 101, missing.
    assert_eq!(watches.len(), 6);
    let ok: Vec<_> = watches.iter().filter(|e| e.outcome == 0).collect();
    assert_eq!(ok.len(), 1);
    assert_eq!(ok[0].session_id, id);
    assert_eq!(ok[0].patient_id, "p-badwatch");
    assert_eq!(ok[0].action, "read");
    app.finish().await;
}

both_backends!(
    a_watcher_at_the_streams_rate_sees_every_answered_frame,
    a_watch_resumed_from_seq_has_no_gap_and_no_duplicate,
    bad_watches_name_their_field,
);
