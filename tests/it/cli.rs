//! The `gaitq` binary on the shared fixtures (copied into tests/data).

use crate::process::{gaitq, tmp};
use common::offline::data;
use gaitq::formats::read_angles;
use gaitq::kinematics::{AngleKind, Joint};
use gaitq::model::AngleSeries;
use std::path::Path;
use std::process::Command;

fn angles_of(input: &Path, out: &Path) -> (AngleSeries, String) {
    let o = gaitq(&[
        "angles",
        input.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--npose-seconds",
        "2",
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{stderr}");
    (read_angles(out).unwrap(), stderr)
}

#[test]
fn noise_free_fixture_matches_its_truth_within_a_micro_degree() {
    let (got, stderr) = angles_of(&data("synthetic/gait_noisefree.csv"), &tmp("noisefree.csv"));
    let truth = read_angles(&data("synthetic/gait_noisefree_truth.csv")).unwrap();
    assert_eq!(got.len(), 720);
    assert_eq!(got.len(), truth.len());
    let mut worst: f64 = 0.0;
    for (n, (a, b)) in got.frames.iter().zip(&truth.frames).enumerate() {
        assert!((got.times[n] - truth.times[n]).abs() < 1e-9);
        for j in 0..6 {
            let (a, b) = (a.joints[j].unwrap(), b.joints[j].unwrap());
            for k in 0..3 {
                let d = (a[k] - b[k]).abs();
                assert!(
                    d <= 1e-6,
                    "frame {n}, {}: {} vs {}",
                    Joint::ALL[j].angle_column(AngleKind::ALL[k]),
                    a[k],
                    b[k]
                );
                worst = worst.max(d);
            }
        }
    }
    assert!(
        worst > 0.0,
        "the truth file is rounded to 6 decimals, so some difference is expected"
    );
    assert!(
        stderr.contains("calibration: n_pose on 120 frames"),
        "{stderr}"
    );
    assert!(stderr.contains("right_knee_flexion"), "{stderr}");
}

#[test]
fn noisy_fixture_is_within_0_6_degrees_rmse_on_every_angle() {
    let (got, _) = angles_of(&data("synthetic/gait_noise05.csv"), &tmp("noise05.csv"));
    let truth = read_angles(&data("synthetic/gait_noise05_truth.csv")).unwrap();
    for j in Joint::ALL {
        for k in AngleKind::ALL {
            let a: Vec<f64> = got.column(j, k).into_iter().map(Option::unwrap).collect();
            let b: Vec<f64> = truth.column(j, k).into_iter().map(Option::unwrap).collect();
            let e = gaitq::kinematics::metrics::rmse(&b, &a).unwrap();
            assert!(e < 0.6, "{}: {e}", j.angle_column(k));
            assert!(e > 0.05, "noise should show: {}: {e}", j.angle_column(k));
        }
    }
}

#[test]
fn a_bad_row_is_reported_with_line_and_column() {
    let text = std::fs::read_to_string(data("synthetic/gait_noisefree.csv")).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    let mut cells: Vec<String> = lines[5].split(',').map(str::to_owned).collect();
    cells[6] = "oops".into();
    lines[5] = cells.join(",");
    let bad = tmp("bad.csv");
    std::fs::write(&bad, lines.join("\n")).unwrap();
    let o = gaitq(&[
        "angles",
        bad.to_str().unwrap(),
        "-o",
        tmp("bad-out.csv").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("bad.csv:6, column `left_thigh_x`: `oops` is not a number"),
        "{err}"
    );
}

#[test]
fn a_sensor_that_moves_fails_the_calibration_naming_it() {
    // Calibrating over the first 4 s takes in 2 s of walking.
    let o = gaitq(&[
        "angles",
        data("synthetic/gait_noisefree.csv").to_str().unwrap(),
        "-o",
        tmp("moved.csv").to_str().unwrap(),
        "--npose-seconds",
        "4",
    ]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("moved") && err.contains("more than the stillness limit of 3°"),
        "{err}"
    );
}

#[test]
fn simulate_then_angles_reproduces_the_truth() {
    let (rec, truth) = (tmp("sim.csv"), tmp("sim-truth.csv"));
    let o = gaitq(&[
        "simulate",
        "--motion",
        "sit-to-stand",
        "--duration",
        "7",
        "--rate",
        "100",
        "--seed",
        "5",
        "--heading-deg",
        "-170",
        "--turn-deg-per-s",
        "-20",
        "-o",
        rec.to_str().unwrap(),
        "--truth",
        truth.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (got, _) = angles_of(&rec, &tmp("sim-angles.csv"));
    let truth = read_angles(&truth).unwrap();
    assert_eq!(got.len(), 700);
    assert!(common::offline::max_series_diff(&got, &truth) < 1e-5);
}

#[test]
fn a_crooked_pelvis_sensor_with_drifting_headings_through_the_cli() {
    let (rec, truth) = (tmp("walk.csv"), tmp("walk-truth.csv"));
    let o = gaitq(&[
        "simulate",
        "--duration",
        "40",
        "--forward-axis-error-deg",
        "30",
        "--mag-drift-deg-per-min",
        "3",
        "--seed",
        "4",
        "-o",
        rec.to_str().unwrap(),
        "--truth",
        truth.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (out, truth) = (tmp("walk-angles.csv"), read_angles(&truth).unwrap());
    let run = |extra: &[&str]| {
        let mut args = vec!["angles", rec.to_str().unwrap(), "-o", out.to_str().unwrap()];
        args.extend_from_slice(extra);
        let o = gaitq(&args);
        let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
        assert!(o.status.success(), "{stderr}");
        (read_angles(&out).unwrap(), stderr)
    };
    let worst = |got: &AngleSeries| common::offline::worst_rmse(&truth, got);
    let (fixed, _) = run(&[]);
    let (walked, stderr) = run(&["--method", "walking", "--walk-seconds", "20"]);
    assert!(
        stderr.contains("walking: N-pose 120 frames, movement 1200 frames"),
        "{stderr}"
    );
    assert!(stderr.contains("declared pelvis axis +30."), "{stderr}");
    // Noise-free: the static method carries the pelvis error and the
    // drift, the walking one neither.
    let (fixed, walked) = (worst(&fixed), worst(&walked));
    eprintln!("worst RMSE: static {fixed:.2}°, walking {walked:.2}°");
    assert!(fixed > 10.0, "static {fixed}");
    assert!(walked < 1.5, "walking {walked}");
    let bad = gaitq(&[
        "angles",
        rec.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--method",
        "running",
    ]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("n-pose, walking"));
}

#[test]
fn validate_goniometer_beats_the_seed_and_manual_alignment() {
    let o = gaitq(&["validate", "goniometer"]);
    assert!(o.status.success());
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("0.5° standard deviation per axis"), "{out}");
    let row = out
        .lines()
        .find(|l| l.trim_start().starts_with("this run"))
        .unwrap();
    let v: Vec<f64> = row
        .split_whitespace()
        .skip(2)
        .map(|x| x.parse().unwrap())
        .collect();
    assert_eq!(v.len(), 4);
    assert!(v[2] < 1.12 && v[3] < 2.28, "{row}");
    assert!(v[2] < v[0] && v[3] < v[1], "{row}");
}

#[test]
fn validate_synthetic_reports_every_angle() {
    let o = gaitq(&["validate", "synthetic", "--noise-deg", "0"]);
    assert!(o.status.success());
    let out = String::from_utf8_lossy(&o.stdout);
    let rows: Vec<&str> = out
        .lines()
        .filter(|l| {
            l.contains("_flexion")
                || l.contains("_adduction")
                || l.contains("_rotation")
                || l.contains("dorsiflexion")
                || l.contains("inversion")
        })
        .collect();
    assert_eq!(rows.len(), 18, "{out}");
    for r in rows {
        for v in r.split_whitespace().skip(1) {
            assert!(v.parse::<f64>().unwrap() < 1e-6, "{r}");
        }
    }
}

#[test]
fn serve_keeps_its_data_in_gaitq_db_and_stops_cleanly_on_sigterm() {
    use std::io::{BufRead, BufReader};
    let dir = tmp("serve-cwd");
    std::fs::create_dir_all(&dir).unwrap();
    let _ = std::fs::remove_file(dir.join("gaitq.db"));
    let mut child = KillOnDrop(
        crate::process::command()
            .arg("serve")
            .current_dir(&dir)
            .env("GAITQ_LISTEN", "127.0.0.1:0")
            .env_remove("GAITQ_DATABASE_URL")
            .env("RUST_LOG", "info")
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let mut lines = BufReader::new(child.0.stderr.take().unwrap()).lines();
    let serving = lines
        .by_ref()
        .map_while(Result::ok)
        .find(|l| l.contains("gaitq serving"));
    assert!(serving.is_some(), "the server did not come up");
    assert!(
        dir.join("gaitq.db").exists(),
        "./gaitq.db is the default database"
    );
    // SQLite's worker threads run at background priority (gaitq::sys::priority).
    #[cfg(target_os = "linux")]
    {
        use gaitq::sys::priority::{nice_of, threads_named};
        let pid = child.0.id();
        let workers = || -> Vec<Option<i32>> {
            threads_named(pid, gaitq::storage::SQLITE_WORKER_THREAD)
                .into_iter()
                .map(|tid| nice_of(pid, tid))
                .collect()
        };
        // A connection the pool is opening this moment has its worker
        // before it is lowered (its first step): give it a moment.
        let mut seen = workers();
        for _ in 0..50 {
            if !seen.is_empty() && seen.iter().all(|&n| n == Some(19)) {
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(100));
            seen = workers();
        }
        assert!(!seen.is_empty(), "no SQLite worker threads");
        assert!(seen.iter().all(|&n| n == Some(19)), "{seen:?}");
    }
    let killed = Command::new("kill")
        .args(["-TERM", &child.0.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let rest: Vec<String> = lines.map_while(Result::ok).collect();
    let status = child.0.wait().unwrap();
    assert!(status.success(), "exit {status:?}: {rest:?}");
    assert!(rest.iter().any(|l| l.contains("gaitq stopped")), "{rest:?}");
    // A pipe gets no terminal colour codes.
    let serving = serving.unwrap();
    assert!(
        !serving.contains('\u{1b}') && rest.iter().all(|l| !l.contains('\u{1b}')),
        "{serving:?}"
    );
}

/// A child process that a failed assertion does not leave running.
struct KillOnDrop(std::process::Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[test]
fn migrate_creates_the_schema_and_refuses_unknown_urls() {
    let db = tmp("migrate.db");
    let _ = std::fs::remove_file(&db);
    let url = format!("sqlite://{}", db.display());
    let o = gaitq(&["migrate", "--database", &url]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(db.exists());
    let o = gaitq(&["migrate", "--database", "mysql://x"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("unsupported database URL"));
}

#[test]
fn compare_reports_rmse_and_cmc_per_angle_on_a_common_time_base() {
    // gaitq at 60 Hz against the simulator's truth at 100 Hz of the same motion.
    let (rec, truth) = (tmp("cmp.csv"), tmp("cmp-truth.csv"));
    let (rec100, truth100) = (tmp("cmp100.csv"), tmp("cmp100-truth.csv"));
    for (r, t, rate) in [(&rec, &truth, "60"), (&rec100, &truth100, "100")] {
        let o = gaitq(&[
            "simulate",
            "--rate",
            rate,
            "--noise-deg",
            "0.5",
            "-o",
            r.to_str().unwrap(),
            "--truth",
            t.to_str().unwrap(),
        ]);
        assert!(o.status.success());
    }
    let (_, _) = angles_of(&rec, &tmp("cmp-angles.csv"));
    let o = gaitq(&[
        "compare",
        truth100.to_str().unwrap(),
        tmp("cmp-angles.csv").to_str().unwrap(),
        "--cycles",
        "5",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    let rows: Vec<Vec<&str>> = out
        .lines()
        .skip(2)
        .map(|l| l.split_whitespace().collect())
        .collect();
    assert_eq!(rows.len(), 18, "{out}");
    for r in &rows {
        let (rmse, cmc): (f64, f64) = (r[2].parse().unwrap(), r[4].parse().unwrap());
        assert!(rmse > 0.3 && rmse < 1.0, "{r:?}");
        if r[0].ends_with("flexion") && !r[0].contains("ankle") {
            assert!(cmc > 0.99, "{r:?}");
        }
    }
    // A file against itself: RMSE 0, CMC 1.
    let o = gaitq(&["compare", truth.to_str().unwrap(), truth.to_str().unwrap()]);
    let out = String::from_utf8_lossy(&o.stdout);
    let knee = out
        .lines()
        .find(|l| l.contains("right_knee_flexion"))
        .unwrap();
    let v: Vec<&str> = knee.split_whitespace().collect();
    assert_eq!((v[2], v[3], v[4]), ("0.000", "0.000", "1.000"), "{knee}");
}

#[test]
fn angles_exports_mot_and_a_json_summary_of_the_real_trial() {
    let (mot, json) = (tmp("trial.mot"), tmp("trial.json"));
    let o = gaitq(&[
        "angles",
        data("xsens-mtw-walking").to_str().unwrap(),
        "-o",
        mot.to_str().unwrap(),
        "--npose-seconds",
        "1",
        "--summary-json",
        json.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&mot).unwrap();
    assert!(
        text.lines()
            .nth(6)
            .unwrap()
            .starts_with("time\thip_flexion_r\thip_adduction_r")
    );
    assert_eq!(text.lines().count(), 7 + 2505);
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(v["frames"], 2505);
    assert_eq!(v["angles"].as_array().unwrap().len(), 18);
    let knee = v["angles"]
        .as_array()
        .unwrap()
        .iter()
        .find(|a| a["angle"] == "right_knee_flexion")
        .unwrap();
    assert!((55.0..=70.0).contains(&knee["max"].as_f64().unwrap()));
    let cadence = v["gait"]["cadence_steps_per_min"].as_f64().unwrap();
    assert!((60.0..130.0).contains(&cadence), "{cadence}");
    assert!(v["gait"]["left"]["strides"].as_u64().unwrap() >= 8);
    assert!(v["repetitions"].is_null());
}

#[test]
fn serve_options_come_from_the_command_line_then_the_environment_then_the_file() {
    let file = tmp("gaitq.toml");
    std::fs::write(
        &file,
        "listen = \"127.0.0.1:50999\"\nmax_batch_frames = 300\ndrain_seconds = 9\n\
         checkpoint_seconds = 2.5\nlog_key = \"s3cret-key\"\ncors_origins = [\"https://a.example\"]\ngrpc_web = true\n",
    )
    .unwrap();
    let o = crate::process::command()
        .args(["serve", "--config"])
        .arg(&file)
        .args(["--drain-seconds", "1", "--print-config"])
        .env("GAITQ_MAX_BATCH_FRAMES", "400")
        .env_remove("GAITQ_LISTEN")
        .env_remove("GAITQ_DRAIN_SECONDS")
        .env_remove("GAITQ_CHECKPOINT_SECONDS")
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{out}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    for want in [
        "listen = \"127.0.0.1:50999\"", // the file
        "max_batch_frames = 400",       // the environment over the file
        "drain_seconds = 1",            // the command line over the file
        "checkpoint_seconds = 2.5",     // the file
        "checkpoint_frames = 8192",     // the built-in default
        "cors_origins = [\"https://a.example\"]",
        "grpc_web = true",
        "log_key = \"***\"",
    ] {
        assert!(out.lines().any(|l| l == want), "`{want}` not in:\n{out}");
    }
    assert!(!out.contains("s3cret"), "a secret printed:\n{out}");
    // What the file may say is what serve takes.
    std::fs::write(&file, "max_batch_frame = 3\n").unwrap();
    let o = crate::process::command()
        .args(["serve", "--print-config", "--config"])
        .arg(&file)
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("`max_batch_frame` is not an option of serve"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}
