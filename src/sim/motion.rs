//! Clinical angle curves for the simulated exercises. Each starts with the
//! N-pose (every angle 0) and blends into the motion over one second.

use super::rom::{self, RomDraw};
use std::f64::consts::TAU;
use std::fmt;
use std::str::FromStr;

/// The exercises the simulator knows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Motion {
    /// Level walking, stride 1.1 s (109 steps/min), left half a stride behind.
    Gait,
    /// Sitting down and standing up, one repetition every 5 s.
    SitToStand,
    /// Stepping onto a stool with the right leg and back, every 4 s.
    StepUp,
    /// Seated knee flexion and extension, one leg at a time, each
    /// repetition with its own peak and lag ([`RomDraw`]).
    KneeRom,
    /// Standing hip flexion with the knee bent, one leg at a time.
    HipRom,
}

impl Motion {
    pub const ALL: [Motion; 5] = [
        Motion::Gait,
        Motion::SitToStand,
        Motion::StepUp,
        Motion::KneeRom,
        Motion::HipRom,
    ];
    pub const GAIT_STRIDE_S: f64 = 1.1;

    pub const fn name(self) -> &'static str {
        match self {
            Motion::Gait => "gait",
            Motion::SitToStand => "sit-to-stand",
            Motion::StepUp => "step-up",
            Motion::KneeRom => "knee-rom",
            Motion::HipRom => "hip-rom",
        }
    }

    /// The period of one stride or repetition, seconds.
    pub const fn period_s(self) -> f64 {
        match self {
            Motion::Gait => Self::GAIT_STRIDE_S,
            Motion::SitToStand => 5.0,
            Motion::StepUp => 4.0,
            Motion::KneeRom | Motion::HipRom => rom::CYCLE_S,
        }
    }

    /// The pose at time `t` for a recording whose N-pose lasts `npose_s`.
    pub fn pose(self, t: f64, npose_s: f64) -> Pose {
        self.pose_of(t, npose_s, Variant::default())
    }

    /// [`Motion::pose`] with the secondary motions of `variant`.
    pub fn pose_of(self, t: f64, npose_s: f64, variant: Variant) -> Pose {
        let since = t - npose_s;
        if since <= 0.0 {
            return Pose::default();
        }
        let w = smoothstep(since);
        let phase = (since / self.period_s()).fract();
        let mut pose = match self {
            Motion::Gait => gait(phase, &variant),
            Motion::SitToStand => sit_to_stand(phase),
            Motion::StepUp => step_up(phase),
            Motion::KneeRom => Pose {
                pelvis: [0.0; 3],
                joints: rom::knee_rom(since, &variant.rom),
            },
            Motion::HipRom => Pose {
                pelvis: [0.0; 3],
                joints: rom::hip_rom(since, &variant.rom),
            },
        };
        if variant.lopsided {
            pose.joints[RH][2] += 8.0;
            pose.joints[RK][0] *= 1.15;
            pose.joints[RK][1] += 3.0;
            pose.joints[RK][2] -= 5.0;
            pose.joints[RA][2] -= 6.0;
        }
        pose.scale(w);
        pose
    }
}

impl fmt::Display for Motion {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Motion {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Motion::ALL
            .into_iter()
            .find(|m| m.name() == s || m.name().replace('-', "_") == s)
            .ok_or_else(|| {
                format!("unknown motion `{s}` (gait, sit-to-stand, step-up, knee-rom, hip-rom)")
            })
    }
}

/// How the secondary motions (and the range-of-motion repetitions)
/// differ from the plain curves.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Variant {
    /// One-sided secondary motions with a non-zero mean on the right leg
    /// (a steady 8° internal hip rotation, 3° knee adduction, −5° knee
    /// rotation, 15 % more knee flexion, 6° of toe-out), blended in like
    /// the motion.
    pub lopsided: bool,
    /// Gait's hip adduction peaking in loading response (15 % of the
    /// stride) and its abduction in initial swing (65 %), as in measured
    /// gait, where adduction partly follows flexion; otherwise adduction is
    /// a quarter stride behind flexion and does not follow it at all.
    pub measured_hip_adduction: bool,
    /// How gait's ankles move.
    pub ankle: AnkleVariant,
    /// The range-of-motion exercises' repetitions.
    pub rom: RomDraw,
}

