//! Range-of-motion exercises: each repetition's peak flexion and the
//! extension reached after it, per side, from the calibrated neutral.
//!
//! A repetition is an excursion of the flexion angle above 60 % of its
//! range (between the series' lowest and highest values) after it was
//! below 30 % (the hysteresis of [`super::count_repetitions`]). Its peak is
//! the highest flexion of the excursion; its extension is the lowest
//! flexion after it, until the next excursion starts or the series ends,
//! so a knee that stops 5° short of straight reads 5°. An excursion the
//! series ends inside is not a repetition. Each extreme is read off the
//! series smoothed by local parabolas, not off the extreme sample, which
//! noise pushes out.

use crate::kinematics::{FrameAngles, Joint, JointKind, Side};

/// Fewer than this many degrees between the lowest and highest flexion:
/// no repetition (noise, or a joint that did not move).
const MIN_RANGE_DEG: f64 = 10.0;

/// One repetition: degrees of flexion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RomRepetition {
    /// When the peak was reached, seconds of the frames' clock.
    pub peak_at_s: f64,
    pub peak_flexion: f64,
    /// The least flexion after the peak (a lag of extension, when
    /// positive).
    pub extension: f64,
}

/// One side's repetitions and their best, mean and last.
#[derive(Clone, Debug, PartialEq)]
pub struct RomSide {
    pub side: Side,
    pub repetitions: Vec<RomRepetition>,
}

/// Best, mean and last of one figure over the repetitions.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BestMeanLast {
    pub best: f64,
    pub mean: f64,
    pub last: f64,
}

impl RomSide {
    /// Peak flexion: best is the highest. `None` without repetitions.
    pub fn peak(&self) -> Option<BestMeanLast> {
        self.figure(|r| r.peak_flexion, f64::max)
    }

    /// Extension: best is the lowest flexion. `None` without repetitions.
    pub fn extension(&self) -> Option<BestMeanLast> {
        self.figure(|r| r.extension, f64::min)
    }

    fn figure(
        &self,
        of: fn(&RomRepetition) -> f64,
        better: fn(f64, f64) -> f64,
    ) -> Option<BestMeanLast> {
        let last = of(self.repetitions.last()?);
        let values = self.repetitions.iter().map(of);
        let best = values.clone().fold(last, better);
        let mean = values.sum::<f64>() / self.repetitions.len() as f64;
        Some(BestMeanLast { best, mean, last })
    }
}

/// The range-of-motion repetitions of `kind`'s flexion on each side
/// (left, right); a side whose flexion does not move is `None`.
pub fn range_of_motion(
    times: &[f64],
    angles: &[FrameAngles],
    kind: JointKind,
) -> [Option<RomSide>; 2] {
    [Side::Left, Side::Right].map(|side| {
        let joint = Joint::new(side, kind);
        let (t, x): (Vec<f64>, Vec<f64>) = times
            .iter()
            .zip(angles)
            .filter_map(|(&t, f)| f.get(joint).map(|a| (t, a[0])))
            .unzip();
        let repetitions = repetitions_of(&t, &x);
        (!repetitions.is_empty()).then_some(RomSide { side, repetitions })
    })
}

/// The repetitions of one flexion series (`x` at times `t`).
fn repetitions_of(t: &[f64], x: &[f64]) -> Vec<RomRepetition> {
    let (lo, hi) = x
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)));
    let range = hi - lo;
    if range.is_nan() || range < MIN_RANGE_DEG {
        return Vec::new();
    }
    let (up, down) = (lo + 0.6 * range, lo + 0.3 * range);
    // Each repetition's excursion and the trough after it, as index
    // ranges: found on the samples, then each extreme refined.
    let mut spans: Vec<(std::ops::Range<usize>, std::ops::Range<usize>)> = Vec::new();
    let mut rising: Option<usize> = None;
    let mut falling: Option<(usize, usize)> = None;
    for (i, &v) in x.iter().enumerate() {
        match (rising, falling) {
            (Some(a), _) if v < down => {
                rising = None;
                falling = Some((a, i));
            }
            (None, Some((a, b))) if v > up => {
                spans.push((a..b, b..i));
                falling = None;
                rising = Some(i);
            }
            (None, None) if v > up => rising = Some(i),
            _ => {}
        }
    }
    if let Some((a, b)) = falling {
        spans.push((a..b, b..x.len()));
    }
    spans
        .into_iter()
        .map(|(excursion, trough)| {
            let (peak_at_s, peak_flexion) = extreme(t, x, excursion, 1.0);
            let (_, extension) = extreme(t, x, trough, -1.0);
            RomRepetition {
                peak_at_s,
                peak_flexion,
                extension,
            }
        })
        .collect()
}

