//! The frames a gateway sends: `JointAnglesRequest { frames: FrameBatch }`.
//!
//! Each message written here is destructured field by field, without
//! `..`: a field added to the proto stops the build until its encoding is
//! decided here, and the tests' generators set every field.

use super::{Part, Reader, frame, put_batch, put_scalar, scalars};
use crate::grpc::pb;
use prost::bytes::BufMut;

/// A frame's seq, time stamp and sensors.
fn fields(f: &pb::ImuFrame) -> (u64, i64, [Option<&pb::Quaternion>; 7]) {
    let pb::ImuFrame {
        seq,
        timestamp_us,
        pelvis,
        left_thigh,
        right_thigh,
        left_shank,
        right_shank,
        left_foot,
        right_foot,
    } = f;
    (
        *seq,
        *timestamp_us,
        [
            pelvis.as_ref(),
            left_thigh.as_ref(),
            right_thigh.as_ref(),
            left_shank.as_ref(),
            right_shank.as_ref(),
            left_foot.as_ref(),
            right_foot.as_ref(),
        ],
    )
}

impl Part for pb::Quaternion {
    fn len(&self) -> usize {
        let pb::Quaternion { w, x, y, z } = *self;
        5 * [w, x, y, z].iter().filter(|&&v| v != 0.0).count()
    }

    fn put(&self, out: &mut [u8], at: &mut usize) {
        let pb::Quaternion { w, x, y, z } = *self;
        for (key, v) in [(0x0d, w), (0x15, x), (0x1d, y), (0x25, z)] {
            if v != 0.0 {
                put_scalar(out, at, key, &v.to_le_bytes());
            }
        }
    }
}

/// Encodes a request of frames as prost would, or returns `false` for a
/// `start` (or no message), which prost then encodes.
pub fn encode_request(r: &pb::JointAnglesRequest, buf: &mut impl BufMut) -> bool {
    let pb::JointAnglesRequest { msg } = r;
    let Some(pb::joint_angles_request::Msg::Frames(pb::FrameBatch { frames })) = msg else {
        return false;
    };
    put_batch(buf, 0x12, frames.iter().map(fields), 0); // JointAnglesRequest.frames
    true
}

fn quaternion(bytes: &[u8]) -> Option<pb::Quaternion> {
    // A sensor's four components, none of them zero: keys at fixed places.
    if let Ok(b) = <&[u8; 20]>::try_from(bytes)
        && [b[0], b[5], b[10], b[15]] == [0x0d, 0x15, 0x1d, 0x25]
    {
        let at = |i: usize| f32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
        return Some(pb::Quaternion {
            w: at(1),
            x: at(6),
            y: at(11),
            z: at(16),
        });
    }
    scalars::<4, 4>(bytes, 5).map(|[w, x, y, z]| pb::Quaternion {
        w: f32::from_le_bytes(w),
        x: f32::from_le_bytes(x),
        y: f32::from_le_bytes(y),
        z: f32::from_le_bytes(z),
    })
}

fn imu_frame(bytes: &[u8]) -> Option<pb::ImuFrame> {
    let f = frame::<_, 7>(bytes, quaternion)?;
    let mut m = pb::ImuFrame {
        seq: f.seq,
        timestamp_us: f.timestamp_us,
        ..Default::default()
    };
    [
        m.pelvis,
        m.left_thigh,
        m.right_thigh,
        m.left_shank,
        m.right_shank,
        m.left_foot,
        m.right_foot,
    ] = f.parts;
    Some(m)
}

/// Decodes a request of frames in its canonical form, or returns `None`
/// (a `start`, unknown or repeated fields, anything malformed), which
/// prost then decodes or refuses.
pub fn decode_request(bytes: &[u8]) -> Option<pb::JointAnglesRequest> {
    let mut r = Reader(bytes);
    if r.byte()? != 0x12 {
        return None; // JointAnglesRequest.frames
    }
    let mut batch = Reader(r.bytes()?);
    if !r.is_empty() {
        return None;
    }
    let mut frames = Vec::with_capacity(1);
    while !batch.is_empty() {
        if batch.byte()? != 0x0a {
            return None; // FrameBatch.frames
        }
        frames.push(imu_frame(batch.bytes()?)?);
    }
    Some(pb::JointAnglesRequest {
        msg: Some(pb::joint_angles_request::Msg::Frames(pb::FrameBatch {
            frames,
        })),
    })
}

#[cfg(test)]
mod tests {
    use super::super::testing::{Rng, reads_as_prost, writes_as_prost};
    use super::*;
    use prost::Message;

    fn quat(rng: &mut Rng) -> Option<pb::Quaternion> {
        let mut v = || match rng.below(5) {
            0 => 0.0,
            1 => -0.0,
            _ => rng.normal() as f32,
        };
        let q = pb::Quaternion {
            w: v(),
            x: v(),
            y: v(),
            z: v(),
        };
        (rng.below(5) != 0).then_some(q)
    }

    fn frames_request(rng: &mut Rng) -> pb::JointAnglesRequest {
        let frames = (0..rng.below(4))
            .map(|_| pb::ImuFrame {
                seq: rng.varint_value(),
                timestamp_us: rng.varint_value() as i64,
                pelvis: quat(rng),
                left_thigh: quat(rng),
                right_thigh: quat(rng),
                left_shank: quat(rng),
                right_shank: quat(rng),
                left_foot: quat(rng),
                right_foot: quat(rng),
            })
            .collect();
        pb::JointAnglesRequest {
            msg: Some(pb::joint_angles_request::Msg::Frames(pb::FrameBatch {
                frames,
            })),
        }
    }

    #[test]
    fn frames_are_written_byte_for_byte_as_prost_writes_them() {
        writes_as_prost(5, frames_request, |_| true, encode_request);
        let start = pb::JointAnglesRequest {
            msg: Some(pb::joint_angles_request::Msg::Start(Default::default())),
        };
        let mut out = Vec::new();
        assert!(!encode_request(&start, &mut out));
        assert!(out.is_empty());
    }

    #[test]
    fn frames_are_read_as_prost_reads_them_or_left_to_it() {
        reads_as_prost(11, frames_request, |_| true, decode_request);
    }

    #[test]
    fn a_start_a_merge_and_an_unknown_field_are_left_to_prost() {
        let start = pb::JointAnglesRequest {
            msg: Some(pb::joint_angles_request::Msg::Start(Default::default())),
        };
        assert!(decode_request(&start.encode_to_vec()).is_none());
        let one = frames_request(&mut Rng::new(3)).encode_to_vec();
        // The oneof twice: prost merges the two batches.
        let twice = [one.clone(), one.clone()].concat();
        assert!(decode_request(&twice).is_none());
        assert!(pb::JointAnglesRequest::decode(&twice[..]).is_ok());
        // An unknown field after the batch: prost skips it.
        let mut unknown = one.clone();
        unknown.extend_from_slice(&[0x18, 0x01]);
        assert!(decode_request(&unknown).is_none());
        assert_eq!(
            pb::JointAnglesRequest::decode(&unknown[..]).ok(),
            pb::JointAnglesRequest::decode(&one[..]).ok()
        );
    }
}
