//! The offline pipeline shared by the CLI tools: calibrate a recording on
//! its still window, then solve every frame.

use crate::kinematics::{
    Calibration, CalibrationError, CalibrationMethod, CalibrationOptions, Solver, StreamSolver,
};
use crate::model::AngleSeries;
use crate::model::Recording;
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

/// The window and options of a walking calibration on `rec`: an N-pose of
/// `npose_s` from the recording's start, then `walk_s` of movement.
pub fn walking_window(
    rec: &Recording,
    npose_s: f64,
    walk_s: f64,
    options: &CalibrationOptions,
) -> (Window, CalibrationOptions) {
    walking_window_after(rec, Window::FirstSeconds(npose_s), walk_s, options)
}

/// The same for an N-pose anywhere in the recording: `walk_s` of movement
/// follow it.
pub fn walking_window_after(
    rec: &Recording,
    npose: Window,
    walk_s: f64,
    options: &CalibrationOptions,
) -> (Window, CalibrationOptions) {
    let (start, end) = match npose {
        Window::FirstSeconds(s) => {
            let t0 = rec.times.first().copied().unwrap_or(0.0);
            (t0, t0 + s)
        }
        Window::Between(a, b) => (a, b),
    };
    let options = CalibrationOptions {
        method: CalibrationMethod::Walking,
        npose_frames: npose.frames(rec).len(),
        rate_hz: rec.rate_hz().unwrap_or(options.rate_hz),
        ..*options
    };
    (Window::Between(start, end + walk_s), options)
}

/// Calibrates on `window` and computes the angles of every frame; where
/// the stream finds a heading offset the calibration left undetermined,
/// a second pass solves every frame with it.
pub fn solve_recording(
    rec: &Recording,
    window: Window,
    options: &CalibrationOptions,
) -> Result<(Calibration, AngleSeries), CalibrationError> {
    let range = window.frames(rec);
    let calibration = Calibration::compute(&rec.frames[range], options)?;
    let pass = |calibration: &Calibration| {
        let mut solver = StreamSolver::new(calibration);
        let frames: Vec<_> = rec
            .times
            .iter()
            .zip(&rec.frames)
            .map(|(t, f)| solver.solve(*t, f).1)
            .collect();
        (frames, solver.refined_calibration(calibration))
    };
    // A heading offset the calibration left undetermined and the stream
    // found later: solved again from the start with it, as a stream
    // cannot.
    let frames = match pass(&calibration) {
        (_, Some(refined)) => pass(&refined).0,
        (frames, None) => frames,
    };
    Ok((
        calibration,
        AngleSeries {
            times: rec.times.clone(),
            frames,
        },
    ))
}

/// One angle's agreement between two angle series.
/// A recording solved as a live session solves its stream: one pass of
/// the stream solver from the calibration (no refinement), the running
/// statistics, the exercise's figures from the shanks' orientations, and
/// every joint's heading correction at the end (walking calibrations).
pub struct StreamedSession {
    pub angles: AngleSeries,
    pub stats: crate::kinematics::stats::AngleStats,
    pub figures: crate::kinematics::gait::ExerciseFigures,
    pub heading: Option<[crate::kinematics::heading::JointHeading; 6]>,
}

