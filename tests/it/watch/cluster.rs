//! Watching from any replica: three `gaitq serve` processes on one
//! PostgreSQL; the gateway streams to A, therapists watch on B and C
//! (relayed from A); A is killed with SIGKILL and the gateway resumes on
//! C. Every watcher ends with the session's summary, having seen every
//! seq once but those it was told it skipped. Once in plaintext, once
//! with TLS, tokens and certificates: the gateway's client certificate,
//! the therapists' tokens, and the servers relaying to each other with
//! their server identity over mutual TLS.

use super::*;
use crate::cluster::start_server_with;
use crate::process::free_port;
use crate::security::{ISSUER, Pki};
use gaitq::grpc::client::{Credentials, GaitClient, ReplayOptions, connect, replay};
use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Forwards every connection to `first` while `first_up`, else to `then`:
/// the gateway's balancer, which moves it to C once A is dead.
async fn failover(
    listener: tokio::net::TcpListener,
    first: SocketAddr,
    then: SocketAddr,
    first_up: Arc<AtomicBool>,
) {
    while let Ok((mut inbound, _)) = listener.accept().await {
        let target = if first_up.load(Ordering::SeqCst) {
            first
        } else {
            then
        };
        tokio::spawn(async move {
            if let Ok(mut out) = tokio::net::TcpStream::connect(target).await {
                let _ = tokio::io::copy_bidirectional(&mut inbound, &mut out).await;
            }
        });
    }
}

/// How the test reaches the servers: plaintext, or TLS with the test's CA.
struct Reach {
    pki: Option<Pki>,
}

impl Reach {
    fn url(&self, port: u16) -> String {
        match self.pki {
            Some(_) => format!("https://localhost:{port}"),
            None => format!("http://127.0.0.1:{port}"),
        }
    }

    /// A therapist's credentials (a clinic-a token with gaitq.read).
    fn therapist(&self) -> Credentials {
        self.pki.as_ref().map_or_else(Credentials::default, |p| {
            p.credentials(Some(p.token("clinic-a", "gaitq.read", 600)), None)
        })
    }

    /// The gateway's: its client certificate.
    fn gateway(&self) -> Credentials {
        self.pki.as_ref().map_or_else(Credentials::default, |p| {
            let cert =
                p.ca.client("spiffe://clinics.test/tenant/clinic-a/gateway/gw-1", None)
                    .unwrap();
            p.credentials(None, Some(&cert))
        })
    }

    /// `serve`'s TLS and authentication arguments.
    fn serve_args(&self) -> Vec<String> {
        let Some(p) = &self.pki else {
            return Vec::new();
        };
        let file = |name: &str, text: &str| {
            let path = p.dir.join(name);
            std::fs::write(&path, text).unwrap();
            path.display().to_string()
        };
        vec![
            "--tls-cert".into(),
            file("server.pem", &p.server.cert_pem),
            "--tls-key".into(),
            file("server-key.pem", &p.server.key_pem),
            "--client-ca".into(),
            file("ca.pem", &p.ca.cert_pem),
            "--jwks-file".into(),
            p.dir.join("jwks.json").display().to_string(),
            "--jwt-issuer".into(),
            ISSUER.into(),
        ]
    }

    async fn client(&self, port: u16) -> GaitClient {
        connect(&self.url(port), &self.therapist()).await.unwrap()
    }
}

