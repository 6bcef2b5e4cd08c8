//! The import formats: round trips through every writer, every rule, and
//! the real Xsens MTw trial.

use common::offline::{data, solve};
use gaitq::analysis::{Window, solve_recording};
use gaitq::formats::{self, mot, mvnx, sto, xsens};
use gaitq::kinematics::{AngleKind, CalibrationOptions, Joint, JointKind, Side};
use gaitq::model::Recording;
use gaitq::sim::{SimOptions, simulate};

use std::io::Write;

fn tmpdir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("gaitq-fmt-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn sample() -> Recording {
    simulate(&SimOptions {
        duration_s: 3.0,
        rate_hz: 100.0,
        noise_rms_deg: 0.3 * 3f64.sqrt(),
        ..SimOptions::default()
    })
    .recording
}

/// Same length, same missing sensors, orientations equal to `tol` (radians).
fn assert_same(a: &Recording, b: &Recording, tol: f64) {
    assert_eq!(a.len(), b.len());
    for (n, (x, y)) in a.frames.iter().zip(&b.frames).enumerate() {
        assert!((a.times[n] - b.times[n]).abs() < 1e-6, "time of frame {n}");
        for s in 0..7 {
            match (x.orientations[s], y.orientations[s]) {
                (Some(p), Some(q)) => assert!(
                    p.angle_to(&q) < tol,
                    "frame {n} sensor {s}: {}",
                    p.angle_to(&q)
                ),
                (None, None) => {}
                other => panic!("frame {n} sensor {s}: {other:?}"),
            }
        }
    }
}

#[test]
fn xsens_folder_round_trips_across_a_counter_wrap_with_gaps() {
    let mut rec = sample();
    // The left shank drops packets 100–109, the right foot starts late and
    // the pelvis ends early.
    for f in &mut rec.frames[100..110] {
        f.orientations[3] = None;
    }
    for f in &mut rec.frames[..5] {
        f.orientations[6] = None;
    }
    let n = rec.len();
    for f in &mut rec.frames[n - 7..] {
        f.orientations[0] = None;
    }
    for matrix in [false, true] {
        let dir = tmpdir(if matrix { "mat" } else { "quat" });
        write_xsens_folder(&dir, &rec, 100.0, 65_500, matrix).unwrap();
        let (back, report) = xsens::read_folder(&dir).unwrap();
        assert_same(&rec, &back, 1e-7);
        assert_eq!(report.rate_hz, Some(100.0));
        let notes = report.notes.join("\n");
        assert!(notes.contains("packets 65500–"), "{notes}");
        assert!(
            notes.contains("left_shank") && notes.contains("10 in gaps"),
            "{notes}"
        );
        assert!(
            notes.contains("right_foot") && notes.contains("5 before its first"),
            "{notes}"
        );
        assert!(
            notes.contains("pelvis") && notes.contains("7 after its last"),
            "{notes}"
        );
    }
}

