//! The CSV recording: `time_s`, then `<segment>_w,_x,_y,_z` for the seven
//! segments (`q_GS`, scalar first). Four empty cells are a missing sensor.
//!
//! Columns are found by name, so their order is free; every one of the 29
//! must be there and no other (see `csv_table`). A near-unit quaternion is normalized; a
//! non-finite, zero or clearly non-unit one is an error naming the line and
//! the column.

use super::ReadError;
use super::csv_table::{Table, TableWriter};
use crate::kinematics::rotation::unit_quaternion;
use crate::kinematics::{SEGMENTS, SensorFrame};
use crate::model::Recording;
use std::io::{Read, Write};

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

/// Reads a recording row by row; `source_name` (a path, say) goes into
/// error messages.
pub fn read(reader: impl Read, source_name: &str) -> Result<Recording, ReadError> {
    let mut table = Table::open(reader, source_name, header())?;
    let mut rec = Recording::default();
    while let Some(row) = table.next_row()? {
        let t = row
            .number(0)?
            .filter(|t| t.is_finite())
            .ok_or_else(|| row.error(0, "time must be a finite number"))?;
        if let Some(&prev) = rec.times.last()
            && t <= prev
        {
            return Err(row.error(0, format!("time {t} does not increase (previous {prev})")));
        }
        let mut frame = SensorFrame::default();
        for s in SEGMENTS {
            let base = 1 + 4 * s.index();
            let q = [
                row.number(base)?,
                row.number(base + 1)?,
                row.number(base + 2)?,
                row.number(base + 3)?,
            ];
            match q {
                [None, None, None, None] => {}
                [Some(w), Some(x), Some(y), Some(z)] => {
                    let q = unit_quaternion(w, x, y, z)
                        .map_err(|e| row.error(base, format!("{} quaternion: {e}", s.name())))?;
                    frame.orientations[s.index()] = Some(q);
                }
                _ => {
                    return Err(row.error(
                        base,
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
pub fn write(out: impl Write, rec: &Recording) -> std::io::Result<()> {
    let mut w = TableWriter::new(out, &header())?;
    for (t, frame) in rec.times.iter().zip(&rec.frames) {
        w.number(Some(*t), 6)?;
        for q in &frame.orientations {
            for v in q.map_or([None; 4], |q| [q.w, q.i, q.j, q.k].map(Some)) {
                w.number(v, 9)?;
            }
        }
        w.end_row()?;
    }
    w.finish()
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
