//! What must not change the angles: the global heading, the sensor mounts,
//! the direction the subject faces, the side (mirrored), the sign of q.

use common::offline::{max_series_diff, solve};
use gaitq::kinematics::rotation::elementary;
use gaitq::kinematics::{Axis, Joint, Quat, Segment};
use gaitq::model::Recording;
use gaitq::sim::{Motion, Rng, SimOptions, mirror, simulate};

const EXACT: f64 = 1e-8;

fn sim(opt: SimOptions) -> gaitq::sim::Simulation {
    simulate(&SimOptions {
        duration_s: 8.0,
        ..opt
    })
}

fn map(rec: &Recording, f: impl Fn(usize, Quat) -> Quat) -> Recording {
    let mut out = rec.clone();
    for frame in &mut out.frames {
        for (i, q) in frame.orientations.iter_mut().enumerate() {
            *q = q.map(|q| f(i, q));
        }
    }
    out
}

#[test]
fn turning_the_whole_recording_about_the_vertical_changes_nothing() {
    let s = sim(SimOptions::default());
    let base = solve(&s.recording);
    assert!(max_series_diff(&base, &s.truth) < EXACT);
    for deg in [37.0, -90.0, 179.0, 180.0, -123.4] {
        let turn = elementary(Axis::Z, f64::to_radians(deg));
        let turned = solve(&map(&s.recording, |_, q| turn * q));
        let d = max_series_diff(&base, &turned);
        assert!(d < EXACT, "turned {deg}°: {d}°");
    }
}

#[test]
fn any_sensor_mount_gives_the_same_angles() {
    let a = sim(SimOptions {
        seed: 11,
        ..SimOptions::default()
    });
    for seed in [12, 13, 14, 15] {
        let b = sim(SimOptions {
            seed,
            ..SimOptions::default()
        });
        assert!(
            a.mounts
                .iter()
                .zip(&b.mounts)
                .all(|(x, y)| x.angle_to(y) > 1e-3)
        );
        let d = max_series_diff(&solve(&a.recording), &solve(&b.recording));
        assert!(d < EXACT, "seed {seed}: {d}°");
    }
    // And a level, lateral mount too.
    let c = sim(SimOptions {
        random_mounts: false,
        ..SimOptions::default()
    });
    assert!(max_series_diff(&solve(&a.recording), &solve(&c.recording)) < EXACT);
}

#[test]
fn the_subject_may_face_any_direction_even_across_180_degrees() {
    for heading_deg in [0.0, 90.0, 179.9, 180.0, -179.9, -90.0] {
        // Turning 30°/s: every heading run sweeps through ±180° within 8 s.
        let s = sim(SimOptions {
            heading_deg,
            turn_deg_per_s: 30.0,
            ..SimOptions::default()
        });
        let d = max_series_diff(&solve(&s.recording), &s.truth);
        assert!(d < EXACT, "heading {heading_deg}°: {d}°");
    }
}

#[test]
fn a_mirrored_motion_gives_the_same_angles_on_the_other_side() {
    for motion in [Motion::Gait, Motion::StepUp] {
        let s = sim(SimOptions {
            motion,
            turn_deg_per_s: 10.0,
            ..SimOptions::default()
        });
        // Mirror every sensor and swap the left and right ones.
        let mut mirrored = map(&s.recording, |_, q| mirror(&q));
        for f in &mut mirrored.frames {
            let o = f.orientations;
            for seg in gaitq::kinematics::SEGMENTS {
                f.orientations[seg.mirrored().index()] = o[seg.index()];
            }
        }
        let base = solve(&s.recording);
        let other = solve(&mirrored);
        let mut worst: f64 = 0.0;
        for (a, b) in base.frames.iter().zip(&other.frames) {
            for j in Joint::ALL {
                let mj = Joint::new(j.side.mirrored(), j.kind);
                let (x, y) = (a.get(j).unwrap(), b.get(mj).unwrap());
                for k in 0..3 {
                    worst = worst.max((x[k] - y[k]).abs());
                }
            }
        }
        assert!(worst < EXACT, "{motion}: {worst}°");
        // The motion is not symmetric, so the sides do differ.
        let asym = base.frames.iter().map(|f| {
            let (l, r) = (f.joints[0].unwrap(), f.joints[1].unwrap());
            (l[0] - r[0]).abs()
        });
        assert!(asym.fold(0.0, f64::max) > 5.0);
    }
}

