//! Hand-written wire code for the two messages of a live stream: the
//! frames a gateway sends (`JointAnglesRequest` with a `FrameBatch`) and
//! the angles it is answered with (`JointAnglesResponse` with an
//! `AngleBatch`). Every other message, and every unusual form of these
//! two, goes through prost.
//!
//! At 60 messages a second per stream, prost's generic paths were a sixth
//! of the server's instructions: each field read or written through a
//! buffer trait, every nested length computed twice. These functions write
//! the bytes prost writes and read what prost reads, but straight from
//! and into slices. The decoder takes only the canonical form (each known
//! field once, with its own wire type) and hands anything else back, so
//! that prost decides unknown fields, merges and errors as it always did.
//! The tests hold both to prost's output on random and mutated messages.

use super::pb;
use prost::bytes::BufMut;

/// The most bytes one `AngleFrame` takes: two 10-byte varints with their
/// keys, six joints of three doubles with theirs, each with a key and a
/// one-byte length.
const FRAME_MAX: usize = 2 * 11 + 6 * (2 + 3 * 9);

fn varint_len(v: u64) -> usize {
    // One byte per started group of seven bits; zero takes one.
    (64 - (v | 1).leading_zeros() as usize).div_ceil(7)
}

fn put_varint(out: &mut [u8], at: &mut usize, mut v: u64) {
    while v >= 0x80 {
        out[*at] = (v as u8) | 0x80;
        *at += 1;
        v >>= 7;
    }
    out[*at] = v as u8;
    *at += 1;
}

fn joint_len(j: &pb::JointAngles) -> usize {
    9 * ((j.flexion != 0.0) as usize
        + (j.adduction != 0.0) as usize
        + (j.internal_rotation != 0.0) as usize)
}

fn frame_len(f: &pb::AngleFrame) -> usize {
    let mut n = 0;
    if f.seq != 0 {
        n += 1 + varint_len(f.seq);
    }
    if f.timestamp_us != 0 {
        n += 1 + varint_len(f.timestamp_us as u64);
    }
    for j in joints(f).into_iter().flatten() {
        n += 2 + joint_len(j);
    }
    n
}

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

/// Writes one frame, its key and length first, into `out`; returns the
/// bytes written.
fn put_frame(f: &pb::AngleFrame, len: usize, out: &mut [u8; FRAME_MAX + 3]) -> usize {
    let mut at = 0;
    out[0] = 0x0a; // AngleBatch.frames, length-delimited
    at += 1;
    put_varint(out, &mut at, len as u64);
    if f.seq != 0 {
        out[at] = 0x08;
        at += 1;
        put_varint(out, &mut at, f.seq);
    }
    if f.timestamp_us != 0 {
        out[at] = 0x10;
        at += 1;
        put_varint(out, &mut at, f.timestamp_us as u64);
    }
    for (tag, j) in (3u8..).zip(joints(f)) {
        let Some(j) = j else { continue };
        out[at] = (tag << 3) | 2;
        out[at + 1] = joint_len(j) as u8;
        at += 2;
        for (key, v) in [
            (0x09, j.flexion),
            (0x11, j.adduction),
            (0x19, j.internal_rotation),
        ] {
            if v != 0.0 {
                out[at] = key;
                out[at + 1..at + 9].copy_from_slice(&v.to_le_bytes());
                at += 9;
            }
        }
    }
    at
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
    let mut body = 0;
    for f in &b.frames {
        let n = frame_len(f);
        body += 1 + varint_len(n as u64) + n;
    }
    if b.duplicates != 0 {
        body += 1 + varint_len(b.duplicates);
    }
    if !b.session_id.is_empty() {
        body += 1 + varint_len(b.session_id.len() as u64) + b.session_id.len();
    }
    if b.durable_seq != 0 {
        body += 1 + varint_len(b.durable_seq);
    }
    let mut head = [0u8; 11];
    let mut at = 0;
    head[0] = 0x0a; // JointAnglesResponse.angles
    at += 1;
    put_varint(&mut head, &mut at, body as u64);
    buf.put_slice(&head[..at]);
    let mut out = [0u8; FRAME_MAX + 3];
    for f in &b.frames {
        let n = put_frame(f, frame_len(f), &mut out);
        buf.put_slice(&out[..n]);
    }
    let mut tail = [0u8; 22];
    let mut at = 0;
    if b.duplicates != 0 {
        tail[at] = 0x18;
        at += 1;
        put_varint(&mut tail, &mut at, b.duplicates);
    }
    if !b.session_id.is_empty() {
        tail[at] = 0x22;
        at += 1;
        put_varint(&mut tail, &mut at, b.session_id.len() as u64);
        buf.put_slice(&tail[..at]);
        buf.put_slice(b.session_id.as_bytes());
        at = 0;
    }
    if b.durable_seq != 0 {
        tail[at] = 0x28;
        at += 1;
        put_varint(&mut tail, &mut at, b.durable_seq);
    }
    buf.put_slice(&tail[..at]);
    true
}

