//! OpenSim motion files (`.mot`) with the Rajagopal (2015) model's
//! coordinate names, so that the angles open on that model in OpenSim.
//!
//! Signs: the model's `hip_flexion`, `hip_adduction`, `hip_rotation`
//! (internal), `knee_angle` (flexion, 0 to 120°) and `ankle_angle`
//! (dorsiflexion) are positive in the same direction as gaitq's clinical
//! angles on both sides, so values carry over unchanged. Knee ab/adduction,
//! knee rotation, inversion and ankle rotation have no coordinate in that
//! model and are left out. A frame whose joint is missing holds `nan`, which
//! OpenSim reads as missing.

use crate::kinematics::{Joint, JointKind, Side};
use crate::model::AngleSeries;
use std::io::Write;

/// `(column, joint, angle index)` in file order.
pub fn columns() -> Vec<(String, Joint, usize)> {
    let mut out = Vec::new();
    for (side, s) in [(Side::Right, "r"), (Side::Left, "l")] {
        let hip = Joint::new(side, JointKind::Hip);
        out.push((format!("hip_flexion_{s}"), hip, 0));
        out.push((format!("hip_adduction_{s}"), hip, 1));
        out.push((format!("hip_rotation_{s}"), hip, 2));
        out.push((
            format!("knee_angle_{s}"),
            Joint::new(side, JointKind::Knee),
            0,
        ));
        out.push((
            format!("ankle_angle_{s}"),
            Joint::new(side, JointKind::Ankle),
            0,
        ));
    }
    out
}

pub fn write(mut out: impl Write, series: &AngleSeries, name: &str) -> std::io::Result<()> {
    let cols = columns();
    writeln!(
        out,
        "{name}\nversion=1\nnRows={}\nnColumns={}\ninDegrees=yes\nendheader",
        series.len(),
        cols.len() + 1
    )?;
    let names: Vec<&str> = cols.iter().map(|c| c.0.as_str()).collect();
    writeln!(out, "time\t{}", names.join("\t"))?;
    for (t, f) in series.times.iter().zip(&series.frames) {
        write!(out, "{t:.6}")?;
        for (_, joint, k) in &cols {
            match f.get(*joint) {
                Some(a) => write!(out, "\t{:.6}", a[*k])?,
                None => write!(out, "\tnan")?,
            }
        }
        writeln!(out)?;
    }
    Ok(())
}
