//! The CSV recording: `time_s`, then `<segment>_w,_x,_y,_z` for the seven
//! segments (`q_GS`, scalar first). Four empty cells are a missing sensor.
//!
//! Columns are found by name, so their order is free; every one of the 29
//! must be there and no other. A near-unit quaternion is normalized; a
//! non-finite, zero or clearly non-unit one is an error naming the line and
//! the column.

use super::{FormatError, ReadError, write_number};
use crate::kinematics::rotation::unit_quaternion;
use crate::kinematics::{SEGMENTS, SensorFrame};
use crate::model::Recording;
use std::io::{BufRead, Write};

const COMPONENTS: [&str; 4] = ["w", "x", "y", "z"];

/// The header the writer produces and the reader expects (in any order).
pub fn header() -> Vec<String> {
    let mut h = vec!["time_s".to_owned()];
    for s in SEGMENTS {
        for c in COMPONENTS {
            h.push(format!("{}_{c}", s.name()));
        }
    }
    h
}

/// Reads a recording; `source_name` (a path, say) goes into error messages.
pub fn read(reader: impl BufRead, source_name: &str) -> Result<Recording, ReadError> {
    let mut lines = reader.lines().enumerate();
    let io = |source| ReadError::Io {
        source_name: source_name.to_owned(),
        source,
    };
    let fmt_err = |line: usize, col: Option<&str>, msg: String| {
        ReadError::from(FormatError::new(source_name, line, col, msg))
    };

    let header_line = loop {
        match lines.next() {
            None => return Err(fmt_err(0, None, "empty file: no header".into())),
            Some((_, l)) => {
                let l = l.map_err(io)?;
                if !l.trim().is_empty() {
                    break l;
                }
            }
        }
    };
    let names: Vec<&str> = header_line.split(',').map(str::trim).collect();
    let expected = header();
    // position[k] = index in the file of expected column k
    let mut position = vec![usize::MAX; expected.len()];
    for (i, name) in names.iter().enumerate() {
        let k = expected
            .iter()
            .position(|e| e == name)
            .ok_or_else(|| fmt_err(1, Some(name), "unknown column in the header".to_owned()))?;
        if position[k] != usize::MAX {
            return Err(fmt_err(1, Some(name), "column appears twice".to_owned()));
        }
        position[k] = i;
    }
    if let Some(k) = position.iter().position(|&p| p == usize::MAX) {
        return Err(fmt_err(
            1,
            Some(&expected[k]),
            "column missing from the header".to_owned(),
        ));
    }

    let mut rec = Recording::default();
    for (i, line) in lines {
        let line_no = i + 1;
        let line = line.map_err(io)?;
        if line.trim().is_empty() {
            continue;
        }
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        if cells.len() != names.len() {
            return Err(fmt_err(
                line_no,
                None,
                format!("{} cells, the header has {}", cells.len(), names.len()),
            ));
        }
        let number = |k: usize| -> Result<Option<f64>, ReadError> {
            let cell = cells[position[k]];
            if cell.is_empty() {
                return Ok(None);
            }
            cell.parse::<f64>().map(Some).map_err(|_| {
                fmt_err(
                    line_no,
                    Some(&expected[k]),
                    format!("`{cell}` is not a number"),
                )
            })
        };
        let t = number(0)?.filter(|t| t.is_finite()).ok_or_else(|| {
            fmt_err(
                line_no,
                Some("time_s"),
                "time must be a finite number".into(),
            )
        })?;
        if let Some(&prev) = rec.times.last()
            && t <= prev
        {
            return Err(fmt_err(
                line_no,
                Some("time_s"),
                format!("time {t} does not increase (previous {prev})"),
            ));
        }
        let mut frame = SensorFrame::default();
        for s in SEGMENTS {
            let base = 1 + 4 * s.index();
            let q = [
                number(base)?,
                number(base + 1)?,
                number(base + 2)?,
                number(base + 3)?,
            ];
            match q {
                [None, None, None, None] => {}
                [Some(w), Some(x), Some(y), Some(z)] => {
                    let q = unit_quaternion(w, x, y, z).map_err(|e| {
                        fmt_err(
                            line_no,
                            Some(&expected[base]),
                            format!("{} quaternion: {e}", s.name()),
                        )
                    })?;
                    frame.orientations[s.index()] = Some(q);
                }
                _ => {
                    return Err(fmt_err(
                        line_no,
                        Some(&expected[base]),
                        format!(
                            "{} quaternion is partly empty: leave all four cells empty for a missing sensor",
                            s.name()
                        ),
                    ));
                }
            }
        }
        rec.times.push(t);
        rec.frames.push(frame);
    }
    Ok(rec)
}

