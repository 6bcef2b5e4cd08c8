//! Xsens MT Manager text exports: a folder with one tab-separated file per
//! sensor (`<trial>_<sensor id>.txt`) and a mapping from sensor id to
//! segment, either an OpenSense `myIMUMappings.xml` or gaitq's own
//! `mapping.txt` (lines `<sensor id> <segment>`, `#` comments).
//!
//! Orientation from `Quat_q0..Quat_q3` or the rotation matrix `Mat[i][j]`
//! (sensor to global), the rate from `// Update Rate: …Hz`. Sensors are
//! lined up by `PacketCounter` (which wraps at 65,536), not by row: a packet
//! a sensor lacks is a missing frame for that sensor, and the report says
//! how many were missing where.

use super::imu_names::{any_segment, opensense_name, opensense_segment};
use super::{FormatError, ReadError, open};
use crate::kinematics::rotation::unit_quaternion;
use crate::kinematics::{Quat, SEGMENTS, Segment, SensorFrame};
use crate::model::{ImportReport, Recording};
use nalgebra::{Matrix3, Rotation3};
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};

const WRAP: i64 = 65_536;

/// Sensor id → segment, and the trial prefix when the mapping names one.
pub type Mapping = (Vec<(String, Segment)>, Option<String>);

fn err(file: &Path, line: usize, col: Option<&str>, msg: impl Into<String>) -> ReadError {
    FormatError::new(&file.display().to_string(), line, col, msg).into()
}

/// Sensor id → segment, and the trial prefix if the mapping names one.
pub fn read_mapping(dir: &Path) -> Result<Mapping, ReadError> {
    let xml = dir.join("myIMUMappings.xml");
    if xml.exists() {
        return read_opensense_mapping(&xml);
    }
    let txt = dir.join("mapping.txt");
    if txt.exists() {
        let mut out = Vec::new();
        for (i, line) in open(&txt)?.lines().enumerate() {
            let line = line.map_err(|source| ReadError::Io {
                source_name: txt.display().to_string(),
                source,
            })?;
            let line = line.split('#').next().unwrap_or("").trim();
            if line.is_empty() {
                continue;
            }
            let mut parts = line.split_whitespace();
            let (Some(id), Some(seg), None) = (parts.next(), parts.next(), parts.next()) else {
                return Err(err(&txt, i + 1, None, "expected `<sensor id> <segment>`"));
            };
            let segment = any_segment(seg).ok_or_else(|| {
                err(
                    &txt,
                    i + 1,
                    Some("segment"),
                    format!("unknown segment `{seg}`"),
                )
            })?;
            out.push((id.trim_start_matches('_').to_owned(), segment));
        }
        return Ok((out, None));
    }
    Err(err(
        dir,
        0,
        None,
        "no myIMUMappings.xml or mapping.txt: which sensor is on which segment?",
    ))
}

fn read_opensense_mapping(path: &Path) -> Result<Mapping, ReadError> {
    use quick_xml::events::Event;
    let text = std::fs::read_to_string(path).map_err(|source| ReadError::Io {
        source_name: path.display().to_string(),
        source,
    })?;
    let mut reader = quick_xml::Reader::from_str(&text);
    let line_at = |pos: u64| text[..(pos as usize).min(text.len())].matches('\n').count() + 1;
    let (mut current, mut tag) = (None::<String>, String::new());
    let (mut out, mut prefix) = (Vec::new(), None);
    loop {
        let pos = reader.buffer_position();
        match reader.read_event() {
            Err(e) => {
                return Err(err(
                    path,
                    line_at(pos),
                    None,
                    format!("not well-formed XML: {e}"),
                ));
            }
            Ok(Event::Eof) => break,
            Ok(Event::Start(e)) => {
                tag = e.name().as_ref().to_owned();
                if tag == "ExperimentalSensor" {
                    current = e
                        .attributes()
                        .flatten()
                        .find(|a| a.key.as_ref() == "name")
                        .map(|a| a.value.trim_start_matches('_').to_owned());
                }
            }
            Ok(Event::Text(t)) => {
                let value = t.trim().to_owned();
                if tag == "trial_prefix" && !value.is_empty() {
                    prefix = Some(value);
                } else if tag == "name_in_model" && !value.is_empty() {
                    let id = current.clone().ok_or_else(|| {
                        err(
                            path,
                            line_at(pos),
                            Some("name_in_model"),
                            "outside an ExperimentalSensor",
                        )
                    })?;
                    if let Some(seg) = opensense_segment(&value) {
                        out.push((id, seg));
                    }
                }
            }
            Ok(Event::End(_)) => tag.clear(),
            Ok(_) => {}
        }
    }
    Ok((out, prefix))
}

