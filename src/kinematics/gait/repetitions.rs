//! Repetitions of an exercise that is not walking (sit-to-stand, step-up),
//! counted on the joint that moves most.

use crate::kinematics::{FrameAngles, Joint, JointKind};

/// Repetitions of an exercise in a joint angle (degrees): rises above 60 %
/// of its range after having been below 30 % (hysteresis against noise).
/// Fewer than 10° of range counts nothing.
pub fn count_repetitions(angle: &[f64]) -> usize {
    let (lo, hi) = angle
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
    let range = hi - lo;
    // An empty series has range −∞; NaN never reaches 10.
    if range.is_nan() || range < 10.0 {
        return 0;
    }
    let (up, down) = (lo + 0.6 * (hi - lo), lo + 0.3 * (hi - lo));
    let (mut armed, mut count) = (true, 0);
    for &x in angle {
        if armed && x > up {
            count += 1;
            armed = false;
        } else if x < down {
            armed = true;
        }
    }
    count
}

/// The exercise's dominant angle: the hip or knee flexion (either side)
/// with the largest range, in `Joint::ALL` index; and its repetitions.
pub fn repetitions(angles: &[FrameAngles]) -> Option<(Joint, usize)> {
    let mut best: Option<(Joint, f64, Vec<f64>)> = None;
    for joint in Joint::ALL
        .into_iter()
        .filter(|j| j.kind != JointKind::Ankle)
    {
        let x: Vec<f64> = angles
            .iter()
            .filter_map(|f| f.get(joint).map(|a| a[0]))
            .collect();
        let range =
            x.iter().cloned().fold(f64::MIN, f64::max) - x.iter().cloned().fold(f64::MAX, f64::min);
        if best.as_ref().is_none_or(|b| range > b.1) {
            best = Some((joint, range, x));
        }
    }
    best.map(|(j, _, x)| (j, count_repetitions(&x)))
}
