//! Synthetic seven-IMU recordings with known joint angles, and the seed's
//! goniometer experiment (§4.1) in simulation. Pure: no I/O.
//!
//! The generator is independent of the shared fixtures: it builds every
//! segment's orientation forward, from a pelvis trajectory and the clinical
//! angles of each joint (`q_GB,child = q_GB,parent ⊗ Θ`, with `Θ` from
//! [`joint_rotation`]), then puts a sensor on each segment with a mount
//! `q_SB` (`q_GS = q_GB ⊗ q_SB*`) and adds orientation noise.

pub mod goniometer;
pub mod motion;
mod rng;
pub mod rom;

pub use motion::{AnkleVariant, Motion, Pose};
pub use rng::Rng;
pub use rom::RomDraw;

use crate::kinematics::angles::joint_rotation;
use crate::kinematics::rotation::elementary;
use crate::kinematics::{
    Axis, FrameAngles, Joint, Quat, SEGMENTS, Segment, SensorFrame, calibration,
};
use crate::model::AngleSeries;
use crate::model::Recording;
use std::f64::consts::FRAC_PI_2;

/// What to simulate.
#[derive(Clone, Debug, PartialEq)]
pub struct SimOptions {
    pub motion: Motion,
    pub duration_s: f64,
    pub rate_hz: f64,
    /// The still N-pose at the start, seconds.
    pub npose_s: f64,
    /// Random sensor mounts (any rotation); otherwise lateral, level mounts.
    pub random_mounts: bool,
    /// Orientation noise: the RMS angle of each sample's error rotation,
    /// degrees (a random rotation with `noise_rms_deg / √3` standard
    /// deviation per axis).
    pub noise_rms_deg: f64,
    /// How far (about the vertical) the pelvis sensor's `+z` misses the
    /// subject's forward direction, degrees: the seed's known weakness.
    pub forward_axis_error_deg: f64,
    /// The subject's heading in G at the start, degrees.
    pub heading_deg: f64,
    /// How fast the subject turns after the N-pose, degrees per second.
    pub turn_deg_per_s: f64,
    /// Every this many seconds after the N-pose the subject turns round
    /// (180° in two seconds, alternating left and right); 0: never.
    pub turn_round_every_s: f64,
    /// One-sided, non-zero-mean secondary motions
    /// ([`motion::Variant::lopsided`]).
    pub lopsided: bool,
    /// Hip adduction that partly follows flexion, as in measured gait
    /// ([`motion::Variant::measured_hip_adduction`]).
    pub measured_hip_adduction: bool,
    /// How gait's ankles move ([`AnkleVariant`]).
    pub ankle: AnkleVariant,
    /// The range-of-motion exercises' peaks and lags ([`RomDraw`], with
    /// a seed of its own).
    pub rom: RomDraw,
    /// What each sensor's fusion believes north to be: its heading offset
    /// is drawn uniformly from ±this many degrees (180: any heading).
    pub mag_offset_deg: f64,
    /// Every sensor's heading offset is exactly `±mag_offset_deg`, only its
    /// sign drawn (a field that misleads every sensor as much).
    pub mag_offset_fixed: bool,
    /// Each sensor's heading drift, drawn uniformly from ±this, degrees
    /// per minute.
    pub mag_drift_deg_per_min: f64,
    /// A sudden heading step of the right shank's sensor (a magnet near
    /// it): degrees, and when, seconds.
    pub mag_step: Option<(f64, f64)>,
    /// The subject stops and stands still (the N-pose) from this time for
    /// this long, seconds, easing out of and back into the motion over a
    /// second each.
    pub stand_still: Option<(f64, f64)>,
    pub seed: u64,
}

impl Default for SimOptions {
    fn default() -> Self {
        SimOptions {
            motion: Motion::Gait,
            duration_s: 12.0,
            rate_hz: 60.0,
            npose_s: 2.0,
            random_mounts: true,
            noise_rms_deg: 0.0,
            forward_axis_error_deg: 0.0,
            heading_deg: 30.0,
            turn_deg_per_s: 0.0,
            turn_round_every_s: 0.0,
            lopsided: false,
            measured_hip_adduction: false,
            ankle: AnkleVariant::default(),
            rom: RomDraw::default(),
            mag_offset_deg: 0.0,
            mag_offset_fixed: false,
            mag_drift_deg_per_min: 0.0,
            mag_step: None,
            stand_still: None,
            seed: 1,
        }
    }
}