/// One sensor's samples: unwrapped packet counter and orientation.
struct SensorFile {
    path: PathBuf,
    rate_hz: Option<f64>,
    samples: Vec<(i64, Quat)>,
}

fn find_file(dir: &Path, id: &str, prefix: Option<&str>) -> Result<PathBuf, ReadError> {
    if let Some(p) = prefix {
        let f = dir.join(format!("{p}_{id}.txt"));
        if f.exists() {
            return Ok(f);
        }
    }
    let suffix = format!("_{id}.txt");
    let entries = std::fs::read_dir(dir).map_err(|source| ReadError::Io {
        source_name: dir.display().to_string(),
        source,
    })?;
    let mut found: Vec<PathBuf> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.ends_with(&suffix))
        })
        .collect();
    found.sort();
    match found.len() {
        1 => Ok(found.remove(0)),
        0 => Err(err(
            dir,
            0,
            None,
            format!("no file for sensor {id} (…_{id}.txt)"),
        )),
        _ => Err(err(
            dir,
            0,
            None,
            format!("several files for sensor {id}: name the trial prefix in the mapping"),
        )),
    }
}

fn read_sensor_file(path: &Path) -> Result<SensorFile, ReadError> {
    let io = |source| ReadError::Io {
        source_name: path.display().to_string(),
        source,
    };
    let mut rate_hz = None;
    let mut header: Option<Vec<String>> = None;
    let mut columns = None;
    let mut samples: Vec<(i64, Quat)> = Vec::new();
    let mut prev_raw: Option<i64> = None;
    for (i, line) in open(path)?.lines().enumerate() {
        let line_no = i + 1;
        let line = line.map_err(io)?;
        let trimmed = line.trim_end_matches('\r');
        if trimmed.trim().is_empty() {
            continue;
        }
        if let Some(comment) = trimmed.strip_prefix("//") {
            if let Some(r) = comment.trim().strip_prefix("Update Rate:") {
                let r = r.trim().trim_end_matches("Hz").trim();
                rate_hz = Some(r.parse::<f64>().ok().filter(|r| *r > 0.0).ok_or_else(|| {
                    err(
                        path,
                        line_no,
                        Some("Update Rate"),
                        format!("`{r}` is not a rate in Hz"),
                    )
                })?);
            }
            continue;
        }
        let sep = if trimmed.contains('\t') { '\t' } else { ',' };
        let cells: Vec<&str> = trimmed.split(sep).map(str::trim).collect();
        let Some(names) = &header else {
            let names: Vec<String> = cells.iter().map(|s| s.to_string()).collect();
            let find = |n: &str| names.iter().position(|c| c == n);
            let counter = find("PacketCounter").ok_or_else(|| {
                err(
                    path,
                    line_no,
                    Some("PacketCounter"),
                    "column missing from the header",
                )
            })?;
            let quat: Option<Vec<usize>> = ["Quat_q0", "Quat_q1", "Quat_q2", "Quat_q3"]
                .iter()
                .map(|n| find(n))
                .collect();
            let mat: Option<Vec<usize>> = (1..=3)
                .flat_map(|r| (1..=3).map(move |c| format!("Mat[{r}][{c}]")))
                .map(|n| find(&n))
                .collect();
            columns = Some(match (quat, mat) {
                (Some(q), _) => (counter, q, true),
                (None, Some(m)) => (counter, m, false),
                _ => {
                    return Err(err(
                        path,
                        line_no,
                        None,
                        "no orientation: need Quat_q0..Quat_q3 or Mat[1][1]..Mat[3][3]",
                    ));
                }
            });
            header = Some(names);
            continue;
        };
        let (counter_col, orient, is_quat) = columns.as_ref().expect("set with the header");
        let cell = |k: usize| -> Result<f64, ReadError> {
            let c = cells.get(k).copied().unwrap_or("");
            c.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    err(
                        path,
                        line_no,
                        Some(&names[k]),
                        format!("`{c}` is not a finite number"),
                    )
                })
        };
        let raw_cell = cells.get(*counter_col).copied().unwrap_or("");
        let raw: i64 = raw_cell
            .parse()
            .ok()
            .filter(|c| (0..WRAP).contains(c))
            .ok_or_else(|| {
                err(
                    path,
                    line_no,
                    Some("PacketCounter"),
                    format!("`{raw_cell}` is not a packet counter (0–65535)"),
                )
            })?;
        let q = if *is_quat {
            let v: Vec<f64> = orient.iter().map(|&k| cell(k)).collect::<Result<_, _>>()?;
            unit_quaternion(v[0], v[1], v[2], v[3])
                .map_err(|e| err(path, line_no, Some("Quat_q0"), e.to_string()))?
        } else {
            let v: Vec<f64> = orient.iter().map(|&k| cell(k)).collect::<Result<_, _>>()?;
            // v is row-major: Mat[1][1], Mat[1][2], … (rows of R).
            let m = Matrix3::from_row_slice(&v);
            let off = (m.transpose() * m - Matrix3::identity()).abs().max();
            if off > 1e-2 || m.determinant() <= 0.0 {
                return Err(err(
                    path,
                    line_no,
                    Some("Mat[1][1]"),
                    format!("not a rotation matrix (orthonormality off by {off:.3})"),
                ));
            }
            Quat::from_rotation_matrix(&Rotation3::from_matrix(&m))
        };
        let unwrapped = match (prev_raw, samples.last()) {
            (Some(p), Some(&(last, _))) => {
                let delta = (raw - p).rem_euclid(WRAP);
                if delta == 0 {
                    return Err(err(
                        path,
                        line_no,
                        Some("PacketCounter"),
                        format!("packet {raw} appears twice"),
                    ));
                }
                last + delta
            }
            _ => raw,
        };
        prev_raw = Some(raw);
        samples.push((unwrapped, q));
    }
    if header.is_none() {
        return Err(err(path, 0, None, "no header line"));
    }
    Ok(SensorFile {
        path: path.to_owned(),
        rate_hz,
        samples,
    })
}

