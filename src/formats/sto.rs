//! OpenSense / OpenSim orientation files (`.sto`): a header ending in
//! `endheader` (with `DataRate=`), a tab-separated column line `time` then
//! one column per IMU (`pelvis_imu`, `femur_r_imu`, `tibia_r_imu`,
//! `calcn_r_imu`, … `_l`), each cell `w,x,y,z` (`q_GS`). Columns for other
//! IMUs (`torso_imu`) are ignored; a segment without a column is missing.

use super::imu_names::{opensense_name, opensense_segment};
use super::{FormatError, ReadError};
use crate::kinematics::rotation::unit_quaternion;
use crate::kinematics::{SEGMENTS, SensorFrame};
use crate::model::ImportReport;
use crate::model::Recording;
use std::io::{BufRead, Write};

pub fn read(reader: impl BufRead, source: &str) -> Result<(Recording, ImportReport), ReadError> {
    let err = |line: usize, col: Option<&str>, msg: String| {
        ReadError::from(FormatError::new(source, line, col, msg))
    };
    let io = |e| ReadError::Io {
        source_name: source.to_owned(),
        source: e,
    };
    let mut report = ImportReport {
        format: "opensim-sto",
        ..Default::default()
    };
    let mut lines = reader.lines().enumerate();
    let mut in_header = true;
    let mut columns: Option<Vec<(usize, usize)>> = None; // (cell index, segment index)
    let mut names: Vec<String> = Vec::new();
    let mut rec = Recording::default();
    for (i, line) in lines.by_ref() {
        let n = i + 1;
        let line = line.map_err(io)?;
        let line = line.trim_end_matches('\r');
        if in_header {
            if line.trim() == "endheader" {
                in_header = false;
            } else if let Some(r) = line.trim().strip_prefix("DataRate=") {
                report.rate_hz = Some(
                    r.trim()
                        .parse()
                        .map_err(|_| err(n, Some("DataRate"), format!("`{r}` is not a rate")))?,
                );
            }
            continue;
        }
        if line.trim().is_empty() {
            continue;
        }
        let cells: Vec<&str> = line.split('\t').map(str::trim).collect();
        let Some(cols) = &columns else {
            if cells.first() != Some(&"time") {
                return Err(err(
                    n,
                    Some("time"),
                    "the column line must start with `time`".into(),
                ));
            }
            names = cells.iter().map(|s| s.to_string()).collect();
            let mut cols = Vec::new();
            let mut ignored = Vec::new();
            for (k, name) in cells.iter().enumerate().skip(1) {
                match opensense_segment(name) {
                    Some(seg) if cols.iter().any(|&(_, s)| s == seg.index()) => {
                        return Err(err(n, Some(name), format!("a second column for {seg}")));
                    }
                    Some(seg) => cols.push((k, seg.index())),
                    None => ignored.push(*name),
                }
            }
            for seg in SEGMENTS {
                if !cols.iter().any(|&(_, s)| s == seg.index()) {
                    report.notes.push(format!(
                        "no column for {seg} ({}): it is missing throughout",
                        opensense_name(seg)
                    ));
                }
            }
            if !ignored.is_empty() {
                report
                    .notes
                    .push(format!("ignored columns: {}", ignored.join(", ")));
            }
            columns = Some(cols);
            continue;
        };
        if cells.len() != names.len() {
            return Err(err(
                n,
                None,
                format!("{} cells, the column line has {}", cells.len(), names.len()),
            ));
        }
        let t: f64 = cells[0]
            .parse()
            .ok()
            .filter(|t: &f64| t.is_finite())
            .ok_or_else(|| err(n, Some("time"), format!("`{}` is not a time", cells[0])))?;
        if rec.times.last().is_some_and(|&p| t <= p) {
            return Err(err(n, Some("time"), format!("time {t} does not increase")));
        }
        let mut frame = SensorFrame::default();
        for &(k, s) in cols {
            let cell = cells[k];
            if cell.is_empty() {
                continue;
            }
            let v: Vec<f64> = cell
                .split(',')
                .map(|x| x.trim().parse::<f64>())
                .collect::<Result<_, _>>()
                .map_err(|_| {
                    err(
                        n,
                        Some(&names[k]),
                        format!("`{cell}` is not four numbers w,x,y,z"),
                    )
                })?;
            if v.len() != 4 {
                return Err(err(
                    n,
                    Some(&names[k]),
                    format!("`{cell}` is not four numbers w,x,y,z"),
                ));
            }
            frame.orientations[s] = Some(
                unit_quaternion(v[0], v[1], v[2], v[3])
                    .map_err(|e| err(n, Some(&names[k]), e.to_string()))?,
            );
        }
        rec.times.push(t);
        rec.frames.push(frame);
    }
    if columns.is_none() {
        return Err(err(
            0,
            None,
            if in_header {
                "no `endheader` line"
            } else {
                "no column line"
            }
            .into(),
        ));
    }
    if report.rate_hz.is_none() {
        report.rate_hz = rec.rate_hz();
    }
    report.notes.insert(0, format!("{} frames", rec.len()));
    Ok((rec, report))
}

/// Writes an orientations file as OpenSim's XsensDataReader does.
pub fn write(mut out: impl Write, rec: &Recording, rate_hz: f64) -> std::io::Result<()> {
    writeln!(
        out,
        "DataRate={rate_hz:.6}\nDataType=Quaternion\nversion=3\nOpenSimVersion=gaitq\nendheader"
    )?;
    let names: Vec<&str> = SEGMENTS.iter().map(|&s| opensense_name(s)).collect();
    writeln!(out, "time\t{}", names.join("\t"))?;
    for (t, f) in rec.times.iter().zip(&rec.frames) {
        write!(out, "{t}")?;
        for q in &f.orientations {
            match q {
                Some(q) => write!(out, "\t{},{},{},{}", q.w, q.i, q.j, q.k)?,
                None => write!(out, "\t")?,
            }
        }
        writeln!(out)?;
    }
    Ok(())
}