/// Gait's ankle curves (dorsiflexion, inversion, internal rotation), each
/// scaled and shifted later in the stride by a fraction of it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AnkleVariant {
    pub scale: [f64; 3],
    pub shift: [f64; 3],
}

impl Default for AnkleVariant {
    fn default() -> Self {
        AnkleVariant {
            scale: [1.0; 3],
            shift: [0.0; 3],
        }
    }
}

/// The body's pose: the pelvis relative to the upright, forward-facing
/// `B0` (Z, X′, Y″ angles in degrees: anterior tilt, obliquity, rotation)
/// and the six joints' clinical angles in degrees.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Pose {
    pub pelvis: [f64; 3],
    pub joints: [[f64; 3]; 6],
}

impl Pose {
    /// Every angle times `w` (0: the N-pose).
    pub fn scale(&mut self, w: f64) {
        for v in self
            .pelvis
            .iter_mut()
            .chain(self.joints.iter_mut().flatten())
        {
            *v *= w;
        }
    }
}

fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// A Gaussian bump on the periodic phase circle.
fn bump(phase: f64, centre: f64, width: f64) -> f64 {
    let mut d = (phase - centre).rem_euclid(1.0);
    if d > 0.5 {
        d -= 1.0;
    }
    (-0.5 * (d / width).powi(2)).exp()
}

/// A raised-cosine pulse from `a` to `b` (fractions of the cycle), 0 outside.
fn pulse(phase: f64, a: f64, b: f64) -> f64 {
    if phase <= a || phase >= b {
        0.0
    } else {
        0.5 * (1.0 - (TAU * (phase - a) / (b - a)).cos())
    }
}

// Joint indices in `Joint::ALL` order.
const LH: usize = 0;
const RH: usize = 1;
const LK: usize = 2;
const RK: usize = 3;
const LA: usize = 4;
const RA: usize = 5;

/// One leg's hip, knee and ankle over a stride; phase 0 is initial contact.
fn gait_leg(p: f64, variant: &Variant) -> [[f64; 3]; 3] {
    let c = (TAU * p).cos();
    let s = (TAU * p).sin();
    let adduction = if variant.measured_hip_adduction {
        5.0 * (TAU * (p + 0.1)).sin()
    } else {
        5.0 * s
    };
    let hip = [10.0 + 20.0 * c, adduction, 4.0 * (TAU * p + 1.0).sin()];
    let knee = [
        5.0 + 13.0 * bump(p, 0.15, 0.07) + 55.0 * bump(p, 0.72, 0.11),
        2.0 * s,
        5.0 * (TAU * p - 0.5).sin(),
    ];
    let AnkleVariant { scale, shift } = variant.ankle;
    let at = |k: usize| (p + shift[k]).rem_euclid(1.0);
    let ankle = [
        scale[0] * (8.0 * bump(at(0), 0.45, 0.12) - 18.0 * bump(at(0), 0.63, 0.05)),
        scale[1] * 4.0 * (TAU * at(1) + 0.3).sin(),
        scale[2] * 3.0 * (TAU * at(2) - 1.0).sin(),
    ];
    [hip, knee, ankle]
}

fn gait(phase: f64, variant: &Variant) -> Pose {
    let right = gait_leg(phase, variant);
    let left = gait_leg((phase + 0.5).fract(), variant);
    Pose {
        pelvis: [
            2.0 * (2.0 * TAU * phase).sin(),
            4.0 * (TAU * phase).sin(),
            5.0 * (TAU * phase).sin(),
        ],
        joints: [left[0], right[0], left[1], right[1], left[2], right[2]],
    }
}

fn sit_to_stand(phase: f64) -> Pose {
    let s = pulse(phase, 0.1, 0.9);
    let mut joints = [[0.0; 3]; 6];
    for (hip, knee, ankle, side) in [(LH, LK, LA, -1.0), (RH, RK, RA, 1.0)] {
        joints[hip] = [90.0 * s, (3.0 + side) * s, 4.0 * s];
        joints[knee] = [95.0 * s, 2.0 * s, (5.0 - side) * s];
        joints[ankle] = [15.0 * s, 3.0 * s, 2.0 * s];
    }
    Pose {
        pelvis: [20.0 * s, 0.0, 2.0 * s],
        joints,
    }
}

