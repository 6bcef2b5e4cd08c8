//! Agreement metrics: RMSE (seed eqs. 15–16) and Kadaba's coefficient of
//! multiple correlation (seed eqs. 17–19).

/// Why a metric has no value.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MetricError {
    #[error("no samples")]
    Empty,
    #[error("series of different lengths: {0} and {1}")]
    LengthMismatch(usize, usize),
    #[error("CMC needs at least two methods per cycle, got {0}")]
    TooFewMethods(usize),
    #[error("the waveforms have no variance about their grand mean")]
    NoVariance,
    #[error("the waveforms differ more than they vary (the CMC's radicand is negative): no CMC")]
    Dissimilar,
    #[error("a sample is not finite")]
    NotFinite,
}

/// Root-mean-square error between a reference and a measurement
/// (eqs. 15–16: `e(n) = reference(n) − measured(n)`).
///
/// ```
/// use gaitq::kinematics::metrics::rmse;
/// // e = [1, −2, 2]: √((1 + 4 + 4) / 3) = √3.
/// let r = rmse(&[10.0, 20.0, 30.0], &[9.0, 22.0, 28.0]).unwrap();
/// assert!((r - 3f64.sqrt()).abs() < 1e-12);
/// ```
pub fn rmse(reference: &[f64], measured: &[f64]) -> Result<f64, MetricError> {
    if reference.len() != measured.len() {
        return Err(MetricError::LengthMismatch(reference.len(), measured.len()));
    }
    if reference.is_empty() {
        return Err(MetricError::Empty);
    }
    let sum: f64 = reference
        .iter()
        .zip(measured)
        .map(|(r, m)| (r - m) * (r - m))
        .sum();
    let value = (sum / reference.len() as f64).sqrt();
    if value.is_finite() {
        Ok(value)
    } else {
        Err(MetricError::NotFinite)
    }
}

/// Kadaba's CMC over `G` cycles, each holding `P ≥ 2` methods' waveforms of
/// `F_g` frames (`cycles[g][p][f]`), exactly as eq. 17 prints it:
///
/// `CMC = √(1 − Σ_g[Σ_p Σ_f (θ_gp(f) − θ̄_gf)² / (G F_g (P−1))]
///            / Σ_g[Σ_p Σ_f (θ_gp(f) − θ̄_g)² / (G (P F_g − 1))])`
///
/// with `θ̄_gf` the mean over methods at frame f (eq. 18) and `θ̄_g` the grand
/// mean of cycle g (eq. 19). Identical waveforms give 1.
///
/// ```
/// use gaitq::kinematics::metrics::cmc;
/// // One cycle, two methods, three frames, by hand: the ratio is 5/41.
/// let c = cmc(&[vec![vec![0.0, 1.0, 2.0], vec![0.0, 1.0, 3.0]]]).unwrap();
/// assert!((c - (36.0f64 / 41.0).sqrt()).abs() < 1e-12);
/// ```
pub fn cmc(cycles: &[Vec<Vec<f64>>]) -> Result<f64, MetricError> {
    if cycles.is_empty() {
        return Err(MetricError::Empty);
    }
    let g = cycles.len() as f64;
    let (mut within, mut total) = (0.0, 0.0);
    for cycle in cycles {
        let p = cycle.len();
        if p < 2 {
            return Err(MetricError::TooFewMethods(p));
        }
        let f = cycle[0].len();
        if f == 0 {
            return Err(MetricError::Empty);
        }
        if let Some(other) = cycle.iter().find(|w| w.len() != f) {
            return Err(MetricError::LengthMismatch(f, other.len()));
        }
        if cycle.iter().flatten().any(|x| !x.is_finite()) {
            return Err(MetricError::NotFinite);
        }
        let grand = cycle.iter().flatten().sum::<f64>() / (p * f) as f64;
        let mut w = 0.0;
        let mut t = 0.0;
        for frame in 0..f {
            let mean = cycle.iter().map(|wave| wave[frame]).sum::<f64>() / p as f64;
            for wave in cycle {
                w += (wave[frame] - mean).powi(2);
                t += (wave[frame] - grand).powi(2);
            }
        }
        within += w / (g * f as f64 * (p as f64 - 1.0));
        total += t / (g * ((p * f) as f64 - 1.0));
    }
    if total <= 0.0 {
        return Err(MetricError::NoVariance);
    }
    let radicand = 1.0 - within / total;
    if radicand < 0.0 {
        return Err(MetricError::Dissimilar);
    }
    Ok(radicand.sqrt())
}

