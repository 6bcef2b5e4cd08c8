//! Several servers, one PostgreSQL: three `gaitq serve` processes behind a
//! TCP proxy that spreads connections over them; one is killed with
//! SIGKILL in the middle of 30 live sessions, and every session ends
//! completed on the other two with every frame exactly once.

use crate::process::free_port;
use common::app::{Backend, fresh_database};
use gaitq::grpc::client::{ReplayOptions, replay};
use gaitq::session::SessionStatus;
use gaitq::storage::{DatabaseUrl, Store};
use std::io::{BufRead, BufReader};
use std::net::SocketAddr;
use std::process::{Child, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;

const SESSIONS: usize = 30;

/// A `gaitq serve` process on `url` (2-s leases, saves every 0.3 s),
/// once it serves.
pub(crate) fn start_server(url: &str, port: u16, id: &str) -> Child {
    start_server_with(url, port, id, &[])
}

/// The same with `extra` arguments (TLS, say).
pub(crate) fn start_server_with(url: &str, port: u16, id: &str, extra: &[String]) -> Child {
    let mut child = crate::process::command()
        .args(["serve", "--listen", &format!("127.0.0.1:{port}")])
        .args(["--database", url, "--server-id", id, "--lease-seconds", "2"])
        .args(["--checkpoint-seconds", "0.3"])
        .args(extra)
        .env("RUST_LOG", "warn,gaitq::grpc::server=info")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
    assert!(
        lines
            .by_ref()
            .map_while(Result::ok)
            .any(|l| l.contains("gaitq serving")),
        "server {id} did not come up"
    );
    let who = id.to_owned();
    std::thread::spawn(move || {
        for l in lines.map_while(Result::ok) {
            if l.contains("relay") {
                eprintln!("[{who}] {l}");
            }
        }
    });
    child
}

/// Accepts on `listener` and forwards each connection to the next backend
/// in turn that answers (a dead one is skipped), as an L4 balancer would.
async fn spread(listener: tokio::net::TcpListener, backends: Vec<SocketAddr>) {
    let next = Arc::new(AtomicUsize::new(0));
    while let Ok((mut inbound, _)) = listener.accept().await {
        let (backends, next) = (backends.clone(), next.clone());
        tokio::spawn(async move {
            let first = next.fetch_add(1, Ordering::Relaxed);
            for k in 0..backends.len() {
                let target = backends[(first + k) % backends.len()];
                if let Ok(mut out) = tokio::net::TcpStream::connect(target).await {
                    let _ = tokio::io::copy_bidirectional(&mut inbound, &mut out).await;
                    return;
                }
            }
        });
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn three_servers_one_killed_every_session_completes_on_the_others() {
    let Some((url, pg)) = fresh_database(Backend::Postgres, "").await else {
        return;
    };
    let ports: Vec<u16> = (0..3).map(|_| free_port()).collect();
    let mut servers: Vec<Option<Child>> = ports
        .iter()
        .enumerate()
        .map(|(i, p)| Some(start_server(&url, *p, &format!("node-{i}"))))
        .collect();
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let proxy_addr = listener.local_addr().unwrap();
    let backends = ports
        .iter()
        .map(|p| SocketAddr::from(([127, 0, 0, 1], *p)))
        .collect();
    let proxy = tokio::spawn(spread(listener, backends));
    let sim = gaitq::sim::simulate(&gaitq::sim::SimOptions {
        duration_s: 12.0,
        ..Default::default()
    });
    let rec = Arc::new(sim.recording);
    let total = rec.len() as u64;
    let mut gateways = tokio::task::JoinSet::new();
    for i in 0..SESSIONS {
        let opt = ReplayOptions {
            label: "cluster".into(),
            speed: 2.0,
            max_retries: 20,
            ..common::wire::gateway(format!("http://{proxy_addr}"), &format!("p-node-{i}"), &rec)
        };
        let rec = rec.clone();
        gateways.spawn(async move { (i, replay(&opt, &rec, |_| {}).await) });
    }
    tokio::time::sleep(Duration::from_secs(3)).await;
    let mut victim = servers[1].take().unwrap();
    crate::process::sigkill(&mut victim);
    let mut resumed = 0;
    while let Some(r) = tokio::time::timeout(Duration::from_secs(120), gateways.join_next())
        .await
        .expect("the gateways finished")
    {
        let (i, outcome) = r.unwrap();
        let outcome = outcome.unwrap_or_else(|e| panic!("gateway {i}: {e}"));
        resumed += usize::from(outcome.reconnects > 0);
        let s = outcome.summary.unwrap();
        assert_eq!(s.status, Some(SessionStatus::Completed), "gateway {i}");
        assert_eq!(s.frames_accepted, total, "gateway {i}");
    }
    // The sessions the killed server had moved to the others.
    assert!(resumed >= 1, "no session was on the killed server");
    let store = Store::connect(&DatabaseUrl::new(url.clone()))
        .await
        .unwrap();
    for i in 0..SESSIONS {
        let sessions = store
            .list_sessions(&format!("p-node-{i}"), 10, None)
            .await
            .unwrap();
        assert_eq!(sessions.len(), 1);
        common::app::assert_every_frame_once(
            &store,
            &sessions[0].session_id,
            total,
            &format!("p-node-{i}"),
        )
        .await;
    }
    store.close().await;
    proxy.abort();
    for s in servers.iter_mut().flatten() {
        let _ = s.kill();
        let _ = s.wait();
    }
    if let Some((base, name)) = pg {
        common::app::drop_database(&base, &name).await;
    }
    eprintln!("cluster: {resumed} of {SESSIONS} sessions resumed on another server");
}
