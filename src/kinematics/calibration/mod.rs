//! Sensor-to-segment calibrations: what a calibration holds and reports,
//! its options, and [`Calibration::compute`], the one entry point, which
//! dispatches on the [`CalibrationMethod`] to a file of its own per method.

pub(crate) mod hinge;
mod legs;
mod n_pose;
pub mod walking;
pub mod window;

pub use walking::{KneeFit, WalkingFit};

use super::Quat;
use super::angles::{SensorFrame, joint_rotation};
use super::rotation::{Axis, elementary};
use super::skeleton::{Joint, Segment};
use nalgebra::{Unit, Vector3};
use std::f64::consts::FRAC_PI_2;
use std::fmt;
use std::str::FromStr;

/// How a calibration was obtained; [`Calibration::compute`] dispatches on it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum CalibrationMethod {
    #[default]
    NPose,
    /// An N-pose, then walking: the heading from the knees
    /// ([`walking`]).
    Walking,
}

impl CalibrationMethod {
    pub const fn name(self) -> &'static str {
        match self {
            CalibrationMethod::NPose => "n_pose",
            CalibrationMethod::Walking => "walking",
        }
    }

    /// The method named `name` (as [`CalibrationMethod::name`] spells it).
    pub fn parse(name: &str) -> Option<CalibrationMethod> {
        [CalibrationMethod::NPose, CalibrationMethod::Walking]
            .into_iter()
            .find(|m| m.name() == name)
    }
}

/// For a walking calibration: how the legs' sensors' headings are tied to
/// the pelvis sensor's (`docs/CONVENTIONS.md`, "Walking calibration", 4).
/// From orientations alone that takes an assumption.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum LegHeadings {
    /// Trusted while every knee's and ankle's two sensors agree within
    /// 5°. Beyond 30° (6-D fusion, a badly disturbed field) linked through
    /// the hips; in between (misled magnetometers) linked if that turns
    /// the legs apart by no more than twice the largest disagreement plus
    /// 3°, trusted otherwise. A warning says which and why.
    #[default]
    Auto,
    /// Always trusted (9-D magnetometers).
    Trusted,
    /// Always linked through the hips (6-D fusion): hip adduction is
    /// assumed not to follow flexion in the walk, and the pelvis's heading
    /// comes from the declared axis.
    Independent,
}

impl LegHeadings {
    pub const ALL: [LegHeadings; 3] = [
        LegHeadings::Auto,
        LegHeadings::Trusted,
        LegHeadings::Independent,
    ];

    pub const fn name(self) -> &'static str {
        match self {
            LegHeadings::Auto => "auto",
            LegHeadings::Trusted => "trusted",
            LegHeadings::Independent => "independent",
        }
    }
}

/// The pelvis sensor's axis that points where the subject faces, in sensor
/// coordinates: a signed axis (`+z`, `-x`, …) or any unit vector (`0,0.1,1`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ForwardAxis(Unit<Vector3<f64>>);

impl ForwardAxis {
    /// The default, `+z`, the convention of Xsens pelvis mounts at L5/S1.
    pub fn plus_z() -> ForwardAxis {
        ForwardAxis(Vector3::z_axis())
    }

    /// A forward axis from a vector, `None` for a zero or non-finite one.
    pub fn from_vector(v: Vector3<f64>) -> Option<ForwardAxis> {
        if !v.iter().all(|x| x.is_finite()) {
            return None;
        }
        Unit::try_new(v, 1e-9).map(ForwardAxis)
    }

    pub fn vector(&self) -> Vector3<f64> {
        self.0.into_inner()
    }
}

impl Default for ForwardAxis {
    fn default() -> Self {
        ForwardAxis::plus_z()
    }
}

impl fmt::Display for ForwardAxis {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let v = self.vector();
        for (axis, name) in [(Axis::X, "x"), (Axis::Y, "y"), (Axis::Z, "z")] {
            let u = axis.unit();
            if (v - u).norm() < 1e-12 {
                return write!(f, "+{name}");
            }
            if (v + u).norm() < 1e-12 {
                return write!(f, "-{name}");
            }
        }
        write!(f, "{},{},{}", v.x, v.y, v.z)
    }
}

/// A forward axis that is neither a signed axis nor a usable vector.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "`{0}` is not a forward axis: use a signed sensor axis such as `+z` or `-x`, or a vector `x,y,z`"
)]
pub struct BadForwardAxis(pub String);

