//! Walking calibrations through the service: the same angles as offline,
//! the 6-D link, and a resumed session's heading correction.
use super::*;

/// The calibration as stored: its walking fit as `Calibrate` returned it.
async fn assert_stored_as_returned(app: &TestApp, cal: &pb::Calibration) {
    let stored = app
        .client
        .clone()
        .get_calibration(pb::GetCalibrationRequest {
            calibration_id: cal.calibration_id.clone(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(stored.walking, cal.walking);
}

/// Every frame of `rec` in batches of 200.
fn in_batches_of_200(rec: &gaitq::model::Recording) -> Vec<Vec<pb::ImuFrame>> {
    imu_frames(rec, 0..rec.len())
        .chunks(200)
        .map(<[_]>::to_vec)
        .collect()
}

/// A walking calibration and a ten-minute session with drifting, stepping
/// magnetometers through the service give the offline pipeline's angles
/// (the wire carries f32 quaternions: within 1e-3°), and the batches
/// carry the joints' heading states.
async fn a_walking_session_through_the_service_equals_offline(b: Backend) {
    let Some(app) = spawn_app(b).await else {
        return;
    };
    let sim = simulate(&SimOptions {
        duration_s: 600.0,
        noise_rms_deg: NOISE_RMS_DEG,
        mag_drift_deg_per_min: 0.5,
        mag_step: Some((20.0, 300.0)),
        turn_round_every_s: 60.0,
        seed: 3,
        ..SimOptions::default()
    });
    let rec = &sim.recording;
    let (window, options) = walking_window(rec, NPOSE_S, WALK_S, &CalibrationOptions::default());
    let rounded = as_on_the_wire(rec);
    let (offline_cal, offline) = solve_recording(&rounded, window, &options).unwrap();
    // And the full-precision offline result, as `gaitq angles` gives it.
    let (_, full) = solve_recording(rec, window, &options).unwrap();

    let cal = calibrate_walking(&app, "p-walk", rec, window).await;
    assert_eq!(cal.method, pb::CalibrationMethod::Walking as i32);
    let fit = cal.walking.as_ref().expect("the walking fit");
    assert_eq!(fit.knees.len(), 2);
    assert!(
        fit.knees.iter().all(|k| k.used && k.hinge_fit > 0.99),
        "{fit:?}"
    );
    assert_eq!(
        fit.npose_frames as usize,
        offline_cal.walking.as_ref().unwrap().npose_frames
    );
    assert!((cal.heading_deg - offline_cal.heading_rad.to_degrees()).abs() < 1e-3);

    let batches = in_batches_of_200(rec);
    let (out, summary) = run_session(&app, session_start("p-walk"), batches)
        .await
        .unwrap();
    let (mut n, mut reported, mut tracking) = (0usize, 0usize, false);
    let (mut worst, mut worst_full) = (0f64, 0f64);
    for batch in &out {
        if !batch.heading.is_empty() {
            assert_eq!(batch.heading.len(), 6);
            reported += 1;
            tracking |= batch
                .heading
                .iter()
                .all(|h| h.state == pb::HeadingState::Tracking as i32);
        }
        for f in &batch.frames {
            let (want, want_full) = (&offline.frames[n], &full.frames[n]);
            for (j, a) in angles_of(f).iter().enumerate() {
                let a = a.unwrap();
                let (w, wf) = (want.joints[j].unwrap(), want_full.joints[j].unwrap());
                for k in 0..3 {
                    worst = worst.max((a[k] - w[k]).abs());
                    worst_full = worst_full.max((a[k] - wf[k]).abs());
                }
            }
            n += 1;
        }
    }
    assert_eq!(n, rec.len());
    assert!(
        worst < 1e-6,
        "the service differs from offline on its inputs by {worst}°"
    );
    assert!(
        worst_full < 1e-3,
        "the service differs from full-precision offline by {worst_full}°"
    );
    assert!(reported >= 100, "heading states in {reported} batches");
    assert_eq!(summary.heading.len(), 6, "the summary's heading states");
    assert!(
        summary
            .heading
            .iter()
            .all(|h| h.state != pb::HeadingState::Unspecified as i32
                && h.rating > 0.0
                && h.rating <= 1.0 + 1e-9
                && h.offset_deg.is_finite()),
        "{:?}",
        summary.heading
    );
    // The 20° step of the right shank's sensor was re-anchored at its two
    // joints.
    let reanchors = |joint: &str| {
        summary
            .heading
            .iter()
            .find(|h| h.joint == joint)
            .unwrap()
            .reanchors
    };
    assert!(
        reanchors("right_knee") >= 1 && reanchors("right_ankle") >= 1,
        "{:?}",
        summary.heading
    );
    // And as stored.
    let stored = app
        .client
        .clone()
        .get_session(pb::GetSessionRequest {
            session_id: summary.session_id.clone(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(stored.heading, summary.heading);
    assert!(tracking, "every joint tracking at some point");
    app.finish().await;
}

/// 6-D fusion (every sensor's heading anywhere) calibrated over gRPC with
/// the default leg headings: the server links the legs through the hips,
/// as offline, says so in the calibration and keeps it in storage.
async fn a_six_d_calibration_links_the_legs_and_says_so(b: Backend) {
    let Some(app) = spawn_app(b).await else {
        return;
    };
    let sim = simulate(&SimOptions {
        duration_s: NPOSE_S + WALK_S,
        noise_rms_deg: NOISE_RMS_DEG,
        mag_offset_deg: 180.0,
        seed: 4,
        ..SimOptions::default()
    });
    let rec = &sim.recording;
    let (window, options) = walking_window(rec, NPOSE_S, WALK_S, &CalibrationOptions::default());
    let (offline, _) = solve_recording(&as_on_the_wire(rec), window, &options).unwrap();
    assert!(offline.walking.as_ref().unwrap().legs_linked);
    let cal = calibrate_walking(&app, "p-6d", rec, window).await;
    let fit = cal.walking.as_ref().unwrap();
    assert!(fit.legs_linked, "{:?}", cal.warnings);
    assert_eq!(fit.declared_axis_error_deg, None);
    assert!(
        cal.warnings
            .iter()
            .any(|w| w.contains("linked to the pelvis through the hips")),
        "{:?}",
        cal.warnings
    );
    assert!((cal.heading_deg - offline.heading_rad.to_degrees()).abs() < 1e-3);
    assert_stored_as_returned(&app, &cal).await;
    app.finish().await;
}

/// Through the service: a walking session interrupted after two minutes
/// and resumed goes on with the heading correction it had: the angles
/// after the resume are offline's resumed from the stored states, and
/// close to the uninterrupted stream's, where a tracker started afresh
/// from the calibration is degrees off.
async fn a_resumed_walking_session_keeps_its_heading_correction(b: Backend) {
    use gaitq::kinematics::StreamSolver;
    let Some(app) = spawn_app(b).await else {
        return;
    };
    let sim = simulate(&SimOptions {
        duration_s: 240.0,
        noise_rms_deg: NOISE_RMS_DEG,
        mag_drift_deg_per_min: 0.5,
        seed: 4,
        ..SimOptions::default()
    });
    let rec = as_on_the_wire(&sim.recording);
    let (window, options) = walking_window(&rec, NPOSE_S, WALK_S, &CalibrationOptions::default());
    let (_, uninterrupted) = solve_recording(&rec, window, &options).unwrap();
    // The wire gets the full-precision recording (rounded once, as the
    // offline `rec` is).
    calibrate_walking(&app, "p-walk-resume", &sim.recording, window).await;
    let frames = imu_frames(&sim.recording, 0..rec.len());

    // Two minutes, every frame answered, then the connection fails.
    let cut = 120 * 60;
    // Through a proxy to cut, as a network failure would: a client that
    // only closed its side would have the session completed.
    let proxy = Proxy::start(app.addr).await;
    let (tx, mut stream) =
        open_stream_on(proxy.client().await, session_start("p-walk-resume")).await;
    let (mut answered, mut id) = (0, String::new());
    for c in frames[..cut].chunks(600) {
        tx.send(frames_request(c.to_vec())).await.unwrap();
        let b = next_batch(&mut stream).await;
        if id.is_empty() {
            id = b.session_id.clone();
        }
        answered += b.frames.len();
    }
    assert_eq!(answered, cut);
    proxy.cut();
    drop((tx, stream));
    until_interrupted(&app.store, &id).await;
    let saved = app
        .store
        .get_session(&id)
        .await
        .unwrap()
        .unwrap()
        .state
        .heading;
    let saved = saved.expect("the joints' heading states are saved");

    let mut resume = session_start("p-walk-resume");
    if let Some(pb::joint_angles_request::Msg::Start(s)) = &mut resume.msg {
        s.resume_session_id = Some(id.clone());
    }
    let batches: Vec<Vec<pb::ImuFrame>> = frames[cut..].chunks(600).map(<[_]>::to_vec).collect();
    let (out, _) = run_session(&app, resume, batches).await.unwrap();
    // Offline with the calibration as stored (its heading model as the
    // database keeps it), from the stored states.
    let stored = app
        .store
        .latest_calibration("p-walk-resume")
        .await
        .unwrap()
        .expect("the calibration")
        .calibration;
    let mut offline = StreamSolver::resumed(&stored, Some(&saved));
    let mut afresh = StreamSolver::new(&stored);
    let (mut n, mut worst, mut drift, mut fresh) = (cut, 0f64, 0f64, 0f64);
    for b in &out {
        for f in &b.frames {
            let want = offline.solve(rec.times[n], &rec.frames[n]).1;
            let new = afresh.solve(rec.times[n], &rec.frames[n]).1;
            for (j, a) in angles_of(f).iter().enumerate() {
                let (a, w) = (a.unwrap(), want.joints[j].unwrap());
                let u = uninterrupted.frames[n].joints[j].unwrap();
                let x = new.joints[j].unwrap();
                for k in 0..3 {
                    worst = worst.max((a[k] - w[k]).abs());
                    drift = drift.max((a[k] - u[k]).abs());
                    fresh = fresh.max((x[k] - u[k]).abs());
                }
            }
            n += 1;
        }
    }
    assert_eq!(n, rec.len());
    eprintln!(
        "after the resume: {worst:.2e}° from offline resumed, {drift:.3}° from uninterrupted (a fresh tracker {fresh:.2}°)"
    );
    assert!(worst < 1e-6, "the service differs from offline by {worst}°");
    assert!(
        drift < 0.5,
        "the resumed stream is {drift}° off the uninterrupted one"
    );
    assert!(fresh > 1.0, "a fresh tracker must be off here: {fresh}°");
    app.finish().await;
}
both_backends!(a_resumed_walking_session_keeps_its_heading_correction);

/// Through the service: a walking calibration on sit-to-stands (planar, so
/// no heading offset shows) returns its knees and ankles UNDETERMINED with
/// rating 0 in `Calibration.walking.joints`, stored so; a session too short
/// for the tracker to find the ankles reports them UNDETERMINED in its
/// batches and counts them in its summary.
async fn undetermined_joints_are_said_on_the_wire_and_in_the_summary(b: Backend) {
    let Some(app) = spawn_app(b).await else {
        return;
    };
    let sim = simulate(&SimOptions {
        duration_s: NPOSE_S + WALK_S,
        motion: gaitq::sim::Motion::SitToStand,
        noise_rms_deg: NOISE_RMS_DEG,
        seed: 5,
        ..SimOptions::default()
    });
    let rec = &sim.recording;
    let (window, _) = walking_window(rec, NPOSE_S, WALK_S, &CalibrationOptions::default());
    let cal = calibrate_walking(&app, "p-undetermined", rec, window).await;
    let fit = cal.walking.as_ref().unwrap();
    let names: Vec<&str> = fit.joints.iter().map(|j| j.joint.as_str()).collect();
    assert_eq!(
        names,
        [
            "left_hip",
            "right_hip",
            "left_knee",
            "right_knee",
            "left_ankle",
            "right_ankle"
        ]
    );
    for j in &fit.joints {
        let undetermined = j.state == pb::HeadingState::Undetermined as i32;
        assert_eq!(undetermined, !j.joint.ends_with("hip"), "{j:?}");
        if undetermined {
            assert_eq!(j.rating, 0.0, "{j:?}");
            assert!(
                cal.warnings.iter().any(|w| w.contains(&j.joint)),
                "no warning names {}: {:?}",
                j.joint,
                cal.warnings
            );
        }
    }
    assert_stored_as_returned(&app, &cal).await;
    // 20 s of the same sit-to-stands: the tracker finds nothing.
    let batches = in_batches_of_200(rec);
    let (out, summary) = run_session(&app, session_start("p-undetermined"), batches)
        .await
        .unwrap();
    for batch in out.iter().filter(|b| !b.heading.is_empty()) {
        for h in batch.heading.iter().filter(|h| !h.joint.ends_with("hip")) {
            assert_eq!(h.state, pb::HeadingState::Undetermined as i32, "{h:?}");
            assert!(h.rating < 0.3, "{h:?}");
        }
    }
    assert_eq!(summary.undetermined_joints, 4, "{:?}", summary.heading);
    app.finish().await;
}
both_backends!(undetermined_joints_are_said_on_the_wire_and_in_the_summary);

both_backends!(
    a_walking_session_through_the_service_equals_offline,
    a_six_d_calibration_links_the_legs_and_says_so,
);
