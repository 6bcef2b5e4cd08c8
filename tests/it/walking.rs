//! The walking calibration against the simulator's ground truth: the
//! heading from the knees, whatever the declared pelvis axis says. Each
//! case also runs the static N-pose method on the same recording, which
//! must stay bad there (or the test does not bite).

use crate::app::*;
use crate::both_backends;
use crate::support::worst_rmse;
use gaitq::analysis::{Window, solve_recording, walking_window};
use gaitq::grpc::client::requests;
use gaitq::grpc::pb;
use gaitq::kinematics::CalibrationOptions;
use gaitq::sim::{Motion, SimOptions, simulate};

const NPOSE_S: f64 = 2.0;
const WALK_S: f64 = 20.0;
/// 1° of noise per sensor: the RMS angle of each sample's error rotation
/// is 1° (the simulator's `noise_deg` is per axis).
const NOISE_PER_AXIS_DEG: f64 = 0.577_350_269_189_625_8;

/// (static, walking) worst RMSE over the 18 angles, degrees.
fn both_methods(opt: &SimOptions) -> (f64, f64) {
    let sim = simulate(opt);
    let options = CalibrationOptions::default();
    let (_, fixed) = solve_recording(&sim.recording, Window::FirstSeconds(NPOSE_S), &options)
        .expect("static calibration");
    let (window, walking) = walking_window(&sim.recording, NPOSE_S, WALK_S, &options);
    let (cal, walked) =
        solve_recording(&sim.recording, window, &walking).expect("walking calibration");
    // The sensors' headings agree here: no warning that they do not.
    assert!(!cal.warns_sensors_disagree(), "{:?}", cal.warnings);
    let fit = cal.walking.expect("a walking fit");
    assert!(fit.knees.iter().all(|k| k.used), "{fit:?}");
    let off = fit.declared_axis_error_deg.expect("a declared heading");
    let wrapped = (off - opt.forward_axis_error_deg + 540.0).rem_euclid(360.0) - 180.0;
    assert!(
        wrapped.abs() < 3.0,
        "reported the declared axis {off:.1}° off, truly {}°",
        opt.forward_axis_error_deg
    );
    (
        worst_rmse(&sim.truth, &fixed),
        worst_rmse(&sim.truth, &walked),
    )
}

/// The worst (static, walking) RMSE over every motion, declared-axis error
/// and seed, for recordings made by `opt`.
fn worst_over_cases(lopsided: bool, errors: &[f64]) -> (f64, f64) {
    let mut worst_walking: f64 = 0.0;
    let mut best_static = f64::INFINITY;
    for motion in [Motion::Gait, Motion::SitToStand] {
        for &error in errors {
            for seed in 1..=5 {
                let opt = SimOptions {
                    motion,
                    duration_s: NPOSE_S + WALK_S,
                    npose_s: NPOSE_S,
                    noise_deg: NOISE_PER_AXIS_DEG,
                    forward_axis_error_deg: error,
                    lopsided,
                    seed,
                    ..SimOptions::default()
                };
                let (fixed, walked) = both_methods(&opt);
                eprintln!(
                    "{motion} pelvis {error}° lopsided {lopsided} seed {seed}: static {fixed:.2}°, walking {walked:.2}°"
                );
                worst_walking = worst_walking.max(walked);
                best_static = best_static.min(fixed);
            }
        }
    }
    (best_static, worst_walking)
}

#[test]
fn a_crooked_pelvis_sensor_does_not_matter_to_the_walking_calibration() {
    let (best_static, worst_walking) = worst_over_cases(false, &[20.0, 45.0, 90.0, 180.0]);
    assert!(
        best_static >= 8.0,
        "the static method must be bad here: {best_static:.2}°"
    );
    assert!(
        worst_walking <= 1.5,
        "walking calibration worst RMSE {worst_walking:.2}°"
    );
}

#[test]
fn lopsided_gait_with_a_crooked_pelvis_sensor_stays_within_two_degrees() {
    let (best_static, worst_walking) = worst_over_cases(true, &[20.0, 45.0, 90.0, 180.0]);
    assert!(
        best_static >= 8.0,
        "the static method must be bad here: {best_static:.2}°"
    );
    assert!(
        worst_walking <= 2.0,
        "walking calibration worst RMSE {worst_walking:.2}°"
    );
}

