//! Xsens MVNX (XML): the frame rate from `<subject frameRate>`, the sensor
//! order from `<sensors><sensor label>`, and per `<frame type="normal">` the
//! `<sensorOrientation>` quaternions (`q0 q1 q2 q3` per sensor, `q_GS`).
//! Calibration frames (`identity`, `tpose`, `npose`, …) are skipped and
//! counted. Sensors on other segments (T8, hands, …) are ignored.

use super::imu_names::{mvn_label, mvn_segment};
use super::{FormatError, ReadError};
use crate::kinematics::rotation::unit_quaternion;
use crate::kinematics::{SEGMENTS, SensorFrame};
use crate::model::ImportReport;
use crate::model::Recording;
use quick_xml::events::{BytesStart, Event};
use std::io::Write;

fn attr(e: &BytesStart, name: &str) -> Option<String> {
    e.attributes()
        .flatten()
        .find(|a| a.key.as_ref() == name)
        .map(|a| a.value.to_string())
}

pub fn read(text: &str, source: &str) -> Result<(Recording, ImportReport), ReadError> {
    let line_at = |pos: u64| text[..(pos as usize).min(text.len())].matches('\n').count() + 1;
    let err = |pos: u64, field: Option<&str>, msg: String| {
        ReadError::from(FormatError::new(source, line_at(pos), field, msg))
    };
    let mut report = ImportReport {
        format: "xsens-mvnx",
        ..Default::default()
    };
    let mut reader = quick_xml::Reader::from_str(text);
    let mut labels: Vec<String> = Vec::new();
    let mut in_sensors = false;
    // The current frame: (time s, is normal) and whether we are in its sensorOrientation.
    let mut frame: Option<(f64, bool)> = None;
    let mut in_orientation = false;
    let mut skipped: std::collections::BTreeMap<String, usize> = Default::default();
    let mut rec = Recording::default();
    let mut index_of: Vec<Option<usize>> = Vec::new();
    loop {
        let pos = reader.buffer_position();
        let event = reader
            .read_event()
            .map_err(|e| err(pos, None, format!("not well-formed XML: {e}")))?;
        match event {
            Event::Eof => break,
            Event::Start(e) | Event::Empty(e) => match e.name().as_ref() {
                "subject" => {
                    if let Some(r) = attr(&e, "frameRate") {
                        report.rate_hz = Some(r.parse().map_err(|_| {
                            err(pos, Some("frameRate"), format!("`{r}` is not a rate"))
                        })?);
                    }
                }
                "sensors" => in_sensors = true,
                "sensor" if in_sensors => {
                    labels.push(attr(&e, "label").ok_or_else(|| {
                        err(pos, Some("sensor.label"), "a sensor without a label".into())
                    })?);
                }
                "frame" => {
                    let kind = attr(&e, "type").unwrap_or_else(|| "normal".into());
                    if kind != "normal" {
                        *skipped.entry(kind).or_default() += 1;
                        frame = Some((0.0, false));
                        continue;
                    }
                    let t = match (attr(&e, "time"), attr(&e, "index"), report.rate_hz) {
                        (Some(ms), _, _) => {
                            ms.parse::<f64>().map(|ms| ms / 1000.0).map_err(|_| {
                                err(
                                    pos,
                                    Some("frame.time"),
                                    format!("`{ms}` is not a time in ms"),
                                )
                            })?
                        }
                        (None, Some(i), Some(r)) => {
                            i.parse::<f64>().map(|i| i / r).map_err(|_| {
                                err(pos, Some("frame.index"), format!("`{i}` is not an index"))
                            })?
                        }
                        _ => {
                            return Err(err(
                                pos,
                                Some("frame.time"),
                                "a frame without a time".into(),
                            ));
                        }
                    };
                    frame = Some((t, true));
                }
                "sensorOrientation" if matches!(frame, Some((_, true))) => in_orientation = true,
                _ => {}
            },
            Event::End(e) => match e.name().as_ref() {
                "sensors" => {
                    in_sensors = false;
                    index_of = labels
                        .iter()
                        .map(|l| mvn_segment(l).map(|s| s.index()))
                        .collect();
                    let ignored: Vec<&str> = labels
                        .iter()
                        .filter(|l| mvn_segment(l).is_none())
                        .map(String::as_str)
                        .collect();
                    if !ignored.is_empty() {
                        report
                            .notes
                            .push(format!("ignored sensors: {}", ignored.join(", ")));
                    }
                    for seg in SEGMENTS {
                        if !labels.iter().any(|l| l == mvn_label(seg)) {
                            report.notes.push(format!(
                                "no {} sensor: {seg} is missing throughout",
                                mvn_label(seg)
                            ));
                        }
                    }
                }
                "sensorOrientation" => in_orientation = false,
                "frame" => frame = None,
                _ => {}
            },
            Event::Text(t) if in_orientation => {
                let Some((time, _)) = frame else { continue };
                let text: &str = &t;
                let v: Vec<f64> = text
                    .split_whitespace()
                    .map(|x| x.parse::<f64>())
                    .collect::<Result<_, _>>()
                    .map_err(|_| {
                        err(
                            pos,
                            Some("sensorOrientation"),
                            "not a list of numbers".into(),
                        )
                    })?;
                if v.len() != 4 * labels.len() {
                    return Err(err(
                        pos,
                        Some("sensorOrientation"),
                        format!("{} numbers for {} sensors (4 each)", v.len(), labels.len()),
                    ));
                }
                if rec.times.last().is_some_and(|&p| time <= p) {
                    return Err(err(
                        pos,
                        Some("frame.time"),
                        format!("time {time} s does not increase"),
                    ));
                }
                let mut f = SensorFrame::default();
                for (k, seg) in index_of.iter().enumerate() {
                    if let Some(s) = seg {
                        let q = &v[4 * k..4 * k + 4];
                        f.orientations[*s] =
                            Some(unit_quaternion(q[0], q[1], q[2], q[3]).map_err(|e| {
                                err(
                                    pos,
                                    Some("sensorOrientation"),
                                    format!("{} sensor: {e}", labels[k]),
                                )
                            })?);
                    }
                }
                rec.times.push(time);
                rec.frames.push(f);
            }
            _ => {}
        }
    }
    if labels.is_empty() {
        return Err(err(0, Some("sensors"), "no <sensors> list".into()));
    }
    let skipped: Vec<String> = skipped.iter().map(|(k, n)| format!("{n} {k}")).collect();
    report.notes.insert(
        0,
        format!(
            "{} frames{}",
            rec.len(),
            if skipped.is_empty() {
                String::new()
            } else {
                format!("; skipped calibration frames: {}", skipped.join(", "))
            }
        ),
    );
    Ok((rec, report))
}

