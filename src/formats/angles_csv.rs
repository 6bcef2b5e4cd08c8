//! The angles CSV: `time_s`, then `<side>_<joint>_<angle>` for the 18
//! clinical angles in [`Joint::ALL`] order (the columns of the synthetic
//! truth files). Degrees, nine decimals; a joint that could not be computed
//! (a sensor missing) is three empty cells.

use super::ReadError;
use super::csv_table::{Table, TableWriter};
use crate::kinematics::{AngleKind, FrameAngles, Joint};
use crate::model::AngleSeries;
use std::io::{Read, Write};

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
pub fn write(out: impl Write, series: &AngleSeries) -> std::io::Result<()> {
    let mut w = TableWriter::new(out, &header())?;
    for (t, f) in series.times.iter().zip(&series.frames) {
        w.number(Some(*t), 6)?;
        for j in &f.joints {
            for v in j.map_or([None; 3], |a| a.map(Some)) {
                w.number(v, 9)?;
            }
        }
        w.end_row()?;
    }
    w.finish()
}

/// Reads an angles file row by row (columns by name, in any order).
pub fn read(reader: impl Read, source_name: &str) -> Result<AngleSeries, ReadError> {
    let mut table = Table::open(reader, source_name, header())?;
    let mut series = AngleSeries::default();
    while let Some(row) = table.next_row()? {
        let t = row
            .finite(0)?
            .ok_or_else(|| row.error(0, "time is empty"))?;
        let mut frame = FrameAngles::default();
        for j in Joint::ALL {
            let base = 1 + 3 * j.index();
            frame.joints[j.index()] = match [
                row.finite(base)?,
                row.finite(base + 1)?,
                row.finite(base + 2)?,
            ] {
                [Some(a), Some(b), Some(c)] => Some([a, b, c]),
                [None, None, None] => None,
                _ => {
                    return Err(row.error(
                        base,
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