/// A simulated recording and the joint angles that made it.
#[derive(Clone, Debug)]
pub struct Simulation {
    pub recording: Recording,
    pub truth: AngleSeries,
    /// The mounts used, `q_SB` per segment.
    pub mounts: [Quat; 7],
}

/// The pelvis mount: the sensor's `+z` points forward (along `X_B`), turned
/// `roll` about itself, tilted `tilt` in the sagittal plane and off by
/// `yaw_error` about the vertical. Returns `q_SB`.
pub fn pelvis_mount(roll: f64, tilt: f64, yaw_error: f64) -> Quat {
    let q_bs = elementary(Axis::Y, yaw_error)
        * elementary(Axis::Z, tilt)
        * elementary(Axis::Y, FRAC_PI_2)
        * elementary(Axis::Z, roll);
    q_bs.inverse()
}

/// Runs a simulation.
pub fn simulate(opt: &SimOptions) -> Simulation {
    let mut rng = Rng::new(opt.seed);
    let mounts = SEGMENTS.map(|s| {
        if s == Segment::Pelvis {
            let (roll, tilt) = if opt.random_mounts {
                (rng.angle(), rng.uniform(-0.3, 0.3))
            } else {
                (0.0, 0.0)
            };
            pelvis_mount(roll, tilt, opt.forward_axis_error_deg.to_radians())
        } else if opt.random_mounts {
            rng.rotation()
        } else {
            // Lateral mount: sensor +z out of the segment's side.
            let out = if s.side() == Some(crate::kinematics::Side::Left) {
                -1.0
            } else {
                1.0
            };
            elementary(Axis::Y, if out > 0.0 { 0.0 } else { std::f64::consts::PI })
        }
    });
    // Heading errors from a stream of their own, so that the mounts and
    // the noise do not change with them.
    let mut mag = Rng::new(opt.seed ^ 0x6d61_6721);
    let offsets = SEGMENTS.map(|_| {
        let u = mag.uniform(-1.0, 1.0);
        let u = if opt.mag_offset_fixed { u.signum() } else { u };
        u * opt.mag_offset_deg.to_radians()
    });
    let drifts =
        SEGMENTS.map(|_| mag.uniform(-1.0, 1.0) * opt.mag_drift_deg_per_min.to_radians() / 60.0);
    let n = (opt.duration_s * opt.rate_hz).round().max(1.0) as usize;
    let sigma = opt.noise_rms_deg.to_radians() / 3f64.sqrt();
    let mut recording = Recording::default();
    let mut truth = AngleSeries::default();
    for i in 0..n {
        let t = i as f64 / opt.rate_hz;
        // Time in the motion: it stops while the subject stands still.
        let (tm, still_weight) = match opt.stand_still {
            Some((at, len)) if t > at => {
                let resumed = (t - at - len).max(0.0);
                let w = (1.0 - smooth((t - at).min(1.0))) + smooth(resumed.min(1.0));
                (at + resumed, w.clamp(0.0, 1.0))
            }
            _ => (t, 1.0),
        };
        let mut pose = opt.motion.pose_of(
            tm,
            opt.npose_s,
            motion::Variant {
                lopsided: opt.lopsided,
                measured_hip_adduction: opt.measured_hip_adduction,
                ankle: opt.ankle,
                rom: opt.rom,
            },
        );
        pose.scale(still_weight);
        let since = (tm - opt.npose_s).max(0.0);
        let heading = (opt.heading_deg
            + opt.turn_deg_per_s * since
            + turned_round(since, opt.turn_round_every_s))
        .to_radians();
        let segments = segment_orientations(heading, &pose);
        let mut frame = SensorFrame::default();
        for s in SEGMENTS {
            let mut error = offsets[s.index()] + drifts[s.index()] * t;
            if let Some((deg, at)) = opt.mag_step
                && s == Segment::RightShank
                && t >= at
            {
                error += deg.to_radians();
            }
            let clean =
                elementary(Axis::Z, error) * segments[s.index()] * mounts[s.index()].inverse();
            frame.orientations[s.index()] = Some(if sigma > 0.0 {
                clean * rng.small_rotation(sigma)
            } else {
                clean
            });
        }
        recording.times.push(t);
        recording.frames.push(frame);
        truth.times.push(t);
        truth.frames.push(FrameAngles {
            joints: pose.joints.map(Some),
        });
    }
    Simulation {
        recording,
        truth,
        mounts,
    }
}

