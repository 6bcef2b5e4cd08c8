//! The mean orientation of a still window.

use super::Quat;
use nalgebra::{Matrix4, Quaternion, SymmetricEigen, Vector4};

/// The mean of a set of orientations and how far the set strays from it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeanOrientation {
    pub mean: Quat,
    /// The largest angle between a sample and the mean, degrees.
    pub max_deviation_deg: f64,
    /// Movement: the largest angle between a short moving mean (of
    /// [`MOVING_MEAN_SAMPLES`] consecutive samples) and the mean, degrees.
    /// White sensor jitter averages out of it; a real drift or turn does not.
    pub movement_deg: f64,
    /// Jitter: the RMS angle of the samples from the mean, degrees.
    pub jitter_deg: f64,
    /// The number of samples averaged.
    pub samples: usize,
}

/// How many consecutive samples the moving mean of
/// [`MeanOrientation::movement_deg`] averages (0.25 s at 60 Hz).
pub const MOVING_MEAN_SAMPLES: usize = 15;

/// Markley's quaternion mean (Markley et al. 2007, "Averaging quaternions"):
/// the eigenvector of the largest eigenvalue of `Σ q qᵀ`. It is insensitive
/// to the sign of each sample (q and −q are one rotation) and minimises the
/// sum of squared chordal distances. `None` for an empty set.
///
/// ```
/// use gaitq::kinematics::{Axis, rotation::elementary, mean::markley_mean};
/// let a = elementary(Axis::Z, 0.1);
/// let b = elementary(Axis::Z, 0.3);
/// let neg_b = gaitq::kinematics::Quat::new_unchecked(-b.into_inner());
/// let m = markley_mean([a, neg_b].iter().copied()).unwrap();
/// assert!(m.mean.angle_to(&elementary(Axis::Z, 0.2)) < 1e-12);
/// assert!((m.max_deviation_deg - 0.1f64.to_degrees()).abs() < 1e-9);
/// ```
pub fn markley_mean(samples: impl Iterator<Item = Quat> + Clone) -> Option<MeanOrientation> {
    let mut m = Matrix4::<f64>::zeros();
    let mut n = 0usize;
    for q in samples.clone() {
        let v: Vector4<f64> = q.into_inner().coords;
        m += v * v.transpose();
        n += 1;
    }
    if n == 0 {
        return None;
    }
    let eig = SymmetricEigen::new(m);
    let (best, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))?;
    let v = eig.eigenvectors.column(best);
    // nalgebra's quaternion coords are (i, j, k, w).
    let mean = Quat::new_normalize(Quaternion::new(v[3], v[0], v[1], v[2]));
    let mut max_deviation = 0.0f64;
    let mut squares = 0.0;
    // The moving mean: sign-aligned quaternions summed over the last k
    // samples (a chordal mean, exact enough for the small angles of a
    // still window).
    let k = MOVING_MEAN_SAMPLES.min(n);
    let aligned = |q: Quat| {
        let v = q.into_inner().coords;
        if v.dot(&mean.coords) < 0.0 { -v } else { v }
    };
    let mut ring = [Vector4::zeros(); MOVING_MEAN_SAMPLES];
    let mut sum = Vector4::zeros();
    let mut movement = 0.0f64;
    for (i, q) in samples.enumerate() {
        let a = q.angle_to(&mean);
        max_deviation = max_deviation.max(a);
        squares += a * a;
        let v = aligned(q);
        sum += v - ring[i % k];
        ring[i % k] = v;
        if i + 1 >= k {
            let moving = Quat::new_normalize(Quaternion::from_vector(sum));
            movement = movement.max(moving.angle_to(&mean));
        }
    }
    Some(MeanOrientation {
        mean,
        max_deviation_deg: max_deviation.to_degrees(),
        movement_deg: movement.to_degrees(),
        jitter_deg: (squares / n as f64).sqrt().to_degrees(),
        samples: n,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::{Axis, Sequence, rotation::elementary};

    #[test]
    fn mean_of_symmetric_spread_is_the_centre() {
        let centre = Sequence::ZYX.compose([1.0, 0.3, -2.0]);
        let offsets = [
            elementary(Axis::X, 0.02),
            elementary(Axis::X, -0.02),
            elementary(Axis::Y, 0.01),
            elementary(Axis::Y, -0.01),
        ];
        let samples: Vec<Quat> = offsets.iter().map(|o| centre * o).collect();
        let m = markley_mean(samples.iter().copied()).unwrap();
        assert!(m.mean.angle_to(&centre) < 1e-9);
        assert!((m.max_deviation_deg - 0.02f64.to_degrees()).abs() < 1e-6);
        assert_eq!(m.samples, 4);
    }

    #[test]
    fn jitter_is_told_from_movement() {
        let centre = Sequence::ZYX.compose([1.0, 0.3, -2.0]);
        let mut rng = crate::sim::Rng::new(7);
        // 2 s at 60 Hz of 1° white noise per axis: jitter, no movement.
        let still: Vec<Quat> = (0..120)
            .map(|_| centre * rng.small_rotation(1f64.to_radians()))
            .collect();
        let m = markley_mean(still.iter().copied()).unwrap();
        assert!(m.max_deviation_deg > 3.0, "{m:?}");
        assert!(m.movement_deg < 1.5, "{m:?}");
        // RMS of a 3-D Gaussian with σ = 1° per axis: √3 ≈ 1.73°.
        assert!((m.jitter_deg - 3f64.sqrt()).abs() < 0.3, "{m:?}");
        // A slow 8° turn over the window is movement, noise or not.
        let turning: Vec<Quat> = still
            .iter()
            .enumerate()
            .map(|(i, q)| elementary(Axis::X, (8.0 * i as f64 / 119.0).to_radians()) * q)
            .collect();
        let m = markley_mean(turning.iter().copied()).unwrap();
        assert!(m.movement_deg > 3.0, "{m:?}");
    }

    #[test]
    fn empty_has_no_mean() {
        assert!(markley_mean(std::iter::empty()).is_none());
    }
}
