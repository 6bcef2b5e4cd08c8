//! The gRPC service end to end: the real server on port 0, the generated
//! client, SQLite in memory (and PostgreSQL when configured).

use crate::app::*;
use crate::both_backends;
use gaitq::analysis::{Window, solve_recording};
use gaitq::grpc::pb::{self, joint_angles_response::Msg as Out};
use gaitq::grpc::server::ServerConfig;
use gaitq::kinematics::{CalibrationOptions, Joint};
use gaitq::session::SessionStatus;
use std::time::Duration;
use tokio::sync::mpsc;
use tokio_stream::StreamExt;
use tonic::Code;
use tonic_health::pb::health_check_response::ServingStatus;

const FIXTURE: &str = "synthetic/gait_noisefree.csv";

async fn calibration_is_stored_and_read_back(b: Backend) {
    let Some(app) = spawn_app(b).await else {
        return;
    };
    let rec = fixture(FIXTURE);
    let first = calibrate_on(&app, "p-001", &rec).await;
    assert_eq!(first.version, 1);
    assert_eq!(first.patient_id, "p-001");
    assert_eq!(first.method, pb::CalibrationMethod::NPose as i32);
    assert_eq!(first.window_frames, 120);
    assert_eq!(first.quality.len(), 7);
    assert!(
        first
            .quality
            .iter()
            .all(|q| q.stillness_deg < 1e-3 && q.samples == 120)
    );
    assert_eq!(first.sensor_to_segment.len(), 7);
    assert_eq!(first.pelvis_forward_axis, "+z");
    // The same as the offline calibration.
    let (offline, _) = solve_recording(
        &rec,
        Window::FirstSeconds(2.0),
        &CalibrationOptions::default(),
    )
    .unwrap();
    assert!((first.heading_deg - offline.heading_rad.to_degrees()).abs() < 1e-4);
    let second = calibrate_on(&app, "p-001", &rec).await;
    let third = calibrate_on(&app, "p-001", &rec).await;
    assert_eq!((second.version, third.version), (2, 3));
    let other = calibrate_on(&app, "p-002", &rec).await;
    assert_eq!(other.version, 1, "versions count per patient");

    let mut client = app.client.clone();
    let got = client
        .get_calibration(pb::GetCalibrationRequest {
            calibration_id: first.calibration_id.clone(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(got, first);

    let page = |token: String| pb::ListCalibrationsRequest {
        patient_id: "p-001".into(),
        page_size: 2,
        page_token: token,
    };
    let p1 = client
        .list_calibrations(page(String::new()))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(
        p1.calibrations
            .iter()
            .map(|c| c.version)
            .collect::<Vec<_>>(),
        [3, 2]
    );
    assert!(!p1.next_page_token.is_empty());
    let p2 = client
        .list_calibrations(page(p1.next_page_token))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(
        p2.calibrations
            .iter()
            .map(|c| c.version)
            .collect::<Vec<_>>(),
        [1]
    );
    assert!(p2.next_page_token.is_empty());

    let e = client
        .get_calibration(pb::GetCalibrationRequest {
            calibration_id: "nope".into(),
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::NotFound);
    assert!(
        e.message().starts_with("calibration_id:"),
        "{}",
        e.message()
    );
    let e = client
        .list_calibrations(pb::ListCalibrationsRequest {
            patient_id: "p-001".into(),
            page_size: 2,
            page_token: "garbage".into(),
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument);
    assert!(e.message().starts_with("page_token:"));
    app.finish().await;
}

async fn angles_through_the_wire_equal_the_offline_pipeline(b: Backend) {
    let Some(app) = spawn_app(b).await else {
        return;
    };
    let rec = fixture(FIXTURE);
    let cal = calibrate_on(&app, "p-wire", &rec).await;
    let frames = imu_frames(&rec, 0..rec.len());
    let batches: Vec<Vec<pb::ImuFrame>> = frames.chunks(64).map(<[_]>::to_vec).collect();
    let (out, summary) = run_session(&app, session_start("p-wire"), batches)
        .await
        .unwrap();
    let got: Vec<&pb::AngleFrame> = out.iter().flat_map(|b| &b.frames).collect();
    assert_eq!(got.len(), rec.len());
    assert_eq!(out[0].session_id, summary.session_id);

    // (1) The same pipeline: offline on the f32-rounded wire inputs agrees to 1e-9°.
    let mut rounded = rec.clone();
    for f in &mut rounded.frames {
        for q in f.orientations.iter_mut().flatten() {
            let c = [q.w, q.i, q.j, q.k].map(|v| f64::from(v as f32));
            *q = gaitq::kinematics::rotation::unit_quaternion(c[0], c[1], c[2], c[3]).unwrap();
        }
    }
    let (_, exact) = solve_recording(
        &rounded,
        Window::FirstSeconds(2.0),
        &CalibrationOptions::default(),
    )
    .unwrap();
    // (2) Against the CLI's full-precision result: within what f32 inputs
    // allow (components rounded to 2^-24 relative, ~1e-5° per segment).
    let (_, offline) = solve_recording(
        &rec,
        Window::FirstSeconds(2.0),
        &CalibrationOptions::default(),
    )
    .unwrap();
    let (mut worst_exact, mut worst_f32): (f64, f64) = (0.0, 0.0);
    for (n, f) in got.iter().enumerate() {
        assert_eq!(f.seq, n as u64 + 1);
        for (j, a) in angles_of(f).iter().enumerate() {
            let w = a.unwrap();
            let (e, o) = (
                exact.frames[n].joints[j].unwrap(),
                offline.frames[n].joints[j].unwrap(),
            );
            for k in 0..3 {
                worst_exact = worst_exact.max((w[k] - e[k]).abs());
                worst_f32 = worst_f32.max((w[k] - o[k]).abs());
            }
        }
    }
    assert!(worst_exact < 1e-9, "{worst_exact}");
    assert!(worst_f32 < 1e-3, "{worst_f32}");

    assert_eq!(summary.status, pb::SessionStatus::Completed as i32);
    assert_eq!(summary.calibration_id, cal.calibration_id);
    assert_eq!(
        (
            summary.frames_accepted,
            summary.frames_rejected,
            summary.frames_duplicate
        ),
        (720, 0, 0)
    );
    assert!((summary.duration_s - rec.times[719]).abs() < 1e-5);
    assert_eq!(summary.angles.len(), 18);
    let knee = summary
        .angles
        .iter()
        .find(|a| a.angle == "right_knee_flexion")
        .unwrap();
    let column = offline.column(Joint::ALL[3], gaitq::kinematics::AngleKind::Flexion);
    let max = column.iter().map(|x| x.unwrap()).fold(f64::MIN, f64::max);
    assert!((knee.max - max).abs() < 1e-3);
    assert!((knee.range_of_motion - (knee.max - knee.min)).abs() < 1e-12);

    // It is persisted, and GetSession / ListSessions read it back.
    let mut client = app.client.clone();
    let stored = client
        .get_session(pb::GetSessionRequest {
            session_id: summary.session_id.clone(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(stored, summary);
    let list = client
        .list_sessions(pb::ListSessionsRequest {
            patient_id: "p-wire".into(),
            page_size: 0,
            page_token: String::new(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(list.sessions, vec![summary]);
    app.finish().await;
}

fn quat(w: f32, x: f32, y: f32, z: f32) -> Option<pb::Quaternion> {
    Some(pb::Quaternion { w, x, y, z })
}

async fn frame_rules_reject_count_and_go_on(b: Backend) {
    let Some(app) = spawn_app(b).await else {
        return;
    };
    let rec = fixture(FIXTURE);
    calibrate_on(&app, "p-rules", &rec).await;
    let f = imu_frames(&rec, 0..10);
    let mut batch1 = vec![f[0], f[1]];
    let mut nan = f[2];
    nan.left_shank = quat(f32::NAN, 0.0, 0.0, 1.0);
    let mut zero = f[3];
    zero.pelvis = quat(0.0, 0.0, 0.0, 0.0);
    let mut off = f[4];
    off.right_foot = quat(1.05, 0.0, 0.0, 0.0);
    let mut near = f[5];
    let p = near.pelvis.as_mut().unwrap();
    for c in [&mut p.w, &mut p.x, &mut p.y, &mut p.z] {
        *c *= 1.004;
    }
    batch1.extend([nan, zero, off, near]);
    // A duplicate of seq 2, then seq 5 again (rejected earlier, so not a
    // duplicate but lower than 6: rejected), then 7.
    let batch2 = vec![f[1], f[4], f[6]];
    let mut missing = f[7];
    missing.right_shank = None;
    let batch3 = vec![missing, f[8], f[8]];
    let (out, s) = run_session(&app, session_start("p-rules"), vec![batch1, batch2, batch3])
        .await
        .unwrap();
    let rej: Vec<(u64, &str)> = out
        .iter()
        .flat_map(|b| &b.rejected)
        .map(|r| (r.seq, r.reason.as_str()))
        .collect();
    assert_eq!(rej.len(), 4, "{rej:?}");
    assert_eq!(rej[0].0, 3);
    assert!(
        rej[0]
            .1
            .starts_with("left_shank: a component is not finite"),
        "{}",
        rej[0].1
    );
    assert_eq!(rej[1], (4, "pelvis: the quaternion is zero"));
    assert_eq!(rej[2].0, 5);
    assert!(
        rej[2].1.starts_with("right_foot: the norm is 1.0500"),
        "{}",
        rej[2].1
    );
    assert_eq!(rej[3], (5, "seq 5 is lower than the last accepted seq 6"));
    let seqs: Vec<u64> = out.iter().flat_map(|b| &b.frames).map(|f| f.seq).collect();
    assert_eq!(seqs, [1, 2, 6, 7, 8, 9]);
    assert_eq!(
        out.iter().map(|b| b.duplicates).collect::<Vec<_>>(),
        [0, 1, 1]
    );
    // The near-unit pelvis was normalized and used: frame 6 equals the offline one.
    let (_, offline) = solve_recording(
        &rec,
        Window::FirstSeconds(2.0),
        &CalibrationOptions::default(),
    )
    .unwrap();
    let six = out[0].frames.iter().find(|f| f.seq == 6).unwrap();
    let hip = six.left_hip.as_ref().unwrap();
    assert!((hip.flexion - offline.frames[5].joints[0].unwrap()[0]).abs() < 1e-3);
    // Missing right shank: right knee and ankle unset, the rest there.
    let eight = angles_of(out[2].frames.iter().find(|f| f.seq == 8).unwrap());
    assert_eq!(
        eight.map(|j| j.is_some()),
        [true, true, true, false, true, false]
    );
    assert_eq!(
        (s.frames_accepted, s.frames_rejected, s.frames_duplicate),
        (6, 4, 2)
    );
    app.finish().await;
}

async fn expect_code(app: &TestApp, reqs: Vec<pb::JointAnglesRequest>) -> tonic::Status {
    let mut client = app.client.clone();
    match client.compute_joint_angles(tokio_stream::iter(reqs)).await {
        Err(e) => e,
        Ok(r) => {
            let mut s = r.into_inner();
            loop {
                match s.next().await {
                    Some(Ok(_)) => continue,
                    Some(Err(e)) => return e,
                    None => panic!("the stream ended without an error"),
                }
            }
        }
    }
}

async fn stream_rules_end_the_stream_with_the_right_code(b: Backend) {
    let Some(app) = spawn_app_with(
        b,
        ServerConfig {
            max_batch_frames: 5,
            ..ServerConfig::default()
        },
    )
    .await
    else {
        return;
    };
    let rec = fixture(FIXTURE);
    let f = imu_frames(&rec, 0..10);

    // Unknown patient.
    let e = expect_code(&app, vec![session_start("p-nobody")]).await;
    assert_eq!(e.code(), Code::NotFound);
    assert!(
        e.message().starts_with("start.patient_id: no such patient"),
        "{}",
        e.message()
    );
    // A known patient without a calibration.
    app.client
        .clone()
        .register_patient(pb::RegisterPatientRequest {
            patient_id: "p-new".into(),
        })
        .await
        .unwrap();
    let e = expect_code(&app, vec![session_start("p-new")]).await;
    assert_eq!(e.code(), Code::FailedPrecondition);
    assert!(
        e.message()
            .starts_with("start.calibration_id: patient `p-new` has no calibration"),
        "{}",
        e.message()
    );
    // A bad patient id.
    let e = expect_code(&app, vec![session_start("Jane Doe")]).await;
    assert_eq!(e.code(), Code::InvalidArgument);
    assert!(e.message().starts_with("start.patient_id:"));

    calibrate_on(&app, "p-s", &rec).await;
    // Unknown calibration.
    let mut start = session_start("p-s");
    if let Some(pb::joint_angles_request::Msg::Start(s)) = &mut start.msg {
        s.calibration_id = Some("c-unknown".into());
    }
    let e = expect_code(&app, vec![start]).await;
    assert_eq!(e.code(), Code::NotFound);
    assert!(
        e.message()
            .starts_with("start.calibration_id: no such calibration"),
        "{}",
        e.message()
    );
    // No start first.
    let e = expect_code(&app, vec![frames_request(f[..2].to_vec())]).await;
    assert_eq!(e.code(), Code::InvalidArgument);
    assert!(
        e.message().starts_with("msg: the first message"),
        "{}",
        e.message()
    );
    // Empty stream.
    let e = expect_code(&app, vec![]).await;
    assert_eq!(e.code(), Code::InvalidArgument);
    // A second start after frames were accepted: error, and the session is interrupted with what was accepted.
    let e = expect_code(
        &app,
        vec![
            session_start("p-s"),
            frames_request(f[..3].to_vec()),
            session_start("p-s"),
        ],
    )
    .await;
    assert_eq!(e.code(), Code::InvalidArgument);
    assert_eq!(e.message(), "start: message 3 is a second `start`");
    // A batch over the limit.
    let e = expect_code(
        &app,
        vec![
            session_start("p-s"),
            frames_request(f[..2].to_vec()),
            frames_request(f[2..8].to_vec()),
        ],
    )
    .await;
    assert_eq!(e.code(), Code::ResourceExhausted);
    assert!(
        e.message()
            .starts_with("frames: message 3 carries 6 frames, more than the limit of 5"),
        "{}",
        e.message()
    );

    let sessions = app.store.list_sessions("p-s", 10, None).await.unwrap();
    assert_eq!(sessions.len(), 2);
    for s in &sessions {
        assert_eq!(s.status, SessionStatus::Interrupted);
    }
    let mut accepted: Vec<u64> = sessions.iter().map(|s| s.state.accepted).collect();
    accepted.sort();
    assert_eq!(accepted, [2, 3]);
    app.finish().await;
}

async fn a_failed_calibration_names_the_sensor_and_stores_nothing(b: Backend) {
    let Some(app) = spawn_app(b).await else {
        return;
    };
    let rec = fixture(FIXTURE);
    // Four seconds: the last two are walking.
    let reqs = calibrate_requests("p-moved", imu_frames(&rec, rec.window(0.0, 4.0)), 100);
    let e = app
        .client
        .clone()
        .calibrate(tokio_stream::iter(reqs))
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::FailedPrecondition);
    assert!(
        e.message()
            .starts_with("frames.pelvis: sensor pelvis moved")
            || e.message().contains("moved"),
        "{}",
        e.message()
    );
    assert!(
        e.message().contains("more than the stillness limit of 3°"),
        "{}",
        e.message()
    );
    assert!(
        !app.store.patient_exists("p-moved").await.unwrap(),
        "nothing stored"
    );
    // A vertical forward axis.
    let mut reqs = calibrate_requests("p-axis", imu_frames(&rec, rec.window(0.0, 2.0)), 100);
    if let Some(pb::calibrate_request::Msg::Start(s)) = &mut reqs[0].msg {
        s.pelvis_forward_axis = "sideways".into();
    }
    let e = app
        .client
        .clone()
        .calibrate(tokio_stream::iter(reqs))
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument);
    assert!(
        e.message().starts_with("start.pelvis_forward_axis:"),
        "{}",
        e.message()
    );
    app.finish().await;
}

/// Opens a session through a channel the test controls.
async fn open_stream(
    app: &TestApp,
    start: pb::JointAnglesRequest,
) -> (
    mpsc::Sender<pb::JointAnglesRequest>,
    tonic::Streaming<pb::JointAnglesResponse>,
) {
    open_stream_on(app.client.clone(), start).await
}

async fn a_client_that_disconnects_leaves_an_interrupted_session(b: Backend) {
    let Some(app) = spawn_app(b).await else {
        return;
    };
    let rec = fixture(FIXTURE);
    calibrate_on(&app, "p-gone", &rec).await;
    let f = imu_frames(&rec, 0..300);
    let proxy = Proxy::start(app.addr).await;
    let (tx, mut stream) = open_stream_on(proxy.client().await, session_start("p-gone")).await;
    tx.send(frames_request(f[..100].to_vec())).await.unwrap();
    let first = next_batch(&mut stream).await;
    tx.send(frames_request(f[100..250].to_vec())).await.unwrap();
    let second = next_batch(&mut stream).await;
    assert_eq!(first.frames.len() + second.frames.len(), 250);
    // The network fails mid-session.
    proxy.cut();
    assert!(stream.next().await.is_none_or(|r| r.is_err()));
    drop(tx);
    let id = first.session_id.clone();
    until_interrupted(&app.store, &id).await;
    let s = app.store.get_session(&id).await.unwrap().unwrap();
    assert_eq!(s.state.accepted, 250);
    assert!(s.ended_at_us.is_some());
    let summary = app
        .client
        .clone()
        .get_session(pb::GetSessionRequest { session_id: id })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(summary.status, pb::SessionStatus::Interrupted as i32);
    assert_eq!(summary.angles.len(), 18);
    app.finish().await;
}

async fn an_interrupted_session_resumes_with_every_frame_once(b: Backend) {
    let Some(app) = spawn_app(b).await else {
        return;
    };
    let rec = fixture(FIXTURE);
    calibrate_on(&app, "p-resume", &rec).await;
    let f = imu_frames(&rec, 0..rec.len());
    let proxy = Proxy::start(app.addr).await;
    let (tx, mut stream) = open_stream_on(proxy.client().await, session_start("p-resume")).await;
    tx.send(frames_request(f[..200].to_vec())).await.unwrap();
    let id = next_batch(&mut stream).await.session_id;
    proxy.cut();
    drop((tx, stream));
    until_interrupted(&app.store, &id).await;
    // The gateway reconnects and resends from a little before the cut.
    let mut start = session_start("p-resume");
    if let Some(pb::joint_angles_request::Msg::Start(s)) = &mut start.msg {
        s.resume_session_id = Some(id.clone());
    }
    let batches: Vec<Vec<pb::ImuFrame>> = f[150..].chunks(100).map(<[_]>::to_vec).collect();
    let (out, summary) = run_session(&app, start.clone(), batches).await.unwrap();
    assert_eq!(summary.session_id, id);
    assert_eq!(summary.status, pb::SessionStatus::Completed as i32);
    assert_eq!(summary.frames_accepted, 720);
    assert_eq!(summary.frames_duplicate, 50);
    assert_eq!(out.iter().map(|b| b.frames.len()).sum::<usize>(), 520);
    // A completed session cannot be resumed.
    let e = expect_code(&app, vec![start]).await;
    assert_eq!(e.code(), Code::FailedPrecondition);
    assert!(
        e.message().starts_with("start.resume_session_id:"),
        "{}",
        e.message()
    );
    app.finish().await;
}

async fn shutdown_persists_open_sessions(b: Backend) {
    let config = ServerConfig {
        drain: Duration::from_millis(300),
        ..ServerConfig::default()
    };
    let Some(mut app) = spawn_app_with(b, config).await else {
        return;
    };
    let rec = fixture(FIXTURE);
    calibrate_on(&app, "p-stop", &rec).await;
    let f = imu_frames(&rec, 0..100);
    let (tx, mut stream) = open_stream(&app, session_start("p-stop")).await;
    tx.send(frames_request(f[..40].to_vec())).await.unwrap();
    let id = next_batch(&mut stream).await.session_id;
    assert_eq!(health_of(&app.channel, "").await, ServingStatus::Serving);

    app.shut_down().await;
    // The open stream was told, and its session saved.
    let end = stream.next().await.unwrap().unwrap_err();
    assert_eq!(end.code(), Code::Unavailable);
    assert!(
        end.message().contains("saved as interrupted"),
        "{}",
        end.message()
    );
    let s = app.store.get_session(&id).await.unwrap().unwrap();
    assert_eq!(s.status, SessionStatus::Interrupted);
    assert_eq!(s.state.accepted, 40);
    drop(tx);
    app.finish().await;
}

async fn health_goes_not_serving_while_draining(b: Backend) {
    let config = ServerConfig {
        drain: Duration::from_secs(30),
        ..ServerConfig::default()
    };
    let Some(mut app) = spawn_app_with(b, config).await else {
        return;
    };
    let rec = fixture(FIXTURE);
    calibrate_on(&app, "p-drain", &rec).await;
    let (tx, mut stream) = open_stream(&app, session_start("p-drain")).await;
    tx.send(frames_request(imu_frames(&rec, 0..5)))
        .await
        .unwrap();
    next_batch(&mut stream).await;
    let _ = app.shutdown_handle().expect("not yet shut down").send(());
    let channel = app.channel.clone();
    eventually("health NOT_SERVING", || {
        let channel = channel.clone();
        async move {
            health_of(&channel, "gaitq.v1.GaitService").await == ServingStatus::NotServing
        }
    })
    .await;
    // New streams are refused while draining; the open one still works.
    let e = expect_code(&app, vec![session_start("p-drain")]).await;
    assert_eq!(e.code(), Code::Unavailable);
    tx.send(frames_request(imu_frames(&rec, 5..10)))
        .await
        .unwrap();
    assert_eq!(next_batch(&mut stream).await.frames.len(), 5);
    // Half-close: the session completes normally inside the drain period.
    drop(tx);
    match stream.next().await.unwrap().unwrap().msg {
        Some(Out::Summary(s)) => assert_eq!(
            (s.status, s.frames_accepted),
            (pb::SessionStatus::Completed as i32, 10)
        ),
        other => panic!("{other:?}"),
    }
    app.shut_down().await;
    app.finish().await;
}

async fn align_stream_returns_level_frame_orientations(b: Backend) {
    let Some(app) = spawn_app(b).await else {
        return;
    };
    let rec = fixture(FIXTURE);
    let cal = calibrate_on(&app, "p-align", &rec).await;
    let reqs = vec![
        pb::AlignRequest {
            msg: Some(pb::align_request::Msg::Start(pb::AlignStart {
                patient_id: "p-align".into(),
                calibration_id: None,
            })),
        },
        pb::AlignRequest {
            msg: Some(pb::align_request::Msg::Frames(pb::FrameBatch {
                frames: imu_frames(&rec, 0..3),
            })),
        },
    ];
    let mut s = app
        .client
        .clone()
        .align_stream(tokio_stream::iter(reqs))
        .await
        .unwrap()
        .into_inner();
    let r = s.next().await.unwrap().unwrap();
    assert!(s.next().await.is_none());
    assert_eq!(r.calibration_id, cal.calibration_id);
    assert_eq!(r.frames.len(), 3);
    // In the N-pose every segment is upright and faces +X of the level
    // frame: q_LB = C = q_x(+90°) = (cos 45°, sin 45°, 0, 0).
    let h = std::f32::consts::FRAC_1_SQRT_2;
    for f in &r.frames {
        for q in [&f.pelvis, &f.left_thigh, &f.right_foot] {
            let q = q.as_ref().unwrap();
            let d = ((q.w - h).abs() + (q.x - h).abs() + q.y.abs() + q.z.abs())
                .min((q.w + h).abs() + (q.x + h).abs() + q.y.abs() + q.z.abs());
            assert!(d < 1e-5, "{q:?}");
        }
    }
    app.finish().await;
}

async fn health_and_reflection_answer(b: Backend) {
    let Some(app) = spawn_app(b).await else {
        return;
    };
    assert_eq!(
        health_of(&app.channel, "gaitq.v1.GaitService").await,
        ServingStatus::Serving
    );

    use tonic_reflection::pb::v1::{
        ServerReflectionRequest, server_reflection_client::ServerReflectionClient,
        server_reflection_request::MessageRequest, server_reflection_response::MessageResponse,
    };
    let mut refl = ServerReflectionClient::new(app.channel.clone());
    let req = ServerReflectionRequest {
        host: String::new(),
        message_request: Some(MessageRequest::ListServices(String::new())),
    };
    let mut s = refl
        .server_reflection_info(tokio_stream::iter(vec![req]))
        .await
        .unwrap()
        .into_inner();
    let r = s.next().await.unwrap().unwrap();
    let Some(MessageResponse::ListServicesResponse(list)) = r.message_response else {
        panic!("{r:?}")
    };
    let names: Vec<String> = list.service.into_iter().map(|s| s.name).collect();
    assert!(
        names.contains(&"gaitq.v1.GaitService".to_owned()),
        "{names:?}"
    );
    assert!(
        names.contains(&"grpc.health.v1.Health".to_owned()),
        "{names:?}"
    );
    app.finish().await;
}

async fn concurrent_calibrations_get_distinct_versions(b: Backend) {
    let Some(app) = spawn_app(b).await else {
        return;
    };
    let rec = fixture(FIXTURE);
    let mut tasks = Vec::new();
    for _ in 0..6 {
        let client = app.client.clone();
        let reqs = calibrate_requests("p-race", imu_frames(&rec, rec.window(0.0, 2.0)), 40);
        tasks.push(tokio::spawn(async move {
            client.clone().calibrate(tokio_stream::iter(reqs)).await
        }));
    }
    let mut versions = Vec::new();
    for t in tasks {
        versions.push(
            t.await
                .unwrap()
                .unwrap()
                .into_inner()
                .calibration
                .unwrap()
                .version,
        );
    }
    versions.sort();
    assert_eq!(versions, [1, 2, 3, 4, 5, 6]);
    app.finish().await;
}

both_backends!(
    concurrent_calibrations_get_distinct_versions,
    calibration_is_stored_and_read_back,
    angles_through_the_wire_equal_the_offline_pipeline,
    frame_rules_reject_count_and_go_on,
    stream_rules_end_the_stream_with_the_right_code,
    a_failed_calibration_names_the_sensor_and_stores_nothing,
    a_client_that_disconnects_leaves_an_interrupted_session,
    an_interrupted_session_resumes_with_every_frame_once,
    shutdown_persists_open_sessions,
    health_goes_not_serving_while_draining,
    align_stream_returns_level_frame_orientations,
    health_and_reflection_answer,
);

async fn the_summary_carries_gait_figures_and_the_frames_are_stored(b: Backend) {
    let config = ServerConfig {
        checkpoint_interval: Duration::from_millis(50),
        ..ServerConfig::default()
    };
    let Some(app) = spawn_app_with(b, config).await else {
        return;
    };
    // Own simulator: 20 s of gait at 60 Hz, 109.1 steps/min.
    let sim = gaitq::sim::simulate(&gaitq::sim::SimOptions {
        duration_s: 20.0,
        noise_deg: 0.2,
        ..Default::default()
    });
    let rec = sim.recording;
    calibrate_on(&app, "p-gait", &rec).await;
    let frames = imu_frames(&rec, 0..rec.len());
    // Small batches, each a little apart, so that several checkpoints store frames mid-session.
    let (tx, mut stream) = open_stream(&app, session_start("p-gait")).await;
    let mut got = Vec::new();
    for chunk in frames.chunks(100) {
        tx.send(frames_request(chunk.to_vec())).await.unwrap();
        got.extend(next_batch(&mut stream).await.frames);
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    drop(tx);
    let summary = match stream.next().await.unwrap().unwrap().msg {
        Some(Out::Summary(s)) => s,
        other => panic!("{other:?}"),
    };
    let g = summary.gait.as_ref().expect("walking");
    let cadence = 120.0 / gaitq::sim::Motion::GAIT_STRIDE_S;
    assert!(
        (g.cadence_steps_per_min - cadence).abs() < 0.01 * cadence,
        "{}",
        g.cadence_steps_per_min
    );
    let (l, r) = (g.left.as_ref().unwrap(), g.right.as_ref().unwrap());
    assert!(l.strides >= 14 && r.strides >= 14, "{l:?} {r:?}");
    assert_eq!(g.rom_symmetry_pct.len(), 9);
    assert!(summary.repetitions.is_none());
    // The stored frames come back, in order, equal to what was streamed (f32 storage).
    let mut s = app
        .client
        .clone()
        .get_session_angles(pb::GetSessionAnglesRequest {
            session_id: summary.session_id.clone(),
        })
        .await
        .unwrap()
        .into_inner();
    let mut stored = Vec::new();
    while let Some(b) = s.next().await {
        stored.extend(b.unwrap().frames);
    }
    assert_eq!(stored.len(), got.len());
    for (a, b) in stored.iter().zip(&got) {
        assert_eq!((a.seq, a.timestamp_us), (b.seq, b.timestamp_us));
        let (x, y) = (angles_of(a), angles_of(b));
        for j in 0..6 {
            let (x, y) = (x[j].unwrap(), y[j].unwrap());
            assert!((0..3).all(|k| (x[k] - y[k]).abs() < 1e-4), "{x:?} {y:?}");
        }
    }
    // GetSession carries the same figures.
    let again = app
        .client
        .clone()
        .get_session(pb::GetSessionRequest {
            session_id: summary.session_id.clone(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(again.gait, summary.gait);
    let e = app
        .client
        .clone()
        .get_session_angles(pb::GetSessionAnglesRequest {
            session_id: "nope".into(),
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::NotFound);
    app.finish().await;
}

async fn a_sit_to_stand_session_counts_repetitions(b: Backend) {
    let Some(app) = spawn_app(b).await else {
        return;
    };
    let sim = gaitq::sim::simulate(&gaitq::sim::SimOptions {
        motion: gaitq::sim::Motion::SitToStand,
        duration_s: 22.0,
        ..Default::default()
    });
    calibrate_on(&app, "p-sts", &sim.recording).await;
    let frames = imu_frames(&sim.recording, 0..sim.recording.len());
    let (_, s) = run_session(
        &app,
        session_start("p-sts"),
        frames.chunks(200).map(<[_]>::to_vec).collect(),
    )
    .await
    .unwrap();
    assert!(s.gait.is_none());
    let r = s.repetitions.expect("repetitions");
    assert_eq!(r.count, 4, "20 s of 5 s repetitions");
    assert!(r.angle.ends_with("_flexion"));
    app.finish().await;
}

both_backends!(
    the_summary_carries_gait_figures_and_the_frames_are_stored,
    a_sit_to_stand_session_counts_repetitions
);