#[test]
fn xsens_errors_name_file_line_and_column() {
    let dir = tmpdir("bad");
    write_xsens_folder(&dir, &sample(), 100.0, 10, false).unwrap();
    let file = std::fs::read_dir(&dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .find(|p| p.to_string_lossy().ends_with("2201.txt"))
        .unwrap();
    let text = std::fs::read_to_string(&file).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    let mut cells: Vec<String> = lines[8].split('\t').map(str::to_owned).collect();
    cells[3] = "x1".into();
    lines[8] = cells.join("\t");
    std::fs::write(&file, lines.join("\n")).unwrap();
    let e = xsens::read_folder(&dir).unwrap_err().to_string();
    assert!(
        e.contains("2201.txt:9, column `Quat_q1`: `x1` is not a finite number"),
        "{e}"
    );

    // A repeated packet.
    lines[8] = lines[7].clone();
    std::fs::write(&file, lines.join("\n")).unwrap();
    let e = xsens::read_folder(&dir).unwrap_err().to_string();
    assert!(
        e.contains(":9, column `PacketCounter`: packet") && e.contains("appears twice"),
        "{e}"
    );

    std::fs::remove_file(dir.join("myIMUMappings.xml")).unwrap();
    let e = xsens::read_folder(&dir).unwrap_err().to_string();
    assert!(e.contains("no myIMUMappings.xml or mapping.txt"), "{e}");
    // gaitq's own mapping file works too.
    let mapping: String = gaitq::kinematics::SEGMENTS
        .iter()
        .map(|s| format!("00B4{:04X} {}\n", 0x2200 + s.index(), s.name()))
        .collect();
    std::fs::write(dir.join("mapping.txt"), format!("# id segment\n{mapping}")).unwrap();
    let e = xsens::read_folder(&dir).unwrap_err().to_string();
    assert!(
        e.contains("appears twice"),
        "the mapping is read, the bad file still fails: {e}"
    );
}

#[test]
fn the_real_xsens_trial_imports_and_gives_plausible_walking_angles() {
    let dir = data("xsens-mtw-walking");
    let (rec, report) = formats::import(&dir).unwrap();
    assert_eq!(report.rate_hz, Some(100.0));
    assert_eq!(rec.len(), 2976 - 472 + 1);
    let notes = report.notes.join("\n");
    assert!(
        notes.contains("left_foot") && notes.contains("73 after its last"),
        "{notes}"
    );
    assert!(
        notes.contains("ignored sensors: 00B42268") || !notes.contains("torso"),
        "{notes}"
    );
    let (cal, angles) = solve_recording(
        &rec,
        Window::FirstSeconds(1.0),
        &CalibrationOptions::default(),
    )
    .unwrap();
    assert!(cal.quality.iter().all(|q| q.stillness_deg < 3.0));
    for side in [Side::Left, Side::Right] {
        let knee: Vec<f64> = angles
            .column(Joint::new(side, JointKind::Knee), AngleKind::Flexion)
            .into_iter()
            .flatten()
            .collect();
        let peak = knee.iter().cloned().fold(f64::MIN, f64::max);
        assert!(
            (55.0..=70.0).contains(&peak),
            "{side:?} knee flexion peak {peak}"
        );
        let hip: Vec<f64> = angles
            .column(Joint::new(side, JointKind::Hip), AngleKind::Flexion)
            .into_iter()
            .flatten()
            .collect();
        let range = hip.iter().cloned().fold(f64::MIN, f64::max)
            - hip.iter().cloned().fold(f64::MAX, f64::min);
        assert!(
            (35.0..=45.0).contains(&range),
            "{side:?} hip flexion range {range}"
        );
    }
    // OpenSim's own conversion of the same trial agrees with the matrix import.
    let (from_sto, _) =
        formats::import(&dir.join("MT_012005D6_009-001_7imu_orientations.sto")).unwrap();
    assert_eq!(from_sto.len(), 2903 - 472 + 1);
    for n in [0, 1000, 2431] {
        for s in 0..7 {
            let (a, b) = (
                rec.frames[n].orientations[s].unwrap(),
                from_sto.frames[n].orientations[s].unwrap(),
            );
            assert!(
                a.angle_to(&b) < 1e-5,
                "frame {n} sensor {s}: {}",
                a.angle_to(&b)
            );
        }
    }
}

#[test]
fn sto_round_trips_and_names_bad_cells() {
    let mut rec = sample();
    rec.frames[10].orientations[4] = None;
    let mut buf = Vec::new();
    sto::write(&mut buf, &rec, 100.0).unwrap();
    let (back, report) = sto::read(buf.as_slice(), "a.sto").unwrap();
    assert_same(&rec, &back, 1e-12);
    assert_eq!(report.rate_hz, Some(100.0));
    let text = String::from_utf8(buf).unwrap();
    let bad = text.replacen("\t0.", "\t0x.", 1);
    let e = sto::read(bad.as_bytes(), "a.sto").unwrap_err().to_string();
    assert!(
        e.starts_with("a.sto:7, column `femur_l_imu`: `0x.")
            && e.ends_with("is not four numbers w,x,y,z"),
        "{e}"
    );
    let e = sto::read(
        "DataRate=100\nendheader\nnottime\tpelvis_imu\n".as_bytes(),
        "b.sto",
    )
    .unwrap_err()
    .to_string();
    assert_eq!(
        e,
        "b.sto:3, column `time`: the column line must start with `time`"
    );
    let e = sto::read("DataRate=100\n".as_bytes(), "c.sto")
        .unwrap_err()
        .to_string();
    assert_eq!(e, "c.sto: no `endheader` line");
    // Only some IMUs: the rest are missing, extra columns ignored.
    let (r, report) = sto::read(
        "endheader\ntime\tpelvis_imu\ttorso_imu\n0\t1,0,0,0\t1,0,0,0\n0.01\t1,0,0,0\t1,0,0,0\n"
            .as_bytes(),
        "d.sto",
    )
    .unwrap();
    assert_eq!(r.len(), 2);
    assert!(r.frames[0].orientations[0].is_some() && r.frames[0].orientations[1].is_none());
    assert!(
        report
            .notes
            .iter()
            .any(|n| n.contains("ignored columns: torso_imu"))
    );
}

#[test]
fn mvnx_round_trips_skipping_calibration_frames() {
    let rec = sample();
    let mut buf = Vec::new();
    mvnx::write(&mut buf, &rec, 100.0).unwrap();
    let text = String::from_utf8(buf).unwrap();
    let (back, report) = mvnx::read(&text, "a.mvnx").unwrap();
    assert_same(&rec, &back, 1e-12);
    assert_eq!(report.rate_hz, Some(100.0));
    assert!(
        report.notes[0].contains("skipped calibration frames: 1 identity, 1 npose"),
        "{:?}",
        report.notes
    );
    let bad = text.replacen(
        "type=\"normal\"><sensorOrientation>",
        "type=\"normal\"><sensorOrientation>1 2 ",
        1,
    );
    let e = mvnx::read(&bad, "a.mvnx").unwrap_err().to_string();
    assert!(
        e.contains("a.mvnx:") && e.contains("column `sensorOrientation`: 30 numbers for 7 sensors"),
        "{e}"
    );
    let e = mvnx::read("<mvnx><subject", "b.mvnx")
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("b.mvnx:"), "{e}");
}