#[test]
fn without_any_disturbance_the_walking_calibration_is_within_a_degree() {
    let (_, worst_walking) = worst_over_cases(false, &[0.0]);
    assert!(
        worst_walking <= 1.0,
        "walking calibration worst RMSE {worst_walking:.2}°"
    );
    // And noise-free, the static method is exact, as it always was.
    let sim = simulate(&SimOptions {
        duration_s: NPOSE_S + WALK_S,
        ..SimOptions::default()
    });
    let (_, fixed) = solve_recording(
        &sim.recording,
        Window::FirstSeconds(NPOSE_S),
        &CalibrationOptions::default(),
    )
    .unwrap();
    assert!(worst_rmse(&sim.truth, &fixed) < 1e-9);
}

/// The recording as the wire carries it (f32 quaternions, microsecond time
/// stamps), for offline results to compare the service's with.
fn as_on_the_wire(rec: &gaitq::model::Recording) -> gaitq::model::Recording {
    let mut rounded = rec.clone();
    for t in &mut rounded.times {
        *t = (*t * 1e6).round() / 1e6;
    }
    for f in &mut rounded.frames {
        for q in f.orientations.iter_mut().flatten() {
            let c = [q.w, q.i, q.j, q.k].map(|v| f64::from(v as f32));
            *q = gaitq::kinematics::rotation::unit_quaternion(c[0], c[1], c[2], c[3]).unwrap();
        }
    }
    rounded
}

