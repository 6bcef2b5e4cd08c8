//! The seed's goniometer experiment (§4.1), simulated.
//!
//! Three links in series joined by two hinges G1 and G2 (both about the
//! links' Z axis, the flexion axis); one IMU per link. G1 is set to −30°,
//! 0°, …, 120° and, for each, G2 to the same steps: 36 settings, each held
//! for a while and sampled with orientation noise. The links map onto the
//! skeleton as pelvis → right thigh → right shank, so G1 reads as right hip
//! flexion and G2 as right knee flexion.
//!
//! Two ways to read the angles are compared, as in the seed's Table 1:
//! - *manual alignment*: each sensor is stuck on its link by hand, its axes
//!   taken as the link's axes; the placement is off by a random rotation
//!   (`placement_error_deg` standard deviation per axis);
//! - *the method*: each sensor is mounted with an unknown random rotation,
//!   and the N-pose calibration (both hinges at 0°) aligns it.

use super::{Rng, pelvis_mount};
use crate::kinematics::angles::clinical_angles;
use crate::kinematics::rotation::elementary;
use crate::kinematics::{
    Axis, Calibration, CalibrationError, CalibrationOptions, Joint, JointKind, Quat, SensorFrame,
    Side, Solver, calibration::body_frame, metrics::rmse,
};

/// The seed's Table 1: manual G1, G2, then the method's G1, G2 (degrees).
pub const SEED_TABLE_1: [f64; 4] = [2.02, 4.14, 1.12, 2.28];

/// The set angles of each goniometer, degrees.
pub const STEPS_DEG: [f64; 6] = [-30.0, 0.0, 30.0, 60.0, 90.0, 120.0];

#[derive(Clone, Debug, PartialEq)]
pub struct GoniometerOptions {
    /// Orientation noise per sensor: standard deviation per axis, degrees.
    pub noise_deg: f64,
    /// Manual placement error: standard deviation per axis, degrees.
    pub placement_error_deg: f64,
    pub rate_hz: f64,
    /// How long each setting is held (every frame is scored), seconds.
    pub hold_s: f64,
    /// The still calibration window at 0°/0°, seconds.
    pub calibration_s: f64,
    /// Independent repetitions (new placements and mounts each time).
    pub trials: usize,
    pub seed: u64,
}

impl Default for GoniometerOptions {
    fn default() -> Self {
        GoniometerOptions {
            noise_deg: 0.5,
            placement_error_deg: 2.0,
            rate_hz: 60.0,
            hold_s: 1.0,
            calibration_s: 2.0,
            trials: 10,
            seed: 1,
        }
    }
}

/// RMSE (degrees) of G1 and G2 for each way of aligning.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GoniometerResult {
    pub manual: [f64; 2],
    pub method: [f64; 2],
    /// Scored frames per goniometer and alignment.
    pub frames: usize,
}

const HIP: Joint = Joint::new(Side::Right, JointKind::Hip);
const KNEE: Joint = Joint::new(Side::Right, JointKind::Knee);

/// The three links' orientations for set angles `g1`, `g2` (degrees).
fn links(heading: f64, g1: f64, g2: f64) -> [Quat; 3] {
    let l0 = body_frame(heading);
    let l1 = l0 * elementary(Axis::Z, g1.to_radians());
    let l2 = l1 * elementary(Axis::Z, -g2.to_radians());
    [l0, l1, l2]
}

/// A frame of the seven-sensor skeleton carrying the three links' sensors.
fn frame(sensors: [Quat; 3]) -> SensorFrame {
    let [a, b, c] = sensors.map(Some);
    SensorFrame {
        orientations: [a, b, b, c, c, c, c],
    }
}

pub fn run(opt: &GoniometerOptions) -> Result<GoniometerResult, CalibrationError> {
    let mut rng = Rng::new(opt.seed);
    let sigma = opt.noise_deg.to_radians();
    let hold = ((opt.hold_s * opt.rate_hz).round() as usize).max(1);
    let cal_frames = ((opt.calibration_s * opt.rate_hz).round() as usize).max(1);
    let (mut set1, mut set2) = (Vec::new(), Vec::new());
    let (mut manual1, mut manual2, mut method1, mut method2) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());

    for _ in 0..opt.trials.max(1) {
        let heading = rng.angle();
        let placement = [(); 3].map(|_| rng.small_rotation(opt.placement_error_deg.to_radians()));
        let mounts = [
            pelvis_mount(rng.angle(), rng.uniform(-0.3, 0.3), 0.0),
            rng.rotation(),
            rng.rotation(),
        ];
        let read = |links: [Quat; 3], mounts: &[Quat; 3], rng: &mut Rng| {
            [0, 1, 2].map(|i| links[i] * mounts[i].inverse() * rng.small_rotation(sigma))
        };

        let still = links(heading, 0.0, 0.0);
        let window: Vec<SensorFrame> = (0..cal_frames)
            .map(|_| frame(read(still, &mounts, &mut rng)))
            .collect();
        let cal = Calibration::compute(&window, &CalibrationOptions::default())?;
        let solver = Solver::new(&cal);

        for g1 in STEPS_DEG {
            for g2 in STEPS_DEG {
                let truth = links(heading, g1, g2);
                for _ in 0..hold {
                    set1.push(g1);
                    set2.push(g2);
                    let m = read(truth, &placement, &mut rng);
                    manual1.push(clinical_angles(HIP, &(m[0].conjugate() * m[1]))[0]);
                    manual2.push(clinical_angles(KNEE, &(m[1].conjugate() * m[2]))[0]);
                    let angles = solver.joint_angles(&frame(read(truth, &mounts, &mut rng)));
                    method1.push(angles.get(HIP).expect("all sensors present")[0]);
                    method2.push(angles.get(KNEE).expect("all sensors present")[0]);
                }
            }
        }
    }
    let r = |a: &[f64], b: &[f64]| rmse(a, b).expect("equal, non-empty series");
    Ok(GoniometerResult {
        manual: [r(&set1, &manual1), r(&set2, &manual2)],
        method: [r(&set1, &method1), r(&set2, &method2)],
        frames: set1.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_free_method_is_exact_and_manual_is_not() {
        let r = run(&GoniometerOptions {
            noise_deg: 0.0,
            trials: 2,
            ..GoniometerOptions::default()
        })
        .unwrap();
        assert!(r.method[0] < 1e-9 && r.method[1] < 1e-9, "{r:?}");
        assert!(r.manual[0] > 0.5 && r.manual[1] > 0.5, "{r:?}");
        assert_eq!(r.frames, 2 * 36 * 60);
    }

    #[test]
    fn perfect_placement_makes_manual_exact() {
        let r = run(&GoniometerOptions {
            noise_deg: 0.0,
            placement_error_deg: 0.0,
            trials: 1,
            ..GoniometerOptions::default()
        })
        .unwrap();
        assert!(r.manual[0] < 1e-9 && r.manual[1] < 1e-9, "{r:?}");
    }

    #[test]
    fn method_beats_the_seed_and_manual_at_half_a_degree() {
        let r = run(&GoniometerOptions::default()).unwrap();
        assert!(
            r.method[0] < SEED_TABLE_1[2] && r.method[1] < SEED_TABLE_1[3],
            "{r:?}"
        );
        assert!(
            r.method[0] < r.manual[0] && r.method[1] < r.manual[1],
            "{r:?}"
        );
    }
}
