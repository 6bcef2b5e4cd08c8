//! The walking calibration against the simulator's ground truth: the
//! heading from the knees, whatever the declared pelvis axis says. Each
//! case also runs the static N-pose method on the same recording, which
//! must stay bad there (or the test does not bite).

use crate::support::worst_rmse;
use gaitq::analysis::{Window, solve_recording, walking_window};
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
