//! Crash safety with real processes and real signals: the server is
//! killed with SIGKILL at random points of streamed sessions (in a
//! checkpoint, between two, in the final save), restarted on the same
//! address, and the gateway resumes after the durable watermark. Every
//! session ends completed, holding seqs 1..N exactly once.

use crate::process::free_port;
use common::app::{Backend, fresh_database};
use gaitq::grpc::client::{ReplayOptions, replay};
use gaitq::session::SessionStatus;
use gaitq::storage::{DatabaseUrl, Store};
use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

/// Sessions per backend, and kills per session: 20 kill points.
const SESSIONS: usize = 4;
const KILLS_PER_SESSION: usize = 5;

/// A `gaitq serve` process on `port`, with short checkpoints.
struct Server {
    child: Child,
}

impl Server {
    fn start(url: &str, port: u16) -> Server {
        let mut child = crate::process::command()
            .args(["serve", "--listen", &format!("127.0.0.1:{port}")])
            .args(["--database", url, "--server-id", "fault-server"])
            .args(["--checkpoint-seconds", "0.2", "--drain-seconds", "1"])
            .env("RUST_LOG", "warn,gaitq::grpc::server=info")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let stderr = child.stderr.take().unwrap();
        let mut lines = BufReader::new(stderr).lines();
        let up = lines
            .by_ref()
            .map_while(Result::ok)
            .any(|l| l.contains("gaitq serving"));
        assert!(up, "the server did not come up");
        // Keep draining its stderr so it never blocks on a full pipe; what
        // went wrong goes to the test's output.
        std::thread::spawn(move || {
            for l in lines.map_while(Result::ok) {
                if l.contains("ERROR") {
                    eprintln!("server: {l}");
                }
            }
        });
        Server { child }
    }

    fn kill(mut self) {
        let killed = Command::new("kill")
            .args(["-KILL", &self.child.id().to_string()])
            .status()
            .unwrap();
        assert!(killed.success());
        let _ = self.child.wait();
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

async fn sigkill_at_random_points_loses_nothing(b: Backend) {
    let file = std::env::temp_dir().join(format!("gaitq-faults-{}.db", uuid::Uuid::new_v4()));
    let Some((url, pg)) = fresh_database(b, &format!("sqlite://{}", file.display())).await else {
        return;
    };
    let port = free_port();
    let sim = gaitq::sim::simulate(&gaitq::sim::SimOptions {
        duration_s: 14.0,
        ..Default::default()
    });
    let rec = Arc::new(sim.recording);
    let total = rec.len() as u64;
    let mut rng = gaitq::sim::Rng::new(2026);
    let mut server = Some(Server::start(&url, port));
    let mut kills = 0;
    for n in 0..SESSIONS {
        let patient = format!("p-fault-{n}");
        let opt = ReplayOptions {
            label: "fault".into(),
            batch: 12,
            // Four times real time: a session streams for about 3.5 s.
            speed: 4.0,
            max_retries: 30,
            ..common::wire::gateway(format!("http://127.0.0.1:{port}"), &patient, &rec)
        };
        let answered = Arc::new(AtomicU64::new(0));
        let seen = answered.clone();
        let rec2 = rec.clone();
        let gateway = tokio::spawn(async move {
            replay(&opt, &rec2, move |k| seen.store(k, Ordering::Relaxed)).await
        });
        // Kill points spread over the stream, the last one near its end
        // (the final save).
        let mut marks: Vec<u64> = (0..KILLS_PER_SESSION)
            .map(|k| {
                let lo = total * k as u64 / KILLS_PER_SESSION as u64;
                let hi = total * (k as u64 + 1) / KILLS_PER_SESSION as u64;
                lo + (rng.unit() * (hi - lo) as f64) as u64
            })
            .collect();
        marks[KILLS_PER_SESSION - 1] = total - 1 - (rng.unit() * 12.0) as u64;
        for mark in marks {
            // Bounded: the gateway must get there within 30 s.
            for _ in 0..3000 {
                if answered.load(Ordering::Relaxed) >= mark || gateway.is_finished() {
                    break;
                }
                tokio::time::sleep(Duration::from_millis(10)).await;
            }
            if gateway.is_finished() {
                break;
            }
            // A random moment within the next 200 ms (a checkpoint's period).
            tokio::time::sleep(Duration::from_millis((rng.unit() * 200.0) as u64)).await;
            server.take().unwrap().kill();
            kills += 1;
            server = Some(Server::start(&url, port));
        }
        let outcome = tokio::time::timeout(Duration::from_secs(120), gateway)
            .await
            .expect("the gateway finished")
            .unwrap()
            .expect("the gateway completed its session");
        let summary = outcome.summary.unwrap();
        assert_eq!(summary.status, Some(SessionStatus::Completed));
        assert_eq!(summary.frames_accepted, total, "{patient}");
        // What is stored: one session, seqs 1..N, each once.
        let store = Store::connect(&DatabaseUrl::new(url.clone()))
            .await
            .unwrap();
        let sessions = store.list_sessions(&patient, 10, None).await.unwrap();
        assert_eq!(sessions.len(), 1, "one session for {patient}");
        common::app::assert_every_frame_once(&store, &summary.session_id, total, &patient).await;
        assert_eq!(sessions[0].state.gate.seen().ranges(), &[(1, total)]);
        store.close().await;
    }
    assert!(kills >= SESSIONS * (KILLS_PER_SESSION - 1), "{kills} kills");
    drop(server);
    if let Some((base, name)) = pg {
        common::app::drop_database(&base, &name).await;
    }
    let _ = std::fs::remove_file(&file);
}

common::both_backends!(sigkill_at_random_points_loses_nothing);
