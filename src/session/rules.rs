//! The rules a frame stream follows, independent of the wire: sequence
//! numbers (duplicates dropped, lower ones rejected), quaternion validation,
//! and the running summary of a joint-angle session. Pure: no I/O.

use crate::kinematics::rotation::unit_quaternion;
use crate::kinematics::stats::AngleStats;
use crate::kinematics::{FrameAngles, SEGMENTS, SensorFrame, StreamSolver};

/// A frame as it arrives: sequence number, time stamp and, per segment in
/// [`SEGMENTS`] order, the four components of `q_GS` (`None`: no sensor).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RawFrame {
    pub seq: u64,
    pub timestamp_us: i64,
    pub quaternions: [Option<[f64; 4]>; 7],
}

/// The sequence numbers accepted so far, as sorted, disjoint inclusive
/// ranges (a gap-free stream is one range).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct SeqSet {
    /// Every range but the last, in order.
    done: Vec<(u64, u64)>,
    /// The last range, held apart so that a frame's seq is checked and
    /// added without touching the heap (a cache miss per frame at
    /// thousands of streams).
    tail: Option<(u64, u64)>,
}

impl SeqSet {
    pub fn from_ranges(mut ranges: Vec<(u64, u64)>) -> SeqSet {
        ranges.sort_unstable();
        let tail = ranges.pop();
        SeqSet { done: ranges, tail }
    }

    pub fn ranges(&self) -> Vec<(u64, u64)> {
        self.done.iter().copied().chain(self.tail).collect()
    }

    pub fn last(&self) -> Option<u64> {
        self.tail.map(|r| r.1)
    }

    pub fn contains(&self, seq: u64) -> bool {
        match self.tail {
            None => false,
            Some((_, hi)) if seq > hi => false,
            Some((lo, _)) if seq >= lo => true,
            Some(_) => {
                let i = self.done.partition_point(|r| r.1 < seq);
                self.done.get(i).is_some_and(|r| r.0 <= seq)
            }
        }
    }

    /// Adds a number above every one held.
    fn push(&mut self, seq: u64) {
        match &mut self.tail {
            Some(r) if r.1 + 1 == seq => r.1 = seq,
            tail => {
                if let Some(t) = tail.replace((seq, seq)) {
                    self.done.push(t);
                }
            }
        }
    }
}

/// What becomes of one frame.
// Returned by value on the per-frame path: boxing the frame would allocate
// for every frame, which is what the size difference would cost to avoid.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug, PartialEq)]
pub enum Admission {
    Accept(SensorFrame),
    /// Its `seq` was accepted before (a resend): dropped, counted.
    Duplicate,
    /// Not usable; the reason names the problem.
    Reject(String),
}

/// The per-stream frame rules.
#[derive(Clone, Debug, Default)]
pub struct FrameGate {
    seen: SeqSet,
}

impl FrameGate {
    pub fn resume(seen: SeqSet) -> FrameGate {
        FrameGate { seen }
    }

    pub fn seen(&self) -> &SeqSet {
        &self.seen
    }

    pub fn admit(&mut self, raw: &RawFrame) -> Admission {
        if self.seen.contains(raw.seq) {
            return Admission::Duplicate;
        }
        if let Some(last) = self.seen.last()
            && raw.seq < last
        {
            return Admission::Reject(format!(
                "seq {} is lower than the last accepted seq {last}",
                raw.seq
            ));
        }
        let mut frame = SensorFrame::default();
        for seg in SEGMENTS {
            if let Some([w, x, y, z]) = raw.quaternions[seg.index()] {
                match unit_quaternion(w, x, y, z) {
                    Ok(q) => frame.orientations[seg.index()] = Some(q),
                    Err(e) => return Admission::Reject(format!("{}: {e}", seg.name())),
                }
            }
        }
        self.seen.push(raw.seq);
        Admission::Accept(frame)
    }
}

/// The counts and statistics of a joint-angle session: everything its
/// summary says, and everything needed to resume it.
#[derive(Clone, Debug, Default)]
pub struct SessionState {
    pub gate: FrameGate,
    pub accepted: u64,
    pub rejected: u64,
    pub duplicate: u64,
    pub first_timestamp_us: Option<i64>,
    pub last_timestamp_us: Option<i64>,
    pub stats: AngleStats,
    /// Gait figures (or repetitions) of the whole session, computed when
    /// it ends from its stored frames.
    pub figures: Option<crate::kinematics::gait::SessionFigures>,
    /// Walking calibrations: every joint's heading correction at the last
    /// save.
    pub heading: Option<[crate::kinematics::heading::JointHeading; 6]>,
    /// The exercise the session was started for (`None`: detected).
    pub exercise: Option<crate::kinematics::gait::Exercise>,
    /// Why the figures are not what the exercise asked for: its movement
    /// contradicted it.
    pub exercise_mismatch: Option<String>,
}

