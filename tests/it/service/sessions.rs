//! A session's life: a disconnect, a resume, a shutdown, health while
//! draining, and the summary's figures.
use super::*;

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
    let e = stream_error(&app, vec![start]).await;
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
    let e = stream_error(&app, vec![session_start("p-drain")]).await;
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
        noise_rms_deg: 0.2 * 3f64.sqrt(),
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
    a_client_that_disconnects_leaves_an_interrupted_session,
    an_interrupted_session_resumes_with_every_frame_once,
    shutdown_persists_open_sessions,
    health_goes_not_serving_while_draining,
    health_and_reflection_answer,
    the_summary_carries_gait_figures_and_the_frames_are_stored,
    a_sit_to_stand_session_counts_repetitions,
);