impl FromStr for ForwardAxis {
    type Err = BadForwardAxis;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = || BadForwardAxis(s.to_owned());
        let t = s.trim().to_ascii_lowercase();
        let signed = |sign: f64, rest: &str| -> Option<ForwardAxis> {
            let axis = match rest {
                "x" => Axis::X,
                "y" => Axis::Y,
                "z" => Axis::Z,
                _ => return None,
            };
            ForwardAxis::from_vector(sign * axis.unit())
        };
        if let Some(rest) = t.strip_prefix('+') {
            return signed(1.0, rest).ok_or_else(bad);
        }
        if let Some(a) = t.strip_prefix('-').and_then(|rest| signed(-1.0, rest)) {
            return Ok(a);
        }
        if let Some(a) = signed(1.0, &t) {
            return Ok(a);
        }
        let parts: Vec<f64> = t
            .split(',')
            .map(|p| p.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| bad())?;
        match parts[..] {
            [x, y, z] => ForwardAxis::from_vector(Vector3::new(x, y, z)).ok_or_else(bad),
            _ => Err(bad()),
        }
    }
}

/// The joint angles the patient actually held during calibration, in the
/// clinical convention (degrees; rows in [`Joint::ALL`] order, columns
/// flexion, adduction, internal rotation). All zero is the N-pose.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct ReferencePose {
    pub joints: [[f64; 3]; 6],
}

impl ReferencePose {
    pub fn is_n_pose(&self) -> bool {
        self.joints.iter().flatten().all(|&a| a == 0.0)
    }

    /// The joint rotation `Θ = q_z(α) ⊗ q_x(β) ⊗ q_y(γ)` for a joint's
    /// declared clinical angles.
    pub fn joint_rotation(&self, joint: Joint) -> Quat {
        joint_rotation(joint, self.joints[joint.index()])
    }

    /// Segment orientations relative to `B0` in this pose: identity for the
    /// pelvis, then the declared joint rotations composed down each leg.
    pub fn segment_offsets(&self) -> [Quat; 7] {
        let mut out = [Quat::identity(); 7];
        // Joint::ALL lists hips before knees before ankles, so every parent
        // is set before its child.
        for joint in Joint::ALL {
            out[joint.child().index()] = out[joint.parent().index()] * self.joint_rotation(joint);
        }
        out
    }
}

/// Calibration settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CalibrationOptions {
    pub method: CalibrationMethod,
    pub pelvis_forward_axis: ForwardAxis,
    /// The largest movement (degrees) of a sensor during the still window:
    /// the largest angle of a short moving mean from the window's mean
    /// (see [`MeanOrientation`](crate::kinematics::mean::MeanOrientation)),
    /// so that sensor jitter does not count; more fails the calibration.
    pub stillness_limit_deg: f64,
    pub reference_pose: ReferencePose,
    /// For [`CalibrationMethod::Walking`]: how many of the frames are the
    /// still N-pose; the movement follows them.
    pub npose_frames: usize,
    /// For [`CalibrationMethod::Walking`]: when the movement cannot
    /// calibrate, use the N-pose method (with a warning) instead of failing.
    pub fallback_to_static: bool,
    /// For [`CalibrationMethod::Walking`]: whether the legs' headings
    /// against the pelvis sensor's are trusted or linked through the hips.
    pub leg_headings: LegHeadings,
    /// For [`CalibrationMethod::Walking`]: the frames' rate, Hz (the
    /// movement's stillness test needs time).
    pub rate_hz: f64,
}

impl CalibrationOptions {
    pub const DEFAULT_STILLNESS_LIMIT_DEG: f64 = 3.0;
}

impl Default for CalibrationOptions {
    fn default() -> Self {
        CalibrationOptions {
            method: CalibrationMethod::NPose,
            pelvis_forward_axis: ForwardAxis::plus_z(),
            stillness_limit_deg: Self::DEFAULT_STILLNESS_LIMIT_DEG,
            reference_pose: ReferencePose::default(),
            npose_frames: 0,
            fallback_to_static: false,
            leg_headings: LegHeadings::Auto,
            rate_hz: 60.0,
        }
    }
}

/// How one sensor behaved during the calibration window.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct SensorQuality {
    /// Movement: the largest angle of a short moving mean from the
    /// sensor's mean, degrees (what the stillness limit applies to).
    pub stillness_deg: f64,
    /// Jitter: the RMS angle of the samples from the mean, degrees.
    pub jitter_deg: f64,
    /// How many samples of this sensor the window held.
    pub samples: usize,
}

/// A sensor-to-body calibration: everything the solver needs, and the figures
/// that tell a clinician whether to trust it.
#[derive(Clone, Debug, PartialEq)]
pub struct Calibration {
    pub method: CalibrationMethod,
    pub pelvis_forward_axis: ForwardAxis,
    pub reference_pose: ReferencePose,
    /// `ψ0`, radians: the heading of the subject in G at calibration.
    pub heading_rad: f64,
    /// `q_SB` per segment, in [`SEGMENTS`] order.
    pub sensor_to_segment: [Quat; 7],
    pub quality: [SensorQuality; 7],
    /// The number of frames in the window.
    pub window_frames: usize,
    pub warnings: Vec<String>,
    /// What the movement showed, for a walking calibration.
    pub walking: Option<WalkingFit>,
}

