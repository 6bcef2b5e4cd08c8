//! Watching from any replica with TLS and tokens: three servers on one
//! database, each with its own lease owner; the gateway streams to A
//! (mutual TLS, its certificate's clinic), a therapist's token watches on
//! B and on C. B and C relay A's watch over mutual TLS with their server
//! identity, which A accepts for that call alone, and audits as the
//! therapist via the relaying server. Every watcher sees every frame and
//! the summary; another clinic's token is not found; the server identity
//! can make no other call.
use super::*;
use gaitq::grpc::client::{ReplayOptions, replay};
use gaitq::storage::{DatabaseUrl, Lease, Store};
use std::time::Duration;

const SERVER_ID: &str = "spiffe://clinics.test/server/node";

/// A server of the three; `name`: the name it checks the others'
/// certificates for (else their advertised host, 127.0.0.1).
async fn server(
    url: &str,
    owner: &'static str,
    pg: Option<(String, String)>,
    pki: &Pki,
    name: Option<&str>,
) -> TestApp {
    let store = Store::connect(&DatabaseUrl::new(url.to_owned()))
        .await
        .unwrap();
    store.migrate().await.unwrap();
    let store = store.with_lease(Lease {
        owner: owner.into(),
        ..Lease::default()
    });
    let config = ServerConfig {
        relay_server_name: name.map(str::to_owned),
        ..pki.config(false).await
    };
    spawn_app_on(store, pg, config).await
}

/// Reads a watch to its summary: the seqs seen, the summary.
async fn watch_to_end(
    client: &mut GaitClient,
    session_id: &str,
) -> Result<(Vec<u64>, Option<pb::SessionSummary>), tonic::Status> {
    let mut stream = client
        .watch_session(pb::WatchSessionRequest {
            session_id: session_id.to_owned(),
            max_rate_hz: Some(1000),
            from_seq: Some(1),
        })
        .await?
        .into_inner();
    let (mut seqs, mut summary) = (Vec::new(), None);
    let deadline = tokio::time::Instant::now() + Duration::from_secs(60);
    while let Some(m) = tokio::time::timeout_at(deadline, stream.next())
        .await
        .expect("the watch ends within a minute")
    {
        match m?.msg {
            Some(pb::watch_session_response::Msg::Update(u)) => {
                seqs.extend(u.frames.iter().map(|f| f.seq))
            }
            Some(pb::watch_session_response::Msg::Summary(s)) => summary = Some(s),
            None => {}
        }
    }
    Ok((seqs, summary))
}

