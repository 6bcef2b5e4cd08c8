//! The angles a stream answers with: `JointAnglesResponse { angles:
//! AngleBatch }`.

use super::{
    Part, Reader, frame, once, put_batch, put_field_into, put_scalar, scalars, varint_len,
};
use crate::grpc::pb;
use prost::bytes::BufMut;

fn joints(f: &pb::AngleFrame) -> [Option<&pb::JointAngles>; 6] {
    [
        f.left_hip.as_ref(),
        f.right_hip.as_ref(),
        f.left_knee.as_ref(),
        f.right_knee.as_ref(),
        f.left_ankle.as_ref(),
        f.right_ankle.as_ref(),
    ]
}

impl Part for pb::JointAngles {
    fn len(&self) -> usize {
        let values = [self.flexion, self.adduction, self.internal_rotation];
        9 * values.iter().filter(|&&v| v != 0.0).count()
    }

    fn put(&self, out: &mut [u8], at: &mut usize) {
        for (key, v) in [
            (0x09, self.flexion),
            (0x11, self.adduction),
            (0x19, self.internal_rotation),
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
    let Some(pb::joint_angles_response::Msg::Angles(b)) = &r.msg else {
        return false;
    };
    if !b.rejected.is_empty() || !b.heading.is_empty() {
        return false;
    }
    let mut rest = 0;
    if b.duplicates != 0 {
        rest += 1 + varint_len(b.duplicates);
    }
    if !b.session_id.is_empty() {
        rest += 1 + varint_len(b.session_id.len() as u64) + b.session_id.len();
    }
    if b.durable_seq != 0 {
        rest += 1 + varint_len(b.durable_seq);
    }
    let frames = b.frames.iter().map(|f| (f.seq, f.timestamp_us, joints(f)));
    put_batch(buf, 0x0a, frames, rest); // JointAnglesResponse.angles
    if b.duplicates != 0 {
        put_field_into(buf, 0x18, b.duplicates);
    }
    if !b.session_id.is_empty() {
        put_field_into(buf, 0x22, b.session_id.len() as u64);
        buf.put_slice(b.session_id.as_bytes());
    }
    if b.durable_seq != 0 {
        put_field_into(buf, 0x28, b.durable_seq);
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
            duplicates: rng.varint_value(),
            session_id: "é".repeat(rng.below(100) as usize),
            durable_seq: rng.varint_value(),
            ..Default::default()
        };
        pb::JointAnglesResponse {
            msg: Some(pb::joint_angles_response::Msg::Angles(batch)),
        }
    }

    #[test]
    fn angles_are_written_byte_for_byte_as_prost_writes_them() {
        writes_as_prost(7, angles, encode_response);
    }

    #[test]
    fn angles_are_read_as_prost_reads_them_or_left_to_it() {
        // Among the mutations, session ids cut inside a character.
        reads_as_prost(17, angles, decode_response);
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
