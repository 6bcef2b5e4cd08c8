//! The offline side of a test: the shared fixtures (copied into
//! `tests/data`), recordings solved offline, and how far two angle series
//! are apart.

use gaitq::analysis::{Window, solve_recording};
use gaitq::kinematics::{CalibrationOptions, FrameAngles};
use gaitq::model::AngleSeries;
use gaitq::model::Recording;
use std::path::PathBuf;

pub fn data(path: &str) -> PathBuf {
    // This crate sits in tests/common of the gaitq package.
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../data")
        .join(path)
}

/// Angles of a recording calibrated on its first two seconds.
pub fn solve(rec: &Recording) -> AngleSeries {
    solve_recording(
        rec,
        Window::FirstSeconds(2.0),
        &CalibrationOptions::default(),
    )
    .expect("calibration")
    .1
}

/// The largest absolute difference between two frames' angles; panics if
/// one has a joint the other lacks.
pub fn max_diff(a: &FrameAngles, b: &FrameAngles) -> f64 {
    let mut worst: f64 = 0.0;
    for (x, y) in a.joints.iter().zip(&b.joints) {
        match (x, y) {
            (Some(x), Some(y)) => {
                for k in 0..3 {
                    worst = worst.max((x[k] - y[k]).abs());
                }
            }
            (None, None) => {}
            _ => panic!("joint presence differs: {a:?} vs {b:?}"),
        }
    }
    worst
}

pub fn max_series_diff(a: &AngleSeries, b: &AngleSeries) -> f64 {
    assert_eq!(a.len(), b.len());
    a.frames
        .iter()
        .zip(&b.frames)
        .map(|(x, y)| max_diff(x, y))
        .fold(0.0, f64::max)
}

/// The worst RMSE over the 18 angles of two series on the same frames,
/// degrees.
pub fn worst_rmse(truth: &AngleSeries, got: &AngleSeries) -> f64 {
    assert_eq!(truth.len(), got.len());
    let mut sums = [[0.0f64; 3]; 6];
    for (t, g) in truth.frames.iter().zip(&got.frames) {
        for ((sum, t), g) in sums.iter_mut().zip(&t.joints).zip(&g.joints) {
            let (t, g) = (t.expect("truth"), g.expect("angle"));
            for k in 0..3 {
                sum[k] += (t[k] - g[k]).powi(2);
            }
        }
    }
    let n = truth.len() as f64;
    sums.iter()
        .flatten()
        .map(|s| (s / n).sqrt())
        .fold(0.0, f64::max)
}