/// A reader over one message's bytes; every method answers `None` where
/// the canonical form ends.
struct Reader<'a>(&'a [u8]);

impl<'a> Reader<'a> {
    fn byte(&mut self) -> Option<u8> {
        let (&b, rest) = self.0.split_first()?;
        self.0 = rest;
        Some(b)
    }

    fn varint(&mut self) -> Option<u64> {
        let mut v = 0u64;
        for i in 0..10 {
            let b = self.byte()?;
            // The tenth byte may carry only the top bit.
            if i == 9 && b > 1 {
                return None;
            }
            v |= u64::from(b & 0x7f) << (7 * i);
            if b < 0x80 {
                return Some(v);
            }
        }
        None
    }

    fn bytes(&mut self) -> Option<&'a [u8]> {
        let n = usize::try_from(self.varint()?).ok()?;
        if n > self.0.len() {
            return None;
        }
        let (head, rest) = self.0.split_at(n);
        self.0 = rest;
        Some(head)
    }

    fn f32(&mut self) -> Option<f32> {
        let (head, rest) = self.0.split_first_chunk::<4>()?;
        self.0 = rest;
        Some(f32::from_le_bytes(*head))
    }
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
    let mut r = Reader(bytes);
    let mut q = pb::Quaternion::default();
    let mut seen = 0u8;
    while !r.0.is_empty() {
        let key = r.byte()?;
        if key & 7 != 5 || !(1..=4).contains(&(key >> 3)) {
            return None;
        }
        let bit = 1u8 << (key >> 3);
        if seen & bit != 0 {
            return None;
        }
        seen |= bit;
        let v = r.f32()?;
        match key >> 3 {
            1 => q.w = v,
            2 => q.x = v,
            3 => q.y = v,
            _ => q.z = v,
        }
    }
    Some(q)
}

