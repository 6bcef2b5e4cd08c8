//! Gait analytics from segment orientations and joint angles: events,
//! strides, cadence, stance, gait-cycle curves, symmetry; and repetition
//! counting for exercises that are not walking. Pure: no I/O.
//!
//! Events come from the shank's sagittal angular velocity `ω` (about its
//! lateral `Z_B` axis, positive when the distal end swings forward),
//! derived from consecutive orientations: `ω_B = log(q(t−h)* ⊗ q(t+h)) / 2h`.
//! After light smoothing (a 5-sample moving average):
//! - mid-swing is a peak of `ω` above 40 % of the recording's 99th
//!   percentile, the tallest within 60 % of a stride (the stride period
//!   from the autocorrelation of `ω`);
//! - initial contact is the minimum of `ω` in the 0.4 s after mid-swing;
//! - toe-off is the minimum of `ω` in the 0.4 s before mid-swing.
//!
//! Each event time is then refined to the vertex of a least-squares parabola
//! through the unsmoothed samples around it. (Aminian et al. 2002; Salarian
//! et al. 2004.)

mod events;
mod exercise;
mod repetitions;
mod rom;

pub use events::{SideEvents, detect_events, sagittal_angular_velocity};
pub use exercise::{Exercise, ExerciseFigures};
pub use repetitions::{count_repetitions, repetitions};
pub use rom::{BestMeanLast, RomRepetition, RomSide, range_of_motion};

use super::metrics::interpolate;
use super::{AngleKind, FrameAngles, Joint, JointKind, Quat, Side};

