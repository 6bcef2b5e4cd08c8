//! PostgreSQL stopped and started under live streams, for real
//! (`pg_ctlcluster`): the streams go on answering, calls that need the
//! database get UNAVAILABLE, and once it is back every session completes
//! with every frame stored exactly once, without a restart of gaitq. A
//! binary of its own, so that no other test runs while the database is
//! down.

mod disk;

use common::app::{Backend, spawn_app_with};
use gaitq::grpc::api::Reason;
use gaitq::grpc::client::{ReplayOptions, replay};
use gaitq::grpc::pb;
use gaitq::grpc::server::ServerConfig;
use gaitq::session::SessionStatus;
use std::process::Command;
use std::sync::Arc;
use std::time::Duration;

/// Live streams through the outage.
const STREAMS: usize = 50;

/// The machine's PostgreSQL cluster, started again when dropped (a failed
/// assertion must not leave it down).
struct Cluster(String);

impl Cluster {
    fn find() -> Option<Cluster> {
        let version = std::fs::read_dir("/etc/postgresql")
            .ok()?
            .filter_map(|e| e.ok()?.file_name().into_string().ok())
            .next()?;
        Command::new("pg_ctlcluster").arg("--help").output().ok()?;
        Some(Cluster(version))
    }

    fn ctl(&self, action: &str) {
        let ok = Command::new("pg_ctlcluster")
            .args(["--skip-systemctl-redirect", &self.0, "main", action])
            .status()
            .map(|s| s.success())
            .unwrap_or(false);
        assert!(ok, "pg_ctlcluster {action} failed");
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = Command::new("pg_ctlcluster")
            .args(["--skip-systemctl-redirect", &self.0, "main", "start"])
            .status();
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn postgres_stopped_and_started_under_live_streams_loses_nothing() {
    // The server's warnings show with a failure.
    let _ = tracing_subscriber::fmt()
        .with_env_filter("warn")
        .with_test_writer()
        .try_init();
    let Some(cluster) = Cluster::find() else {
        eprintln!("note: skipped: no pg_ctlcluster and /etc/postgresql on this machine");
        return;
    };
    let config = ServerConfig {
        checkpoint_interval: Duration::from_millis(300),
        ..ServerConfig::default()
    };
    let Some(app) = spawn_app_with(Backend::Postgres, config).await else {
        return;
    };
    let sim = gaitq::sim::simulate(&gaitq::sim::SimOptions {
        duration_s: 12.0,
        ..Default::default()
    });
    let rec = Arc::new(sim.recording);
    let total = rec.len() as u64;
    let mut gateways = tokio::task::JoinSet::new();
    for i in 0..STREAMS {
        let opt = ReplayOptions {
            label: "outage".into(),
            batch: 6,
            // Real time: ten seconds of frames after the two-second N-pose.
            speed: 1.0,
            ..common::wire::gateway(
                format!("http://{}", app.addr),
                &format!("p-outage-{i}"),
                &rec,
            )
        };
        let rec = rec.clone();
        gateways.spawn(async move { (i, replay(&opt, &rec, |_| {}).await) });
    }
    // Streams under way (each calibrated and sending), then the outage.
    tokio::time::sleep(Duration::from_secs(4)).await;
    cluster.ctl("stop");
    // A read needs the database: UNAVAILABLE with its reason, not INTERNAL.
    let mut client = app.client.clone();
    let e = client
        .get_session(pb::GetSessionRequest {
            session_id: "s-any".into(),
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), tonic::Code::Unavailable, "{e:?}");
    assert_eq!(
        Reason::of(&e).map(Reason::as_str),
        Some("STORAGE_UNAVAILABLE")
    );
    tokio::time::sleep(Duration::from_secs(2)).await;
    cluster.ctl("start");
    let mut done = 0;
    while let Some(r) = tokio::time::timeout(Duration::from_secs(120), gateways.join_next())
        .await
        .expect("the gateways finished")
    {
        let (i, outcome) = r.unwrap();
        let outcome = outcome.unwrap_or_else(|e| panic!("gateway {i}: {e}"));
        let s = outcome.summary.unwrap();
        assert_eq!(s.status, Some(SessionStatus::Completed), "gateway {i}");
        assert_eq!(s.frames_accepted, total, "gateway {i}");
        common::app::assert_every_frame_once(
            &app.store,
            &s.session_id,
            total,
            &format!("gateway {i}"),
        )
        .await;
        done += 1;
    }
    assert_eq!(done, STREAMS);
    // And the server answers reads again by itself.
    let e = client
        .get_session(pb::GetSessionRequest {
            session_id: "s-any".into(),
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), tonic::Code::NotFound);
    app.finish().await;
}