/// Writes a recording with nine decimals (a missing sensor as empty cells).
pub fn write(mut out: impl Write, rec: &Recording) -> std::io::Result<()> {
    writeln!(out, "{}", header().join(","))?;
    let mut line = String::with_capacity(29 * 13);
    for (t, frame) in rec.times.iter().zip(&rec.frames) {
        line.clear();
        write_number(&mut line, *t, 6);
        for q in &frame.orientations {
            match q {
                Some(q) => {
                    for v in [q.w, q.i, q.j, q.k] {
                        line.push(',');
                        write_number(&mut line, v, 9);
                    }
                }
                None => line.push_str(",,,,"),
            }
        }
        line.push('\n');
        out.write_all(line.as_bytes())?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::Quat;

    fn row(t: &str, cells: &[&str]) -> String {
        let mut v = vec![t.to_owned()];
        v.extend(cells.iter().map(|c| c.to_string()));
        v.join(",")
    }

    fn ident_row(t: &str) -> String {
        row(t, &["1", "0", "0", "0"].repeat(7))
    }

    fn parse(body: &str) -> Result<Recording, ReadError> {
        read(body.as_bytes(), "test.csv")
    }

    #[test]
    fn reads_and_round_trips() {
        let text = format!(
            "{}\n{}\n{}\n",
            header().join(","),
            ident_row("0"),
            ident_row("0.01")
        );
        let rec = parse(&text).unwrap();
        assert_eq!(rec.times, vec![0.0, 0.01]);
        assert_eq!(rec.frames[1].orientations[3], Some(Quat::identity()));
        let mut out = Vec::new();
        write(&mut out, &rec).unwrap();
        assert_eq!(parse(std::str::from_utf8(&out).unwrap()).unwrap(), rec);
    }

    #[test]
    fn columns_may_come_in_any_order() {
        let mut h = header();
        h.reverse();
        let mut cells = ["0", "0", "0", "1"].repeat(7);
        cells.push("0.5");
        let text = format!("{}\n{}\n", h.join(","), cells.join(","));
        let rec = parse(&text).unwrap();
        assert_eq!(rec.times, vec![0.5]);
        assert!(
            rec.frames[0]
                .orientations
                .iter()
                .all(|q| *q == Some(Quat::identity()))
        );
    }

    #[test]
    fn empty_cells_are_a_missing_sensor() {
        let mut cells = ["1", "0", "0", "0"].repeat(7);
        for c in &mut cells[8..12] {
            *c = "";
        }
        let text = format!("{}\n{}\n", header().join(","), row("0", &cells));
        let rec = parse(&text).unwrap();
        assert_eq!(rec.frames[0].orientations[2], None);
        assert!(rec.frames[0].orientations[1].is_some());
    }

    #[test]
    fn near_unit_is_normalized() {
        let mut cells = ["1", "0", "0", "0"].repeat(7);
        cells[0] = "1.005";
        let text = format!("{}\n{}\n", header().join(","), row("0", &cells));
        let q = parse(&text).unwrap().frames[0].orientations[0].unwrap();
        assert!((q.into_inner().norm() - 1.0).abs() < 1e-15);
    }

    fn error_of(cells: &[&str]) -> String {
        let text = format!(
            "{}\n{}\n{}\n",
            header().join(","),
            ident_row("0"),
            row("0.1", cells)
        );
        parse(&text).unwrap_err().to_string()
    }

    #[test]
    fn bad_rows_name_line_and_column() {
        let mut c = ["1", "0", "0", "0"].repeat(7);
        c[5] = "abc";
        assert_eq!(
            error_of(&c),
            "test.csv:3, column `left_thigh_x`: `abc` is not a number"
        );
        let mut c = ["1", "0", "0", "0"].repeat(7);
        c[4] = "NaN";
        assert!(
            error_of(&c).starts_with("test.csv:3, column `left_thigh_w`: left_thigh quaternion")
        );
        let mut c = ["1", "0", "0", "0"].repeat(7);
        c[24] = "0";
        assert!(
            error_of(&c).contains("column `right_foot_w`"),
            "{}",
            error_of(&c)
        );
        let mut c = ["1", "0", "0", "0"].repeat(7);
        c[12] = "1.2";
        assert!(error_of(&c).contains("column `left_shank_w`"));
        let mut c = ["1", "0", "0", "0"].repeat(7);
        c[13] = "";
        assert!(error_of(&c).contains("partly empty"));
        let c = ["1", "0", "0", "0"].repeat(6);
        assert_eq!(error_of(&c), "test.csv:3: 25 cells, the header has 29");
    }

    #[test]
    fn time_must_increase() {
        let text = format!(
            "{}\n{}\n{}\n",
            header().join(","),
            ident_row("1"),
            ident_row("1")
        );
        assert!(
            parse(&text)
                .unwrap_err()
                .to_string()
                .contains("test.csv:3, column `time_s`")
        );
    }

    #[test]
    fn header_problems_are_named() {
        assert_eq!(
            parse("").unwrap_err().to_string(),
            "test.csv: empty file: no header"
        );
        let mut h = header();
        h.pop();
        assert_eq!(
            parse(&h.join(",")).unwrap_err().to_string(),
            "test.csv:1, column `right_foot_z`: column missing from the header"
        );
        let mut h = header();
        h.push("extra".into());
        assert!(
            parse(&h.join(","))
                .unwrap_err()
                .to_string()
                .contains("`extra`: unknown column")
        );
        let mut h = header();
        h.push("time_s".into());
        assert!(
            parse(&h.join(","))
                .unwrap_err()
                .to_string()
                .contains("appears twice")
        );
    }
}