#[test]
fn mot_export_uses_rajagopal_names_and_signs() {
    let sim = simulate(&SimOptions {
        duration_s: 4.0,
        ..SimOptions::default()
    });
    let angles = solve(&sim.recording);
    let mut buf = Vec::new();
    mot::write(&mut buf, &angles, "trial").unwrap();
    let text = String::from_utf8(buf).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], "trial");
    assert!(
        lines.contains(&"inDegrees=yes")
            && lines.contains(&"nRows=240")
            && lines.contains(&"nColumns=11")
    );
    let header: Vec<&str> = lines[6].split('\t').collect();
    assert_eq!(
        header,
        [
            "time",
            "hip_flexion_r",
            "hip_adduction_r",
            "hip_rotation_r",
            "knee_angle_r",
            "ankle_angle_r",
            "hip_flexion_l",
            "hip_adduction_l",
            "hip_rotation_l",
            "knee_angle_l",
            "ankle_angle_l"
        ]
    );
    let row: Vec<f64> = lines[7 + 200]
        .split('\t')
        .map(|x| x.parse().unwrap())
        .collect();
    let t = sim.truth.frames[200];
    let (rh, rk, ra, lk) = (
        t.joints[1].unwrap(),
        t.joints[3].unwrap(),
        t.joints[5].unwrap(),
        t.joints[2].unwrap(),
    );
    for (got, want) in [
        (row[1], rh[0]),
        (row[2], rh[1]),
        (row[3], rh[2]),
        (row[4], rk[0]),
        (row[5], ra[0]),
        (row[9], lk[0]),
    ] {
        assert!((got - want).abs() < 1e-5, "{got} vs {want}");
    }
    assert!(
        row[4] > 0.0 || rk[0] <= 0.0,
        "knee flexion is positive in knee_angle"
    );
}

#[test]
fn gaitq_csv_imports_through_the_same_entry() {
    let (rec, report) = formats::import(&data("synthetic/gait_noisefree.csv")).unwrap();
    assert_eq!(report.format, "gaitq-csv");
    assert_eq!(rec.len(), 720);
    assert!((report.rate_hz.unwrap() - 60.0).abs() < 0.01);
}

/// Writes a recording as an MT Manager folder, as MT Manager exports it: packet counters from `first_packet` (wrapping), a sensor
/// missing in a frame is a skipped packet, `use_matrix` picks `Mat[i][j]`
/// over `Quat_q*` columns, and an OpenSense mapping file names the sensors.
fn write_xsens_folder(
    dir: &std::path::Path,
    rec: &Recording,
    rate_hz: f64,
    first_packet: u32,
    use_matrix: bool,
) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    let prefix = "MT_gaitq_000";
    let mut xml = String::from(
        "<?xml version=\"1.0\" encoding=\"UTF-8\" ?>\n<OpenSimDocument Version=\"40000\">\n<XsensDataReaderSettings>\n",
    );
    xml.push_str(&format!(
        "<trial_prefix>{prefix}</trial_prefix>\n<ExperimentalSensors>\n"
    ));
    for seg in gaitq::kinematics::SEGMENTS {
        let id = format!("00B4{:04X}", 0x2200 + seg.index());
        xml.push_str(&format!(
            "<ExperimentalSensor name=\"_{id}\"><name_in_model>{}</name_in_model></ExperimentalSensor>\n",
            gaitq::formats::imu_names::opensense_name(seg)
        ));
        let mut out = std::io::BufWriter::new(std::fs::File::create(
            dir.join(format!("{prefix}_{id}.txt")),
        )?);
        writeln!(
            out,
            "// Start Time: Unknown\n// Update Rate: {rate_hz:.1}Hz\n// Filter Profile: human (46.1)"
        )?;
        let cols = if use_matrix {
            "Mat[1][1]\tMat[2][1]\tMat[3][1]\tMat[1][2]\tMat[2][2]\tMat[3][2]\tMat[1][3]\tMat[2][3]\tMat[3][3]"
        } else {
            "Quat_q0\tQuat_q1\tQuat_q2\tQuat_q3"
        };
        writeln!(out, "PacketCounter\tSampleTimeFine\t{cols}")?;
        for (i, f) in rec.frames.iter().enumerate() {
            let Some(q) = f.orientations[seg.index()] else {
                continue;
            };
            let packet = (u64::from(first_packet) + i as u64) % 65_536;
            write!(out, "{packet:05}\t{}", i * 10_000)?;
            if use_matrix {
                let m = q.to_rotation_matrix().into_inner();
                for c in 0..3 {
                    for r in 0..3 {
                        write!(out, "\t{:.9}", m[(r, c)])?;
                    }
                }
            } else {
                write!(out, "\t{:.9}\t{:.9}\t{:.9}\t{:.9}", q.w, q.i, q.j, q.k)?;
            }
            writeln!(out)?;
        }
        out.flush()?;
    }
    xml.push_str("</ExperimentalSensors>\n</XsensDataReaderSettings>\n</OpenSimDocument>\n");
    std::fs::write(dir.join("myIMUMappings.xml"), xml)
}
