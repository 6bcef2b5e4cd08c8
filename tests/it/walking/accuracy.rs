//! The walking calibration's accuracy against the simulator's truth and
//! the real Xsens trial.
use super::*;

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

/// The real Xsens MTw walking trial: the walking calibration keeps the
/// sagittal angles of the static method (whose declared `+z` it finds
/// 12.9° off the knees' heading) and reports its fit.
#[test]
fn the_real_xsens_trial_keeps_its_sagittal_angles_with_the_walking_calibration() {
    let rec = gaitq::formats::import(&common::offline::data("xsens-mtw-walking"))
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
        assert!(cmc >= 0.99, "{}: CMC {cmc:.3}", c.column);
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

/// The real Xsens trial as if from 6-D fusion: every sensor's heading
/// turned by its own angle anywhere in ±180°. Its ankles' offsets come out
/// as the trusted run's plus the turns, or are said to be undetermined
/// (a warning, rating 0), never a wrong offset presented as found; its
/// knees' and hips' flexion keep the trusted run's.
#[test]
fn the_real_xsens_trials_ankles_are_found_or_flagged_under_6d_headings() {
    use gaitq::kinematics::heading::HeadingState;
    use gaitq::kinematics::rotation::elementary;
    use gaitq::kinematics::{Axis, Joint, JointKind, Side};
    let rec = gaitq::formats::import(&common::offline::data("xsens-mtw-walking"))
        .unwrap()
        .0;
    let options = CalibrationOptions::default();
    let (window, walking) = walking_window(&rec, 1.0, 30.0, &options);
    let (base, trusted) = solve_recording(&rec, window, &walking).unwrap();
    let base_heading = base.walking.as_ref().unwrap().heading;
    let mut rng = gaitq::sim::Rng::new(11);
    for draw in 0..4 {
        let turns: [f64; 7] =
            std::array::from_fn(|_| rng.uniform(-1.0, 1.0) * std::f64::consts::PI);
        let mut turned = rec.clone();
        for f in &mut turned.frames {
            for (q, t) in f.orientations.iter_mut().zip(turns) {
                *q = q.map(|q| elementary(Axis::Z, t) * q);
            }
        }
        let (cal, got) = solve_recording(&turned, window, &walking).unwrap();
        let at = cal.walking.as_ref().unwrap().heading.at_calibration();
        for side in [Side::Left, Side::Right] {
            let ankle = Joint::new(side, JointKind::Ankle);
            let (shank, foot) = (ankle.parent().index(), ankle.child().index());
            let expected = (base_heading.sensor_heading_rad[foot]
                - base_heading.sensor_heading_rad[shank]
                + turns[shank]
                - turns[foot])
                .to_degrees();
            let found = at[ankle.index()];
            let off = (found.offset_deg - expected + 540.0).rem_euclid(360.0) - 180.0;
            eprintln!(
                "draw {draw} {ankle}: {:?}, {off:+.2}° from the trusted run's",
                found.state
            );
            if found.state == HeadingState::Undetermined {
                assert_eq!(found.rating, 0.0);
                assert!(
                    cal.warnings
                        .iter()
                        .any(|w| w.contains(&ankle.name()) && w.contains("UNDETERMINED")),
                    "{:?}",
                    cal.warnings
                );
            } else {
                assert!(off.abs() <= 3.0, "draw {draw}: {ankle} {off:+.2}° off");
            }
        }
        for c in gaitq::analysis::compare(&trusted, &got, 10)
            .iter()
            .filter(|c| c.column.ends_with("_flexion") && !c.column.contains("ankle"))
        {
            let cmc = c.cmc.unwrap();
            eprintln!("  {}: CMC {cmc:.3}, RMSE {:.2}°", c.column, c.rmse);
            assert!(cmc >= 0.99, "draw {draw}: {}: CMC {cmc:.3}", c.column);
        }
    }
}
