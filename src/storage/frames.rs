//! A session's accepted frames, stored in chunks: per frame its `seq`, time
//! stamp, 18 angles and the two shanks' `q_GB` (for gait events), little
//! endian, `NaN` where a joint or sensor was missing. 120 bytes a frame.

use super::{Result, StorageError, Store};
use crate::kinematics::{FrameAngles, Quat, Segment};
use sqlx::Row;

pub const FRAME_BYTES: usize = 8 + 8 + 18 * 4 + 2 * 4 * 4;

/// One stored frame, held as it is stored (`f32`, `NaN` where missing), so
/// that a live session's unsaved frames take [`FRAME_BYTES`] each in memory
/// too. Two frames are equal when their stored bytes are.
#[derive(Clone, Copy, Debug)]
pub struct StoredFrame {
    pub seq: u64,
    pub timestamp_us: i64,
    /// Each joint's three angles, degrees.
    angles: [[f32; 3]; 6],
    /// Left and right shank `q_GB` (w, x, y, z).
    shanks: [[f32; 4]; 2],
}

impl PartialEq for StoredFrame {
    fn eq(&self, other: &Self) -> bool {
        let bits = |f: &StoredFrame| {
            let mut v = [0u32; 26];
            for (b, x) in v
                .iter_mut()
                .zip(f.angles.iter().flatten().chain(f.shanks.iter().flatten()))
            {
                *b = x.to_bits();
            }
            v
        };
        (self.seq, self.timestamp_us, bits(self)) == (other.seq, other.timestamp_us, bits(other))
    }
}

impl StoredFrame {
    pub fn new(
        seq: u64,
        timestamp_us: i64,
        angles: &FrameAngles,
        segments: &[Option<Quat>; 7],
    ) -> StoredFrame {
        let shank = |s: Segment| {
            segments[s.index()].map_or([f32::NAN; 4], |q| {
                [q.w as f32, q.i as f32, q.j as f32, q.k as f32]
            })
        };
        StoredFrame {
            seq,
            timestamp_us,
            angles: angles
                .joints
                .map(|j| j.map_or([f32::NAN; 3], |a| a.map(|v| v as f32))),
            shanks: [shank(Segment::LeftShank), shank(Segment::RightShank)],
        }
    }

    /// The 18 angles; a joint with any angle missing is missing.
    pub fn angles(&self) -> FrameAngles {
        FrameAngles {
            joints: self.angles.map(|a| {
                let a = a.map(f64::from);
                a.iter().all(|v| v.is_finite()).then_some(a)
            }),
        }
    }

    /// Left and right shank `q_GB`.
    pub fn shanks(&self) -> [Option<Quat>; 2] {
        self.shanks.map(|c| {
            let c = c.map(f64::from);
            c.iter()
                .all(|v| v.is_finite())
                .then(|| Quat::new_normalize(nalgebra::Quaternion::new(c[0], c[1], c[2], c[3])))
        })
    }

    pub fn encode(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.seq.to_le_bytes());
        out.extend_from_slice(&self.timestamp_us.to_le_bytes());
        for v in self
            .angles
            .iter()
            .flatten()
            .chain(self.shanks.iter().flatten())
        {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }

    /// Decodes a chunk; `None` if its length is not whole frames.
    pub fn decode_all(bytes: &[u8]) -> Option<Vec<StoredFrame>> {
        if !bytes.len().is_multiple_of(FRAME_BYTES) {
            return None;
        }
        let f32_at =
            |b: &[u8], i: usize| f32::from_le_bytes(b[i..i + 4].try_into().expect("4 bytes"));
        Some(
            bytes
                .chunks_exact(FRAME_BYTES)
                .map(|b| StoredFrame {
                    seq: u64::from_le_bytes(b[0..8].try_into().expect("8 bytes")),
                    timestamp_us: i64::from_le_bytes(b[8..16].try_into().expect("8 bytes")),
                    angles: std::array::from_fn(|j| {
                        std::array::from_fn(|k| f32_at(b, 16 + 4 * (3 * j + k)))
                    }),
                    shanks: std::array::from_fn(|s| {
                        std::array::from_fn(|k| f32_at(b, 88 + 4 * (4 * s + k)))
                    }),
                })
                .collect(),
        )
    }
}

/// Chunks of frames (each up to a checkpoint's frames) that erasure and
/// retention delete per transaction: short, so other writers wait little.
pub(super) const CHUNKS_PER_DELETE: i64 = 64;

/// The frames in the chunks a `DELETE … RETURNING frame_count` deleted.
pub(super) fn deleted_frames(rows: &[sqlx::any::AnyRow]) -> Result<u64> {
    rows.iter()
        .map(|r| Ok(sqlx::Row::try_get::<i64, _>(r, 0)? as u64))
        .sum()
}