/// Why a calibration failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    #[error("the calibration window holds no frames")]
    EmptyWindow,
    #[error("sensor {segment} has no sample in the calibration window")]
    NoSamples { segment: Segment },
    #[error(
        "sensor {segment} moved {angle_deg:.2}° during calibration (jitter {jitter_deg:.2}° RMS), more than the stillness limit of {limit_deg}°"
    )]
    SensorMoved {
        segment: Segment,
        angle_deg: f64,
        jitter_deg: f64,
        limit_deg: f64,
    },
    #[error(
        "the pelvis forward axis {axis} points {from_vertical_deg:.1}° from vertical (less than 20°): it cannot define a heading"
    )]
    ForwardAxisVertical {
        axis: ForwardAxis,
        from_vertical_deg: f64,
    },
    #[error(
        "the movement after the N-pose cannot calibrate the knees: the best knee flexed past {}° {cycles} times (excitation {excitation:.3}); walk at least five strides or do three sit-to-stands",
        walking::CYCLE_FLEXION_DEG
    )]
    NotEnoughMovement { cycles: usize, excitation: f64 },
    #[error(
        "{seconds:.1} s of movement after the N-pose: send at most {} s",
        window::MAX_MOVEMENT_S
    )]
    TooMuchMovement { seconds: f64 },
    #[error("{field}: {reason}")]
    InvalidOption { field: &'static str, reason: String },
}

impl Calibration {
    /// Calibrates with `options.method` on `frames`: the one entry point
    /// for every method. Frames may lack sensors; each sensor needs at
    /// least one sample.
    ///
    /// ```
    /// use gaitq::kinematics::{Calibration, CalibrationOptions, SensorFrame, Quat};
    /// // Every sensor reads identity: the pelvis +z (forward) points along
    /// // global +Z (up), which cannot define a heading.
    /// let frame = SensorFrame { orientations: [Some(Quat::identity()); 7] };
    /// let err = Calibration::compute(&[frame], &CalibrationOptions::default()).unwrap_err();
    /// assert!(err.to_string().contains("cannot define a heading"));
    /// ```
    pub fn compute(
        frames: &[SensorFrame],
        options: &CalibrationOptions,
    ) -> Result<Calibration, CalibrationError> {
        match options.method {
            CalibrationMethod::NPose => n_pose::n_pose(frames, options),
            CalibrationMethod::Walking => walking::walking(frames, options),
        }
    }
}

/// `B0 = q_z(ψ0) ⊗ C`, `C = q_x(+90°)`: segment axes in G for a subject
/// standing upright and facing heading `ψ0`.
pub fn body_frame(heading_rad: f64) -> Quat {
    elementary(Axis::Z, heading_rad) * elementary(Axis::X, FRAC_PI_2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::JointKind;

    #[test]
    fn forward_axis_parses() {
        assert_eq!("+z".parse::<ForwardAxis>().unwrap().vector(), Vector3::z());
        assert_eq!("-X".parse::<ForwardAxis>().unwrap().vector(), -Vector3::x());
        assert_eq!("y".parse::<ForwardAxis>().unwrap().vector(), Vector3::y());
        let v = "0, 3, 4".parse::<ForwardAxis>().unwrap().vector();
        assert!((v - Vector3::new(0.0, 0.6, 0.8)).norm() < 1e-12);
        for bad in ["", "+w", "0,0,0", "1,2", "a,b,c", "+", "nan,0,1"] {
            assert!(bad.parse::<ForwardAxis>().is_err(), "{bad}");
        }
        assert_eq!(ForwardAxis::plus_z().to_string(), "+z");
        assert_eq!("-y".parse::<ForwardAxis>().unwrap().to_string(), "-y");
    }

    #[test]
    fn body_frame_maps_segment_axes() {
        let c = body_frame(0.0);
        assert!((c * Vector3::x() - Vector3::x()).norm() < 1e-12);
        assert!((c * Vector3::y() - Vector3::z()).norm() < 1e-12);
        assert!((c * Vector3::z() + Vector3::y()).norm() < 1e-12);
    }

    #[test]
    fn reference_pose_chains_down_the_leg() {
        let mut pose = ReferencePose::default();
        let knee = Joint::new(crate::kinematics::Side::Right, JointKind::Knee);
        pose.joints[knee.index()] = [20.0, 0.0, 0.0];
        let off = pose.segment_offsets();
        assert_eq!(off[Segment::RightThigh.index()], Quat::identity());
        // Knee flexion is −α about Z: 20° of flexion is qz(−20°).
        assert!(
            off[Segment::RightShank.index()].angle_to(&elementary(Axis::Z, -20f64.to_radians()))
                < 1e-12
        );
        assert!(
            off[Segment::RightFoot.index()].angle_to(&off[Segment::RightShank.index()]) < 1e-12
        );
        assert!(!pose.is_n_pose());
    }
}
