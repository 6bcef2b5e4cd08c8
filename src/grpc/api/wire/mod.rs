//! Hand-written wire code for the two messages of a live stream: the
//! frames a gateway sends (`JointAnglesRequest` with a `FrameBatch`) and
//! the angles it is answered with (`JointAnglesResponse` with an
//! `AngleBatch`), each way. Every other message, and every unusual form
//! of these two, goes through prost.
//!
//! At 60 messages a second per stream, prost's generic paths were a sixth
//! of the server's instructions: each field read or written through a
//! buffer trait, every nested length computed twice. These functions write
//! the bytes prost writes and read what prost reads, but straight from
//! and into slices. A decoder takes only the canonical form (each known
//! field once, with its own wire type) and hands anything else back, so
//! that prost decides unknown fields, merges and errors as it always did.
//! The tests hold every function to prost's output on random and mutated
//! messages.

mod angles;
mod frames;

pub use angles::{decode_response, encode_response};
pub use frames::{decode_request, encode_request};

use prost::bytes::BufMut;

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

/// More than the most bytes one frame takes either way, with its key and
/// length (202 for a frame of angles).
const FRAME_MAX: usize = 256;

/// A message of fixed-width scalars inside a frame: a quaternion, or a
/// joint's angles.
trait Part {
    /// Its encoded length.
    fn len(&self) -> usize;
    /// Its non-zero values with their keys, as prost writes them.
    fn put(&self, out: &mut [u8], at: &mut usize);
}

fn put_scalar(out: &mut [u8], at: &mut usize, key: u8, value: &[u8]) {
    out[*at] = key;
    out[*at + 1..*at + 1 + value.len()].copy_from_slice(value);
    *at += 1 + value.len();
}

/// The encoded length of a frame of either direction: `seq = 1`,
/// `timestamp_us = 2`, and its parts at tags 3 on.
fn frame_len<P: Part>(seq: u64, timestamp_us: i64, parts: &[Option<&P>]) -> usize {
    let mut n = 0;
    if seq != 0 {
        n += 1 + varint_len(seq);
    }
    if timestamp_us != 0 {
        n += 1 + varint_len(timestamp_us as u64);
    }
    for p in parts.iter().flatten() {
        n += 2 + p.len();
    }
    n
}

/// Writes field `key` (wire type 0, or a length before its bytes) with
/// value `v`.
fn put_field(out: &mut [u8], at: &mut usize, key: u8, v: u64) {
    out[*at] = key;
    *at += 1;
    put_varint(out, at, v);
}

/// [`put_field`] straight into the message's buffer.
fn put_field_into(buf: &mut impl BufMut, key: u8, v: u64) {
    let mut out = [0u8; 11];
    let mut at = 0;
    put_field(&mut out, &mut at, key, v);
    buf.put_slice(&out[..at]);
}

