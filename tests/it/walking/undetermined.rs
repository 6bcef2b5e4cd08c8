//! A joint whose heading offset the calibration's movement does not show:
//! named in a warning, UNDETERMINED with rating 0 at calibration and in
//! the stream, never an offset of 0 in silence; and an ankle's found by
//! the stream's tracker within a minute of walking, and kept by a
//! resumed stream.
use super::*;
use gaitq::kinematics::heading::HeadingState;
use gaitq::kinematics::{Joint, JointKind, Segment, Side, StreamSolver};

/// Each sensor's heading error in `opt`'s recording: the turn about the
/// vertical between its first sample and the same recording's without
/// heading errors (same mounts and noise).
fn heading_errors(opt: &SimOptions) -> [f64; 7] {
    let with = simulate(opt);
    let without = simulate(&SimOptions {
        mag_offset_deg: 0.0,
        ..opt.clone()
    });
    std::array::from_fn(|i| {
        let a = with.recording.frames[0].orientations[i].unwrap();
        let b = without.recording.frames[0].orientations[i].unwrap();
        (a * b.inverse()).scaled_axis().z
    })
}

fn wrap_deg(d: f64) -> f64 {
    (d + 540.0).rem_euclid(360.0) - 180.0
}

#[test]
fn an_ankle_the_calibration_cannot_see_is_undetermined_until_the_walk_shows_it() {
    // Sit-to-stands (planar) show no heading offset; 6-D fusion puts the
    // sensors' headings anywhere in ±180°.
    for seed in 1..=4 {
        let opt = SimOptions {
            duration_s: NPOSE_S + WALK_S,
            motion: Motion::SitToStand,
            noise_rms_deg: NOISE_RMS_DEG,
            mag_offset_deg: 180.0,
            seed,
            ..SimOptions::default()
        };
        let sit = simulate(&opt);
        let (window, options) = walking_window(
            &sit.recording,
            NPOSE_S,
            WALK_S,
            &CalibrationOptions::default(),
        );
        let range = window.frames(&sit.recording);
        let cal = gaitq::kinematics::Calibration::compute(&sit.recording.frames[range], &options)
            .expect("a walking calibration on sit-to-stands");
        let ankles = [Side::Left, Side::Right].map(|s| Joint::new(s, JointKind::Ankle));
        for ankle in ankles {
            assert!(
                cal.warnings
                    .iter()
                    .any(|w| w.contains(&ankle.name()) && w.contains("UNDETERMINED")),
                "seed {seed}: no warning names {ankle}: {:?}",
                cal.warnings
            );
            let at = cal.walking.as_ref().unwrap().heading.at_calibration()[ankle.index()];
            assert_eq!(at.state, HeadingState::Undetermined, "seed {seed}: {ankle}");
            assert_eq!(at.rating, 0.0, "seed {seed}: {ankle}");
        }
        // Then the patient walks: the same sensors, mounts and headings.
        let walk = simulate(&SimOptions {
            motion: Motion::Gait,
            duration_s: NPOSE_S + 60.0,
            ..opt.clone()
        });
        let errors = heading_errors(&opt);
        let mut solver = StreamSolver::new(&cal);
        let mut found_at = [None; 2];
        // The stream is interrupted at 50 s and resumed from its states:
        // an ankle found before goes on from its offset.
        let resume_at = walk
            .recording
            .times
            .iter()
            .position(|t| *t >= 50.0)
            .unwrap();
        for (i, (t, f)) in walk
            .recording
            .times
            .iter()
            .zip(&walk.recording.frames)
            .enumerate()
        {
            if i == resume_at {
                let saved = solver.heading().unwrap();
                solver = StreamSolver::resumed(&cal, Some(&saved));
            }
            solver.solve(*t, f);
            let joints = solver.heading().unwrap();
            for (i, ankle) in ankles.iter().enumerate() {
                let h = joints[ankle.index()];
                if h.state == HeadingState::Undetermined {
                    assert!(
                        h.rating < 0.3,
                        "seed {seed}: {ankle} rated {} at {t} s",
                        h.rating
                    );
                } else if found_at[i].is_none() {
                    found_at[i] = Some(*t);
                }
            }
        }
        let joints = solver.heading().unwrap();
        for (i, (ankle, (shank, foot))) in ankles
            .iter()
            .zip([
                (Segment::LeftShank, Segment::LeftFoot),
                (Segment::RightShank, Segment::RightFoot),
            ])
            .enumerate()
        {
            let truth = (errors[shank.index()] - errors[foot.index()]).to_degrees();
            let got = joints[ankle.index()].offset_deg;
            eprintln!(
                "seed {seed} {ankle}: found at {:?} s, offset {got:+.2}° (truly {:+.2}°)",
                found_at[i],
                wrap_deg(truth)
            );
            assert!(found_at[i].is_some(), "seed {seed}: {ankle} never found");
            assert_ne!(joints[ankle.index()].state, HeadingState::Undetermined);
            assert!(
                wrap_deg(got - truth).abs() <= 2.0,
                "seed {seed}: {ankle} at {got:.2}°, truly {truth:.2}°"
            );
        }
        // The knees' offsets need a walking calibration: still undetermined,
        // and rated so.
        for side in [Side::Left, Side::Right] {
            let knee = joints[Joint::new(side, JointKind::Knee).index()];
            assert_eq!(knee.state, HeadingState::Undetermined, "seed {seed}");
            assert_eq!(knee.rating, 0.0);
        }
    }
}

