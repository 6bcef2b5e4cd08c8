//! Traces: a real server exports its spans over OTLP to an in-process
//! collector; the span of an RPC has the parent the caller's
//! `traceparent` named, and the spans are flushed when the server stops.

use opentelemetry_proto::tonic::collector::trace::v1::trace_service_server::{
    TraceService, TraceServiceServer,
};
use opentelemetry_proto::tonic::collector::trace::v1::{
    ExportTraceServiceRequest, ExportTraceServiceResponse,
};
use opentelemetry_proto::tonic::trace::v1::Span;
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};

#[derive(Clone, Default)]
struct Collector(Arc<Mutex<Vec<Span>>>);

#[tonic::async_trait]
impl TraceService for Collector {
    async fn export(
        &self,
        request: tonic::Request<ExportTraceServiceRequest>,
    ) -> Result<tonic::Response<ExportTraceServiceResponse>, tonic::Status> {
        let mut spans = self.0.lock().unwrap();
        for rs in request.into_inner().resource_spans {
            for ss in rs.scope_spans {
                spans.extend(ss.spans);
            }
        }
        Ok(tonic::Response::new(ExportTraceServiceResponse::default()))
    }
}

const TRACE_ID: &str = "4bf92f3577b34da6a3ce929d0e0e4736";
const PARENT_ID: &str = "00f067aa0ba902b7";

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_rpc_span_reaches_the_collector_with_the_callers_parent() {
    let collector = Collector::default();
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let collector_addr = listener.local_addr().unwrap();
    let service = TraceServiceServer::new(collector.clone());
    let server = tokio::spawn(
        tonic::transport::Server::builder()
            .add_service(service)
            .serve_with_incoming(tonic::transport::server::TcpIncoming::from(listener)),
    );
    let mut gaitq = crate::process::command()
        .args([
            "serve",
            "--listen",
            "127.0.0.1:0",
            "--database",
            "sqlite::memory:",
        ])
        .args(["--otlp-endpoint", &format!("http://{collector_addr}")])
        .args(["--log-format", "json"])
        // sqlx logs its queries at debug level, inside the RPC's span.
        .env("RUST_LOG", "info,sqlx=debug")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(gaitq.stderr.take().unwrap()).lines();
    let serving = lines
        .by_ref()
        .map_while(Result::ok)
        .find(|l| l.contains("gaitq serving"))
        .expect("the server came up");
    let logged = Arc::new(Mutex::new(vec![serving.clone()]));
    let sink = logged.clone();
    let reader = std::thread::spawn(move || {
        for l in lines.map_while(Result::ok) {
            sink.lock().unwrap().push(l);
        }
    });
    let at = serving.find("127.0.0.1:").unwrap();
    let port: String = serving[at + 10..]
        .chars()
        .take_while(char::is_ascii_digit)
        .collect();
    let channel = tonic::transport::Channel::from_shared(format!("http://127.0.0.1:{port}"))
        .unwrap()
        .connect()
        .await
        .unwrap();
    let mut client = gaitq::grpc::pb::gait_service_client::GaitServiceClient::new(channel);
    let mut req = tonic::Request::new(gaitq::grpc::pb::GetSessionRequest {
        session_id: "s-traced".into(),
    });
    req.metadata_mut().insert(
        "traceparent",
        format!("00-{TRACE_ID}-{PARENT_ID}-01").parse().unwrap(),
    );
    let e = client.get_session(req).await.unwrap_err();
    assert_eq!(e.code(), tonic::Code::NotFound);
    // Stopping flushes the spans (after the drain).
    assert!(
        Command::new("kill")
            .args(["-TERM", &gaitq.id().to_string()])
            .status()
            .unwrap()
            .success()
    );
    assert!(gaitq.wait().unwrap().success());
    reader.join().unwrap();
    // Every log line is JSON, and those logged in the RPC carry its trace.
    let lines = logged.lock().unwrap().clone();
    let json: Vec<serde_json::Value> = lines
        .iter()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("not JSON ({e}): {l}")))
        .collect();
    let traced: Vec<&serde_json::Value> =
        json.iter().filter(|j| j["trace_id"] == TRACE_ID).collect();
    assert!(!traced.is_empty(), "no log line of the trace: {lines:?}");
    assert!(
        traced
            .iter()
            .all(|j| j["span_id"].as_str().is_some_and(|s| s.len() == 16))
    );
    let spans = collector.0.lock().unwrap().clone();
    let rpc = spans
        .iter()
        .find(|s| s.name == "rpc" && hex(&s.trace_id) == TRACE_ID)
        .unwrap_or_else(|| {
            panic!(
                "no rpc span of the trace among {:?}",
                spans.iter().map(|s| &s.name).collect::<Vec<_>>()
            )
        });
    assert_eq!(hex(&rpc.parent_span_id), PARENT_ID);
    // The handler's span is its child, in the same trace.
    assert!(
        spans
            .iter()
            .any(|s| s.name == "get_session" && s.parent_span_id == rpc.span_id),
        "{:?}",
        spans.iter().map(|s| &s.name).collect::<Vec<_>>()
    );
    // No patient or session data as span names.
    assert!(spans.iter().all(|s| !s.name.contains("s-traced")));
    server.abort();
}
