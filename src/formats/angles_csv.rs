//! The angles CSV: `time_s`, then `<side>_<joint>_<angle>` for the 18
//! clinical angles in [`Joint::ALL`] order (the columns of the synthetic
//! truth files). Degrees, nine decimals; a joint that could not be computed
//! (a sensor missing) is three empty cells.

use super::{FormatError, ReadError, write_number};
use crate::kinematics::{AngleKind, FrameAngles, Joint};
use crate::model::AngleSeries;
use std::io::{BufRead, Write};

/// The 19 column names.
pub fn header() -> Vec<String> {
    let mut h = vec!["time_s".to_owned()];
    for j in Joint::ALL {
        for a in AngleKind::ALL {
            h.push(j.angle_column(a));
        }
    }
    h
}

/// Writes one header and the frames.
pub fn write(mut out: impl Write, series: &AngleSeries) -> std::io::Result<()> {
    writeln!(out, "{}", header().join(","))?;
    let mut line = String::with_capacity(19 * 15);
    for (t, f) in series.times.iter().zip(&series.frames) {
        line.clear();
        write_number(&mut line, *t, 6);
        for j in &f.joints {
            match j {
                Some(a) => {
                    for v in a {
                        line.push(',');
                        write_number(&mut line, *v, 9);
                    }
                }
                None => line.push_str(",,,"),
            }
        }
        line.push('\n');
        out.write_all(line.as_bytes())?;
    }
    Ok(())
}

/// Reads an angles file (columns by name, in any order).
pub fn read(reader: impl BufRead, source_name: &str) -> Result<AngleSeries, ReadError> {
    let io = |source| ReadError::Io {
        source_name: source_name.to_owned(),
        source,
    };
    let err = |line: usize, col: Option<&str>, msg: String| {
        ReadError::from(FormatError::new(source_name, line, col, msg))
    };
    let mut lines = reader.lines().enumerate();
    let header_line = match lines.next() {
        Some((_, l)) => l.map_err(io)?,
        None => return Err(err(0, None, "empty file: no header".into())),
    };
    let names: Vec<&str> = header_line.split(',').map(str::trim).collect();
    let expected = header();
    let mut position = vec![usize::MAX; expected.len()];
    for (i, name) in names.iter().enumerate() {
        let k = expected
            .iter()
            .position(|e| e == name)
            .ok_or_else(|| err(1, Some(name), "unknown column in the header".into()))?;
        if position[k] != usize::MAX {
            return Err(err(1, Some(name), "column appears twice".into()));
        }
        position[k] = i;
    }
    if let Some(k) = position.iter().position(|&p| p == usize::MAX) {
        return Err(err(
            1,
            Some(&expected[k]),
            "column missing from the header".into(),
        ));
    }

    let mut series = AngleSeries::default();
    for (i, line) in lines {
        let line_no = i + 1;
        let line = line.map_err(io)?;
        if line.trim().is_empty() {
            continue;
        }
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        if cells.len() != names.len() {
            return Err(err(
                line_no,
                None,
                format!("{} cells, the header has {}", cells.len(), names.len()),
            ));
        }
        let value = |k: usize| -> Result<Option<f64>, ReadError> {
            let cell = cells[position[k]];
            if cell.is_empty() {
                return Ok(None);
            }
            match cell.parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(Some(v)),
                _ => Err(err(
                    line_no,
                    Some(&expected[k]),
                    format!("`{cell}` is not a finite number"),
                )),
            }
        };
        let t = value(0)?.ok_or_else(|| err(line_no, Some("time_s"), "time is empty".into()))?;
        let mut frame = FrameAngles::default();
        for j in Joint::ALL {
            let base = 1 + 3 * j.index();
            frame.joints[j.index()] = match [value(base)?, value(base + 1)?, value(base + 2)?] {
                [Some(a), Some(b), Some(c)] => Some([a, b, c]),
                [None, None, None] => None,
                _ => {
                    return Err(err(
                        line_no,
                        Some(&expected[base]),
                        format!(
                            "{j} is partly empty: leave all three cells empty for an absent joint"
                        ),
                    ));
                }
            };
        }
        series.times.push(t);
        series.frames.push(frame);
    }
    Ok(series)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_matches_the_truth_files() {
        let h = header();
        assert_eq!(h.len(), 19);
        assert_eq!(h[1], "left_hip_flexion");
        assert_eq!(h[6], "right_hip_internal_rotation");
        assert_eq!(h[13], "left_ankle_dorsiflexion");
        assert_eq!(h[17], "right_ankle_inversion");
    }

    #[test]
    fn round_trips_with_absent_joints() {
        let mut f = FrameAngles::default();
        f.joints[0] = Some([1.25, -2.5, 3.123456789]);
        f.joints[5] = Some([0.0, 10.0, -45.0]);
        let s = AngleSeries {
            times: vec![0.0, 0.5],
            frames: vec![f, FrameAngles::default()],
        };
        let mut out = Vec::new();
        write(&mut out, &s).unwrap();
        let text = String::from_utf8(out).unwrap();
        assert!(text.lines().nth(2).unwrap().starts_with("0.500000,,,"));
        assert_eq!(read(text.as_bytes(), "a.csv").unwrap(), s);
    }

    #[test]
    fn bad_cells_are_named() {
        let h = header().join(",");
        let row = |cells: &str| format!("{h}\n{cells}\n");
        let ok = ["0"; 19].join(",");
        assert!(read(row(&ok).as_bytes(), "a.csv").is_ok());
        let mut cells = ["0"; 19];
        cells[8] = "x";
        let e = read(row(&cells.join(",")).as_bytes(), "a.csv").unwrap_err();
        assert_eq!(
            e.to_string(),
            "a.csv:2, column `left_knee_adduction`: `x` is not a finite number"
        );
        cells[8] = "";
        let e = read(row(&cells.join(",")).as_bytes(), "a.csv").unwrap_err();
        assert!(e.to_string().contains("left_knee is partly empty"));
        let e = read(row("0,1").as_bytes(), "a.csv").unwrap_err();
        assert_eq!(e.to_string(), "a.csv:2: 2 cells, the header has 19");
    }
}