/// Writes field `key` of a message as a batch of frames (the batch's
/// field 1), given as seq, time stamp and parts, followed by `rest`
/// bytes that the caller writes after it.
fn put_batch<'a, P: Part + 'a, const N: usize>(
    buf: &mut impl BufMut,
    key: u8,
    frames: impl Iterator<Item = (u64, i64, [Option<&'a P>; N])> + Clone,
    rest: usize,
) {
    let body: usize = frames
        .clone()
        .map(|(seq, t, parts)| {
            let n = frame_len(seq, t, &parts);
            1 + varint_len(n as u64) + n
        })
        .sum();
    put_field_into(buf, key, (body + rest) as u64);
    let mut out = [0u8; FRAME_MAX];
    for (seq, t, parts) in frames {
        let mut at = 0;
        put_field(&mut out, &mut at, 0x0a, frame_len(seq, t, &parts) as u64);
        if seq != 0 {
            put_field(&mut out, &mut at, 0x08, seq);
        }
        if t != 0 {
            put_field(&mut out, &mut at, 0x10, t as u64);
        }
        for (tag, p) in (3u8..).zip(parts) {
            let Some(p) = p else { continue };
            put_field(&mut out, &mut at, (tag << 3) | 2, p.len() as u64);
            p.put(&mut out, &mut at);
        }
        buf.put_slice(&out[..at]);
    }
}

/// A reader over one message's bytes; every method answers `None` where
/// the canonical form ends.
struct Reader<'a>(&'a [u8]);

impl<'a> Reader<'a> {
    fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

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

    fn fixed<const N: usize>(&mut self) -> Option<[u8; N]> {
        let (head, rest) = self.0.split_first_chunk::<N>()?;
        self.0 = rest;
        Some(*head)
    }
}

/// Marks field `tag` read; `None` if it was read before (prost would
/// merge or overwrite, so the message is left to it).
fn once(seen: &mut u16, tag: u8) -> Option<()> {
    let bit = 1u16.checked_shl(u32::from(tag))?;
    if *seen & bit != 0 {
        return None;
    }
    *seen |= bit;
    Some(())
}

/// A message of fixed-width scalars at tags 1 to `N`, each of wire type
/// `wire`, as their bytes (zeros where absent, prost's default).
fn scalars<const W: usize, const N: usize>(bytes: &[u8], wire: u8) -> Option<[[u8; W]; N]> {
    let mut r = Reader(bytes);
    let mut out = [[0u8; W]; N];
    let mut seen = 0;
    while !r.is_empty() {
        let key = r.byte()?;
        let tag = key >> 3;
        if key & 7 != wire || tag == 0 || usize::from(tag) > N {
            return None;
        }
        once(&mut seen, tag)?;
        out[usize::from(tag - 1)] = r.fixed()?;
    }
    Some(out)
}

/// A frame of either direction: `seq = 1`, `timestamp_us = 2`, and `N`
/// optional messages at tags 3 on.
struct Frame<T, const N: usize> {
    seq: u64,
    timestamp_us: i64,
    parts: [Option<T>; N],
}

fn frame<T, const N: usize>(
    bytes: &[u8],
    part: impl Fn(&[u8]) -> Option<T>,
) -> Option<Frame<T, N>> {
    let mut r = Reader(bytes);
    let mut f = Frame {
        seq: 0,
        timestamp_us: 0,
        parts: std::array::from_fn(|_| None),
    };
    let mut seen = 0;
    while !r.is_empty() {
        let key = r.byte()?;
        let tag = key >> 3;
        once(&mut seen, tag)?;
        match (usize::from(tag), key & 7) {
            (1, 0) => f.seq = r.varint()?,
            (2, 0) => f.timestamp_us = r.varint()? as i64,
            (t, 2) if (3..3 + N).contains(&t) => f.parts[t - 3] = Some(part(r.bytes()?)?),
            // Other tags (and keys of more than a byte) are not ours.
            _ => return None,
        }
    }
    Some(f)
}

#[cfg(test)]
mod testing {
    use prost::Message;

    /// Holds `ours` to prost's bytes on 5,000 random messages: it writes
    /// those that `by_hand` says are its own, byte for byte, and leaves
    /// every other one to prost without writing a byte.
    pub fn writes_as_prost<M: Message>(
        seed: u64,
        make: impl Fn(&mut Rng) -> M,
        by_hand: impl Fn(&M) -> bool,
        ours: impl Fn(&M, &mut Vec<u8>) -> bool,
    ) {
        let mut rng = Rng::new(seed);
        for _ in 0..5000 {
            let m = make(&mut rng);
            let mut out = Vec::new();
            assert_eq!(ours(&m, &mut out), by_hand(&m));
            if by_hand(&m) {
                assert_eq!(out, m.encode_to_vec());
            } else {
                assert!(out.is_empty());
            }
        }
    }

    /// Holds `ours` to prost's reading of 5,000 random messages, which it
    /// must take where `by_hand` says they are its own (and leave to prost
    /// otherwise), and of 20,000 mutations of its own form, which it may
    /// leave to prost. Values compare by how they print (NaN is not equal
    /// to itself; -0.0 prints apart from 0.0).
    pub fn reads_as_prost<M: Message + Default + std::fmt::Debug>(
        seed: u64,
        make: impl Fn(&mut Rng) -> M,
        by_hand: impl Fn(&M) -> bool,
        ours: impl Fn(&[u8]) -> Option<M>,
    ) {
        let prost = |b: &[u8]| M::decode(b).ok().map(|m| format!("{m:?}"));
        let mut rng = Rng::new(seed);
        for _ in 0..5000 {
            let m = make(&mut rng);
            let bytes = m.encode_to_vec();
            match ours(&bytes) {
                Some(ours) => assert_eq!(Some(format!("{ours:?}")), prost(&bytes)),
                None => assert!(!by_hand(&m), "the canonical form: {m:?}"),
            }
        }
        let mut taken = 0;
        for _ in 0..20_000 {
            // Mutations of the hand-written form (the rest go to prost whole).
            let m = std::iter::repeat_with(|| make(&mut rng))
                .find(&by_hand)
                .expect("an endless generator");
            let mut bytes = m.encode_to_vec();
            rng.mutate(&mut bytes);
            if let Some(m) = ours(&bytes) {
                taken += 1;
                assert_eq!(Some(format!("{m:?}")), prost(&bytes), "{bytes:?}");
            }
        }
        // Some of them taken here, and others left to prost.
        assert!((1000..19_000).contains(&taken), "{taken}");
    }

    /// xorshift64*: the tests' own numbers, the same on every run.
    pub struct Rng(u64);

    impl Rng {
        pub fn new(seed: u64) -> Rng {
            Rng(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1)
        }

        pub fn next_u64(&mut self) -> u64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
        }

        pub fn below(&mut self, n: u64) -> u64 {
            self.next_u64() % n.max(1)
        }

        /// Roughly normal: a centred sum of four uniforms.
        pub fn normal(&mut self) -> f64 {
            (0..4)
                .map(|_| self.below(1 << 20) as f64 / f64::from(1 << 20))
                .sum::<f64>()
                - 2.0
        }

        /// Zeros (which prost leaves out), both signs, and extremes.
        pub fn value(&mut self) -> f64 {
            match self.below(6) {
                0 => 0.0,
                1 => -0.0,
                2 => f64::NAN,
                3 => 1e300,
                _ => self.normal() * 90.0,
            }
        }

        pub fn varint_value(&mut self) -> u64 {
            match self.below(4) {
                0 => 0,
                1 => u64::MAX,
                2 => self.below(300),
                _ => self.next_u64() >> self.below(64),
            }
        }

        /// Flips, drops, inserts or appends bytes, or cuts the message.
        pub fn mutate(&mut self, bytes: &mut Vec<u8>) {
            for _ in 0..=self.below(3) {
                let at = self.below(bytes.len() as u64 + 1) as usize;
                match self.below(5) {
                    0 if at < bytes.len() => bytes[at] ^= 1 << self.below(8),
                    1 if at < bytes.len() => drop(bytes.remove(at)),
                    2 => bytes.insert(at, self.below(256) as u8),
                    3 => bytes.truncate(at),
                    _ => bytes.extend_from_within(..at),
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn varint_lengths() {
        for (v, n) in [(0, 1), (127, 1), (128, 2), (16_383, 2), (16_384, 3)] {
            assert_eq!(varint_len(v), n, "{v}");
        }
        assert_eq!(varint_len(u64::MAX), 10);
    }

    #[test]
    fn a_field_is_read_once() {
        let mut seen = 0;
        assert!(once(&mut seen, 3).is_some());
        assert!(once(&mut seen, 3).is_none());
        assert!(once(&mut seen, 15).is_some());
        assert!(once(&mut seen, 16).is_none());
    }
}
