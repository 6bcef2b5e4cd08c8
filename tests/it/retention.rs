//! Frame retention with the servers' clock moved forward: the frames of
//! sessions that ended more than N days ago are deleted by two servers'
//! jobs on one database (their deleted-frames counts add up to the frames
//! that were stored), their summaries and progress stay as they were, a
//! new session is untouched, and what needed the frames says
//! FRAMES_EXPIRED: the angles, the watch, the FHIR curves, a resume.

use common::app::{Backend, fresh_database, spawn_app_on, until_interrupted};
use common::both_backends;
use common::proxy::Proxy;
use common::wire::{
    calibrate_on, frames_request, imu_frames, next_batch, open_stream_on, run_session,
};
use gaitq::grpc::api::Reason;
use gaitq::grpc::client::requests;
use gaitq::grpc::pb;
use gaitq::grpc::server::ServerConfig;
use gaitq::live::retention::Retention;
use gaitq::sim::{SimOptions, simulate};
use gaitq::storage::{DatabaseUrl, Lease, Store};
use gaitq::sys::clock::Clock;
use std::time::Duration;
use tonic::Code;

const DAY_US: i64 = 86_400_000_000;
const T0: i64 = 1_780_000_000_000_000;

fn expired(s: &tonic::Status) -> bool {
    s.code() == Code::FailedPrecondition && Reason::of(s) == Some(Reason::FramesExpired)
}

