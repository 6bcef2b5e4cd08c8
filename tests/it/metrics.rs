//! The metrics page, scraped over loopback after a known session.

use common::wire::*;
use gaitq::grpc::pb;
use gaitq::grpc::server::{Listeners, ServerConfig};
use tokio::io::{AsyncReadExt, AsyncWriteExt};

async fn scrape(addr: std::net::SocketAddr) -> String {
    let mut sock = tokio::net::TcpStream::connect(addr).await.unwrap();
    sock.write_all(b"GET /metrics HTTP/1.1\r\nHost: gaitq\r\nConnection: close\r\n\r\n")
        .await
        .unwrap();
    let mut out = String::new();
    sock.read_to_string(&mut out).await.unwrap();
    out
}

/// The value of the sample line that starts with `name{labels}`.
fn sample(page: &str, series: &str) -> f64 {
    page.lines()
        .find(|l| l.starts_with(series) && l[series.len()..].starts_with(' '))
        .and_then(|l| l.rsplit(' ').next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no `{series}` in:\n{page}"))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn metrics_count_the_frames_and_rpcs_of_a_session() {
    let store =
        gaitq::storage::Store::connect(&gaitq::storage::DatabaseUrl::new("sqlite::memory:"))
            .await
            .unwrap();
    store.migrate().await.unwrap();
    let main = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let metrics = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let (addr, metrics_addr) = (main.local_addr().unwrap(), metrics.local_addr().unwrap());
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let listeners = Listeners {
        main,
        ops: None,
        metrics: Some(metrics),
    };
    let server = tokio::spawn(gaitq::grpc::server::serve_with(
        listeners,
        store,
        ServerConfig::default(),
        async {
            let _ = stopped.await;
        },
    ));
    let channel = tonic::transport::Channel::from_shared(format!("http://{addr}"))
        .unwrap()
        .connect()
        .await
        .unwrap();
    let mut client = pb::gait_service_client::GaitServiceClient::new(channel);
    let rec = fixture("synthetic/gait_noisefree.csv");
    client
        .calibrate(tokio_stream::iter(calibrate_requests(
            "p-metrics",
            imu_frames(&rec, rec.window(0.0, 2.0)),
            40,
        )))
        .await
        .unwrap();
    // 300 frames, 20 of them resent, and one bad quaternion.
    let mut frames = imu_frames(&rec, 0..300);
    frames[150].pelvis = Some(pb::Quaternion {
        w: 0.0,
        x: 0.0,
        y: 0.0,
        z: 0.0,
    });
    let mut reqs = vec![session_start("p-metrics")];
    reqs.extend(frames.chunks(50).map(|c| frames_request(c.to_vec())));
    reqs.push(frames_request(imu_frames(&rec, 280..300)));
    let mut stream = client
        .compute_joint_angles(tokio_stream::iter(reqs))
        .await
        .unwrap()
        .into_inner();
    let mut session_id = String::new();
    while let Some(m) = tokio_stream::StreamExt::next(&mut stream).await {
        if let Some(pb::joint_angles_response::Msg::Summary(s)) = m.unwrap().msg {
            session_id = s.session_id;
        }
    }
    client
        .get_session(pb::GetSessionRequest { session_id })
        .await
        .unwrap();
    for _ in 0..2 {
        let e = client
            .get_session(pb::GetSessionRequest {
                session_id: "nope".into(),
            })
            .await
            .unwrap_err();
        assert_eq!(e.code(), tonic::Code::NotFound);
    }
    let page = scrape(metrics_addr).await;
    assert!(page.starts_with("HTTP/1.1 200"), "{page}");
    assert!(page.contains("application/openmetrics-text"));
    assert_eq!(
        sample(&page, "gaitq_frames_total{result=\"accepted\"}"),
        299.0
    );
    assert_eq!(
        sample(&page, "gaitq_frames_total{result=\"rejected\"}"),
        1.0
    );
    assert_eq!(
        sample(&page, "gaitq_frames_total{result=\"duplicate\"}"),
        20.0
    );
    assert_eq!(
        sample(
            &page,
            "gaitq_grpc_server_handled_total{method=\"GetSession\",code=\"OK\"}"
        ),
        1.0
    );
    assert_eq!(
        sample(
            &page,
            "gaitq_grpc_server_handled_total{method=\"GetSession\",code=\"NOT_FOUND\"}"
        ),
        2.0
    );
    assert_eq!(
        sample(
            &page,
            "gaitq_grpc_server_handled_total{method=\"ComputeJointAngles\",code=\"OK\"}"
        ),
        1.0
    );
    assert_eq!(sample(&page, "gaitq_open_streams"), 0.0);
    assert!(sample(&page, "gaitq_angle_batch_seconds_count") >= 7.0);
    assert_eq!(
        sample(
            &page,
            "gaitq_grpc_server_handling_seconds_count{method=\"GetSession\"}"
        ),
        3.0
    );
    assert!(page.contains("gaitq_build_info{version="), "{page}");
    // No patient or session id in any label.
    assert!(!page.contains("p-metrics"));
    let _ = stop.send(());
    server.await.unwrap().unwrap();
}
