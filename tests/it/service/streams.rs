//! The angle and align streams: the wire equals the offline pipeline, and
//! the frame and stream rules.
use super::*;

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
    let e = stream_error(&app, vec![session_start("p-nobody")]).await;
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
    let e = stream_error(&app, vec![session_start("p-new")]).await;
    assert_eq!(e.code(), Code::FailedPrecondition);
    assert!(
        e.message()
            .starts_with("start.calibration_id: patient `p-new` has no calibration"),
        "{}",
        e.message()
    );
    // A bad patient id.
    let e = stream_error(&app, vec![session_start("Jane Doe")]).await;
    assert_eq!(e.code(), Code::InvalidArgument);
    assert!(e.message().starts_with("start.patient_id:"));

    calibrate_on(&app, "p-s", &rec).await;
    // Unknown calibration.
    let mut start = session_start("p-s");
    if let Some(pb::joint_angles_request::Msg::Start(s)) = &mut start.msg {
        s.calibration_id = Some("c-unknown".into());
    }
    let e = stream_error(&app, vec![start]).await;
    assert_eq!(e.code(), Code::NotFound);
    assert!(
        e.message()
            .starts_with("start.calibration_id: no such calibration"),
        "{}",
        e.message()
    );
    // No start first.
    let e = stream_error(&app, vec![frames_request(f[..2].to_vec())]).await;
    assert_eq!(e.code(), Code::InvalidArgument);
    assert!(
        e.message().starts_with("msg: the first message"),
        "{}",
        e.message()
    );
    // Empty stream.
    let e = stream_error(&app, vec![]).await;
    assert_eq!(e.code(), Code::InvalidArgument);
    // A second start after frames were accepted: error, and the session is interrupted with what was accepted.
    let e = stream_error(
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
    let e = stream_error(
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

both_backends!(
    angles_through_the_wire_equal_the_offline_pipeline,
    frame_rules_reject_count_and_go_on,
    stream_rules_end_the_stream_with_the_right_code,
    align_stream_returns_level_frame_orientations,
);