async fn a_watch_on_another_server_is_relayed_over_mutual_tls(b: Backend) {
    let pki = Pki::new();
    let file = crate::process::tmp(&format!("relay-{}.db", uuid::Uuid::new_v4().simple()));
    let Some((url, pg)) = fresh_database(b, &format!("sqlite://{}?mode=rwc", file.display())).await
    else {
        return;
    };
    let a = server(&url, "node-a", pg, &pki, None).await;
    let b_app = server(&url, "node-b", None, &pki, None).await;
    let c_app = server(&url, "node-c", None, &pki, Some("localhost")).await;
    let gateway = pki.ca.client(GATEWAY_A, None).unwrap();
    let rec = gaitq::sim::simulate(&gaitq::sim::SimOptions {
        duration_s: 8.0,
        ..Default::default()
    })
    .recording;
    let total = rec.len() as u64;
    let opt = ReplayOptions {
        speed: 1.0,
        credentials: pki.credentials(None, Some(&gateway)),
        ..common::wire::gateway(https(&a), "p-relayed", &rec)
    };
    let streaming = tokio::spawn({
        let rec = rec.clone();
        async move { replay(&opt, &rec, |_| {}).await }
    });
    let therapist = pki.credentials(Some(pki.token("clinic-a", "gaitq.read", 300)), None);
    let mut on_b = client(&b_app, &therapist).await;
    let mut session_id = None;
    for _ in 0..100 {
        if let Ok(r) = on_b
            .list_sessions(pb::ListSessionsRequest {
                patient_id: "p-relayed".into(),
                ..Default::default()
            })
            .await
            && let Some(s) = r.into_inner().sessions.first()
        {
            session_id = Some(s.session_id.clone());
            break;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let session_id = session_id.expect("the gateway's session appears");
    // Another clinic's therapist on B: not found, no relay started for it.
    let foreign = client(
        &b_app,
        &pki.credentials(Some(pki.token("clinic-b", "gaitq.read", 300)), None),
    )
    .await
    .watch_session(pb::WatchSessionRequest {
        session_id: session_id.clone(),
        ..Default::default()
    })
    .await
    .unwrap_err();
    assert_eq!(foreign.code(), Code::NotFound);
    let mut on_c = client(&c_app, &therapist).await;
    let (on_b_seen, on_c_seen) = tokio::join!(
        watch_to_end(&mut on_b, &session_id),
        watch_to_end(&mut on_c, &session_id)
    );
    let outcome = streaming
        .await
        .unwrap()
        .expect("the gateway's session completed");
    assert_eq!(outcome.summary.unwrap().frames_accepted, total);
    for (name, seen) in [("B", on_b_seen), ("C", on_c_seen)] {
        let (seqs, summary) = seen.unwrap_or_else(|s| panic!("the watch on {name}: {s:?}"));
        let mut unique = seqs.clone();
        unique.dedup();
        assert_eq!(unique.len(), seqs.len(), "{name}: no frame twice");
        assert_eq!(seqs, (1..=total).collect::<Vec<_>>(), "{name}: every frame");
        assert_eq!(
            summary.expect("the summary").frames_accepted,
            total,
            "{name}"
        );
    }
    // Each watch audited once where it was asked (B, C: the therapist),
    // and the relays' calls on A as the therapist via B and C (the three
    // servers share the database, so one log has all four).
    let rows = a
        .store
        .for_tenant("clinic-a")
        .list_audit(&Default::default(), 100, None)
        .await
        .unwrap();
    let watches: Vec<(&str, &str)> = rows
        .iter()
        .filter(|r| r.rpc == "WatchSession" && r.outcome == 0)
        .map(|r| (r.actor_kind.as_str(), r.actor_id.as_str()))
        .collect();
    let via = format!("token:user-1 via {SERVER_ID}");
    assert_eq!(
        watches
            .iter()
            .filter(|w| **w == ("server", via.as_str()))
            .count(),
        2,
        "{watches:?}"
    );
    assert_eq!(
        watches
            .iter()
            .filter(|w| **w == ("token", "user-1"))
            .count(),
        2,
        "{watches:?}"
    );
    assert_eq!(watches.len(), 4, "{watches:?}");
    // The server identity makes no other call, and none without the
    // relay's clinic and caller.
    let as_server = pki.credentials(None, Some(&pki.server));
    let mut direct = client(&a, &as_server).await;
    let read = direct
        .get_session(pb::GetSessionRequest {
            session_id: session_id.clone(),
        })
        .await
        .unwrap_err();
    assert_eq!(read.code(), Code::Unauthenticated, "{read:?}");
    let mut request = tonic::Request::new(pb::WatchSessionRequest {
        session_id: session_id.clone(),
        ..Default::default()
    });
    request
        .metadata_mut()
        .insert("x-gaitq-relay-tenant", "clinic-a".parse().unwrap());
    request
        .metadata_mut()
        .insert("x-gaitq-relay-caller", "token:someone".parse().unwrap());
    let not_a_relay = direct.watch_session(request).await.unwrap_err();
    assert_eq!(
        not_a_relay.code(),
        Code::PermissionDenied,
        "{not_a_relay:?}"
    );
    c_app.finish().await;
    b_app.finish().await;
    a.finish().await;
}

both_backends!(a_watch_on_another_server_is_relayed_over_mutual_tls);
