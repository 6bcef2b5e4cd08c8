//! A session's accepted frames, stored in chunks: per frame its `seq`, time
//! stamp, 18 angles and the two shanks' `q_GB` (for gait events), little
//! endian, `NaN` where a joint or sensor was missing. 128 bytes a frame.

use super::{Result, StorageError, Store};
use crate::kinematics::{FrameAngles, Quat, Segment};
use sqlx::Row;

pub const FRAME_BYTES: usize = 8 + 8 + 18 * 4 + 2 * 4 * 4;

/// One stored frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StoredFrame {
    pub seq: u64,
    pub timestamp_us: i64,
    pub angles: FrameAngles,
    /// Left and right shank `q_GB`.
    pub shanks: [Option<Quat>; 2],
}

impl StoredFrame {
    pub fn new(
        seq: u64,
        timestamp_us: i64,
        angles: FrameAngles,
        segments: &[Option<Quat>; 7],
    ) -> StoredFrame {
        StoredFrame {
            seq,
            timestamp_us,
            angles,
            shanks: [
                segments[Segment::LeftShank.index()],
                segments[Segment::RightShank.index()],
            ],
        }
    }

    pub fn encode(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.seq.to_le_bytes());
        out.extend_from_slice(&self.timestamp_us.to_le_bytes());
        for j in &self.angles.joints {
            for k in 0..3 {
                let v = j.map_or(f32::NAN, |a| a[k] as f32);
                out.extend_from_slice(&v.to_le_bytes());
            }
        }
        for q in &self.shanks {
            let c = q.map_or([f32::NAN; 4], |q| {
                [q.w as f32, q.i as f32, q.j as f32, q.k as f32]
            });
            for v in c {
                out.extend_from_slice(&v.to_le_bytes());
            }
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
                .map(|b| {
                    let seq = u64::from_le_bytes(b[0..8].try_into().expect("8 bytes"));
                    let timestamp_us = i64::from_le_bytes(b[8..16].try_into().expect("8 bytes"));
                    let mut angles = FrameAngles::default();
                    for (j, joint) in angles.joints.iter_mut().enumerate() {
                        let a = [0, 1, 2].map(|k| f64::from(f32_at(b, 16 + 4 * (3 * j + k))));
                        *joint = a.iter().all(|v| v.is_finite()).then_some(a);
                    }
                    let shanks = [0, 1].map(|s| {
                        let c = [0, 1, 2, 3].map(|k| f64::from(f32_at(b, 88 + 4 * (4 * s + k))));
                        c.iter().all(|v| v.is_finite()).then(|| {
                            Quat::new_normalize(nalgebra::Quaternion::new(c[0], c[1], c[2], c[3]))
                        })
                    });
                    StoredFrame {
                        seq,
                        timestamp_us,
                        angles,
                        shanks,
                    }
                })
                .collect(),
        )
    }
}

impl Store {
    /// Every stored frame of a session, in `seq` order.
    pub async fn load_frames(&self, session_id: &str) -> Result<Vec<StoredFrame>> {
        self.load_frames_tail(session_id, usize::MAX).await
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
        let f = StoredFrame {
            seq: 42,
            timestamp_us: -7,
            angles,
            shanks: [None, Some(q)],
        };
        let mut bytes = Vec::new();
        f.encode(&mut bytes);
        f.encode(&mut bytes);
        assert_eq!(bytes.len(), 2 * FRAME_BYTES);
        let back = StoredFrame::decode_all(&bytes).unwrap();
        assert_eq!(back.len(), 2);
        assert_eq!((back[0].seq, back[0].timestamp_us), (42, -7));
        assert_eq!(back[0].angles.joints[2], Some([10.5, -2.25, 3.0]));
        assert_eq!(back[0].angles.joints[0], None);
        assert_eq!(back[0].shanks[0], None);
        assert!(back[0].shanks[1].unwrap().angle_to(&q) < 1e-6);
        assert!(StoredFrame::decode_all(&bytes[1..]).is_none());
    }
}