/// Mean and standard deviation; `None` for no values.
fn mean_sd(x: &[f64]) -> Option<(f64, f64)> {
    if x.is_empty() {
        return None;
    }
    let n = x.len() as f64;
    let m = x.iter().sum::<f64>() / n;
    let v = if x.len() > 1 {
        x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    Some((m, v.sqrt()))
}

/// One side's stride figures and cycle curves.
#[derive(Clone, Debug, PartialEq)]
pub struct SideGait {
    pub side: Side,
    pub events: SideEvents,
    pub strides: usize,
    pub stride_time_mean_s: f64,
    /// Coefficient of variation of stride time, percent.
    pub stride_time_cv_pct: f64,
    /// Stance as a fraction of the stride; `None` when no stride had a
    /// toe-off inside it.
    pub stance_fraction: Option<f64>,
    /// Per joint of this side (hip, knee, ankle) and angle: mean and SD
    /// over strides at 0, 1, …, 100 % of the cycle.
    pub cycle_mean: [[[f64; 101]; 3]; 3],
    pub cycle_sd: [[[f64; 101]; 3]; 3],
}

/// The gait analysis of a recording.
#[derive(Clone, Debug, PartialEq)]
pub struct GaitAnalysis {
    pub left: SideGait,
    pub right: SideGait,
    /// Steps per minute (two per stride).
    pub cadence_steps_per_min: f64,
    /// Per joint kind (hip, knee, ankle) and angle: the symmetry index of
    /// range of motion of the mean cycle, `100·|L−R| / ((L+R)/2)` percent.
    pub rom_symmetry_pct: [[f64; 3]; 3],
}

/// One side's figures from known events (the cycle curves from `angles`).
pub fn side_gait(
    side: Side,
    events: SideEvents,
    times: &[f64],
    angles: &[FrameAngles],
) -> Option<SideGait> {
    let ic = &events.initial_contacts;
    if ic.len() < 2 {
        return None;
    }
    let strides: Vec<(f64, f64)> = ic
        .windows(2)
        .map(|w| (w[0], w[1]))
        .filter(|(a, b)| b - a < 2.5)
        .collect();
    if strides.is_empty() {
        return None;
    }
    let durations: Vec<f64> = strides.iter().map(|(a, b)| b - a).collect();
    let (mean, sd) = mean_sd(&durations)?;
    let stance: Vec<f64> = strides
        .iter()
        .filter_map(|&(a, b)| {
            let to = events.toe_offs.iter().find(|&&t| t > a && t < b)?;
            Some((to - a) / (b - a))
        })
        .collect();
    let mut cycle_mean = [[[0.0; 101]; 3]; 3];
    let mut cycle_sd = [[[0.0; 101]; 3]; 3];
    for (jk, kind) in [JointKind::Hip, JointKind::Knee, JointKind::Ankle]
        .into_iter()
        .enumerate()
    {
        let joint = Joint::new(side, kind);
        for angle in AngleKind::ALL {
            let k = angle.index();
            let series: Vec<Option<f64>> =
                angles.iter().map(|f| f.get(joint).map(|a| a[k])).collect();
            let curves: Vec<[f64; 101]> = strides
                .iter()
                .filter_map(|&(a, b)| {
                    let mut c = [0.0; 101];
                    for (p, v) in c.iter_mut().enumerate() {
                        *v = interpolate(times, &series, a + (b - a) * p as f64 / 100.0)?;
                    }
                    Some(c)
                })
                .collect();
            if curves.is_empty() {
                continue;
            }
            for p in 0..101 {
                let at: Vec<f64> = curves.iter().map(|c| c[p]).collect();
                // `curves` is not empty, so neither is `at`.
                let (m, s) = mean_sd(&at).unwrap_or_default();
                cycle_mean[jk][k][p] = m;
                cycle_sd[jk][k][p] = s;
            }
        }
    }
    Some(SideGait {
        side,
        strides: strides.len(),
        stride_time_mean_s: mean,
        stride_time_cv_pct: 100.0 * sd / mean,
        stance_fraction: mean_sd(&stance).map(|(m, _)| m),
        cycle_mean,
        cycle_sd,
        events,
    })
}

/// Analyses walking: `shanks` are the left and right shank `q_GB` series.
/// `None` when either side has fewer than two strides (not walking).
pub fn analyze(
    times: &[f64],
    shanks: [&[Option<Quat>]; 2],
    angles: &[FrameAngles],
) -> Option<GaitAnalysis> {
    let [left, right] = shanks.map(|s| detect_events(times, &sagittal_angular_velocity(times, s)));
    from_events(times, angles, left, right)
}

/// The analysis from known events of both sides.
pub fn from_events(
    times: &[f64],
    angles: &[FrameAngles],
    left: SideEvents,
    right: SideEvents,
) -> Option<GaitAnalysis> {
    let left = side_gait(Side::Left, left, times, angles)?;
    let right = side_gait(Side::Right, right, times, angles)?;
    let stride = (left.stride_time_mean_s * left.strides as f64
        + right.stride_time_mean_s * right.strides as f64)
        / (left.strides + right.strides) as f64;
    let mut rom_symmetry_pct = [[0.0; 3]; 3];
    for (j, row) in rom_symmetry_pct.iter_mut().enumerate() {
        for (k, v) in row.iter_mut().enumerate() {
            let rom = |c: &[f64; 101]| {
                c.iter().cloned().fold(f64::MIN, f64::max)
                    - c.iter().cloned().fold(f64::MAX, f64::min)
            };
            let (l, r) = (rom(&left.cycle_mean[j][k]), rom(&right.cycle_mean[j][k]));
            *v = if l + r > 0.0 {
                100.0 * (l - r).abs() / ((l + r) / 2.0)
            } else {
                0.0
            };
        }
    }
    Some(GaitAnalysis {
        cadence_steps_per_min: 120.0 / stride,
        left,
        right,
        rom_symmetry_pct,
    })
}

/// The figures a session summary carries: gait when the session is
/// walking, otherwise the repetitions of its dominant joint.
// One per session, never on a hot path: the size difference costs nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug, PartialEq)]
pub enum SessionFigures {
    Gait {
        cadence_steps_per_min: f64,
        /// Left, right.
        sides: [SideFigures; 2],
        rom_symmetry_pct: [[f64; 3]; 3],
    },
    Repetitions {
        joint: Joint,
        count: usize,
    },
    /// A range-of-motion exercise of the hips or knees: each side's
    /// repetitions (`None`: that side's flexion did not move).
    RangeOfMotion {
        kind: JointKind,
        sides: [Option<RomSide>; 2],
    },
}

#[derive(Clone, Debug, PartialEq)]
pub struct SideFigures {
    pub strides: usize,
    pub stride_time_mean_s: f64,
    pub stride_time_cv_pct: f64,
    /// `None` when no stride had a toe-off inside it.
    pub stance_fraction: Option<f64>,
    pub events: SideEvents,
}

impl SessionFigures {
    /// Today's detection: walking if both sides have strides, otherwise
    /// the repetitions of the joint that moves most.
    pub fn of(
        times: &[f64],
        shanks: [&[Option<Quat>]; 2],
        angles: &[FrameAngles],
    ) -> Option<SessionFigures> {
        if let Some(g) = analyze(times, shanks, angles) {
            return Some(SessionFigures::gait(&g));
        }
        repetitions(angles).map(|(joint, count)| SessionFigures::Repetitions { joint, count })
    }

    fn gait(g: &GaitAnalysis) -> SessionFigures {
        let side = |s: &SideGait| SideFigures {
            strides: s.strides,
            stride_time_mean_s: s.stride_time_mean_s,
            stride_time_cv_pct: s.stride_time_cv_pct,
            stance_fraction: s.stance_fraction,
            events: s.events.clone(),
        };
        SessionFigures::Gait {
            cadence_steps_per_min: g.cadence_steps_per_min,
            sides: [side(&g.left), side(&g.right)],
            rom_symmetry_pct: g.rom_symmetry_pct,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_repetitions_with_hysteresis() {
        let x: Vec<f64> = (0..1000)
            .map(|i| 45.0 - 45.0 * (i as f64 * 0.0314159 * 2.0).cos())
            .collect();
        // 1000 samples of a 100-sample period: 10 repetitions.
        assert_eq!(count_repetitions(&x), 10);
        let mut noisy = x.clone();
        for (i, v) in noisy.iter_mut().enumerate() {
            *v += if i % 2 == 0 { 3.0 } else { -3.0 };
        }
        assert_eq!(count_repetitions(&noisy), 10);
        assert_eq!(count_repetitions(&[1.0, 2.0, 1.5]), 0);
    }

    #[test]
    fn angular_velocity_of_a_steady_rotation() {
        use super::super::Axis;
        use super::super::rotation::elementary;
        let times: Vec<f64> = (0..50).map(|i| i as f64 * 0.01).collect();
        let q: Vec<Option<Quat>> = times
            .iter()
            .map(|t| Some(elementary(Axis::Z, 2.0 * t)))
            .collect();
        let w = sagittal_angular_velocity(&times, &q);
        assert_eq!(w[0], None);
        assert!(w[1..49].iter().all(|x| (x.unwrap() - 2.0).abs() < 1e-9));
    }
}