/// A walking calibration of `patient` over gRPC on `window` of `rec`.
async fn calibrate_walking(
    app: &TestApp,
    patient: &str,
    rec: &gaitq::model::Recording,
    window: Window,
) -> pb::Calibration {
    let start = pb::CalibrationStart {
        method: pb::CalibrationMethod::Walking as i32,
        npose_seconds: NPOSE_S,
        ..requests::calibration_start(patient, "+z")
    };
    let frames = imu_frames(rec, window.frames(rec));
    app.client
        .clone()
        .calibrate(tokio_stream::iter(requests::calibrate_requests(
            start, &frames, 100,
        )))
        .await
        .expect("walking calibration")
        .into_inner()
        .calibration
        .unwrap()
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
        noise_deg: NOISE_PER_AXIS_DEG,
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

    let batches: Vec<Vec<pb::ImuFrame>> = imu_frames(rec, 0..rec.len())
        .chunks(200)
        .map(<[_]>::to_vec)
        .collect();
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

both_backends!(a_walking_session_through_the_service_equals_offline);

/// 6-D fusion (every sensor's heading anywhere) calibrated over gRPC with
/// the default leg headings: the server links the legs through the hips,
/// as offline, says so in the calibration and keeps it in storage.
async fn a_six_d_calibration_links_the_legs_and_says_so(b: Backend) {
    let Some(app) = spawn_app(b).await else {
        return;
    };
    let sim = simulate(&SimOptions {
        duration_s: NPOSE_S + WALK_S,
        noise_deg: NOISE_PER_AXIS_DEG,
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
    app.finish().await;
}

both_backends!(a_six_d_calibration_links_the_legs_and_says_so);

/// Ten minutes of gait with a turn round every minute, 1° noise.
fn ten_minutes(opt: SimOptions) -> SimOptions {
    SimOptions {
        duration_s: 600.0,
        noise_deg: NOISE_PER_AXIS_DEG,
        turn_round_every_s: 60.0,
        ..opt
    }
}

/// The truth and the walking method's angles.
fn walked(opt: &SimOptions) -> (gaitq::model::AngleSeries, gaitq::model::AngleSeries) {
    let sim = simulate(opt);
    let (window, options) = walking_window(
        &sim.recording,
        NPOSE_S,
        WALK_S,
        &CalibrationOptions::default(),
    );
    let (_, angles) = solve_recording(&sim.recording, window, &options).unwrap();
    (sim.truth, angles)
}

/// The worst RMSE over the 18 angles in each one-second window.
fn one_second_rmse(truth: &gaitq::model::AngleSeries, got: &gaitq::model::AngleSeries) -> Vec<f64> {
    let per = 60;
    (0..truth.len() / per)
        .map(|w| {
            let r = w * per..(w + 1) * per;
            let slice = |s: &gaitq::model::AngleSeries| gaitq::model::AngleSeries {
                times: s.times[r.clone()].to_vec(),
                frames: s.frames[r.clone()].to_vec(),
            };
            worst_rmse(&slice(truth), &slice(got))
        })
        .collect()
}

#[test]
fn heading_drift_is_tracked_over_ten_minutes_of_gait_with_turns() {
    for seed in [1, 2] {
        let opt = ten_minutes(SimOptions {
            mag_drift_deg_per_min: 0.5,
            seed,
            ..SimOptions::default()
        });
        let (fixed, walking) = both_methods(&opt);
        eprintln!("drift ±0.5°/min seed {seed}: static {fixed:.2}°, walking {walking:.2}°");
        assert!(
            fixed >= 2.0,
            "the static method must suffer here: {fixed:.2}°"
        );
        assert!(walking <= 1.5, "walking {walking:.2}°");
    }
}

#[test]
fn a_heading_step_of_one_sensor_is_re_anchored() {
    let (truth, got) = walked(&ten_minutes(SimOptions {
        mag_step: Some((20.0, 300.0)),
        ..SimOptions::default()
    }));
    let whole = worst_rmse(&truth, &got);
    let windows = one_second_rmse(&truth, &got);
    let worst_before = windows[..300].iter().cloned().fold(0.0, f64::max);
    let recovered = windows[300..]
        .iter()
        .rposition(|&r| r >= 3.0)
        .map_or(0, |i| i + 1);
    eprintln!(
        "20° step at 5 min: whole run {whole:.2}°, 1-s RMSE before {worst_before:.2}°, under 3° again {recovered} s after"
    );
    assert!(whole <= 2.0, "whole run {whole:.2}°");
    assert!(
        recovered <= 15,
        "1-s RMSE back under 3° only after {recovered} s"
    );
}

#[test]
fn a_minute_of_standing_still_changes_nothing() {
    // Lopsided: the joints' mean rotations in gait differ from standing, so
    // a tracker that learnt from standing would go wrong.
    let base = ten_minutes(SimOptions {
        mag_drift_deg_per_min: 0.5,
        lopsided: true,
        ..SimOptions::default()
    });
    let (t0, g0) = walked(&base);
    let (t1, g1) = walked(&SimOptions {
        stand_still: Some((240.0, 60.0)),
        ..base
    });
    let (without, with) = (worst_rmse(&t0, &g0), worst_rmse(&t1, &g1));
    eprintln!("60 s standing still: {with:.2}° (without {without:.2}°)");
    assert!(with <= without + 0.05, "{with:.2}° against {without:.2}°");
}

/// The real Xsens MTw walking trial: the walking calibration keeps the
/// sagittal angles of the static method (whose declared `+z` it finds
/// 12.9° off the knees' heading) and reports its fit.
#[test]
fn the_real_xsens_trial_keeps_its_sagittal_angles_with_the_walking_calibration() {
    let rec = gaitq::formats::import(&crate::support::data("xsens-mtw-walking"))
        .unwrap()
        .0;
    let options = CalibrationOptions::default();
    let (_, fixed) = solve_recording(&rec, Window::FirstSeconds(1.0), &options).unwrap();
    let (window, walking) = walking_window(&rec, 1.0, 30.0, &options);
    let (cal, walked) = solve_recording(&rec, window, &walking).unwrap();
    // Its sensors' magnetometers agree: the knees' offsets are within 2.8°.
    assert!(!cal.warns_sensors_disagree(), "{:?}", cal.warnings);
    let fit = cal.walking.expect("a walking fit");
    // So by default its legs' headings are trusted, not linked by the hips.
    assert!(!fit.legs_linked);
    assert!(
        fit.knees
            .iter()
            .all(|k| k.used && k.cycles >= 10 && k.hinge_fit > 0.98),
        "{fit:?}"
    );
    let off = fit.declared_axis_error_deg.unwrap();
    assert!(
        (-16.0..=-10.0).contains(&off),
        "the declared axis is {off:.1}° off"
    );
    let cmp = gaitq::analysis::compare(&fixed, &walked, 10);
    for c in cmp
        .iter()
        .filter(|c| c.column.ends_with("_flexion") && !c.column.contains("ankle"))
    {
        let cmc = c.cmc.unwrap();
        eprintln!("{}: CMC {cmc:.3}, RMSE {:.2}°", c.column, c.rmse);
        assert!(cmc >= 0.98, "{}: CMC {cmc:.3}", c.column);
    }
}

/// Heading offsets at calibration (magnetometers disagreeing from the
/// start) and 6-D fusion (headings anywhere). By default (`Auto`) sensors
/// that disagree by more than 5° link the legs through the hips, as
/// `Independent` always does, where the link turns the legs apart no
/// further than such sensors may be: within the targets, also with
/// the pelvis sensor 20° off and lopsided gait, and the static method
/// as bad as the issue says.
#[test]
fn heading_offsets_at_calibration_are_corrected() {
    use gaitq::kinematics::LegHeadings::{Auto, Independent};
    for (name, mag_offset_deg, headings, crooked, linked, static_at_least, walking_at_most) in [
        // Misled magnetometers: the knees' and ankles' sensors disagree by
        // more than 5°, and linking turns the legs apart no further than
        // such sensors may be, so the default links them.
        ("offsets ±10°, auto", 10.0, Auto, false, true, 5.0, 1.5),
        (
            "offsets ±10°, pelvis 20° off, lopsided, auto",
            10.0,
            Auto,
            true,
            true,
            5.0,
            2.0,
        ),
        (
            "offsets ±10°, independent",
            10.0,
            Independent,
            false,
            true,
            5.0,
            1.5,
        ),
        ("6-D, ±180°, auto", 180.0, Auto, false, true, 20.0, 1.5),
    ] {
        for seed in [1, 2] {
            let sim = simulate(&ten_minutes(SimOptions {
                mag_offset_deg,
                // Every sensor exactly 10° off (sign drawn); 6-D anywhere.
                mag_offset_fixed: mag_offset_deg < 180.0,
                mag_drift_deg_per_min: 0.5,
                forward_axis_error_deg: if crooked { 20.0 } else { 0.0 },
                lopsided: crooked,
                seed,
                ..SimOptions::default()
            }));
            let options = CalibrationOptions::default();
            let (_, fixed) =
                solve_recording(&sim.recording, Window::FirstSeconds(NPOSE_S), &options).unwrap();
            let (window, mut walking) = walking_window(&sim.recording, NPOSE_S, WALK_S, &options);
            walking.leg_headings = headings;
            let (cal, walked) = solve_recording(&sim.recording, window, &walking).unwrap();
            let fit = cal.walking.as_ref().expect("a walking calibration");
            assert_eq!(fit.legs_linked, linked, "{name}: {:?}", cal.warnings);
            // Linked legs take the pelvis's heading from the declared axis:
            // there is then nothing to check the axis against.
            assert_eq!(fit.declared_axis_error_deg.is_none(), linked, "{name}");
            // Trusting the legs' headings, the calibration says the
            // sensors disagree (every seed here has a joint more than 5°
            // off); linking them, it need not.
            let disagree = cal.warns_sensors_disagree();
            assert_eq!(disagree, !linked, "{name}: {:?}", cal.warnings);
            let (fixed, walked) = (
                worst_rmse(&sim.truth, &fixed),
                worst_rmse(&sim.truth, &walked),
            );
            eprintln!("{name} seed {seed}: static {fixed:.2}°, walking {walked:.2}°");
            assert!(fixed >= static_at_least, "{name}: static {fixed:.2}°");
            assert!(walked <= walking_at_most, "{name}: walking {walked:.2}°");
        }
    }
}

/// A resumed stream's heading correction goes on from the joints' last
/// saved states: after the resume its angles are the uninterrupted
/// stream's, where a tracker started afresh from the calibration is
/// degrees off until it has relearnt eight minutes of drift.
#[test]
fn a_resumed_stream_keeps_its_heading_correction() {
    use gaitq::kinematics::{Calibration, StreamSolver};
    use gaitq::model::AngleSeries;
    let sim = simulate(&ten_minutes(SimOptions {
        mag_drift_deg_per_min: 0.5,
        seed: 3,
        ..SimOptions::default()
    }));
    let rec = &sim.recording;
    let (window, options) = walking_window(rec, NPOSE_S, WALK_S, &CalibrationOptions::default());
    let cal = Calibration::compute(&rec.frames[window.frames(rec)], &options).unwrap();
    let cut = 480 * 60;
    let mut whole = StreamSolver::new(&cal);
    for i in 0..cut {
        whole.solve(rec.times[i], &rec.frames[i]);
    }
    let saved = whole.heading().expect("tracked");
    let mut resumed = StreamSolver::resumed(&cal, Some(&saved));
    let mut fresh = StreamSolver::new(&cal);
    let after = cut..cut + 5 * 60;
    let angles = |s: &mut StreamSolver| AngleSeries {
        times: rec.times[after.clone()].to_vec(),
        frames: after
            .clone()
            .map(|i| s.solve(rec.times[i], &rec.frames[i]).1)
            .collect(),
    };
    let truth = AngleSeries {
        times: sim.truth.times[after.clone()].to_vec(),
        frames: sim.truth.frames[after.clone()].to_vec(),
    };
    let (w, r, f) = (
        worst_rmse(&truth, &angles(&mut whole)),
        worst_rmse(&truth, &angles(&mut resumed)),
        worst_rmse(&truth, &angles(&mut fresh)),
    );
    eprintln!(
        "5 s after a resume at 8 min: uninterrupted {w:.2}°, resumed {r:.2}°, afresh {f:.2}°"
    );
    assert!(r <= w + 0.05, "resumed {r:.2}° against {w:.2}°");
    assert!(f >= w + 1.0, "a fresh tracker must be off here: {f:.2}°");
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
        noise_deg: NOISE_PER_AXIS_DEG,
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
