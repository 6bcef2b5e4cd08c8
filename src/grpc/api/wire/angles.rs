//! The angles a stream answers with: `JointAnglesResponse { angles:
//! AngleBatch }`.
//!
//! Each message written here is destructured field by field, without
//! `..`: a field added to the proto stops the build until its encoding is
//! decided here (written by hand, or left to prost as `rejected` and
//! `heading` are), and the tests' generators set every field.

use super::{
    Part, Reader, frame, once, put_batch, put_field_into, put_scalar, scalars, varint_len,
};
use crate::grpc::pb;
use prost::bytes::BufMut;

/// A frame's seq, time stamp and joints.
fn fields(f: &pb::AngleFrame) -> (u64, i64, [Option<&pb::JointAngles>; 6]) {
    let pb::AngleFrame {
        seq,
        timestamp_us,
        left_hip,
        right_hip,
        left_knee,
        right_knee,
        left_ankle,
        right_ankle,
    } = f;
    (
        *seq,
        *timestamp_us,
        [
            left_hip.as_ref(),
            right_hip.as_ref(),
            left_knee.as_ref(),
            right_knee.as_ref(),
            left_ankle.as_ref(),
            right_ankle.as_ref(),
        ],
    )
}

impl Part for pb::JointAngles {
    fn len(&self) -> usize {
        let pb::JointAngles {
            flexion,
            adduction,
            internal_rotation,
        } = *self;
        let values = [flexion, adduction, internal_rotation];
        9 * values.iter().filter(|&&v| v != 0.0).count()
    }

    fn put(&self, out: &mut [u8], at: &mut usize) {
        let pb::JointAngles {
            flexion,
            adduction,
            internal_rotation,
        } = *self;
        for (key, v) in [
            (0x09, flexion),
            (0x11, adduction),
            (0x19, internal_rotation),
        ] {
            if v != 0.0 {
                put_scalar(out, at, key, &v.to_le_bytes());
            }
        }
    }
}

/// Encodes an answer of angles as prost would, or returns `false` for
/// anything else (a summary, rejected frames, heading reports), which
/// prost then encodes.
pub fn encode_response(r: &pb::JointAnglesResponse, buf: &mut impl BufMut) -> bool {
    let pb::JointAnglesResponse { msg } = r;
    let Some(pb::joint_angles_response::Msg::Angles(b)) = msg else {
        return false;
    };
    let pb::AngleBatch {
        frames,
        rejected,
        duplicates,
        session_id,
        durable_seq,
        heading,
    } = b;
    // Rare: left to prost.
    if !rejected.is_empty() || !heading.is_empty() {
        return false;
    }
    let (duplicates, durable_seq) = (*duplicates, *durable_seq);
    let mut rest = 0;
    if duplicates != 0 {
        rest += 1 + varint_len(duplicates);
    }
    if !session_id.is_empty() {
        rest += 1 + varint_len(session_id.len() as u64) + session_id.len();
    }
    if durable_seq != 0 {
        rest += 1 + varint_len(durable_seq);
    }
    put_batch(buf, 0x0a, frames.iter().map(fields), rest); // JointAnglesResponse.angles
    if duplicates != 0 {
        put_field_into(buf, 0x18, duplicates);
    }
    if !session_id.is_empty() {
        put_field_into(buf, 0x22, session_id.len() as u64);
        buf.put_slice(session_id.as_bytes());
    }
    if durable_seq != 0 {
        put_field_into(buf, 0x28, durable_seq);
    }
    true
}

fn joint_angles(bytes: &[u8]) -> Option<pb::JointAngles> {
    scalars::<8, 3>(bytes, 1).map(|[f, a, r]| pb::JointAngles {
        flexion: f64::from_le_bytes(f),
        adduction: f64::from_le_bytes(a),
        internal_rotation: f64::from_le_bytes(r),
    })
}

fn angle_frame(bytes: &[u8]) -> Option<pb::AngleFrame> {
    let f = frame::<_, 6>(bytes, joint_angles)?;
    let mut m = pb::AngleFrame {
        seq: f.seq,
        timestamp_us: f.timestamp_us,
        ..Default::default()
    };
    [
        m.left_hip,
        m.right_hip,
        m.left_knee,
        m.right_knee,
        m.left_ankle,
        m.right_ankle,
    ] = f.parts;
    Some(m)
}