async fn old_frames_go_and_their_summaries_stay(b: Backend) {
    let file = crate::process::tmp(&format!("retention-{}.db", uuid::Uuid::new_v4().simple()));
    let Some((url, pg)) = fresh_database(b, &format!("sqlite://{}?mode=rwc", file.display())).await
    else {
        return;
    };
    let clock = Clock::manual(T0);
    let policy = Retention {
        days: 30,
        interval: Duration::from_millis(100),
    };
    let server = |owner: &'static str| {
        let url = url.clone();
        let clock = clock.clone();
        async move {
            let store = Store::connect(&DatabaseUrl::new(url)).await.unwrap();
            store.migrate().await.unwrap();
            let store = store.with_lease(Lease {
                owner: owner.into(),
                ..Lease::default()
            });
            let config = ServerConfig {
                clock,
                retention: Some(policy),
                ..ServerConfig::default()
            };
            (store, config)
        }
    };
    let (store_a, config_a) = server("server-a").await;
    let (store_b, config_b) = server("server-b").await;
    let (metrics_a, metrics_b) = (config_a.metrics.clone(), config_b.metrics.clone());
    let a = spawn_app_on(store_a, pg, config_a).await;
    let b_app = spawn_app_on(store_b, None, config_b).await;

    // Three sessions and an interrupted one on day 0.
    let rec = simulate(&SimOptions {
        duration_s: 6.0,
        ..SimOptions::default()
    })
    .recording;
    calibrate_on(&a, "p-old", &rec).await;
    let batches: Vec<Vec<pb::ImuFrame>> = imu_frames(&rec, 0..rec.len())
        .chunks(100)
        .map(<[_]>::to_vec)
        .collect();
    let mut old = Vec::new();
    for _ in 0..3 {
        let start = requests::session_start("p-old", "walk", None);
        let (_, summary) = run_session(&a, start, batches.clone()).await.unwrap();
        old.push(summary);
    }
    // Its connection cut: interrupted (a closed request stream would
    // complete it).
    let proxy = Proxy::start(a.addr).await;
    let (tx, mut stream) = open_stream_on(
        proxy.client().await,
        requests::session_start("p-old", "cut", None),
    )
    .await;
    tx.send(frames_request(imu_frames(&rec, 0..100)))
        .await
        .unwrap();
    let cut = next_batch(&mut stream).await.session_id;
    proxy.cut();
    drop((tx, stream));
    until_interrupted(&a.store, &cut).await;
    let mut c = a.client.clone();
    let get = |id: String| pb::GetSessionRequest { session_id: id };
    let stored: u64 = old.iter().map(|s| s.frames_accepted).sum::<u64>()
        + c.get_session(get(cut.clone()))
            .await
            .unwrap()
            .into_inner()
            .frames_accepted;
    let progress = |until: &str| pb::GetPatientProgressRequest {
        patient_id: "p-old".into(),
        until: Some(until.into()),
        ..Default::default()
    };
    let day_1 = gaitq::sys::clock::rfc3339(T0 + DAY_US);
    let progress_before = c
        .get_patient_progress(progress(&day_1))
        .await
        .unwrap()
        .into_inner();
    let mut summaries_before = Vec::new();
    for s in &old {
        summaries_before.push(
            c.get_session(get(s.session_id.clone()))
                .await
                .unwrap()
                .into_inner(),
        );
    }
    // 29 days on: nothing is old enough.
    clock.set(T0 + 29 * DAY_US);
    tokio::time::sleep(policy.interval * 4).await;
    assert_eq!(
        metrics_a.retention_frames_deleted.get() + metrics_b.retention_frames_deleted.get(),
        0
    );
    // 31 days on, and a new session that day.
    clock.set(T0 + 31 * DAY_US);
    let (_, new) = run_session(
        &a,
        requests::session_start("p-old", "new", None),
        batches.clone(),
    )
    .await
    .unwrap();
    let mut deleted = 0;
    for _ in 0..200 {
        deleted =
            metrics_a.retention_frames_deleted.get() + metrics_b.retention_frames_deleted.get();
        if deleted >= stored {
            break;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    tokio::time::sleep(policy.interval * 3).await;
    let (by_a, by_b) = (
        metrics_a.retention_frames_deleted.get(),
        metrics_b.retention_frames_deleted.get(),
    );
    assert_eq!(
        by_a + by_b,
        stored,
        "a deleted {by_a}, b {by_b}; {stored} were stored"
    );
    assert_eq!(deleted, stored);
    assert_eq!(
        metrics_a.retention_sessions_expired.get() + metrics_b.retention_sessions_expired.get(),
        4
    );
    eprintln!("retention: server a deleted {by_a} frames, server b {by_b}, of {stored}");

    let mut cb = b_app.client.clone();
    for s in &summaries_before {
        // The summary as it was, from either server.
        let now = cb
            .get_session(get(s.session_id.clone()))
            .await
            .unwrap()
            .into_inner();
        assert_eq!(&now, s);
        let angles = cb
            .get_session_angles(pb::GetSessionAnglesRequest {
                session_id: s.session_id.clone(),
            })
            .await
            .expect_err("the frames are gone");
        assert!(expired(&angles), "{angles:?}");
        let watch = cb
            .watch_session(pb::WatchSessionRequest {
                session_id: s.session_id.clone(),
                ..Default::default()
            })
            .await
            .expect_err("nothing to watch");
        assert!(expired(&watch), "{watch:?}");
        let fhir = |curves| pb::ExportSessionFhirRequest {
            session_id: s.session_id.clone(),
            curves,
            ..Default::default()
        };
        assert!(expired(
            &cb.export_session_fhir(fhir(true)).await.unwrap_err()
        ));
        cb.export_session_fhir(fhir(false)).await.unwrap();
    }
    let progress_after = cb
        .get_patient_progress(progress(&day_1))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(progress_after, progress_before);
    // The interrupted session cannot be resumed.
    let resume = requests::session_start("p-old", "cut", Some(cut.clone()));
    let refused = run_session(&a, resume, batches[..1].to_vec())
        .await
        .unwrap_err();
    assert!(expired(&refused), "{refused:?}");
    // The new session keeps its frames.
    let mut frames = 0;
    let mut s = cb
        .get_session_angles(pb::GetSessionAnglesRequest {
            session_id: new.session_id.clone(),
        })
        .await
        .unwrap()
        .into_inner();
    while let Some(batch) = s.message().await.unwrap() {
        frames += batch.frames.len() as u64;
    }
    assert_eq!(frames, new.frames_accepted);
    if b == Backend::Sqlite {
        // The freed pages went back to the file system.
        let db = sqlx::AnyPool::connect(&format!("sqlite://{}", file.display()))
            .await
            .unwrap();
        let free: i64 = sqlx::query_scalar("PRAGMA freelist_count")
            .fetch_one(&db)
            .await
            .unwrap();
        assert_eq!(free, 0);
        db.close().await;
    }
    b_app.finish().await;
    a.finish().await;
}

both_backends!(old_frames_go_and_their_summaries_stay);