fn imu_frame(bytes: &[u8]) -> Option<pb::ImuFrame> {
    let mut r = Reader(bytes);
    let mut f = pb::ImuFrame::default();
    let mut seen = 0u16;
    while !r.0.is_empty() {
        let key = r.byte()?;
        let (tag, wire) = (key >> 3, key & 7);
        // Tags above 9 (and keys of more than a byte) are not ours.
        if tag > 9 {
            return None;
        }
        let bit = 1u16 << tag;
        if seen & bit != 0 {
            return None;
        }
        seen |= bit;
        match (tag, wire) {
            (1, 0) => f.seq = r.varint()?,
            (2, 0) => f.timestamp_us = r.varint()? as i64,
            (3..=9, 2) => {
                let q = Some(quaternion(r.bytes()?)?);
                match tag {
                    3 => f.pelvis = q,
                    4 => f.left_thigh = q,
                    5 => f.right_thigh = q,
                    6 => f.left_shank = q,
                    7 => f.right_shank = q,
                    8 => f.left_foot = q,
                    _ => f.right_foot = q,
                }
            }
            _ => return None,
        }
    }
    Some(f)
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
    if !r.0.is_empty() {
        return None;
    }
    let mut frames = Vec::with_capacity(1);
    while !batch.0.is_empty() {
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
    use super::*;
    use prost::Message;

    /// xorshift64*: the tests' own numbers, the same on every run.
    struct Rng(u64);

    impl Rng {
        fn new(seed: u64) -> Rng {
            Rng(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1)
        }

        fn next_u64(&mut self) -> u64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
        }

        fn below(&mut self, n: u64) -> u64 {
            self.next_u64() % n.max(1)
        }

        /// Roughly normal: a centred sum of four uniforms.
        fn normal(&mut self) -> f64 {
            (0..4)
                .map(|_| self.below(1 << 20) as f64 / f64::from(1 << 20))
                .sum::<f64>()
                - 2.0
        }
    }

    fn value(rng: &mut Rng) -> f64 {
        // Zeros (which prost leaves out), both signs, and extremes.
        match rng.below(6) {
            0 => 0.0,
            1 => -0.0,
            2 => f64::NAN,
            3 => 1e300,
            _ => rng.normal() * 90.0,
        }
    }

    fn varint_value(rng: &mut Rng) -> u64 {
        match rng.below(4) {
            0 => 0,
            1 => u64::MAX,
            2 => rng.below(300),
            _ => rng.next_u64() >> rng.below(64),
        }
    }

    fn joint(rng: &mut Rng) -> Option<pb::JointAngles> {
        (rng.below(4) != 0).then(|| pb::JointAngles {
            flexion: value(rng),
            adduction: value(rng),
            internal_rotation: value(rng),
        })
    }

    fn angle_batch(rng: &mut Rng) -> pb::AngleBatch {
        pb::AngleBatch {
            frames: (0..rng.below(4))
                .map(|_| pb::AngleFrame {
                    seq: varint_value(rng),
                    timestamp_us: varint_value(rng) as i64,
                    left_hip: joint(rng),
                    right_hip: joint(rng),
                    left_knee: joint(rng),
                    right_knee: joint(rng),
                    left_ankle: joint(rng),
                    right_ankle: joint(rng),
                })
                .collect(),
            duplicates: varint_value(rng),
            session_id: if rng.below(2) == 0 {
                String::new()
            } else {
                "x".repeat(rng.below(200) as usize)
            },
            durable_seq: varint_value(rng),
            ..Default::default()
        }
    }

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
                seq: varint_value(rng),
                timestamp_us: varint_value(rng) as i64,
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

    /// What a decoder must answer: prost's value, compared by how it
    /// prints (NaN is not equal to itself; -0.0 prints apart from 0.0), or
    /// prost's refusal.
    fn decoded(bytes: &[u8]) -> Option<String> {
        pb::JointAnglesRequest::decode(bytes)
            .ok()
            .map(|m| format!("{m:?}"))
    }

    #[test]
    fn angles_are_written_byte_for_byte_as_prost_writes_them() {
        let mut rng = Rng::new(7);
        for _ in 0..5000 {
            let r = pb::JointAnglesResponse {
                msg: Some(pb::joint_angles_response::Msg::Angles(angle_batch(
                    &mut rng,
                ))),
            };
            let mut ours = Vec::new();
            assert!(encode_response(&r, &mut ours));
            assert_eq!(ours, r.encode_to_vec(), "{r:?}");
        }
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
            let mut out = Vec::new();
            assert!(!encode_response(&pb::JointAnglesResponse { msg }, &mut out));
            assert!(out.is_empty());
        }
    }

    #[test]
    fn frames_are_read_as_prost_reads_them() {
        let mut rng = Rng::new(11);
        for _ in 0..5000 {
            let bytes = frames_request(&mut rng).encode_to_vec();
            let ours = decode_request(&bytes).expect("canonical form");
            assert_eq!(Some(format!("{ours:?}")), decoded(&bytes));
        }
    }

    #[test]
    fn mutated_frames_are_read_as_prost_reads_them_or_left_to_it() {
        let mut rng = Rng::new(13);
        let mut taken = 0;
        for _ in 0..20_000 {
            let mut bytes = frames_request(&mut rng).encode_to_vec();
            // Flip, drop, duplicate or append bytes, or cut the message.
            for _ in 0..=rng.below(3) {
                let at = rng.below(bytes.len() as u64 + 1) as usize;
                match rng.below(5) {
                    0 if at < bytes.len() => bytes[at] ^= 1 << rng.below(8),
                    1 if at < bytes.len() => drop(bytes.remove(at)),
                    2 => bytes.insert(at, rng.below(256) as u8),
                    3 => bytes.truncate(at),
                    _ => bytes.extend_from_within(..at),
                }
            }
            if let Some(ours) = decode_request(&bytes) {
                taken += 1;
                assert_eq!(Some(format!("{ours:?}")), decoded(&bytes), "{bytes:?}");
            }
        }
        // The fast path saw some of them, and left others to prost.
        assert!((1000..19_000).contains(&taken), "{taken}");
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
        assert!(decoded(&twice).is_some());
        // An unknown field after the batch: prost skips it.
        let mut unknown = one.clone();
        unknown.extend_from_slice(&[0x18, 0x01]);
        assert!(decode_request(&unknown).is_none());
        assert_eq!(decoded(&unknown), decoded(&one));
    }

    #[test]
    fn varint_lengths() {
        for (v, n) in [(0, 1), (127, 1), (128, 2), (16_383, 2), (16_384, 3)] {
            assert_eq!(varint_len(v), n, "{v}");
        }
        assert_eq!(varint_len(u64::MAX), 10);
    }
}