/// Reads a trial folder into a recording on one packet time base.
pub fn read_folder(dir: &Path) -> Result<(Recording, ImportReport), ReadError> {
    let (mapping, prefix) = read_mapping(dir)?;
    let mut report = ImportReport {
        format: "xsens-mt-manager",
        ..Default::default()
    };
    let mut files: Vec<(Segment, SensorFile)> = Vec::new();
    for seg in SEGMENTS {
        let ids: Vec<&String> = mapping
            .iter()
            .filter(|(_, s)| *s == seg)
            .map(|(id, _)| id)
            .collect();
        match ids.as_slice() {
            [] => report.notes.push(format!(
                "no sensor mapped to {seg}: it is missing throughout"
            )),
            [id] => files.push((
                seg,
                read_sensor_file(&find_file(dir, id, prefix.as_deref())?)?,
            )),
            _ => {
                return Err(err(
                    dir,
                    0,
                    None,
                    format!("several sensors mapped to {seg}"),
                ));
            }
        }
    }
    if files.is_empty() {
        return Err(err(
            dir,
            0,
            None,
            "the mapping names none of the seven segments",
        ));
    }
    let rates: Vec<f64> = files.iter().filter_map(|(_, f)| f.rate_hz).collect();
    let rate = rates.first().copied();
    if rates.iter().any(|r| Some(*r) != rate) {
        return Err(err(
            dir,
            0,
            None,
            format!("the sensors' update rates differ: {rates:?}"),
        ));
    }
    let rate = rate.ok_or_else(|| err(dir, 0, None, "no `// Update Rate:` in any sensor file"))?;
    report.rate_hz = Some(rate);

    // Put every sensor's counters on the first one's unwrapped scale.
    let reference = files
        .iter()
        .find_map(|(_, f)| f.samples.first().map(|s| s.0));
    let Some(reference) = reference else {
        return Err(err(dir, 0, None, "the sensor files hold no samples"));
    };
    for (_, f) in &mut files {
        if let Some(&(first, _)) = f.samples.first() {
            let shift = ((reference - first) as f64 / WRAP as f64).round() as i64 * WRAP;
            for s in &mut f.samples {
                s.0 += shift;
            }
        }
    }
    let start = files
        .iter()
        .filter_map(|(_, f)| f.samples.first().map(|s| s.0))
        .min()
        .expect("samples");
    let end = files
        .iter()
        .filter_map(|(_, f)| f.samples.last().map(|s| s.0))
        .max()
        .expect("samples");
    let n = (end - start + 1) as usize;
    let mut rec = Recording {
        times: (0..n).map(|i| i as f64 / rate).collect(),
        frames: vec![SensorFrame::default(); n],
    };
    for (seg, f) in &files {
        for &(c, q) in &f.samples {
            rec.frames[(c - start) as usize].orientations[seg.index()] = Some(q);
        }
        let (first, last) = (f.samples[0].0, f.samples[f.samples.len() - 1].0);
        let inside = (last - first + 1) as usize - f.samples.len();
        let before = (first - start) as usize;
        let after = (end - last) as usize;
        if inside + before + after > 0 {
            report.notes.push(format!(
                "{seg} ({}): {} packets missing ({before} before its first, {inside} in gaps, {after} after its last)",
                f.path.file_name().and_then(|n| n.to_str()).unwrap_or("?"),
                inside + before + after
            ));
        }
    }
    let complete = rec
        .frames
        .iter()
        .filter(|f| f.orientations.iter().all(Option::is_some))
        .count();
    report.notes.insert(
        0,
        format!(
            "{} sensors, packets {}–{} ({} frames at {rate} Hz), {complete} frames with all seven sensors",
            files.len(),
            start.rem_euclid(WRAP),
            end.rem_euclid(WRAP),
            n
        ),
    );
    let unmapped: Vec<&str> = mapping
        .iter()
        .filter(|(_, s)| !SEGMENTS.contains(s))
        .map(|(id, _)| id.as_str())
        .collect();
    if !unmapped.is_empty() {
        report
            .notes
            .push(format!("ignored sensors: {}", unmapped.join(", ")));
    }
    Ok((rec, report))
}

/// Writes a recording as an MT Manager folder (for tests and for feeding
/// other tools): packet counters from `first_packet` (wrapping), a sensor
/// missing in a frame is a skipped packet, `use_matrix` picks `Mat[i][j]`
/// over `Quat_q*` columns, and an OpenSense mapping file names the sensors.
pub fn write_folder(
    dir: &Path,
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
    for seg in SEGMENTS {
        let id = format!("00B4{:04X}", 0x2200 + seg.index());
        xml.push_str(&format!(
            "<ExperimentalSensor name=\"_{id}\"><name_in_model>{}</name_in_model></ExperimentalSensor>\n",
            opensense_name(seg)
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
            let packet = (u64::from(first_packet) + i as u64) % WRAP as u64;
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