#[test]
fn quaternion_sign_flips_change_nothing() {
    let s = sim(SimOptions {
        noise_rms_deg: 0.5 * 3f64.sqrt(),
        ..SimOptions::default()
    });
    let mut rng = Rng::new(99);
    let flips: Vec<bool> = (0..s.recording.len() * 7)
        .map(|_| rng.unit() < 0.5)
        .collect();
    let mut flipped = s.recording.clone();
    for (n, f) in flipped.frames.iter_mut().enumerate() {
        for (i, q) in f.orientations.iter_mut().enumerate() {
            if flips[7 * n + i] {
                *q = q.map(|q| Quat::new_unchecked(-q.into_inner()));
            }
        }
    }
    assert!(max_series_diff(&solve(&s.recording), &solve(&flipped)) < EXACT);
}

#[test]
fn a_missing_sensor_drops_only_the_joints_that_need_it() {
    let s = sim(SimOptions::default());
    let mut rec = s.recording.clone();
    let last = rec.len() - 1;
    rec.frames[last].orientations[Segment::RightShank.index()] = None;
    rec.frames[last - 1].orientations[Segment::Pelvis.index()] = None;
    let got = solve(&rec);
    let f = got.frames[last];
    let present: Vec<bool> = f.joints.iter().map(Option::is_some).collect();
    // left hip, right hip, left knee, right knee, left ankle, right ankle
    assert_eq!(present, [true, true, true, false, true, false]);
    let g = got.frames[last - 1];
    let present: Vec<bool> = g.joints.iter().map(Option::is_some).collect();
    assert_eq!(present, [false, false, true, true, true, true]);
    // What is there is still right.
    let t = s.truth.frames[last];
    for j in [0, 1, 2, 4] {
        let (a, b) = (f.joints[j].unwrap(), t.joints[j].unwrap());
        assert!((0..3).all(|k| (a[k] - b[k]).abs() < EXACT));
    }
}

#[test]
fn a_declared_reference_pose_makes_the_calibration_angles_come_out_as_declared() {
    use gaitq::kinematics::calibration::ReferencePose;
    use gaitq::kinematics::{Calibration, CalibrationOptions, SensorFrame, Solver};
    use gaitq::sim::{Pose, segment_orientations};
    // A patient who cannot straighten the right knee (25°) and stands with
    // the left hip 10° flexed and 5° adducted.
    let mut held = Pose::default();
    held.joints[3] = [25.0, 0.0, 0.0];
    held.joints[0] = [10.0, 5.0, 0.0];
    let mut rng = Rng::new(5);
    let mounts: Vec<Quat> = (0..7)
        .map(|i| {
            if i == 0 {
                gaitq::sim::pelvis_mount(0.3, 0.1, 0.0)
            } else {
                rng.rotation()
            }
        })
        .collect();
    let frame_of = |pose: &Pose| {
        let seg = segment_orientations(1.0, pose);
        SensorFrame {
            orientations: std::array::from_fn(|i| Some(seg[i] * mounts[i].inverse())),
        }
    };
    let window = vec![frame_of(&held); 30];
    let declared = ReferencePose {
        joints: held.joints,
    };
    let with = Calibration::compute(
        &window,
        &CalibrationOptions {
            reference_pose: declared,
            ..Default::default()
        },
    )
    .unwrap();
    let without = Calibration::compute(&window, &CalibrationOptions::default()).unwrap();
    let at_cal = Solver::new(&with).joint_angles(&window[0]);
    for j in 0..6 {
        let (a, b) = (at_cal.joints[j].unwrap(), held.joints[j]);
        assert!(
            (0..3).all(|k| (a[k] - b[k]).abs() < 1e-9),
            "joint {j}: {a:?} vs {b:?}"
        );
    }
    // Later motion is measured from the true zero with the declaration, and
    // off by the held pose without it.
    let mut moved = held;
    moved.joints[3] = [60.0, 2.0, -3.0];
    let f = frame_of(&moved);
    let right = Solver::new(&with).joint_angles(&f).joints[3].unwrap();
    assert!(
        (0..3).all(|k| (right[k] - moved.joints[3][k]).abs() < 1e-9),
        "{right:?}"
    );
    let mut flexed = held;
    flexed.joints[3] = [60.0, 0.0, 0.0];
    let naive = Solver::new(&without)
        .joint_angles(&frame_of(&flexed))
        .joints[3]
        .unwrap();
    assert!(
        (naive[0] - 35.0).abs() < 1e-9,
        "the N-pose assumption reads 60 − 25 = 35°: {naive:?}"
    );
}