/// The session of `patient`, once the gateway has opened it (asked of B).
async fn session_of(c: &mut GaitClient, patient: &str) -> String {
    for _ in 0..200 {
        if let Ok(r) = c
            .list_sessions(pb::ListSessionsRequest {
                patient_id: patient.into(),
                ..Default::default()
            })
            .await
            && let Some(s) = r.into_inner().sessions.first()
        {
            return s.session_id.clone();
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    panic!("the gateway's session did not appear");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn watchers_on_other_servers_follow_a_session_whose_server_dies() {
    follow_a_session_whose_server_dies(Reach { pki: None }).await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn over_tls_watchers_on_other_servers_follow_a_session_whose_server_dies() {
    follow_a_session_whose_server_dies(Reach {
        pki: Some(Pki::new()),
    })
    .await
}

async fn follow_a_session_whose_server_dies(reach: Reach) {
    let Some((url, pg)) = fresh_database(Backend::Postgres, "").await else {
        return;
    };
    let ports: Vec<u16> = (0..3).map(|_| free_port()).collect();
    let args = reach.serve_args();
    let mut a = Some(start_server_with(&url, ports[0], "node-a", &args));
    let b = start_server_with(&url, ports[1], "node-b", &args);
    let c = start_server_with(&url, ports[2], "node-c", &args);
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let gateway_addr = listener.local_addr().unwrap();
    let a_up = Arc::new(AtomicBool::new(true));
    let at = |p: u16| SocketAddr::from(([127, 0, 0, 1], p));
    let proxy = tokio::spawn(failover(listener, at(ports[0]), at(ports[2]), a_up.clone()));
    let sim = gaitq::sim::simulate(&gaitq::sim::SimOptions {
        duration_s: 14.0,
        ..Default::default()
    });
    let rec = Arc::new(sim.recording);
    let total = rec.len() as u64;
    let opt = ReplayOptions {
        label: "watched".into(),
        speed: 1.0,
        max_retries: 40,
        credentials: reach.gateway(),
        ..common::wire::gateway(reach.url(gateway_addr.port()), "p-watched", &rec)
    };
    let gateway = tokio::spawn({
        let rec = rec.clone();
        async move { replay(&opt, &rec, |_| {}).await }
    });
    let mut on_b = reach.client(ports[1]).await;
    let id = session_of(&mut on_b, "p-watched").await;
    // Two watchers on B (one relay between them), one on C.
    let mut watchers = Vec::new();
    for port in [ports[1], ports[1], ports[2]] {
        let mut c = reach.client(port).await;
        let id = id.clone();
        watchers.push(tokio::spawn(async move {
            let mut w = c
                .watch_session(pb::WatchSessionRequest {
                    session_id: id,
                    max_rate_hz: Some(1000),
                    from_seq: Some(1),
                })
                .await
                .unwrap()
                .into_inner();
            read_watch(&mut w, |_| false).await
        }));
    }
    tokio::time::sleep(Duration::from_secs(4)).await;
    let mut victim = a.take().unwrap();
    a_up.store(false, Ordering::SeqCst);
    crate::process::sigkill(&mut victim);
    let outcome = tokio::time::timeout(Duration::from_secs(90), gateway)
        .await
        .expect("the gateway finished")
        .unwrap()
        .expect("the gateway's session completed");
    assert!(outcome.reconnects >= 1, "the gateway moved to C");
    let summary = outcome.summary.unwrap();
    assert_eq!(summary.frames_accepted, total);
    let mut all = Vec::new();
    for w in watchers {
        let seen = tokio::time::timeout(Duration::from_secs(60), w)
            .await
            .expect("the watcher ended")
            .unwrap();
        let missing: Vec<u64> = (1..=total)
            .filter(|q| seen.seqs.binary_search(q).is_err())
            .collect();
        eprintln!("missing {missing:?}");
        all.push(seen);
    }
    for (i, seen) in all.into_iter().enumerate() {
        assert!(seen.error.is_none(), "watcher {i}: {:?}", seen.error);
        let s = seen
            .summary
            .unwrap_or_else(|| panic!("watcher {i} got no summary"));
        assert_eq!(s.status, pb::SessionStatus::Completed as i32, "watcher {i}");
        assert_eq!(s.frames_accepted, total, "watcher {i}");
        assert!(
            seen.seqs.windows(2).all(|w| w[0] < w[1]),
            "watcher {i}: no duplicate"
        );
        let skipped = seen.updates.last().map_or(0, |u| u.frames_skipped);
        assert_eq!(
            seen.seqs.len() as u64 + skipped,
            total,
            "watcher {i}: every seq seen or reported skipped ({skipped} skipped; missing {:?})",
            (1..=total)
                .filter(|q| seen.seqs.binary_search(q).is_err())
                .collect::<Vec<_>>()
        );
        eprintln!("watcher {i}: {} frames, {skipped} skipped", seen.seqs.len());
    }
    proxy.abort();
    for mut s in [b, c] {
        let _ = s.kill();
        let _ = s.wait();
    }
    if let Some((base, name)) = pg {
        common::app::drop_database(&base, &name).await;
    }
}
