//! Every refusal carries a machine-readable reason (and the field at
//! fault) as gRPC error details, the way a client branches on it.

use common::app::*;
use common::both_backends;
use common::wire::*;
use gaitq::grpc::api::Reason;
use gaitq::grpc::pb;
use gaitq::grpc::server::ServerConfig;
use tonic::Code;
use tonic_types::StatusExt;

/// The status's code, reason and `field` metadata.
fn parts(s: &tonic::Status) -> (Code, String, String) {
    let info = s.get_details_error_info().expect("an ErrorInfo");
    assert_eq!(info.domain, "gaitq.v1");
    let field = info.metadata.get("field").cloned().unwrap_or_default();
    assert_eq!(
        Reason::of(s).map(Reason::as_str),
        Some(info.reason.as_str())
    );
    (s.code(), info.reason, field)
}

fn expect(s: &tonic::Status, code: Code, reason: &str, field: &str) {
    assert_eq!(
        parts(s),
        (code, reason.to_owned(), field.to_owned()),
        "{}",
        s.message()
    );
}

async fn refusals_carry_their_reason_and_field(b: Backend) {
    let config = ServerConfig {
        max_batch_frames: 10,
        ..ServerConfig::default()
    };
    let Some(app) = spawn_app_with(b, config).await else {
        return;
    };
    let mut client = app.client.clone();

    let s = client
        .register_patient(pb::RegisterPatientRequest {
            patient_id: "Jane Doe".into(),
        })
        .await
        .unwrap_err();
    expect(&s, Code::InvalidArgument, "INVALID_FIELD", "patient_id");
    let v = s.get_details_bad_request().unwrap().field_violations;
    assert_eq!(v.len(), 1);
    assert_eq!(v[0].field, "patient_id");
    assert!(
        v[0].description.contains("pseudonymous"),
        "{}",
        v[0].description
    );

    let s = client
        .get_session(pb::GetSessionRequest {
            session_id: "no-such".into(),
        })
        .await
        .unwrap_err();
    expect(&s, Code::NotFound, "SESSION_NOT_FOUND", "session_id");
    let s = client
        .get_calibration(pb::GetCalibrationRequest {
            calibration_id: "no-such".into(),
        })
        .await
        .unwrap_err();
    expect(
        &s,
        Code::NotFound,
        "CALIBRATION_NOT_FOUND",
        "calibration_id",
    );

    let s = stream_error(&app, vec![session_start("p-nobody")]).await;
    expect(&s, Code::NotFound, "PATIENT_NOT_FOUND", "start.patient_id");
    client
        .register_patient(pb::RegisterPatientRequest {
            patient_id: "p-new".into(),
        })
        .await
        .unwrap();
    let s = stream_error(&app, vec![session_start("p-new")]).await;
    expect(
        &s,
        Code::FailedPrecondition,
        "NO_CALIBRATION",
        "start.calibration_id",
    );

    let rec = fixture("synthetic/gait_noisefree.csv");
    let start = pb::CalibrationStart {
        method: pb::CalibrationMethod::Walking as i32,
        leg_headings: 7,
        ..gaitq::grpc::client::requests::calibration_start("p-err", "")
    };
    let frames = imu_frames(&rec, rec.window(0.0, 2.0));
    let s = client
        .calibrate(tokio_stream::iter(
            gaitq::grpc::client::requests::calibrate_requests(start, &frames, 5),
        ))
        .await
        .unwrap_err();
    expect(
        &s,
        Code::InvalidArgument,
        "INVALID_FIELD",
        "start.leg_headings",
    );
    calibrate_on(&app, "p-err", &rec).await;
    let s = stream_error(&app, vec![frames_request(imu_frames(&rec, 0..1))]).await;
    expect(&s, Code::InvalidArgument, "STREAM_PROTOCOL", "msg");
    let s = stream_error(
        &app,
        vec![
            session_start("p-err"),
            frames_request(imu_frames(&rec, 0..11)),
        ],
    )
    .await;
    expect(&s, Code::ResourceExhausted, "TOO_MANY_FRAMES", "frames");
    assert!(
        s.message().contains("message 2 carries 11 frames"),
        "{}",
        s.message()
    );

    let mut start = session_start("p-err");
    if let Some(pb::joint_angles_request::Msg::Start(st)) = &mut start.msg {
        st.resume_session_id = Some("no-such".into());
    }
    let s = stream_error(&app, vec![start]).await;
    expect(
        &s,
        Code::NotFound,
        "SESSION_NOT_FOUND",
        "start.resume_session_id",
    );
    app.finish().await;
}

both_backends!(refusals_carry_their_reason_and_field);
