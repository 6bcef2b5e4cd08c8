//! Running per-angle statistics (min, max, mean, range of motion), updated
//! one frame at a time with no allocation: what a session summary carries.

use super::FrameAngles;

/// The statistics of one angle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AngleSummary {
    pub count: u64,
    pub min: f64,
    pub max: f64,
    pub mean: f64,
}

impl AngleSummary {
    /// Range of motion: `max − min`.
    pub fn range(&self) -> f64 {
        self.max - self.min
    }
}

/// Accumulates the 18 angles over frames; absent joints are skipped.
#[derive(Clone, Debug, PartialEq)]
pub struct AngleStats {
    count: [u64; 6],
    min: [[f64; 3]; 6],
    max: [[f64; 3]; 6],
    sum: [[f64; 3]; 6],
}

impl Default for AngleStats {
    fn default() -> Self {
        AngleStats {
            count: [0; 6],
            min: [[f64::INFINITY; 3]; 6],
            max: [[f64::NEG_INFINITY; 3]; 6],
            sum: [[0.0; 3]; 6],
        }
    }
}

impl AngleStats {
    pub fn push(&mut self, frame: &FrameAngles) {
        for (j, angles) in frame.joints.iter().enumerate() {
            if let Some(a) = angles {
                self.count[j] += 1;
                for (k, &v) in a.iter().enumerate() {
                    self.min[j][k] = self.min[j][k].min(v);
                    self.max[j][k] = self.max[j][k].max(v);
                    self.sum[j][k] += v;
                }
            }
        }
    }

    /// The raw accumulators of joint `j`: count, min, max, sum per angle
    /// (for storing a running session and resuming it exactly).
    pub fn joint_parts(&self, j: usize) -> (u64, [f64; 3], [f64; 3], [f64; 3]) {
        (self.count[j], self.min[j], self.max[j], self.sum[j])
    }

    /// Rebuilds joint `j`'s accumulators from [`AngleStats::joint_parts`].
    pub fn set_joint_parts(&mut self, j: usize, parts: (u64, [f64; 3], [f64; 3], [f64; 3])) {
        (self.count[j], self.min[j], self.max[j], self.sum[j]) = parts;
    }

    /// The summary of joint `j` (in `Joint::ALL` order), angle `k`, or
    /// `None` if the joint was never computed.
    pub fn get(&self, j: usize, k: usize) -> Option<AngleSummary> {
        let count = self.count[j];
        (count > 0).then(|| AngleSummary {
            count,
            min: self.min[j][k],
            max: self.max[j][k],
            mean: self.sum[j][k] / count as f64,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summarizes_by_hand() {
        let mut s = AngleStats::default();
        let mut f = FrameAngles::default();
        f.joints[1] = Some([10.0, -2.0, 0.0]);
        s.push(&f);
        f.joints[1] = Some([30.0, 4.0, 1.0]);
        s.push(&f);
        f.joints[1] = None;
        s.push(&f);
        let a = s.get(1, 0).unwrap();
        assert_eq!(
            (a.count, a.min, a.max, a.mean, a.range()),
            (2, 10.0, 30.0, 20.0, 20.0)
        );
        assert_eq!(s.get(1, 1).unwrap().mean, 1.0);
        assert_eq!(s.get(0, 0), None);
    }
}
