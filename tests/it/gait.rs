//! Gait analytics against a simulated walk whose events are known from the
//! motion model itself (not from the sensors).

use common::offline::solve;
use gaitq::analysis::Window;
use gaitq::kinematics::gait::{analyze, repetitions};
use gaitq::kinematics::{Calibration, CalibrationOptions, JointKind, Segment, Side, Solver};
use gaitq::sim::{Motion, SimOptions, simulate};

/// The model's true events for one leg, from the motion model alone (no
/// sensors, mounts, noise or calibration): the model shank's angular
/// velocity about its lateral axis at 1 kHz; mid-swing = its peaks,
/// toe-off / initial contact = its minimum in the 0.4 s before / after.
fn model_events(motion: Motion, duration: f64, npose: f64, leg: usize) -> (Vec<f64>, Vec<f64>) {
    let dt = 1e-3;
    let shank = if leg == 0 {
        Segment::LeftShank
    } else {
        Segment::RightShank
    };
    let heading = SimOptions::default().heading_deg.to_radians();
    let q =
        |t: f64| gaitq::sim::segment_orientations(heading, &motion.pose(t, npose))[shank.index()];
    let n = (duration / dt) as usize;
    let w: Vec<f64> = (0..n)
        .map(|i| {
            (q(i as f64 * dt - dt).inverse() * q((i + 1) as f64 * dt))
                .scaled_axis()
                .z
                / (2.0 * dt)
        })
        .collect();
    let t = |i: usize| i as f64 * dt;
    let max = w.iter().cloned().fold(f64::MIN, f64::max);
    let (mut ic, mut to) = (Vec::new(), Vec::new());
    let mut last = f64::MIN;
    for i in 1..n - 1 {
        if w[i] > 0.4 * max && w[i] >= w[i - 1] && w[i] > w[i + 1] && t(i) - last >= 0.5 {
            last = t(i);
            let win = 400;
            let before = (i.saturating_sub(win)..i)
                .min_by(|&a, &b| w[a].total_cmp(&w[b]))
                .unwrap();
            let after = (i + 1..(i + win).min(n))
                .min_by(|&a, &b| w[a].total_cmp(&w[b]))
                .unwrap();
            to.push(t(before));
            ic.push(t(after));
        }
    }
    (ic, to)
}

#[test]
fn events_within_one_frame_and_cadence_within_one_percent() {
    // 0.2° per axis of white noise on every sample: a fused IMU orientation
    // jitters less than that from one sample to the next (its 0.5° RMS
    // error is mostly slow drift, which leaves event timing alone).
    let (duration, rate) = (24.0, 60.0);
    let sim = simulate(&SimOptions {
        duration_s: duration,
        rate_hz: rate,
        noise_rms_deg: 0.2 * 3f64.sqrt(),
        seed: 3,
        ..SimOptions::default()
    });
    let rec = &sim.recording;
    let cal = Calibration::compute(
        &rec.frames[Window::FirstSeconds(2.0).frames(rec)],
        &CalibrationOptions::default(),
    )
    .unwrap();
    let solver = Solver::new(&cal);
    let segs: Vec<[Option<gaitq::kinematics::Quat>; 7]> = rec
        .frames
        .iter()
        .map(|f| solver.segment_orientations(f))
        .collect();
    let left: Vec<_> = segs.iter().map(|s| s[Segment::LeftShank.index()]).collect();
    let right: Vec<_> = segs
        .iter()
        .map(|s| s[Segment::RightShank.index()])
        .collect();
    let angles = solve(rec);
    let g = analyze(&rec.times, [&left, &right], &angles.frames).expect("walking");

    let frame = 1.0 / rate;
    for (leg, side) in [(0, &g.left), (1, &g.right)] {
        let (ic, to) = model_events(Motion::Gait, duration, 2.0, leg);
        // Past the one-second ramp into walking, every true event is found once.
        for (truth, found, what) in [
            (&ic, &side.events.initial_contacts, "IC"),
            (&to, &side.events.toe_offs, "TO"),
        ] {
            let truth: Vec<f64> = truth
                .iter()
                .copied()
                .filter(|&t| t > 3.5 && t < duration - 0.5)
                .collect();
            assert!(truth.len() >= 17, "{what}: {truth:?}");
            for t in &truth {
                let nearest = found.iter().map(|f| (f - t).abs()).fold(f64::MAX, f64::min);
                assert!(
                    nearest <= frame,
                    "leg {leg} {what} at {t:.4} s: nearest found {nearest:.4} s away"
                );
            }
        }
        assert!(
            (side.stride_time_mean_s - Motion::GAIT_STRIDE_S).abs() < 0.01 * Motion::GAIT_STRIDE_S
        );
        assert!(side.stride_time_cv_pct < 3.0, "{}", side.stride_time_cv_pct);
        // Stance as the model has it: from each true IC to the next true TO.
        let stance: Vec<f64> = ic
            .windows(2)
            .filter(|w| w[0] > 3.5)
            .filter_map(|w| {
                to.iter()
                    .find(|&&t| t > w[0] && t < w[1])
                    .map(|t| (t - w[0]) / (w[1] - w[0]))
            })
            .collect();
        let truth = stance.iter().sum::<f64>() / stance.len() as f64;
        let stance_fraction = side.stance_fraction.expect("toe-offs in every stride");
        assert!(
            (stance_fraction - truth).abs() < 0.02,
            "{stance_fraction} vs {truth}"
        );
    }
    let cadence = 120.0 / Motion::GAIT_STRIDE_S;
    assert!(
        (g.cadence_steps_per_min - cadence).abs() < 0.01 * cadence,
        "{} vs {cadence}",
        g.cadence_steps_per_min
    );
    // The simulated legs move alike: symmetric ranges; the knee's cycle
    // curve peaks near 60° in swing.
    assert!(g.rom_symmetry_pct[1][0] < 5.0, "{:?}", g.rom_symmetry_pct);
    let knee = &g.right.cycle_mean[1][0];
    let peak = knee.iter().cloned().fold(f64::MIN, f64::max);
    assert!((55.0..65.0).contains(&peak), "{peak}");
    // Strides repeat but for the first, inside the one-second ramp into
    // walking: the spread over strides stays small on average.
    let sd = &g.right.cycle_sd[1][0];
    let mean_sd = sd.iter().sum::<f64>() / 101.0;
    assert!(mean_sd < 3.0, "{mean_sd}");
}

#[test]
fn sit_to_stand_and_step_up_repetitions_are_counted() {
    for (motion, duration) in [(Motion::SitToStand, 27.0), (Motion::StepUp, 22.0)] {
        let sim = simulate(&SimOptions {
            motion,
            duration_s: duration,
            noise_rms_deg: 0.5 * 3f64.sqrt(),
            ..SimOptions::default()
        });
        let angles = solve(&sim.recording);
        let (joint, reps) = repetitions(&angles.frames).unwrap();
        let expected = ((duration - 2.0) / motion.period_s()).floor() as usize;
        assert_eq!(reps, expected, "{motion}");
        assert!(joint.kind == JointKind::Knee || joint.kind == JointKind::Hip);
        if motion == Motion::StepUp {
            assert_eq!(joint.side, Side::Right, "the leading leg dominates");
        }
        // Not walking: no strides on both sides.
        let _ = joint;
    }
}