fn step_up(phase: f64) -> Pose {
    let lead = pulse(phase, 0.05, 0.55);
    let trail = pulse(phase, 0.35, 0.85);
    let mut joints = [[0.0; 3]; 6];
    joints[RH] = [65.0 * lead, 4.0 * lead, 5.0 * lead];
    joints[RK] = [85.0 * lead, 3.0 * lead, 6.0 * lead];
    joints[RA] = [15.0 * lead - 10.0 * trail, 4.0 * lead, 3.0 * lead];
    joints[LH] = [40.0 * trail, -3.0 * trail, 3.0 * trail];
    joints[LK] = [60.0 * trail, 2.0 * trail, 4.0 * trail];
    joints[LA] = [12.0 * trail - 8.0 * lead, 3.0 * trail, 2.0 * trail];
    Pose {
        pelvis: [8.0 * lead, 5.0 * (lead - trail), 6.0 * (lead - trail)],
        joints,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hips(measured_hip_adduction: bool) -> Variant {
        Variant {
            measured_hip_adduction,
            ..Variant::default()
        }
    }

    #[test]
    fn npose_is_zero_and_motion_is_smooth() {
        for m in Motion::ALL {
            assert_eq!(m.pose(1.0, 2.0), Pose::default());
            let mut prev = m.pose(2.0, 2.0);
            for i in 1..600 {
                let p = m.pose(2.0 + i as f64 / 100.0, 2.0);
                for j in 0..6 {
                    for k in 0..3 {
                        assert!(
                            (p.joints[j][k] - prev.joints[j][k]).abs() < 3.5,
                            "{m} {i} {j} {k}"
                        );
                    }
                }
                prev = p;
            }
        }
    }

    /// Measured gait's hip adduction follows flexion (positive
    /// correlation over the stride); the plain gait's does not at all.
    #[test]
    fn measured_hip_adduction_follows_flexion() {
        let correlation = |measured: bool| {
            let hip: Vec<[f64; 3]> = (0..1000)
                .map(|i| gait(i as f64 / 1000.0, &hips(measured)).joints[RH])
                .collect();
            let mean = |k: usize| hip.iter().map(|h| h[k]).sum::<f64>() / 1000.0;
            let (mf, ma) = (mean(0), mean(1));
            let (mut sfa, mut sff, mut saa) = (0.0, 0.0, 0.0);
            for h in &hip {
                let (f, a) = (h[0] - mf, h[1] - ma);
                sfa += f * a;
                sff += f * f;
                saa += a * a;
            }
            sfa / (sff * saa).sqrt()
        };
        assert!(correlation(false).abs() < 1e-9, "{}", correlation(false));
        // sin 36°: adduction a tenth of a stride earlier than the plain
        // gait's, which lags flexion (a cosine) by a quarter stride.
        let c = correlation(true);
        assert!((c - (0.1 * TAU).sin()).abs() < 1e-9, "{c}");
        // Peak adduction in loading response, peak abduction in initial swing.
        let at = |p: f64| gait(p, &hips(true)).joints[RH][1];
        assert!((at(0.15) - 5.0).abs() < 1e-9 && (at(0.65) + 5.0).abs() < 1e-9);
    }

    #[test]
    fn gait_has_clinical_ranges() {
        let knee: Vec<f64> = (0..1000)
            .map(|i| gait(i as f64 / 1000.0, &hips(false)).joints[RK][0])
            .collect();
        let max = knee.iter().cloned().fold(f64::MIN, f64::max);
        assert!((55.0..70.0).contains(&max), "{max}");
        let hip: Vec<f64> = (0..1000)
            .map(|i| gait(i as f64 / 1000.0, &hips(false)).joints[RH][0])
            .collect();
        let range = hip.iter().cloned().fold(f64::MIN, f64::max)
            - hip.iter().cloned().fold(f64::MAX, f64::min);
        assert!((35.0..45.0).contains(&range), "{range}");
    }

    #[test]
    fn names_parse() {
        for m in Motion::ALL {
            assert_eq!(m.name().parse::<Motion>().unwrap(), m);
        }
        assert_eq!(
            "sit_to_stand".parse::<Motion>().unwrap(),
            Motion::SitToStand
        );
        assert!("run".parse::<Motion>().is_err());
    }
}
