//! TLS and mutual TLS: gateways' certificates, the plaintext ops port,
//! and the secured quick start of README.
use super::*;

async fn mutual_tls_works_and_what_fails_stores_nothing(b: Backend) {
    let pki = Pki::new();
    let Some(app) = spawn_app_with(b, pki.config(true).await).await else {
        return;
    };
    // A gateway with its clinic's certificate streams a session.
    let gateway = pki.ca.client(GATEWAY_A, None).unwrap();
    let mut c = client(&app, &pki.credentials(None, Some(&gateway))).await;
    let s = stream_session(&mut c, "p-gw", "walk").await.unwrap();
    assert_eq!(s.frames_accepted, 200);
    let stored = app
        .store
        .for_tenant("clinic-a")
        .get_session(&s.session_id)
        .await
        .unwrap()
        .expect("stored under the gateway's clinic");
    assert_eq!(stored.status, SessionStatus::Completed);
    let rows = app
        .store
        .for_tenant("clinic-a")
        .list_audit(&Default::default(), 10, None)
        .await
        .unwrap();
    assert!(
        rows.iter().all(
            |r| r.actor_kind == gaitq::model::ActorKind::Certificate && r.actor_id == GATEWAY_A
        ),
        "{rows:?}"
    );

    // Plaintext, no client certificate, another CA's, an expired one.
    let token = Some(pki.token("clinic-a", ALL_SCOPES, 300));
    let plaintext = connect(&format!("http://{}", app.addr), &Credentials::default()).await;
    if let Ok(mut c) = plaintext {
        assert!(stream_session(&mut c, "p-bad", "x").await.is_err());
    }
    let mut no_cert = client(&app, &pki.credentials(token.clone(), None)).await;
    assert!(stream_session(&mut no_cert, "p-bad", "x").await.is_err());
    let other_ca = DevCa::new("another CA").unwrap();
    let foreign = other_ca.client(GATEWAY_A, None).unwrap();
    if let Ok(mut c) = connect(&https(&app), &pki.credentials(None, Some(&foreign))).await {
        assert!(stream_session(&mut c, "p-bad", "x").await.is_err());
    }
    let expired = pki.ca.client(GATEWAY_A, Some((2020, 2021))).unwrap();
    if let Ok(mut c) = connect(&https(&app), &pki.credentials(None, Some(&expired))).await {
        assert!(stream_session(&mut c, "p-bad", "x").await.is_err());
    }
    nothing_stored(&app, "p-bad").await;
    // The ops port's health needs no certificate: see ops_health_*.
    app.finish().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_ops_port_answers_health_in_plaintext_with_the_main_ports_status() {
    use tonic_health::pb::health_check_response::ServingStatus;
    let pki = Pki::new();
    let store =
        gaitq::storage::Store::connect(&gaitq::storage::DatabaseUrl::new("sqlite::memory:"))
            .await
            .unwrap();
    store.migrate().await.unwrap();
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let ops = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let (addr, ops_addr) = (listener.local_addr().unwrap(), ops.local_addr().unwrap());
    let mut config = pki.config(true).await;
    config.drain = std::time::Duration::from_secs(5);
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let listeners = gaitq::grpc::server::Listeners {
        main: listener,
        ops: Some(ops),
        metrics: None,
    };
    let server = tokio::spawn(gaitq::grpc::server::serve_with(
        listeners,
        store,
        config,
        async {
            let _ = stopped.await;
        },
    ));
    let ops_channel = tonic::transport::Channel::from_shared(format!("http://{ops_addr}"))
        .unwrap()
        .connect()
        .await
        .unwrap();
    assert_eq!(health_of(&ops_channel, "").await, ServingStatus::Serving);
    assert_eq!(
        health_of(&ops_channel, "gaitq.v1.GaitService").await,
        ServingStatus::Serving
    );
    // The ops port serves nothing else.
    let mut gait = pb::gait_service_client::GaitServiceClient::new(ops_channel.clone());
    let e = gait
        .get_session(pb::GetSessionRequest {
            session_id: "s".into(),
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::Unimplemented);
    // A gateway holds a stream open; during the drain both ports say NOT_SERVING.
    let gateway = pki.ca.client(GATEWAY_A, None).unwrap();
    let mut c = connect(
        &format!("https://localhost:{}", addr.port()),
        &pki.credentials(None, Some(&gateway)),
    )
    .await
    .unwrap();
    let rec = rec();
    let frames = requests::recording_frames(&rec, rec.window(0.0, 2.0));
    c.calibrate(tokio_stream::iter(requests::calibrate_requests(
        requests::calibration_start("p-ops", ""),
        &frames,
        40,
    )))
    .await
    .unwrap();
    let (tx, rx) = tokio::sync::mpsc::channel(4);
    tx.send(requests::session_start("p-ops", "walk", None))
        .await
        .unwrap();
    tx.send(requests::session_frames(requests::recording_frames(
        &rec,
        0..5,
    )))
    .await
    .unwrap();
    let mut responses = c
        .compute_joint_angles(tokio_stream::wrappers::ReceiverStream::new(rx))
        .await
        .unwrap()
        .into_inner();
    responses.next().await.unwrap().unwrap();
    stop.send(()).unwrap();
    eventually("NOT_SERVING on the ops port", || {
        let ch = ops_channel.clone();
        async move { health_of(&ch, "").await == ServingStatus::NotServing }
    })
    .await;
    drop(tx);
    while responses.next().await.is_some() {}
    server.await.unwrap().unwrap();
}

/// The README's secured quick start, as a new user runs it: credentials,
/// a secured server, a gateway with clinic A's token; without a token the
/// same gateway is refused.
#[test]
fn the_three_command_secured_quick_start_works() {
    use std::io::{BufRead, BufReader};
    use std::process::{Command, Stdio};
    let dir = std::env::temp_dir().join(format!("gaitq-quick-{}", uuid::Uuid::new_v4().simple()));
    let gaitq = env!("CARGO_BIN_EXE_gaitq");
    let made = Command::new(gaitq)
        .arg("dev-credentials")
        .arg(&dir)
        .output()
        .unwrap();
    assert!(made.status.success(), "{made:?}");
    let printed = String::from_utf8_lossy(&made.stdout).to_string();
    let serve_line = printed
        .lines()
        .find(|l| l.trim_start().starts_with("gaitq serve"))
        .expect("the serve command is printed")
        .trim()
        .to_owned();
    let mut args: Vec<String> = serve_line
        .split_whitespace()
        .skip(1)
        .map(str::to_owned)
        .collect();
    args.extend(["--listen".into(), "127.0.0.1:0".into(), "--database".into()]);
    args.push(format!("sqlite://{}", dir.join("gaitq.db").display()));
    let mut server = Command::new(gaitq)
        .args(&args)
        .env("RUST_LOG", "info")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(server.stderr.take().unwrap()).lines();
    let serving = lines
        .by_ref()
        .map_while(Result::ok)
        .find(|l| l.contains("gaitq serving"))
        .expect("the secured server came up");
    let at = serving.find("127.0.0.1:").unwrap() + "127.0.0.1:".len();
    let port: String = serving[at..]
        .chars()
        .take_while(char::is_ascii_digit)
        .collect();
    let token = std::fs::read_to_string(dir.join("token-clinic-a.txt")).unwrap();
    let replay = |token: Option<&str>| {
        let mut c = Command::new(gaitq);
        c.args(["replay", "--server", &format!("https://localhost:{port}")])
            .arg("--ca")
            .arg(dir.join("ca.pem"))
            .args(["--patient", "p-quick", "--max-retries", "0"])
            .arg(common::offline::data("synthetic/gait_noisefree.csv"));
        match token {
            Some(t) => c.env("GAITQ_TOKEN", t.trim()),
            None => c.env_remove("GAITQ_TOKEN"),
        };
        c.output().unwrap()
    };
    let ok = replay(Some(&token));
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    assert!(String::from_utf8_lossy(&ok.stdout).contains("frames accepted 720"));
    let refused = replay(None);
    assert!(!refused.status.success());
    assert!(
        String::from_utf8_lossy(&refused.stderr).contains("NO_CREDENTIALS"),
        "{}",
        String::from_utf8_lossy(&refused.stderr)
    );
    let _ = Command::new("kill")
        .args(["-TERM", &server.id().to_string()])
        .status();
    assert!(server.wait().unwrap().success());
    let _ = std::fs::remove_dir_all(&dir);
}

both_backends!(mutual_tls_works_and_what_fails_stores_nothing,);
