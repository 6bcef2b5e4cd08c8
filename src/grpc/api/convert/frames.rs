//! Frames: a gateway's sensor frame in, angle and aligned frames out.

use crate::grpc::pb;
use crate::kinematics::{FrameAngles, JointAngles, Quat};
use crate::session::RawFrame;
use crate::storage::StoredFrame;

fn components(q: &Option<pb::Quaternion>) -> Option<[f64; 4]> {
    q.as_ref().map(|q| {
        [
            f64::from(q.w),
            f64::from(q.x),
            f64::from(q.y),
            f64::from(q.z),
        ]
    })
}

impl From<&pb::ImuFrame> for RawFrame {
    fn from(f: &pb::ImuFrame) -> RawFrame {
        RawFrame {
            seq: f.seq,
            timestamp_us: f.timestamp_us,
            quaternions: [
                components(&f.pelvis),
                components(&f.left_thigh),
                components(&f.right_thigh),
                components(&f.left_shank),
                components(&f.right_shank),
                components(&f.left_foot),
                components(&f.right_foot),
            ],
        }
    }
}

pub fn quaternion(q: &Quat) -> pb::Quaternion {
    pb::Quaternion {
        w: q.w as f32,
        x: q.i as f32,
        y: q.j as f32,
        z: q.k as f32,
    }
}

pub fn joint_angles(a: &JointAngles) -> pb::JointAngles {
    pb::JointAngles {
        flexion: a[0],
        adduction: a[1],
        internal_rotation: a[2],
    }
}

pub fn angle_frame(raw: &RawFrame, a: &FrameAngles) -> pb::AngleFrame {
    let j = |i: usize| a.joints[i].as_ref().map(joint_angles);
    pb::AngleFrame {
        seq: raw.seq,
        timestamp_us: raw.timestamp_us,
        left_hip: j(0),
        right_hip: j(1),
        left_knee: j(2),
        right_knee: j(3),
        left_ankle: j(4),
        right_ankle: j(5),
    }
}

pub fn aligned_frame(raw: &RawFrame, q: &[Option<Quat>; 7]) -> pb::AlignedFrame {
    let s = |i: usize| q[i].as_ref().map(quaternion);
    pb::AlignedFrame {
        seq: raw.seq,
        timestamp_us: raw.timestamp_us,
        pelvis: s(0),
        left_thigh: s(1),
        right_thigh: s(2),
        left_shank: s(3),
        right_shank: s(4),
        left_foot: s(5),
        right_foot: s(6),
    }
}

/// A stored frame as the wire's angle frame.
pub fn stored_angle_frame(f: &StoredFrame) -> pb::AngleFrame {
    let raw = RawFrame {
        seq: f.seq,
        timestamp_us: f.timestamp_us,
        quaternions: [None; 7],
    };
    angle_frame(&raw, &f.angles())
}

/// A wire angle frame's angles: the inverse of [`angle_frame`].
pub fn wire_angles(f: &pb::AngleFrame) -> FrameAngles {
    let j = |a: &Option<pb::JointAngles>| {
        a.as_ref()
            .map(|a| [a.flexion, a.adduction, a.internal_rotation])
    };
    FrameAngles {
        joints: [
            j(&f.left_hip),
            j(&f.right_hip),
            j(&f.left_knee),
            j(&f.right_knee),
            j(&f.left_ankle),
            j(&f.right_ankle),
        ],
    }
}

/// A wire angle frame (a relayed watch's) as a stored frame, without the
/// shanks: the inverse of [`stored_angle_frame`].
pub fn stored_from_wire(f: &pb::AngleFrame) -> StoredFrame {
    StoredFrame::new(f.seq, f.timestamp_us, &wire_angles(f), &[None; 7])
}
