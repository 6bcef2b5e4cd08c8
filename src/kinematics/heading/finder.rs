//! The search, while streaming, for an ankle's heading offset that the
//! calibration's movement did not determine: the same gravity-only
//! estimate ([`OffsetStats::gravity`]) over the stream's last minute of
//! movement, tried each time a stretch of it is complete.

use crate::kinematics::Quat;
use crate::kinematics::joint_offset::{MIN_STRETCHES, Offset, OffsetPriors, OffsetStats};
use std::collections::VecDeque;

/// Seconds of movement per stretch.
pub const STRETCH_S: f64 = 5.0;
/// Stretches kept: a minute of movement, over which drift (0.5°/min)
/// moves the offset by a quarter of a degree either side.
pub const STRETCHES: usize = 12;

#[derive(Clone, Debug)]
pub(super) struct Finder {
    priors: OffsetPriors,
    done: VecDeque<OffsetStats>,
    current: OffsetStats,
    current_s: f64,
    /// A stretch was completed since the last try.
    fresh: bool,
}

impl Finder {
    pub(super) fn new(priors: OffsetPriors) -> Finder {
        Finder {
            priors,
            done: VecDeque::with_capacity(STRETCHES),
            current: OffsetStats::default(),
            current_s: 0.0,
            fresh: false,
        }
    }

    /// One moving frame of the joint's two sensors, `dt` seconds after
    /// the last.
    pub(super) fn add(&mut self, qp: &Quat, qc: &Quat, dt: f64) {
        self.current.add(qp, qc);
        self.current_s += dt;
        if self.current_s >= STRETCH_S {
            if self.done.len() == STRETCHES {
                self.done.pop_front();
            }
            self.done.push_back(std::mem::take(&mut self.current));
            self.current_s = 0.0;
            self.fresh = true;
        }
    }

    /// The offset, once the stretches kept determine it; tried once per
    /// completed stretch.
    pub(super) fn try_find(&mut self) -> Option<(Offset, OffsetStats)> {
        if !std::mem::take(&mut self.fresh) || self.done.len() < MIN_STRETCHES {
            return None;
        }
        let stretches: Vec<OffsetStats> = self.done.iter().copied().collect();
        let found = OffsetStats::gravity(&stretches, &self.priors).ok()?;
        let mut all = OffsetStats::default();
        for s in stretches {
            all += s;
        }
        Some((found, all))
    }
}
