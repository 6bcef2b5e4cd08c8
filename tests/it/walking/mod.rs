//! The walking calibration against the simulator's ground truth: the
//! heading from the knees, whatever the declared pelvis axis says. Each
//! case also runs the static N-pose method on the same recording, which
//! must stay bad there (or the test does not bite).

mod accuracy;
mod service;
mod tracking;
mod undetermined;

use common::app::*;
use common::both_backends;
use common::offline::worst_rmse;
use common::proxy::Proxy;
use common::wire::*;
use gaitq::analysis::{Window, solve_recording, walking_window};
use gaitq::grpc::client::requests;
use gaitq::grpc::pb;
use gaitq::kinematics::CalibrationOptions;
use gaitq::sim::{Motion, SimOptions, simulate};

pub(crate) const NPOSE_S: f64 = 2.0;
pub(crate) const WALK_S: f64 = 20.0;
/// 1° of noise per sensor: the RMS angle of each sample's error rotation.
const NOISE_RMS_DEG: f64 = 1.0;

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
                    noise_rms_deg: NOISE_RMS_DEG,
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
pub(crate) async fn calibrate_walking(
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

/// Ten minutes of gait with a turn round every minute, 1° noise.
fn ten_minutes(opt: SimOptions) -> SimOptions {
    SimOptions {
        duration_s: 600.0,
        noise_rms_deg: NOISE_RMS_DEG,
        turn_round_every_s: 60.0,
        ..opt
    }
}

/// The truth, the walking calibration and its angles of `opt`'s recording.
fn walked_with_calibration(
    opt: &SimOptions,
) -> (
    gaitq::model::AngleSeries,
    gaitq::kinematics::Calibration,
    gaitq::model::AngleSeries,
) {
    let sim = simulate(opt);
    let (window, options) = walking_window(
        &sim.recording,
        NPOSE_S,
        WALK_S,
        &CalibrationOptions::default(),
    );
    let (cal, got) = solve_recording(&sim.recording, window, &options).unwrap();
    (sim.truth, cal, got)
}

/// The truth and the walking method's angles.
fn walked(opt: &SimOptions) -> (gaitq::model::AngleSeries, gaitq::model::AngleSeries) {
    let (truth, _, angles) = walked_with_calibration(opt);
    (truth, angles)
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