/// One frame's result in a session.
// Per frame, by value: boxing would allocate for every frame.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug, PartialEq)]
pub enum FrameOutcome {
    /// The angles, and the segment orientations `q_GB` behind them.
    Angles(FrameAngles, [Option<crate::kinematics::Quat>; 7]),
    Duplicate,
    Rejected(String),
}

impl SessionState {
    pub fn ingest(&mut self, solver: &mut StreamSolver, raw: &RawFrame) -> FrameOutcome {
        match self.gate.admit(raw) {
            Admission::Accept(frame) => {
                let (segments, angles) = solver.solve(raw.timestamp_us as f64 / 1e6, &frame);
                self.accepted += 1;
                self.stats.push(&angles);
                let t = raw.timestamp_us;
                self.first_timestamp_us = Some(self.first_timestamp_us.map_or(t, |f| f.min(t)));
                self.last_timestamp_us = Some(self.last_timestamp_us.map_or(t, |l| l.max(t)));
                FrameOutcome::Angles(angles, segments)
            }
            Admission::Duplicate => {
                self.duplicate += 1;
                FrameOutcome::Duplicate
            }
            Admission::Reject(reason) => {
                self.rejected += 1;
                FrameOutcome::Rejected(reason)
            }
        }
    }

    /// Seconds from the first to the last accepted frame.
    pub fn duration_s(&self) -> f64 {
        match (self.first_timestamp_us, self.last_timestamp_us) {
            (Some(a), Some(b)) => (b - a) as f64 / 1e6,
            _ => 0.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn raw(seq: u64) -> RawFrame {
        RawFrame {
            seq,
            timestamp_us: seq as i64 * 10_000,
            quaternions: [Some([1.0, 0.0, 0.0, 0.0]); 7],
        }
    }

    #[test]
    fn sequence_rules() {
        let mut g = FrameGate::default();
        assert!(matches!(g.admit(&raw(5)), Admission::Accept(_)));
        assert_eq!(g.admit(&raw(5)), Admission::Duplicate);
        assert!(matches!(g.admit(&raw(7)), Admission::Accept(_)));
        assert_eq!(
            g.admit(&raw(6)),
            Admission::Reject("seq 6 is lower than the last accepted seq 7".into())
        );
        assert_eq!(
            g.admit(&raw(5)),
            Admission::Duplicate,
            "older resends are duplicates too"
        );
        assert!(matches!(g.admit(&raw(8)), Admission::Accept(_)));
        assert_eq!(g.seen().ranges(), &[(5, 5), (7, 8)]);
    }

    #[test]
    fn a_rejected_seq_is_not_marked_seen() {
        let mut g = FrameGate::default();
        let mut bad = raw(1);
        bad.quaternions[3] = Some([0.0, 0.0, 0.0, 0.0]);
        assert_eq!(
            g.admit(&bad),
            Admission::Reject("left_shank: the quaternion is zero".into())
        );
        assert!(matches!(g.admit(&raw(1)), Admission::Accept(_)));
        let mut bad = raw(2);
        bad.quaternions[0] = Some([1.2, 0.0, 0.0, 0.0]);
        assert!(
            matches!(g.admit(&bad), Admission::Reject(r) if r.starts_with("pelvis: the norm is 1.2000"))
        );
        let mut bad = raw(2);
        bad.quaternions[6] = Some([f64::INFINITY, 0.0, 0.0, 0.0]);
        assert!(matches!(g.admit(&bad), Admission::Reject(r) if r.contains("right_foot")));
        let mut near = raw(2);
        near.quaternions[6] = Some([0.995, 0.0, 0.0, 0.0]);
        assert!(
            matches!(g.admit(&near), Admission::Accept(f) if (f.orientations[6].unwrap().w - 1.0).abs() < 1e-15)
        );
    }

    #[test]
    fn seq_set_agrees_with_a_plain_set() {
        // Increasing seqs with gaps of 0 to 2, checked at every step against
        // a BTreeSet, and through its ranges as a resumed session reads them.
        let mut s = SeqSet::default();
        let mut plain = std::collections::BTreeSet::new();
        let mut x = 0x2545_f491_u64;
        let mut seq = 0;
        for _ in 0..300 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            seq += 1 + x % 3;
            s.push(seq);
            plain.insert(seq);
            let resumed = SeqSet::from_ranges(s.ranges());
            assert_eq!(resumed, s);
            for n in 0..=seq + 2 {
                assert_eq!(s.contains(n), plain.contains(&n), "{n}");
            }
            assert_eq!(s.last(), Some(seq));
        }
    }

    #[test]
    fn seq_set_contains() {
        let s = SeqSet::from_ranges(vec![(10, 20), (1, 3)]);
        for (n, want) in [
            (0, false),
            (1, true),
            (3, true),
            (4, false),
            (10, true),
            (20, true),
            (21, false),
        ] {
            assert_eq!(s.contains(n), want, "{n}");
        }
        assert_eq!(s.last(), Some(20));
    }
}