/// The value of a sampled series at `t`, linearly interpolated between the
/// samples around it; a sample at exactly `t` is taken as it is. `None`
/// outside the samples or next to a missing value.
///
/// ```
/// use gaitq::kinematics::metrics::interpolate;
/// let (t, v) = ([0.0, 1.0, 2.0], [Some(0.0), Some(10.0), None]);
/// assert!((interpolate(&t, &v, 0.25).unwrap() - 2.5).abs() < 1e-12);
/// assert_eq!(interpolate(&t, &v, 1.0), Some(10.0));
/// assert_eq!(interpolate(&t, &v, 1.5), None);
/// assert_eq!(interpolate(&t, &v, 2.5), None);
/// ```
pub fn interpolate(times: &[f64], values: &[Option<f64>], t: f64) -> Option<f64> {
    let i = times.partition_point(|&x| x < t);
    if i < times.len() && times[i] == t {
        return values[i];
    }
    if i == 0 || i >= times.len() {
        return None;
    }
    let (t0, t1) = (times[i - 1], times[i]);
    let (v0, v1) = (values[i - 1]?, values[i]?);
    Some(v0 + (v1 - v0) * (t - t0) / (t1 - t0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rmse_errors() {
        assert_eq!(rmse(&[], &[]), Err(MetricError::Empty));
        assert_eq!(
            rmse(&[1.0], &[1.0, 2.0]),
            Err(MetricError::LengthMismatch(1, 2))
        );
        assert_eq!(rmse(&[1.0, 2.0], &[1.0, 2.0]), Ok(0.0));
    }

    #[test]
    fn cmc_two_cycles_by_hand() {
        // Cycle 1 as in the doc-test: within 1/2 over (G F (P−1)) = 2·3·1,
        // total 41/6 over (G (P F − 1)) = 2·5.
        // Cycle 2: identical waveforms [1, 3] (F = 2): within 0; grand mean 2,
        // total 4 · 1 = 4 over 2·3.
        let cycles = vec![
            vec![vec![0.0, 1.0, 2.0], vec![0.0, 1.0, 3.0]],
            vec![vec![1.0, 3.0], vec![1.0, 3.0]],
        ];
        let within = 0.5 / 6.0;
        let total = (41.0 / 6.0) / 10.0 + 4.0 / 6.0;
        let expected = (1.0f64 - within / total).sqrt();
        assert!((cmc(&cycles).unwrap() - expected).abs() < 1e-12);
    }

    #[test]
    fn cmc_three_methods_identical_is_one() {
        let wave = vec![0.0, 10.0, 40.0, 10.0];
        let c = cmc(&[vec![wave.clone(), wave.clone(), wave]]).unwrap();
        assert!((c - 1.0).abs() < 1e-15);
    }

    #[test]
    fn cmc_degenerate_inputs() {
        assert_eq!(cmc(&[]), Err(MetricError::Empty));
        assert_eq!(cmc(&[vec![vec![1.0]]]), Err(MetricError::TooFewMethods(1)));
        assert_eq!(
            cmc(&[vec![vec![1.0, 1.0], vec![1.0, 1.0]]]),
            Err(MetricError::NoVariance)
        );
        assert_eq!(
            cmc(&[vec![vec![1.0, 2.0], vec![1.0]]]),
            Err(MetricError::LengthMismatch(2, 1))
        );
        // Opposite waveforms: they differ more than they vary.
        assert_eq!(
            cmc(&[vec![vec![1.0, -1.0], vec![-1.0, 1.0]]]),
            Err(MetricError::Dissimilar)
        );
    }
}
