//! Range-of-motion exercises: seated knee flexion and extension, and hip
//! flexion with the knee bent, one leg at a time. Every repetition draws
//! its own peak and the extension it returns to, so a test knows each
//! repetition's figures without reading them off the angles.
//!
//! One cycle is [`CYCLE_S`]: the right leg moves in its first half, the
//! left in its second. A leg's repetition `k` rises from the extension of
//! repetition `k − 1` to peak `k` in a quarter cycle, returns to extension
//! `k` in the next, and holds it while the other leg moves.

use super::rng::Rng;
use std::f64::consts::PI;

/// One cycle of both legs, seconds.
pub const CYCLE_S: f64 = 8.0;

/// How the repetitions' figures are drawn, degrees of flexion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RomDraw {
    /// The mean peak flexion.
    pub peak_deg: f64,
    /// The mean lag of extension (the least flexion after a peak).
    pub lag_deg: f64,
    /// Peaks are drawn uniformly from `peak_deg ± spread_deg`, lags from
    /// `lag_deg ± spread_deg / 4` (never below 0).
    pub spread_deg: f64,
    pub seed: u64,
}

impl Default for RomDraw {
    fn default() -> Self {
        RomDraw {
            peak_deg: 105.0,
            lag_deg: 5.0,
            spread_deg: 8.0,
            seed: 1,
        }
    }
}

impl RomDraw {
    /// Repetition `k`'s (peak flexion, extension) of leg `side` (0 left,
    /// 1 right); `k = −1` is the extension the leg starts from.
    pub fn repetition(&self, side: usize, k: i64) -> (f64, f64) {
        let mut rng = Rng::new(
            self.seed
                .wrapping_mul(0x100_0000_01B3)
                .wrapping_add((k + 2).max(0) as u64 * 2 + side as u64),
        );
        let peak = self.peak_deg + rng.uniform(-self.spread_deg, self.spread_deg);
        let lag = self.lag_deg + rng.uniform(-self.spread_deg / 4.0, self.spread_deg / 4.0);
        (peak, lag.max(0.0))
    }

    /// Leg `side`'s flexion `since` seconds into the exercise.
    pub fn flexion(&self, side: usize, since: f64) -> f64 {
        let cycle = since.div_euclid(CYCLE_S) as i64;
        // The right leg's half first, then the left's.
        let phase = since.rem_euclid(CYCLE_S) / CYCLE_S - if side == 1 { 0.0 } else { 0.5 };
        let (k, phase) = if phase < 0.0 {
            (cycle - 1, phase + 1.0)
        } else {
            (cycle, phase)
        };
        let h = |x: f64| 0.5 * (1.0 - (PI * x).cos());
        let (_, before) = self.repetition(side, k - 1);
        let (peak, after) = self.repetition(side, k);
        match phase {
            p if p < 0.25 => before + (peak - before) * h(4.0 * p),
            p if p < 0.5 => peak + (after - peak) * h(4.0 * p - 1.0),
            _ => after,
        }
    }
}

// Joint indices in `Joint::ALL` order.
const HIPS: [usize; 2] = [0, 1];
const KNEES: [usize; 2] = [2, 3];

/// Seated: hips at 90°, each knee through its repetitions. The six
/// joints' clinical angles, pelvis level.
pub fn knee_rom(since: f64, draw: &RomDraw) -> [[f64; 3]; 6] {
    let mut joints = [[0.0; 3]; 6];
    for side in 0..2 {
        joints[HIPS[side]][0] = 90.0;
        joints[KNEES[side]][0] = draw.flexion(side, since);
    }
    joints
}

/// Standing: each hip through its repetitions, its knee bent along at
/// 0.9 of the hip's flexion.
pub fn hip_rom(since: f64, draw: &RomDraw) -> [[f64; 3]; 6] {
    let mut joints = [[0.0; 3]; 6];
    for side in 0..2 {
        let hip = draw.flexion(side, since);
        joints[HIPS[side]][0] = hip;
        joints[KNEES[side]][0] = 0.9 * hip;
    }
    joints
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_leg_reaches_its_drawn_peak_and_extension_and_is_continuous() {
        let d = RomDraw::default();
        for side in 0..2 {
            let offset = if side == 1 { 0.0 } else { 0.5 * CYCLE_S };
            for k in 0..3 {
                let (peak, ext) = d.repetition(side, k);
                let start = k as f64 * CYCLE_S + offset;
                let at = |f: f64| d.flexion(side, start + f * CYCLE_S);
                assert!((at(0.25) - peak).abs() < 1e-9, "{side} {k}");
                assert!((at(0.5) - ext).abs() < 1e-9 && (at(0.99) - ext).abs() < 1e-9);
                assert!((97.0..113.0).contains(&peak) && (3.0..7.0).contains(&ext));
            }
        }
        let mut prev = d.flexion(1, 0.0);
        for i in 1..5000 {
            let x = d.flexion(1, i as f64 / 100.0);
            assert!((x - prev).abs() < 1.5, "{i}");
            prev = x;
        }
    }
}
