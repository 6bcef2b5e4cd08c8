//! The mean orientation of a still window.

use super::Quat;
use nalgebra::{Matrix4, Quaternion, SymmetricEigen, Vector4};

/// The mean of a set of orientations and how far the set strays from it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeanOrientation {
    pub mean: Quat,
    /// The largest angle between a sample and the mean, degrees.
    pub max_deviation_deg: f64,
    /// The number of samples averaged.
    pub samples: usize,
}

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
    let max_deviation = samples.map(|q| q.angle_to(&mean)).fold(0.0, f64::max);
    Some(MeanOrientation {
        mean,
        max_deviation_deg: max_deviation.to_degrees(),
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
    fn empty_has_no_mean() {
        assert!(markley_mean(std::iter::empty()).is_none());
    }
}