impl Store {
    /// Every stored frame of a session, in `seq` order.
    pub async fn load_frames(&self, session_id: &str) -> Result<Vec<StoredFrame>> {
        self.load_frames_tail(session_id, usize::MAX).await
    }

    /// The stored frames with `from_seq <= seq < before_seq` of the one
    /// chunk that holds `from_seq` (or the first chunk after it), in `seq`
    /// order: a page of at most one chunk (`checkpoint_frames`). Empty
    /// when no stored frame is in the range.
    pub async fn load_frames_from(
        &self,
        session_id: &str,
        from_seq: u64,
        before_seq: u64,
    ) -> Result<Vec<StoredFrame>> {
        let from = i64::try_from(from_seq).unwrap_or(i64::MAX);
        let row = sqlx::query(
            "SELECT data FROM session_frames WHERE tenant_id = $1 AND session_id = $2 AND first_seq >= \
             COALESCE((SELECT MAX(first_seq) FROM session_frames WHERE tenant_id = $1 AND session_id = $2 \
             AND first_seq <= $3), $3) ORDER BY first_seq LIMIT 2",
        )
        .bind(&self.tenant)
        .bind(session_id)
        .bind(from)
        .fetch_all(&self.pool)
        .await?;
        let mut out = Vec::new();
        // The chunk holding `from_seq` may end before it: then the next.
        for r in row {
            let data: Vec<u8> = r.try_get(0)?;
            let frames = StoredFrame::decode_all(&data).ok_or_else(|| StorageError::Corrupt {
                what: "session frames",
                id: session_id.to_owned(),
                reason: format!("{} bytes is not a whole number of frames", data.len()),
            })?;
            out.extend(
                frames
                    .into_iter()
                    .filter(|f| f.seq >= from_seq && f.seq < before_seq),
            );
            if !out.is_empty() {
                break;
            }
        }
        Ok(out)
    }

    /// The last whole chunks of a session holding at least `at_least`
    /// frames (all of them if fewer), in `seq` order.
    pub async fn load_frames_tail(
        &self,
        session_id: &str,
        at_least: usize,
    ) -> Result<Vec<StoredFrame>> {
        let counts = sqlx::query(
            "SELECT first_seq, frame_count FROM session_frames WHERE tenant_id = $1 AND session_id = $2 ORDER BY first_seq DESC",
        )
        .bind(&self.tenant)
        .bind(session_id)
        .fetch_all(&self.pool)
        .await?;
        let (mut from, mut total) = (i64::MIN, 0usize);
        for r in &counts {
            if total >= at_least {
                break;
            }
            from = r.try_get(0)?;
            total += r.try_get::<i64, _>(1)?.max(0) as usize;
        }
        let rows = sqlx::query(
            "SELECT data FROM session_frames WHERE tenant_id = $1 AND session_id = $2 AND first_seq >= $3 ORDER BY first_seq",
        )
        .bind(&self.tenant)
        .bind(session_id)
        .bind(from)
        .fetch_all(&self.pool)
        .await?;
        let mut out = Vec::with_capacity(total);
        for r in rows {
            let data: Vec<u8> = r.try_get(0)?;
            out.extend(
                StoredFrame::decode_all(&data).ok_or_else(|| StorageError::Corrupt {
                    what: "session frames",
                    id: session_id.to_owned(),
                    reason: format!("{} bytes is not a whole number of frames", data.len()),
                })?,
            );
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_with_missing_parts() {
        let mut angles = FrameAngles::default();
        angles.joints[2] = Some([10.5, -2.25, 3.0]);
        let q = Quat::from_euler_angles(0.1, 0.2, 0.3);
        let mut segments = [None; 7];
        segments[Segment::RightShank.index()] = Some(q);
        let f = StoredFrame::new(42, -7, &angles, &segments);
        let mut bytes = Vec::new();
        f.encode(&mut bytes);
        f.encode(&mut bytes);
        assert_eq!(bytes.len(), 2 * FRAME_BYTES);
        let back = StoredFrame::decode_all(&bytes).unwrap();
        assert_eq!(back, [f, f]);
        assert_eq!((back[0].seq, back[0].timestamp_us), (42, -7));
        assert_eq!(back[0].angles().joints[2], Some([10.5, -2.25, 3.0]));
        assert_eq!(back[0].angles().joints[0], None);
        assert_eq!(back[0].shanks()[0], None);
        assert!(back[0].shanks()[1].unwrap().angle_to(&q) < 1e-6);
        assert!(StoredFrame::decode_all(&bytes[1..]).is_none());
    }

    /// A live session's unsaved frames take what they will on disk, which
    /// is what README.md's memory bound of `--max-unsaved-frames` counts.
    #[test]
    fn a_frame_in_memory_takes_its_stored_size() {
        assert_eq!(FRAME_BYTES, 120);
        assert_eq!(std::mem::size_of::<StoredFrame>(), FRAME_BYTES);
    }
}
