//! The heading tracker over long walks: drift, a sensor's heading step,
//! standing still, a resumed stream.
use super::*;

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