fn smooth(x: f64) -> f64 {
    x * x * (3.0 - 2.0 * x)
}

/// How far (degrees) a subject who turns round every `every` seconds has
/// turned `since` seconds after the N-pose: 180° per turn, each over two
/// seconds (smoothly), alternately to the left and to the right.
fn turned_round(since: f64, every: f64) -> f64 {
    if every <= 0.0 {
        return 0.0;
    }
    let done = (since / every).floor();
    let into = since - done * every;
    let current = ((into - (every - 2.0)) / 2.0).clamp(0.0, 1.0);
    let current = current * current * (3.0 - 2.0 * current);
    // Alternating: after an even number of turns the subject faces the
    // start again.
    let base = if done as i64 % 2 == 0 { 0.0 } else { 180.0 };
    let dir = if done as i64 % 2 == 0 { 1.0 } else { -1.0 };
    base + dir * 180.0 * current
}

/// `q_GB` of every segment for a subject facing `heading` with the given pose.
pub fn segment_orientations(heading: f64, pose: &motion::Pose) -> [Quat; 7] {
    let pelvis = calibration::body_frame(heading)
        * crate::kinematics::Sequence::ZXY.compose(pose.pelvis.map(f64::to_radians));
    let mut out = [pelvis; 7];
    for joint in Joint::ALL {
        out[joint.child().index()] =
            out[joint.parent().index()] * joint_rotation(joint, pose.joints[joint.index()]);
    }
    out
}

/// The mirror image of an orientation `q_GS` across the global X–Z plane
/// (`M R M` with `M = diag(1, −1, 1)` on both sides, so that the result is a
/// rotation again): for a subject facing +X, the left–right mirror of the
/// motion, as seen by a mirrored sensor whose `+z` keeps pointing the same
/// way along the body.
pub fn mirror(q: &Quat) -> Quat {
    Quat::new_normalize(nalgebra::Quaternion::new(q.w, -q.i, q.j, -q.k))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::{Calibration, CalibrationOptions, Solver};
    use nalgebra::Vector3;

    #[test]
    fn pelvis_mount_points_z_forward() {
        let m = pelvis_mount(0.7, 0.2, 0.0);
        let z_in_b = m.inverse() * Vector3::z();
        assert!(z_in_b.z.abs() < 1e-12, "stays in the sagittal plane");
        assert!(z_in_b.x > 0.9);
    }

    #[test]
    fn noise_free_simulation_is_recovered_exactly() {
        for motion in Motion::ALL {
            let sim = simulate(&SimOptions {
                motion,
                duration_s: 6.0,
                ..SimOptions::default()
            });
            let window = &sim.recording.frames[..sim.recording.window(0.0, 2.0).end];
            let cal = Calibration::compute(window, &CalibrationOptions::default()).unwrap();
            let solver = Solver::new(&cal);
            for (f, truth) in sim.recording.frames.iter().zip(&sim.truth.frames) {
                let got = solver.joint_angles(f);
                for j in 0..6 {
                    let (g, t) = (got.joints[j].unwrap(), truth.joints[j].unwrap());
                    for k in 0..3 {
                        assert!(
                            (g[k] - t[k]).abs() < 1e-9,
                            "{motion:?} {j} {k}: {g:?} {t:?}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn mirror_is_an_involution_and_keeps_rotations_about_y() {
        let q = elementary(Axis::Y, 0.4);
        assert!(mirror(&q).angle_to(&q) < 1e-12);
        let q = elementary(Axis::Z, 0.4);
        assert!(mirror(&q).angle_to(&elementary(Axis::Z, -0.4)) < 1e-12);
        let q = elementary(Axis::X, 0.4) * elementary(Axis::Y, -0.2);
        assert!(mirror(&mirror(&q)).angle_to(&q) < 1e-12);
    }
}
