//! grpc-web: a browser front end reads a stored session over HTTP/1.1,
//! with the CORS answer of an allowed origin.

use common::app::*;
use common::wire::*;
use gaitq::grpc::pb;
use gaitq::grpc::server::ServerConfig;
use prost::Message;
use tokio::io::{AsyncReadExt, AsyncWriteExt};

/// One HTTP/1.1 exchange on a fresh connection; the raw response.
async fn http1(addr: std::net::SocketAddr, request: &[u8]) -> Vec<u8> {
    let mut sock = tokio::net::TcpStream::connect(addr).await.unwrap();
    sock.write_all(request).await.unwrap();
    let mut out = Vec::new();
    let _ = tokio::time::timeout(
        std::time::Duration::from_secs(10),
        sock.read_to_end(&mut out),
    )
    .await;
    out
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_grpc_web_call_of_get_session_answers() {
    let config = ServerConfig {
        grpc_web_origins: Some(vec!["https://clinic.example".into()]),
        ..ServerConfig::default()
    };
    let app = spawn_app_with(Backend::Sqlite, config).await.unwrap();
    let rec = fixture("synthetic/gait_noisefree.csv");
    calibrate_on(&app, "p-web", &rec).await;
    let mut reqs = vec![session_start("p-web")];
    reqs.push(frames_request(imu_frames(&rec, 0..100)));
    let mut stream = app
        .client
        .clone()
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
    // The message, framed as grpc-web frames it: flag 0, length, bytes.
    let body = pb::GetSessionRequest {
        session_id: session_id.clone(),
    }
    .encode_to_vec();
    let mut framed = vec![0u8];
    framed.extend((body.len() as u32).to_be_bytes());
    framed.extend(&body);
    let mut request = format!(
        "POST /gaitq.v1.GaitService/GetSession HTTP/1.1\r\nHost: {}\r\nOrigin: https://clinic.example\r\n\
         Content-Type: application/grpc-web+proto\r\nX-Grpc-Web: 1\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
        app.addr,
        framed.len()
    )
    .into_bytes();
    request.extend(&framed);
    let response = http1(app.addr, &request).await;
    let text = String::from_utf8_lossy(&response).to_lowercase();
    assert!(text.starts_with("http/1.1 200"), "{text}");
    assert!(
        text.contains("content-type: application/grpc-web+proto"),
        "{text}"
    );
    assert!(
        text.contains("access-control-allow-origin: https://clinic.example"),
        "{text}"
    );
    // The body: a data frame with the summary, then the trailers frame.
    let head_end = response.windows(4).position(|w| w == b"\r\n\r\n").unwrap() + 4;
    let payload = if text.contains("transfer-encoding: chunked") {
        dechunk(&response[head_end..])
    } else {
        response[head_end..].to_vec()
    };
    assert_eq!(payload[0], 0, "a data frame first");
    let n = u32::from_be_bytes(payload[1..5].try_into().unwrap()) as usize;
    let summary = pb::SessionSummary::decode(&payload[5..5 + n]).unwrap();
    assert_eq!(summary.session_id, session_id);
    assert_eq!(summary.frames_accepted, 100);
    let trailers = String::from_utf8_lossy(&payload[5 + n + 5..]);
    assert!(trailers.contains("grpc-status:0"), "{trailers}");

    // A preflight from another origin gets no CORS permission.
    let preflight = format!(
        "OPTIONS /gaitq.v1.GaitService/GetSession HTTP/1.1\r\nHost: {}\r\nOrigin: https://evil.example\r\n\
         Access-Control-Request-Method: POST\r\nAccess-Control-Request-Headers: content-type,x-grpc-web\r\nConnection: close\r\n\r\n",
        app.addr
    );
    let answer =
        String::from_utf8_lossy(&http1(app.addr, preflight.as_bytes()).await).to_lowercase();
    assert!(!answer.contains("access-control-allow-origin"), "{answer}");
    app.finish().await;
}

/// The body of a chunked HTTP/1.1 response, unchunked.
fn dechunk(mut body: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    loop {
        let line_end = body.windows(2).position(|w| w == b"\r\n").unwrap();
        let size =
            usize::from_str_radix(std::str::from_utf8(&body[..line_end]).unwrap().trim(), 16)
                .unwrap();
        body = &body[line_end + 2..];
        if size == 0 {
            break;
        }
        out.extend(&body[..size]);
        body = &body[size + 2..];
    }
    out
}
