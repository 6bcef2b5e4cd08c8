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

mod mapping;

pub use mapping::{Mapping, read_mapping};

use super::{FormatError, ReadError, open};
use crate::kinematics::rotation::unit_quaternion;
use crate::kinematics::{Quat, SEGMENTS, Segment, SensorFrame};
use crate::model::{ImportReport, Recording};
use nalgebra::{Matrix3, Rotation3};
use std::io::BufRead;
use std::path::{Path, PathBuf};

const WRAP: i64 = 65_536;

pub(super) fn err(
    file: &Path,
    line: usize,
    col: Option<&str>,
    msg: impl Into<String>,
) -> ReadError {
    FormatError::new(&file.display().to_string(), line, col, msg).into()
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

/// One sensor's samples: unwrapped packet counter and orientation.
struct SensorFile {
    path: PathBuf,
    rate_hz: Option<f64>,
    samples: Vec<(i64, Quat)>,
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
