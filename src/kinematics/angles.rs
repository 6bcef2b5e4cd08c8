//! The data of one frame and the clinical angle convention: the seven
//! sensors' orientations, the six joints' angles, and the ISB signs that
//! turn a joint rotation into clinical angles and back (`docs/METHOD.md`).

use super::rotation::factor_zxy;
use super::skeleton::Joint;
use super::{Quat, Sequence};

/// One sample of the seven sensors: `q_GS` per segment in
/// [`SEGMENTS`](super::SEGMENTS) order; `None` is a missing sensor.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct SensorFrame {
    pub orientations: [Option<Quat>; 7],
}

/// A joint's clinical angles in degrees: flexion (dorsiflexion at the
/// ankle), adduction (inversion), internal rotation.
pub type JointAngles = [f64; 3];

/// The six joints' angles of one frame, in [`Joint::ALL`] order. A joint
/// whose parent or child sensor is missing is `None`, never zeros.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct FrameAngles {
    pub joints: [Option<JointAngles>; 6],
}

impl FrameAngles {
    pub fn get(&self, joint: Joint) -> Option<JointAngles> {
        self.joints[joint.index()]
    }
}

/// The signs that take the factor angles `(α, β, γ)` to the clinical angles
/// of a joint and back (each is ±1, so the map is its own inverse).
pub const fn clinical_signs(joint: Joint) -> [f64; 3] {
    let s = joint.side.sign();
    [joint.kind.flexion_sign(), s, s]
}

/// Clinical angles (degrees) of a joint rotation `Θ`.
#[inline]
pub fn clinical_angles(joint: Joint, theta: &Quat) -> JointAngles {
    let f = factor_zxy(theta);
    let s = clinical_signs(joint);
    [
        (s[0] * f[0]).to_degrees(),
        (s[1] * f[1]).to_degrees(),
        (s[2] * f[2]).to_degrees(),
    ]
}

/// The joint rotation `Θ = q_z(α) ⊗ q_x(β) ⊗ q_y(γ)` whose clinical angles
/// (degrees) are `clinical`: the inverse of [`clinical_angles`].
pub fn joint_rotation(joint: Joint, clinical: JointAngles) -> Quat {
    let s = clinical_signs(joint);
    Sequence::ZXY.compose([0, 1, 2].map(|i| (s[i] * clinical[i]).to_radians()))
}