pub fn stream_recording(
    rec: &Recording,
    calibration: &Calibration,
    exercise: Option<crate::kinematics::gait::Exercise>,
) -> StreamedSession {
    use crate::kinematics::Segment;
    let mut solver = StreamSolver::new(calibration);
    let mut stats = crate::kinematics::stats::AngleStats::default();
    let (mut frames, mut left, mut right) = (Vec::new(), Vec::new(), Vec::new());
    for (t, f) in rec.times.iter().zip(&rec.frames) {
        let (segments, angles) = solver.solve(*t, f);
        stats.push(&angles);
        frames.push(angles);
        left.push(segments[Segment::LeftShank.index()]);
        right.push(segments[Segment::RightShank.index()]);
    }
    let figures = crate::kinematics::gait::ExerciseFigures::of(
        exercise,
        &rec.times,
        [&left, &right],
        &frames,
    );
    StreamedSession {
        angles: AngleSeries {
            times: rec.times.clone(),
            frames,
        },
        stats,
        figures,
        heading: solver.heading(),
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct AngleComparison {
    pub column: String,
    /// Frames on the common time base where both have the angle.
    pub frames: usize,
    pub rmse: f64,
    /// Mean of `b − a`.
    pub bias: f64,
    /// Kadaba's CMC with the overlap split into the requested cycles.
    pub cmc: Option<f64>,
}

/// Compares `b` against `a` on `a`'s time stamps inside their common time
/// span, `b` linearly interpolated; the span is cut into `cycles` equal
/// parts for the CMC (the seed's §4.2 workflow).
pub fn compare(a: &AngleSeries, b: &AngleSeries, cycles: usize) -> Vec<AngleComparison> {
    use crate::kinematics::metrics::{cmc, rmse};
    use crate::kinematics::{AngleKind, Joint};
    let (Some(&a0), Some(&a1), Some(&b0), Some(&b1)) = (
        a.times.first(),
        a.times.last(),
        b.times.first(),
        b.times.last(),
    ) else {
        return Vec::new();
    };
    let (lo, hi) = (a0.max(b0), a1.min(b1));
    let mut out = Vec::new();
    for joint in Joint::ALL {
        for kind in AngleKind::ALL {
            let bv = b.column(joint, kind);
            let mut pairs: Vec<(f64, f64, f64)> = Vec::new();
            for (t, av) in a.times.iter().zip(a.column(joint, kind)) {
                if *t < lo || *t > hi {
                    continue;
                }
                let v = crate::kinematics::metrics::interpolate(&b.times, &bv, *t);
                if let (Some(x), Some(y)) = (av, v) {
                    pairs.push((*t, x, y));
                }
            }
            if pairs.is_empty() {
                continue;
            }
            let xs: Vec<f64> = pairs.iter().map(|p| p.1).collect();
            let ys: Vec<f64> = pairs.iter().map(|p| p.2).collect();
            let n = cycles.max(1);
            let per = pairs.len() / n;
            let cmc_value = (per >= 2)
                .then(|| {
                    let split: Vec<Vec<Vec<f64>>> = (0..n)
                        .map(|g| {
                            vec![
                                xs[g * per..(g + 1) * per].to_vec(),
                                ys[g * per..(g + 1) * per].to_vec(),
                            ]
                        })
                        .collect();
                    cmc(&split).ok()
                })
                .flatten();
            out.push(AngleComparison {
                column: joint.angle_column(kind),
                frames: pairs.len(),
                rmse: rmse(&xs, &ys).unwrap_or(f64::NAN),
                bias: ys.iter().zip(&xs).map(|(y, x)| y - x).sum::<f64>() / xs.len() as f64,
                cmc: cmc_value,
            });
        }
    }
    out
}

/// A recording's angles and, when it is walking, its gait analysis
/// (otherwise the repetitions of its dominant joint).
pub struct Analysis {
    pub calibration: Calibration,
    pub angles: AngleSeries,
    pub gait: Option<crate::kinematics::gait::GaitAnalysis>,
    pub repetitions: Option<(crate::kinematics::Joint, usize)>,
}

pub fn analyze_recording(
    rec: &Recording,
    window: Window,
    options: &CalibrationOptions,
) -> Result<Analysis, CalibrationError> {
    use crate::kinematics::Segment;
    let (calibration, angles) = solve_recording(rec, window, options)?;
    let solver = Solver::new(&calibration);
    let shank = |s: Segment| -> Vec<_> {
        rec.frames
            .iter()
            .map(|f| f.orientations[s.index()].map(|q| q * solver.sensor_to_segment(s)))
            .collect()
    };
    let (left, right) = (shank(Segment::LeftShank), shank(Segment::RightShank));
    let gait = crate::kinematics::gait::analyze(&rec.times, [&left, &right], &angles.frames);
    let repetitions = if gait.is_none() {
        crate::kinematics::gait::repetitions(&angles.frames)
    } else {
        None
    };
    Ok(Analysis {
        calibration,
        angles,
        gait,
        repetitions,
    })
}
