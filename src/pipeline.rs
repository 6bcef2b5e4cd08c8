//! The offline pipeline shared by the CLI tools: calibrate a recording on
//! its still window, then solve every frame.

use crate::formats::Recording;
use crate::formats::angles_csv::AngleSeries;
use crate::kinematics::{Calibration, CalibrationError, CalibrationOptions, Solver};
use std::ops::Range;

/// Where the still calibration window is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Window {
    /// The first `s` seconds of the recording.
    FirstSeconds(f64),
    /// From `t0` (inclusive) to `t1` (exclusive), seconds of recording time.
    Between(f64, f64),
}

impl Window {
    /// The frame indices of the window.
    pub fn frames(self, rec: &Recording) -> Range<usize> {
        match self {
            Window::FirstSeconds(s) => {
                let t0 = rec.times.first().copied().unwrap_or(0.0);
                rec.window(t0, t0 + s)
            }
            Window::Between(a, b) => rec.window(a, b),
        }
    }
}

/// Calibrates on `window` and computes the angles of every frame.
pub fn solve_recording(
    rec: &Recording,
    window: Window,
    options: &CalibrationOptions,
) -> Result<(Calibration, AngleSeries), CalibrationError> {
    let range = window.frames(rec);
    let calibration = Calibration::n_pose(&rec.frames[range], options)?;
    let solver = Solver::new(&calibration);
    let mut frames = Vec::with_capacity(rec.len());
    solver.joint_angles_batch(&rec.frames, &mut frames);
    Ok((
        calibration,
        AngleSeries {
            times: rec.times.clone(),
            frames,
        },
    ))
}
