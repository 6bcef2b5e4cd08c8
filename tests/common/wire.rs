//! The wire side of a test: requests built from recordings, whole
//! sessions run, streams opened and read, errors taken from a stream.

use crate::app::TestApp;
use crate::offline::data;
use gaitq::grpc::client::ReplayOptions;
use gaitq::grpc::client::requests;
use gaitq::grpc::pb;
use gaitq::grpc::pb::gait_service_client::GaitServiceClient;
use gaitq::grpc::pb::joint_angles_response::Msg;
use gaitq::model::Recording;
use tokio_stream::StreamExt;
use tonic::transport::Channel;

/// Frames `range` of a recording as wire frames (`seq` = index + 1).
pub fn imu_frames(rec: &Recording, range: std::ops::Range<usize>) -> Vec<pb::ImuFrame> {
    requests::recording_frames(rec, range)
}

pub fn fixture(name: &str) -> Recording {
    gaitq::formats::read_recording(&data(name)).unwrap()
}

/// An N-pose calibration stream for `patient` in messages of `batch` frames.
pub fn calibrate_requests(
    patient: &str,
    frames: Vec<pb::ImuFrame>,
    batch: usize,
) -> Vec<pb::CalibrateRequest> {
    requests::calibrate_requests(requests::calibration_start(patient, ""), &frames, batch)
}

/// Calibrates `patient` on the fixture's first two seconds.
pub async fn calibrate_on(app: &TestApp, patient: &str, rec: &Recording) -> pb::Calibration {
    let window = rec.window(0.0, 2.0);
    let reqs = calibrate_requests(patient, imu_frames(rec, window), 5);
    app.client
        .clone()
        .calibrate(tokio_stream::iter(reqs))
        .await
        .expect("calibrate")
        .into_inner()
        .calibration
        .unwrap()
}

pub fn session_start(patient: &str) -> pb::JointAnglesRequest {
    requests::session_start(patient, "10 m walk", None)
}

pub fn frames_request(frames: Vec<pb::ImuFrame>) -> pb::JointAnglesRequest {
    requests::session_frames(frames)
}

/// A test gateway's options: calibrate on the recording's first two
/// seconds, then stream as fast as the server takes it; tests override
/// what they need.
pub fn gateway(server: String, patient: &str, rec: &Recording) -> ReplayOptions {
    ReplayOptions {
        server,
        credentials: Default::default(),
        patient_id: patient.to_owned(),
        label: "test".into(),
        batch: 10,
        speed: 0.0,
        calibration_frames: Some(rec.window(0.0, 2.0)),
        calibration: Default::default(),
        max_retries: 10,
        exercise: None,
    }
}

/// A wire angle frame's six joints, `[flexion, adduction, internal
/// rotation]` each, in `Joint::ALL` order.
pub fn angles_of(f: &pb::AngleFrame) -> [Option<[f64; 3]>; 6] {
    [
        &f.left_hip,
        &f.right_hip,
        &f.left_knee,
        &f.right_knee,
        &f.left_ankle,
        &f.right_ankle,
    ]
    .map(|j| {
        j.as_ref()
            .map(|a| [a.flexion, a.adduction, a.internal_rotation])
    })
}

/// Runs a whole session: start, the batches, half-close. Returns the
/// angle batches and the summary.
pub async fn run_session(
    app: &TestApp,
    start: pb::JointAnglesRequest,
    batches: Vec<Vec<pb::ImuFrame>>,
) -> Result<(Vec<pb::AngleBatch>, pb::SessionSummary), tonic::Status> {
    let mut reqs = vec![start];
    reqs.extend(batches.into_iter().map(frames_request));
    let mut stream = app
        .client
        .clone()
        .compute_joint_angles(tokio_stream::iter(reqs))
        .await?
        .into_inner();
    let mut batches = Vec::new();
    while let Some(msg) = stream.next().await {
        match msg?.msg {
            Some(Msg::Angles(b)) => batches.push(b),
            Some(Msg::Summary(s)) => {
                assert!(stream.next().await.is_none(), "nothing after the summary");
                return Ok((batches, *s));
            }
            None => panic!("empty response"),
        }
    }
    panic!("the stream ended without a summary");
}

/// Opens a session stream on `client` with `start`; the test sends the
/// rest and may drop or cut it.
pub async fn open_stream_on(
    mut client: GaitServiceClient<Channel>,
    start: pb::JointAnglesRequest,
) -> (
    tokio::sync::mpsc::Sender<pb::JointAnglesRequest>,
    tonic::Streaming<pb::JointAnglesResponse>,
) {
    let (tx, rx) = tokio::sync::mpsc::channel(8);
    tx.send(start).await.unwrap();
    let stream = client
        .compute_joint_angles(tokio_stream::wrappers::ReceiverStream::new(rx))
        .await
        .unwrap()
        .into_inner();
    (tx, stream)
}

/// The next response, which must be an angle batch.
pub async fn next_batch(stream: &mut tonic::Streaming<pb::JointAnglesResponse>) -> pb::AngleBatch {
    match stream.next().await.unwrap().unwrap().msg {
        Some(Msg::Angles(b)) => b,
        other => panic!("expected angles, got {other:?}"),
    }
}

/// The status a session stream ends with: its opening's, or the first
/// error among its answers (the stream must end with one).
pub async fn stream_error(app: &TestApp, reqs: Vec<pb::JointAnglesRequest>) -> tonic::Status {
    let mut stream = match app
        .client
        .clone()
        .compute_joint_angles(tokio_stream::iter(reqs))
        .await
    {
        Ok(r) => r.into_inner(),
        Err(s) => return s,
    };
    while let Some(msg) = stream.next().await {
        if let Err(s) = msg {
            return s;
        }
    }
    panic!("the stream ended without an error");
}