/// 6-D headings across noise levels: every angle within two sensors'
/// noise floor (`noise × √(2/3)`) plus 0.5°, and no cliff between
/// neighbouring levels; an ankle far from a hinge (±10° of inversion) is
/// flagged UNDETERMINED, not reported as found.
#[test]
fn six_d_accuracy_degrades_with_noise_without_a_cliff() {
    let mut last: Option<f64> = None;
    for level in [0.5, 0.9, 1.0, 1.5, 1.73, 2.0, 2.5, 3.0] {
        let opt = SimOptions {
            duration_s: 120.0,
            noise_rms_deg: level,
            mag_offset_deg: 180.0,
            mag_drift_deg_per_min: 0.5,
            turn_round_every_s: 60.0,
            seed: 2,
            ..SimOptions::default()
        };
        let (truth, cal, got) = walked_with_calibration(&opt);
        let worst = worst_rmse(&truth, &got);
        let bound = level * (2.0f64 / 3.0).sqrt() + 0.5;
        eprintln!("{level}° RMS: worst {worst:.2}° (bound {bound:.2}°)");
        assert!(worst <= bound, "{level}° RMS: {worst:.2}° over {bound:.2}°");
        let at = cal.walking.unwrap().heading.at_calibration();
        assert!(at.iter().all(|j| j.state != HeadingState::Undetermined));
        if let Some(l) = last {
            assert!(
                (worst - l).abs() <= 0.5,
                "{level}° RMS: from {l:.2}° to {worst:.2}°"
            );
        }
        last = Some(worst);
    }
    let far = SimOptions {
        duration_s: NPOSE_S + WALK_S,
        noise_rms_deg: 1.0,
        mag_offset_deg: 180.0,
        ankle: gaitq::sim::AnkleVariant {
            scale: [1.0, 2.5, 1.0],
            shift: [0.0; 3],
        },
        seed: 1,
        ..SimOptions::default()
    };
    let (_, cal, _) = walked_with_calibration(&far);
    let at = cal.walking.unwrap().heading.at_calibration();
    for ankle in [Side::Left, Side::Right].map(|s| Joint::new(s, JointKind::Ankle)) {
        assert_eq!(
            at[ankle.index()].state,
            HeadingState::Undetermined,
            "{ankle}"
        );
        assert!(
            cal.warnings
                .iter()
                .any(|w| w.contains(&ankle.name()) && w.contains("too far from one hinge")),
            "{:?}",
            cal.warnings
        );
    }
}

/// Offline, an ankle the calibration could not see (three seconds of
/// walking, too few stretches of two) and the stream found later is
/// solved with its offset from the first frame on (within two sensors'
/// noise floor + 0.5° on a leg whose knee calibrated); the knee that
/// flexed too little and its hip (6-D: the leg cannot be linked) are
/// flagged, and nothing off by more than 3° goes unflagged.
#[test]
fn offline_an_ankle_found_later_is_solved_with_it_from_the_start() {
    for seed in 1..=3 {
        let opt = SimOptions {
            duration_s: 120.0,
            noise_rms_deg: NOISE_RMS_DEG,
            mag_offset_deg: 180.0,
            seed,
            ..SimOptions::default()
        };
        let sim = simulate(&opt);
        let (window, options) =
            walking_window(&sim.recording, NPOSE_S, 3.0, &CalibrationOptions::default());
        let (cal, got) = solve_recording(&sim.recording, window, &options).unwrap();
        let at = cal.walking.as_ref().unwrap().heading.at_calibration();
        let flagged: Vec<String> = Joint::ALL
            .iter()
            .filter(|j| at[j.index()].state == HeadingState::Undetermined)
            .map(|j| j.name())
            .collect();
        eprintln!("seed {seed}: UNDETERMINED at calibration {flagged:?}");
        for c in gaitq::analysis::compare(&sim.truth, &got, 1) {
            let joint = Joint::ALL
                .iter()
                .find(|j| c.column.starts_with(&j.name()))
                .unwrap()
                .name();
            eprintln!("  {}: {:.2}°", c.column, c.rmse);
            let side = &joint[..joint.find('_').unwrap()];
            let knee_flagged = flagged.contains(&format!("{side}_knee"));
            if joint.ends_with("ankle") && !knee_flagged {
                // Found while streaming, solved with it from the start.
                assert!(c.rmse <= 1.32, "seed {seed}: {} {:.2}°", c.column, c.rmse);
            } else if c.rmse > 3.0 {
                // Three seconds of walking fit the rest less well; what is
                // wrong by more than 3° is flagged.
                assert!(
                    flagged.contains(&joint),
                    "seed {seed}: {} {:.2}° from an unflagged joint",
                    c.column,
                    c.rmse
                );
            }
        }
        for ankle in [Side::Left, Side::Right].map(|s| Joint::new(s, JointKind::Ankle)) {
            assert!(flagged.contains(&ankle.name()), "seed {seed}: {flagged:?}");
        }
    }
}
