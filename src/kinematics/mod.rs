//! The kinematics core: the seed method (`docs/METHOD.md`) as pure functions.
//!
//! **Invariant:** nothing in this module tree does I/O, spawns tasks, or
//! knows about protobuf, SQL or files. It imports only `std` (no `std::fs`,
//! `std::net`, `std::io`), `nalgebra` and `thiserror`. Every degenerate
//! input comes back as an `Err` or `None`, never as NaN.
//!
//! Conventions (the product's contract, see `docs/CONVENTIONS.md`):
//! Hamilton quaternions, scalar first; `q_GS` maps sensor vectors to the
//! global frame G (Z up, any heading); segment frames are ISB style
//! (X anterior, Y superior, Z to the subject's right) on both legs.
//!
//! Layout:
//! - [`rotation`]: elementary rotations and the factorization of a unit
//!   quaternion into three angles for all 12 axis sequences (seed eqs. 1–8).
//! - [`skeleton`]: segments, joints, sides and angle names.
//! - [`mean`]: the quaternion mean of a still window (Markley).
//! - [`angles`]: a frame's sensor orientations and joint angles, and the
//!   clinical sign convention.
//! - [`calibration`]: calibrations, one entry point dispatching on the
//!   method (the seed's N-pose, §3.1).
//! - [`solver`]: alignment and joint angles per frame (seed §3.2).
//! - [`heading`]: per-joint heading correction while streaming, for
//!   walking calibrations (with `turn_rate`, each sensor's turn rate).
//! - [`metrics`]: RMSE and CMC (seed eqs. 15–19).

pub mod angles;
pub mod calibration;
pub mod gait;
pub mod heading;
pub mod joint_offset;
pub mod mean;
pub mod metrics;
pub mod rotation;
pub mod skeleton;
pub mod solver;
pub mod stats;
mod turn_rate;

pub use angles::{FrameAngles, JointAngles, SensorFrame};
pub use calibration::{
    Calibration, CalibrationError, CalibrationMethod, CalibrationOptions, ForwardAxis, KneeFit,
    LegHeadings, ReferencePose, SensorQuality, WalkingFit,
};
pub use rotation::{Axis, Sequence};
pub use skeleton::{AngleKind, Joint, JointKind, SEGMENTS, Segment, Side};
pub use solver::{Solver, StreamSolver};

/// A unit quaternion in double precision: the only orientation type of the core.
pub type Quat = nalgebra::UnitQuaternion<f64>;
