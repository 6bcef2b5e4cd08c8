//! Gait events from the shank's sagittal angular velocity (see the module
//! above for the rules and their sources).

use crate::kinematics::Quat;

/// Sagittal angular velocity (rad/s) of a segment at every sample; `None`
/// where a neighbour is missing.
pub fn sagittal_angular_velocity(times: &[f64], q: &[Option<Quat>]) -> Vec<Option<f64>> {
    let n = q.len();
    (0..n)
        .map(|i| {
            let (a, b) = (i.checked_sub(1)?, i + 1);
            if b >= n {
                return None;
            }
            let (qa, qb) = (q[a]?, q[b]?);
            let dt = times[b] - times[a];
            (dt > 0.0).then(|| (qa.inverse() * qb).scaled_axis().z / dt)
        })
        .collect()
}

fn smooth(x: &[Option<f64>]) -> Vec<Option<f64>> {
    (0..x.len())
        .map(|i| {
            let lo = i.saturating_sub(2);
            let hi = (i + 3).min(x.len());
            let w: Vec<f64> = x[lo..hi].iter().flatten().copied().collect();
            (x[i].is_some() && !w.is_empty()).then(|| w.iter().sum::<f64>() / w.len() as f64)
        })
        .collect()
}

/// Sub-sample position of an extremum near `i`: the vertex of a
/// least-squares parabola through the raw samples within ±50 ms, which
/// averages the noise of a single sample out.
fn refine(times: &[f64], x: &[Option<f64>], i: usize) -> f64 {
    let dt = if i + 1 < times.len() {
        times[i + 1] - times[i]
    } else {
        times[i] - times[i.saturating_sub(1)]
    };
    let half = ((0.05 / dt).round() as usize).max(1);
    let (lo, hi) = (i.saturating_sub(half), (i + half + 1).min(x.len()));
    // Fit v = a u² + b u + c with u = t − t_i.
    let mut m = nalgebra::Matrix3::<f64>::zeros();
    let mut r = nalgebra::Vector3::<f64>::zeros();
    for k in lo..hi {
        let Some(v) = x[k] else { continue };
        let u = times[k] - times[i];
        let basis = nalgebra::Vector3::new(u * u, u, 1.0);
        m += basis * basis.transpose();
        r += basis * v;
    }
    match m.lu().solve(&r) {
        Some(p) if p[0].abs() > 1e-12 => {
            let vertex = -p[1] / (2.0 * p[0]);
            times[i] + vertex.clamp(times[lo] - times[i], times[hi - 1] - times[i])
        }
        _ => times[i],
    }
}

/// One side's events, in seconds.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SideEvents {
    pub initial_contacts: Vec<f64>,
    pub toe_offs: Vec<f64>,
    pub mid_swings: Vec<f64>,
}

/// The stride period: the lag between 0.7 and 2.5 s where the signal's
/// autocorrelation peaks (a shank's two half-strides differ, so the whole
/// stride correlates best).
fn stride_period(times: &[f64], w: &[Option<f64>]) -> Option<f64> {
    if times.len() < 3 {
        return None;
    }
    let dt = (times[times.len() - 1] - times[0]) / (times.len() - 1) as f64;
    let x: Vec<f64> = w.iter().map(|v| v.unwrap_or(0.0)).collect();
    let mean = x.iter().sum::<f64>() / x.len() as f64;
    let x: Vec<f64> = x.iter().map(|v| v - mean).collect();
    let (lo, hi) = (
        (0.7 / dt).ceil() as usize,
        ((2.5 / dt).floor() as usize).min(x.len() / 2),
    );
    (lo..=hi)
        .map(|lag| {
            let n = x.len() - lag;
            let c: f64 = (0..n).map(|i| x[i] * x[i + lag]).sum::<f64>() / n as f64;
            (lag, c)
        })
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(lag, _)| lag as f64 * dt)
}

/// Finds the events in one shank's sagittal angular velocity.
pub fn detect_events(times: &[f64], omega: &[Option<f64>]) -> SideEvents {
    let w = smooth(omega);
    let mut sorted: Vec<f64> = w.iter().flatten().copied().collect();
    if sorted.len() < 10 {
        return SideEvents::default();
    }
    sorted.sort_by(f64::total_cmp);
    let p99 = sorted[(sorted.len() as f64 * 0.99) as usize - 1];
    let threshold = 0.4 * p99;
    // For ordering only: a missing sample sorts after every present one.
    let at = |i: usize| w[i].unwrap_or(f64::INFINITY);
    let index_after = |t: f64| times.partition_point(|&x| x < t);
    // Candidate mid-swings: local maxima above the threshold. Keep the
    // tallest first and drop any within 60 % of a stride of a kept one, so
    // that a stance-phase bump never counts as a second swing.
    let spacing = 0.6 * stride_period(times, &w).unwrap_or(0.8);
    let mut candidates: Vec<usize> = (1..w.len().saturating_sub(1))
        .filter(|&i| matches!((w[i - 1], w[i], w[i + 1]), (Some(a), Some(b), Some(c)) if b > threshold && b >= a && b > c))
        .collect();
    candidates.sort_by(|&x, &y| at(y).total_cmp(&at(x)));
    let mut peaks: Vec<usize> = Vec::new();
    for c in candidates {
        if peaks
            .iter()
            .all(|&p| (times[p] - times[c]).abs() >= spacing)
        {
            peaks.push(c);
        }
    }
    peaks.sort_unstable();
    let mut events = SideEvents::default();
    let argmin = |range: std::ops::Range<usize>| {
        range
            .filter(|&k| w[k].is_some())
            .min_by(|&x, &y| at(x).total_cmp(&at(y)))
    };
    for &i in &peaks {
        events.mid_swings.push(refine(times, omega, i));
        let before = index_after(times[i] - 0.4)..i;
        let after = i + 1..index_after(times[i] + 0.4).min(w.len());
        if let Some(k) = argmin(before).filter(|&k| k > 0 && k + 1 < w.len()) {
            events.toe_offs.push(refine(times, omega, k));
        }
        if let Some(k) = argmin(after).filter(|&k| k + 1 < w.len()) {
            events.initial_contacts.push(refine(times, omega, k));
        }
    }
    events
}
