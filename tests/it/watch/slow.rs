//! A watcher that never reads: it is ended as too slow, what the server
//! holds for it stays bounded, and the gateway is answered throughout.
use super::*;
use gaitq::grpc::pb::gait_service_client::GaitServiceClient;
use gaitq::sys::metrics::Metrics;
use std::sync::Arc;
use tonic::transport::Endpoint;

async fn a_watcher_that_never_reads_is_ended_as_too_slow(b: Backend) {
    let metrics = Arc::new(Metrics::new());
    let config = ServerConfig {
        metrics: metrics.clone(),
        ..ServerConfig::default()
    };
    let Some(app) = spawn_app_with(b, config).await else {
        return;
    };
    let rec = fixture(FIXTURE);
    calibrate_on(&app, "p-stall", &rec).await;
    let frames = looped(&rec, 30_000);
    let (tx, mut stream) = open_stream_on(app.client.clone(), session_start("p-stall")).await;
    tx.send(frames_request(frames[..100].to_vec()))
        .await
        .unwrap();
    let id = next_batch(&mut stream).await.session_id;
    // The watcher's connection takes 16 KB before its reader must read,
    // and it never does.
    let channel = Endpoint::from_shared(format!("http://{}", app.addr))
        .unwrap()
        .initial_stream_window_size(16 * 1024)
        .initial_connection_window_size(16 * 1024)
        .connect()
        .await
        .unwrap();
    let mut stalled = GaitServiceClient::new(channel)
        .watch_session(pb::WatchSessionRequest {
            session_id: id.clone(),
            max_rate_hz: Some(1000),
            from_seq: Some(1),
        })
        .await
        .unwrap()
        .into_inner();
    // The gateway goes on, a batch every 100 ms, until the watcher has
    // been ended and five batches more.
    let (mut sent, mut answered) = (100, 100);
    let mut most_queued = 0;
    let mut after = None;
    for c in frames[100..].chunks(100) {
        tx.send(frames_request(c.to_vec())).await.unwrap();
        sent += c.len();
        let b = next_batch(&mut stream).await;
        answered += b.frames.len();
        most_queued = most_queued.max(metrics.watch_queued_frames.get());
        if metrics.watchers_too_slow.get() == 1 {
            let left = after.get_or_insert(5);
            *left -= 1;
            if *left == 0 {
                break;
            }
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    assert_eq!(
        after,
        Some(0),
        "ended as too slow while the gateway streamed"
    );
    drop(tx);
    match stream.next().await.unwrap().unwrap().msg {
        Some(Out::Summary(s)) => assert_eq!(s.frames_accepted as usize, answered),
        other => panic!("expected the summary, got {other:?}"),
    }
    // Every frame was answered: the watcher held none of them up.
    assert_eq!(answered, sent);
    // At most its queue of 4 updates (each 100 ms: 6 frames at 60 Hz).
    assert!(
        most_queued <= 24,
        "{most_queued} frames queued for one watcher"
    );
    let sent = metrics.watch_frames_sent.get();
    assert!(
        sent < 1000,
        "{sent} frames taken by the transport of a watcher that reads nothing"
    );
    // When it reads at last: what was queued, then the reason.
    let seen = read_watch(&mut stalled, |_| false).await;
    let e = seen.error.expect("ended with an error");
    assert_eq!(e.code(), Code::ResourceExhausted);
    assert_eq!(Reason::of(&e), Some(Reason::WatcherTooSlow));
    assert_eq!(seen.seqs, (1..=seen.seqs.len() as u64).collect::<Vec<_>>());
    assert!(seen.summary.is_none());
    drop(stalled);
    eventually("the watcher's queue to be let go", || async {
        metrics.watch_queued_frames.get() == 0 && metrics.watchers_open.get() == 0
    })
    .await;
    app.finish().await;
}

both_backends!(a_watcher_that_never_reads_is_ended_as_too_slow);