/// Decodes an answer of angles in its canonical form, or returns `None`
/// (a summary, rejected frames, heading reports, unknown or repeated
/// fields, anything malformed), which prost then decodes or refuses.
pub fn decode_response(bytes: &[u8]) -> Option<pb::JointAnglesResponse> {
    let mut r = Reader(bytes);
    if r.byte()? != 0x0a {
        return None; // JointAnglesResponse.angles
    }
    let mut batch = Reader(r.bytes()?);
    if !r.is_empty() {
        return None;
    }
    let mut b = pb::AngleBatch {
        frames: Vec::with_capacity(1),
        ..Default::default()
    };
    let mut seen = 0;
    while !batch.is_empty() {
        let key = batch.byte()?;
        if key != 0x0a {
            once(&mut seen, key >> 3)?;
        }
        match key {
            0x0a => b.frames.push(angle_frame(batch.bytes()?)?),
            0x18 => b.duplicates = batch.varint()?,
            0x22 => b.session_id = std::str::from_utf8(batch.bytes()?).ok()?.to_owned(),
            0x28 => b.durable_seq = batch.varint()?,
            _ => return None,
        }
    }
    Some(pb::JointAnglesResponse {
        msg: Some(pb::joint_angles_response::Msg::Angles(b)),
    })
}

#[cfg(test)]
mod tests {
    use super::super::testing::{Rng, reads_as_prost, writes_as_prost};
    use super::*;
    use prost::Message;

    fn joint(rng: &mut Rng) -> Option<pb::JointAngles> {
        (rng.below(4) != 0).then(|| pb::JointAngles {
            flexion: rng.value(),
            adduction: rng.value(),
            internal_rotation: rng.value(),
        })
    }

    fn angles(rng: &mut Rng) -> pb::JointAnglesResponse {
        let batch = pb::AngleBatch {
            frames: (0..rng.below(4))
                .map(|_| pb::AngleFrame {
                    seq: rng.varint_value(),
                    timestamp_us: rng.varint_value() as i64,
                    left_hip: joint(rng),
                    right_hip: joint(rng),
                    left_knee: joint(rng),
                    right_knee: joint(rng),
                    left_ankle: joint(rng),
                    right_ankle: joint(rng),
                })
                .collect(),
            // Mostly none, so that most answers take the hand-written path.
            rejected: (0..rng.below(8).saturating_sub(6))
                .map(|_| pb::RejectedFrame {
                    seq: rng.varint_value(),
                    reason: "r".repeat(rng.below(3) as usize),
                })
                .collect(),
            duplicates: rng.varint_value(),
            session_id: "é".repeat(rng.below(100) as usize),
            durable_seq: rng.varint_value(),
            heading: (0..rng.below(8).saturating_sub(6))
                .map(|_| pb::JointHeading {
                    joint: "left_knee".repeat(rng.below(2) as usize),
                    state: rng.below(4) as i32,
                    rating: rng.value(),
                    offset_deg: rng.value(),
                    reanchors: rng.below(3) as u32,
                })
                .collect(),
        };
        pb::JointAnglesResponse {
            msg: Some(pb::joint_angles_response::Msg::Angles(batch)),
        }
    }

    /// Whether an answer is of the form written by hand: no rejected
    /// frames and no heading report.
    fn by_hand(r: &pb::JointAnglesResponse) -> bool {
        match &r.msg {
            Some(pb::joint_angles_response::Msg::Angles(b)) => {
                b.rejected.is_empty() && b.heading.is_empty()
            }
            _ => false,
        }
    }

    #[test]
    fn angles_are_written_byte_for_byte_as_prost_writes_them() {
        writes_as_prost(7, angles, by_hand, encode_response);
    }

    #[test]
    fn angles_are_read_as_prost_reads_them_or_left_to_it() {
        // Among the mutations, session ids cut inside a character.
        reads_as_prost(17, angles, by_hand, decode_response);
    }

    #[test]
    fn the_rarer_answers_are_left_to_prost() {
        let mut batch = pb::AngleBatch::default();
        batch.rejected.push(pb::RejectedFrame {
            seq: 3,
            reason: "r".into(),
        });
        let summary = pb::joint_angles_response::Msg::Summary(Default::default());
        for msg in [
            None,
            Some(summary),
            Some(pb::joint_angles_response::Msg::Angles(batch)),
        ] {
            let r = pb::JointAnglesResponse { msg };
            let mut out = Vec::new();
            assert!(!encode_response(&r, &mut out));
            assert!(out.is_empty());
            assert!(decode_response(&r.encode_to_vec()).is_none());
        }
    }
}