/// Writes a minimal MVNX with the seven sensors, preceded by `identity` and
/// `npose` calibration frames as MVN Analyze writes them.
pub fn write(mut out: impl Write, rec: &Recording, rate_hz: f64) -> std::io::Result<()> {
    writeln!(
        out,
        "<?xml version=\"1.0\" encoding=\"UTF-8\" standalone=\"no\"?>\n<mvnx version=\"4\">"
    )?;
    writeln!(
        out,
        "<subject label=\"gaitq\" frameRate=\"{rate_hz}\" segmentCount=\"7\">"
    )?;
    writeln!(out, "<sensors>")?;
    for s in SEGMENTS {
        writeln!(out, "<sensor label=\"{}\"/>", mvn_label(s))?;
    }
    writeln!(
        out,
        "</sensors>\n<frames segmentCount=\"7\" sensorCount=\"7\">"
    )?;
    let ident = ["1 0 0 0"; 7].join(" ");
    writeln!(
        out,
        "<frame time=\"0\" index=\"\" type=\"identity\"><sensorOrientation>{ident}</sensorOrientation></frame>"
    )?;
    writeln!(
        out,
        "<frame time=\"0\" index=\"\" type=\"npose\"><sensorOrientation>{ident}</sensorOrientation></frame>"
    )?;
    for (i, (t, f)) in rec.times.iter().zip(&rec.frames).enumerate() {
        write!(
            out,
            "<frame time=\"{}\" index=\"{i}\" type=\"normal\"><sensorOrientation>",
            t * 1000.0
        )?;
        for (k, q) in f.orientations.iter().enumerate() {
            let q = q.expect("MVNX frames carry every sensor");
            write!(
                out,
                "{}{} {} {} {}",
                if k > 0 { " " } else { "" },
                q.w,
                q.i,
                q.j,
                q.k
            )?;
        }
        writeln!(out, "</sensorOrientation></frame>")?;
    }
    writeln!(out, "</frames>\n</subject>\n</mvnx>")
}
