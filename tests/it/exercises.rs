//! Range-of-motion exercises through the service, against the simulator's
//! drawn repetitions (each repetition's peak flexion and the extension after
//! it, known before any angle is computed): N-pose and walking
//! calibrations, noise from none to 1.5° RMS a sensor.

use crate::walking::{NPOSE_S, WALK_S, calibrate_walking};
use common::app::{Backend, TestApp, spawn_app};
use common::wire::{calibrate_on, imu_frames, run_session};
use gaitq::analysis::walking_window;
use gaitq::grpc::client::requests;
use gaitq::grpc::pb;
use gaitq::kinematics::CalibrationOptions;
use gaitq::sim::{Motion, RomDraw, SimOptions, simulate};

/// Four repetitions a leg (one cycle of both legs is 8 s), and a second
/// of the last extension held.
const EXERCISE_S: f64 = 4.0 * 8.0 + 1.0;

fn start(patient: &str, exercise: pb::Exercise) -> pb::JointAnglesRequest {
    let mut start = requests::session_start(patient, "knee ROM", None);
    if let Some(pb::joint_angles_request::Msg::Start(s)) = &mut start.msg {
        s.exercise = Some(exercise as i32);
    }
    start
}

/// Streams `opt`'s exercise as `exercise`; its summary.
async fn summary_of(
    app: &TestApp,
    patient: &str,
    opt: &SimOptions,
    exercise: pb::Exercise,
) -> pb::SessionSummary {
    let rec = simulate(opt).recording;
    let batches = imu_frames(&rec, 0..rec.len())
        .chunks(200)
        .map(<[_]>::to_vec)
        .collect();
    let (_, summary) = run_session(app, start(patient, exercise), batches)
        .await
        .expect("session");
    summary
}

/// Every repetition of both sides within `tol` degrees of the drawn one;
/// the largest error.
fn check(summary: &pb::SessionSummary, joint: &str, draw: &RomDraw, tol: f64, case: &str) -> f64 {
    assert_eq!(summary.exercise_mismatch, None, "{case}");
    let rom = summary
        .range_of_motion
        .as_ref()
        .unwrap_or_else(|| panic!("{case}: no range of motion"));
    assert_eq!(rom.joint, joint, "{case}");
    let mut worst: f64 = 0.0;
    for (side, name) in [(0, "left"), (1, "right")] {
        let s = if side == 0 { &rom.left } else { &rom.right };
        let s = s
            .as_ref()
            .unwrap_or_else(|| panic!("{case}: no {name} side"));
        assert!(!s.undetermined, "{case} {name}");
        assert_eq!(s.repetitions.len(), 4, "{case} {name}: {s:?}");
        for (k, r) in s.repetitions.iter().enumerate() {
            let (peak, ext) = draw.repetition(side, k as i64);
            let e = (r.peak_flexion - peak).abs().max((r.extension - ext).abs());
            assert!(
                e < tol,
                "{case} {name} repetition {k}: peak {:.2} against {peak:.2}, extension {:.2} against {ext:.2}",
                r.peak_flexion,
                r.extension
            );
            worst = worst.max(e);
        }
        // Best, mean and last over the repetitions the summary lists.
        let peaks: Vec<f64> = s.repetitions.iter().map(|r| r.peak_flexion).collect();
        let p = s.peak_flexion.as_ref().unwrap();
        assert_eq!(p.best, peaks.iter().cloned().fold(f64::MIN, f64::max));
        assert_eq!(p.last, peaks[3]);
        let exts: Vec<f64> = s.repetitions.iter().map(|r| r.extension).collect();
        let x = s.extension.as_ref().unwrap();
        assert_eq!(x.best, exts.iter().cloned().fold(f64::MAX, f64::min));
        assert!((x.mean - exts.iter().sum::<f64>() / 4.0).abs() < 1e-9);
    }
    worst
}

fn exercise_opt(motion: Motion, noise: f64, seed: u64, draw: RomDraw) -> SimOptions {
    SimOptions {
        motion,
        duration_s: NPOSE_S + EXERCISE_S,
        noise_rms_deg: noise,
        rom: draw,
        seed,
        ..SimOptions::default()
    }
}

#[tokio::test]
async fn knee_and_hip_repetitions_come_back_within_a_degree_after_an_n_pose() {
    let Some(app) = spawn_app(Backend::Sqlite).await else {
        return;
    };
    for (motion, joint, exercise) in [
        (Motion::KneeRom, "knee", pb::Exercise::KneeFlexionRom),
        (Motion::HipRom, "hip", pb::Exercise::HipFlexionRom),
    ] {
        for noise in [0.0, 0.5, 1.0, 1.5] {
            for seed in [1, 2] {
                // A lag of 2 to 12° as set, peaks 95 to 120°.
                let draw = RomDraw {
                    peak_deg: 100.0 + 5.0 * seed as f64,
                    lag_deg: 2.0 + 5.0 * seed as f64,
                    spread_deg: 8.0,
                    seed,
                };
                let opt = exercise_opt(motion, noise, seed, draw);
                let patient = format!("p-{joint}-{seed}-{}", (noise * 10.0) as u32);
                calibrate_on(&app, &patient, &simulate(&opt).recording).await;
                let summary = summary_of(&app, &patient, &opt, exercise).await;
                let case = format!("{joint} N-pose noise {noise} seed {seed}");
                let worst = check(&summary, joint, &draw, 1.0, &case);
                eprintln!("{case}: worst {worst:.2}°");
            }
        }
    }
    app.finish().await;
}