/// Half the span of the parabola fitted round each sample, seconds.
const FIT_HALF_S: f64 = 0.25;

/// How far (in standard deviations of the smoothed level) the smoothed
/// series may stray from an end range and still be holding it.
const HOLD_BAND_SD: f64 = 4.0;

/// The highest (`sign` 1) or lowest (−1) level of `x` in `span`, read so
/// that noise does not push it out.
///
/// At each sample, a least-squares parabola through the samples within
/// ±[`FIT_HALF_S`] gives the level at its centre (a Savitzky–Golay filter:
/// it keeps a rounded peak's height, losing 0.005° on a 100° half-cosine
/// rise of 2 s). Where the movement holds its end range, the extreme of
/// that smoothed series would be the deepest dip of the noise over the
/// hold; so the stretch round the extreme where the smoothed series stays
/// within [`HOLD_BAND_SD`] of its noise (not leaving the band for longer
/// than a fit's span) is taken as the hold, and its samples' mean is the
/// level. A rounded extreme, or one without noise, holds for no longer than
/// a fit: its smoothed value is the level.
fn extreme(t: &[f64], x: &[f64], span: std::ops::Range<usize>, sign: f64) -> (f64, f64) {
    let fits = smoothed(t, x, span.clone(), FIT_HALF_S);
    let Some(c) =
        (0..fits.len()).max_by(|&a, &b| (sign * fits[a].1).total_cmp(&(sign * fits[b].1)))
    else {
        return (t[span.start], x[span.start]);
    };
    let (at, level, _) = fits[c];
    // Each fit's residuals give the noise of a sample; the level of a fit
    // through n samples has about 1.5/√n of it.
    let per_fit = (2.0 * FIT_HALF_S / median_step(t).max(1e-9)).max(1.0);
    let band = HOLD_BAND_SD * rms(fits.iter().map(|f| f.2)) * 1.5 / per_fit.sqrt();
    let inside = |i: usize| sign * (level - fits[i].1) <= band;
    let reach = |from: usize, step: isize| {
        let (mut last_in, mut i) = (from, from as isize);
        while i >= 0 && (i as usize) < fits.len() {
            let u = i as usize;
            if inside(u) {
                last_in = u;
            } else if (fits[u].0 - fits[last_in].0).abs() > FIT_HALF_S {
                break;
            }
            i += step;
        }
        last_in
    };
    let (a, b) = (reach(c, -1), reach(c, 1));
    let (from, to) = (fits[a].0, fits[b].0);
    if to - from <= 2.0 * FIT_HALF_S {
        return (at, level);
    }
    let held: Vec<f64> = span
        .filter(|&i| (from..=to).contains(&t[i]))
        .map(|i| x[i])
        .collect();
    (at, held.iter().sum::<f64>() / held.len() as f64)
}

/// The median time between samples.
fn median_step(t: &[f64]) -> f64 {
    let mut d: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    d.sort_by(f64::total_cmp);
    d.get(d.len() / 2).copied().unwrap_or(0.0)
}

/// For each sample of `span` whose neighbours within ±`h` reach out to
/// both sides: its time, the level at its centre of the parabola through
/// them, and that fit's RMS residual. (At the series' ends a fit reaches
/// out to one side only: its level there is an extrapolation, too noisy to
/// read an extreme off.)
fn smoothed(t: &[f64], x: &[f64], span: std::ops::Range<usize>, h: f64) -> Vec<(f64, f64, f64)> {
    let (mut lo, mut hi) = (0, 0);
    span.filter_map(|c| {
        while t[c] - t[lo] > h {
            lo += 1;
        }
        while hi < x.len() && t[hi] - t[c] <= h {
            hi += 1;
        }
        if t[c] - t[lo] < h / 2.0 || t[hi - 1] - t[c] < h / 2.0 {
            return None;
        }
        let near: Vec<(f64, f64)> = (lo..hi).map(|i| (t[i] - t[c], x[i])).collect();
        let [a, b, k] = parabola(&near)?;
        let r = rms(near
            .iter()
            .map(|&(tau, y)| y - (a + b * tau + k * tau * tau)));
        Some((t[c], a, r))
    })
    .collect()
}

fn rms(v: impl Iterator<Item = f64>) -> f64 {
    let (n, s) = v.fold((0usize, 0.0), |(n, s), x| (n + 1, s + x * x));
    if n == 0 { 0.0 } else { (s / n as f64).sqrt() }
}