/// A walking calibration with each sensor's heading anywhere (6-D fusion),
/// then the seated exercise with the same sensors.
#[tokio::test]
async fn knee_repetitions_come_back_within_a_degree_after_a_walking_calibration() {
    let Some(app) = spawn_app(Backend::Sqlite).await else {
        return;
    };
    for noise in [0.0, 0.5, 1.0] {
        for seed in [3, 4] {
            let walk = SimOptions {
                motion: Motion::Gait,
                duration_s: NPOSE_S + WALK_S,
                noise_rms_deg: noise,
                mag_offset_deg: 180.0,
                seed,
                ..SimOptions::default()
            };
            let rec = simulate(&walk).recording;
            let (window, _) = walking_window(&rec, NPOSE_S, WALK_S, &CalibrationOptions::default());
            let patient = format!("p-walk-{seed}-{}", (noise * 10.0) as u32);
            calibrate_walking(&app, &patient, &rec, window).await;
            let draw = RomDraw {
                seed,
                ..RomDraw::default()
            };
            let opt = SimOptions {
                mag_offset_deg: 180.0,
                ..exercise_opt(Motion::KneeRom, noise, seed, draw)
            };
            let summary = summary_of(&app, &patient, &opt, pb::Exercise::KneeFlexionRom).await;
            let case = format!("knee walking noise {noise} seed {seed}");
            let worst = check(&summary, "knee", &draw, 1.0, &case);
            eprintln!("{case}: worst {worst:.2}°");
        }
    }
    app.finish().await;
}

/// Walking started as a knee range-of-motion exercise: warned, and
/// summarised as the walk it was.
#[tokio::test]
async fn a_walk_started_as_a_knee_exercise_is_warned_about() {
    let Some(app) = spawn_app(Backend::Sqlite).await else {
        return;
    };
    let opt = SimOptions {
        motion: Motion::Gait,
        duration_s: 14.0,
        ..SimOptions::default()
    };
    calibrate_on(&app, "p-mismatch", &simulate(&opt).recording).await;
    let summary = summary_of(&app, "p-mismatch", &opt, pb::Exercise::SitToStand).await;
    assert_eq!(summary.exercise, Some(pb::Exercise::SitToStand as i32));
    let why = summary.exercise_mismatch.expect("a warning");
    assert!(why.contains("walking"), "{why}");
    assert!(summary.gait.is_some() && summary.range_of_motion.is_none());
    app.finish().await;
}

/// The reference gateway says the exercise: `gaitq simulate --motion
/// knee-rom`, then `gaitq replay --exercise knee_flexion_rom`, and the
/// stored summary has each side's repetitions.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn gaitq_replay_starts_a_knee_exercise() {
    let Some(app) = spawn_app(Backend::Sqlite).await else {
        return;
    };
    let (rec, truth) = (
        crate::process::tmp("knee-rom.csv"),
        crate::process::tmp("knee-rom-truth.csv"),
    );
    let server = format!("http://{}", app.addr);
    let out = tokio::task::spawn_blocking(move || {
        let sim = crate::process::gaitq(&[
            "simulate",
            "--motion",
            "knee-rom",
            "--duration",
            "35",
            "-o",
            rec.to_str().unwrap(),
            "--truth",
            truth.to_str().unwrap(),
        ]);
        assert!(
            sim.status.success(),
            "{}",
            String::from_utf8_lossy(&sim.stderr)
        );
        crate::process::command()
            .args(["replay", "--server", &server, "--patient", "p-replay-rom"])
            .args(["--npose-seconds", "2", "--exercise", "knee_flexion_rom"])
            .arg(&rec)
            .output()
            .unwrap()
    })
    .await
    .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut client = app.client.clone();
    let sessions = client
        .list_sessions(pb::ListSessionsRequest {
            patient_id: "p-replay-rom".into(),
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner()
        .sessions;
    let s = &sessions[0];
    assert_eq!(s.exercise, Some(pb::Exercise::KneeFlexionRom as i32));
    let check = |side: &Option<pb::RomSide>, k: usize| {
        let reps = &side.as_ref().unwrap().repetitions;
        assert_eq!(reps.len(), 4);
        let draw = RomDraw::default();
        for (i, r) in reps.iter().enumerate() {
            let (peak, ext) = draw.repetition(k, i as i64);
            assert!((r.peak_flexion - peak).abs() < 1.0 && (r.extension - ext).abs() < 1.0);
        }
    };
    let rom = s.range_of_motion.as_ref().unwrap();
    check(&rom.left, 0);
    check(&rom.right, 1);
    app.finish().await;
}