/// The least-squares `a + b·τ + k·τ²` through `(τ, y)`; `None` with fewer
/// than five points or a singular fit.
fn parabola(points: &[(f64, f64)]) -> Option<[f64; 3]> {
    if points.len() < 5 {
        return None;
    }
    let mut m = nalgebra::Matrix3::<f64>::zeros();
    let mut v = nalgebra::Vector3::<f64>::zeros();
    for &(tau, y) in points {
        let row = nalgebra::Vector3::new(1.0, tau, tau * tau);
        m += row * row.transpose();
        v += row * y;
    }
    let c = m.lu().solve(&v)?;
    c.iter().all(|x| x.is_finite()).then(|| [c[0], c[1], c[2]])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Repetitions at 1 per 4 s: up from `e[k-1]` to `p[k]`, down to `e[k]`.
    fn series(peaks: &[f64], ext: &[f64], hz: f64) -> (Vec<f64>, Vec<f64>) {
        let h = |x: f64| 0.5 * (1.0 - (std::f64::consts::PI * x).cos());
        // A second's hold of the last extension at the end.
        let n = ((peaks.len() as f64 * 4.0 + 1.0) * hz) as usize;
        (0..n)
            .map(|i| {
                let s = i as f64 / hz;
                let k = (s / 4.0) as usize;
                if k == peaks.len() {
                    return (s, ext[k - 1]);
                }
                let phi = s / 4.0 - k as f64;
                let before = if k == 0 { ext[0] } else { ext[k - 1] };
                let v = if phi < 0.5 {
                    before + (peaks[k] - before) * h(2.0 * phi)
                } else {
                    peaks[k] + (ext[k] - peaks[k]) * h(2.0 * phi - 1.0)
                };
                (s, v)
            })
            .unzip()
    }

    #[test]
    fn each_repetition_has_its_peak_and_the_extension_after_it() {
        let peaks = [104.0, 111.5, 98.0, 107.0];
        let ext = [6.0, 3.5, 8.0, 5.0];
        let (t, x) = series(&peaks, &ext, 100.0);
        let reps = repetitions_of(&t, &x);
        assert_eq!(reps.len(), 4);
        // Parabolas through ±0.25 s of a 2-s half-cosine rise of 100° miss
        // its top by 0.005° (the cosine's fourth-order term); where the
        // fall stops and holds, they dip below the hold by 0.09°.
        for (r, (p, e)) in reps.iter().zip(peaks.iter().zip(&ext)) {
            assert!((r.peak_flexion - p).abs() < 0.01, "{r:?}");
            assert!((r.extension - e).abs() < 0.1, "{r:?}");
        }
        let side = RomSide {
            side: Side::Right,
            repetitions: peaks
                .iter()
                .zip(&ext)
                .map(|(&peak_flexion, &extension)| RomRepetition {
                    peak_at_s: 0.0,
                    peak_flexion,
                    extension,
                })
                .collect(),
        };
        let peak = side.peak().unwrap();
        assert!((peak.best - 111.5).abs() < 1e-3 && (peak.last - 107.0).abs() < 1e-3);
        assert!((peak.mean - 105.125).abs() < 1e-3);
        let extension = side.extension().unwrap();
        assert!((extension.best - 3.5).abs() < 1e-3 && (extension.last - 5.0).abs() < 1e-3);
    }

    /// White noise of 1° RMS on every sample: the extreme sample would
    /// be 2–3° too far out; the fitted extremes stay within 0.5°.
    #[test]
    fn noise_does_not_push_the_extremes_out() {
        let peaks = [104.0, 111.5, 98.0, 107.0, 101.0, 109.0];
        let ext = [6.0, 3.5, 8.0, 5.0, 4.0, 7.0];
        let (t, mut x) = series(&peaks, &ext, 60.0);
        let mut state = 0x2545_F491_4F6C_DD1Du64;
        let mut uniform = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        for v in &mut x {
            // The sum of 12 uniforms less 6: mean 0, SD 1.
            *v += (0..12).map(|_| uniform()).sum::<f64>() - 6.0;
        }
        let reps = repetitions_of(&t, &x);
        assert_eq!(reps.len(), peaks.len());
        for (r, (p, e)) in reps.iter().zip(peaks.iter().zip(&ext)) {
            assert!((r.peak_flexion - p).abs() < 0.5, "{r:?} against {p}");
            assert!((r.extension - e).abs() < 0.5, "{r:?} against {e}");
        }
    }

    #[test]
    fn an_excursion_cut_by_the_end_is_not_a_repetition_and_stillness_has_none() {
        let (t, x) = series(&[100.0, 100.0], &[5.0, 5.0], 50.0);
        // Cut at the second peak.
        let cut = t.iter().position(|&s| s >= 6.0).unwrap();
        assert_eq!(repetitions_of(&t[..cut], &x[..cut]).len(), 1);
        let still: Vec<f64> = t.iter().map(|s| 5.0 + (s * 7.0).sin() * 4.0).collect();
        assert!(repetitions_of(&t, &still).is_empty());
        assert!(repetitions_of(&[], &[]).is_empty());
    }
}
