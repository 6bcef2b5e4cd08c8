//! What a live session shows its watchers: a [`Tap`] per session, into
//! which the session publishes each batch's accepted frames, its counts
//! and heading reports, and finally its end. Watchers read it at their
//! own pace ([`super::watch`]); the session never waits for them.
//!
//! The tap keeps every frame not yet stored and the last 2 s of the rest
//! (at most [`KEPT_FRAMES`] of those), and how far the session is
//! stored: a watcher that starts from older frames reads the stored ones
//! and goes on in the tap without a gap; a watcher that falls behind the
//! tap skips ahead.

use crate::kinematics::heading::JointHeading;
use crate::session::{SessionRecord, SessionStatus};
use crate::storage::StoredFrame;
use std::collections::{HashMap, VecDeque};
use std::sync::{Arc, Mutex, MutexGuard, Weak};
use tokio::sync::Notify;

/// Frame time a tap keeps behind its newest frame, durable or not.
pub const KEPT_US: i64 = 2_000_000;

/// Stored frames are let go beyond this many in the tap (2 s at
/// 1,000 Hz), whatever their time stamps say.
const KEPT_FRAMES: usize = 2_000;

/// A session's running counts, as its watchers see them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counts {
    pub accepted: u64,
    pub rejected: u64,
    pub duplicate: u64,
}

/// Where the session is.
#[derive(Clone, Debug)]
pub enum Phase {
    Live,
    /// The stream ended early; the session may be resumed. The record is
    /// its final save (`None` if that failed: read it from the store).
    Interrupted(Option<Arc<SessionRecord>>),
    /// Completed: the saved record, gait figures included.
    Completed(Arc<SessionRecord>),
}

/// What a tap holds; read under its lock.
#[derive(Debug)]
pub struct TapState {
    /// Every frame not yet stored and the last [`KEPT_US`] of the rest, in
    /// the order they were accepted.
    pub frames: VecDeque<StoredFrame>,
    /// The position of `frames[0]` among every frame this tap has held.
    pub base: u64,
    pub counts: Counts,
    pub heading: Option<[JointHeading; 6]>,
    /// Goes up with each heading report.
    pub heading_version: u64,
    /// Every frame with a seq up to this is stored.
    pub durable_seq: u64,
    pub phase: Phase,
    /// Fed by a relay of another server's watch, not by a session here.
    pub relayed: bool,
    /// A session streams here: from its open until it tells its end.
    pub streaming_here: bool,
}

impl TapState {
    /// The position after the newest frame.
    pub fn end(&self) -> u64 {
        self.base + self.frames.len() as u64
    }

    /// Where a watch of a live session without `from_seq` starts: the
    /// first frame of the last 2 s (position, seq).
    pub fn live_start(&self) -> Option<(u64, u64)> {
        if !matches!(self.phase, Phase::Live) {
            return None;
        }
        let newest = self.frames.back()?.timestamp_us;
        let i = self
            .frames
            .iter()
            .position(|f| newest - f.timestamp_us <= KEPT_US)?;
        Some((self.base + i as u64, self.frames[i].seq))
    }
}

/// One session's frames on their way to its watchers.
#[derive(Debug)]
pub struct Tap {
    state: Mutex<TapState>,
    /// Woken on every publish and at the end.
    pub changed: Notify,
    key: (String, String),
    taps: Taps,
}

impl Tap {
    pub fn lock(&self) -> MutexGuard<'_, TapState> {
        // A watcher or a session that panicked mid-update leaves frames
        // that are whole (each is pushed or popped at once).
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// A batch: its accepted frames, the counts after it, its heading
    /// report, how far the session is stored; stored frames older than
    /// 2 s are let go.
    pub fn publish(
        &self,
        fresh: &[StoredFrame],
        counts: Counts,
        heading: Option<&[JointHeading; 6]>,
        durable_seq: u64,
    ) {
        {
            let mut s = self.lock();
            s.frames.extend(fresh.iter().copied());
            s.counts = counts;
            if let Some(h) = heading {
                s.heading = Some(*h);
                s.heading_version += 1;
            }
            s.phase = Phase::Live;
            s.durable_seq = s.durable_seq.max(durable_seq);
            // From the front, amortized O(1) a frame: a durable frame goes
            // once it is 2 s older than the newest or the tap holds more
            // than KEPT_FRAMES; the unsaved ones (seqs only go up, so they
            // are the back) stay until they are stored.
            let newest = s.frames.back().map_or(i64::MIN, |f| f.timestamp_us);
            let mut dropped = 0;
            while let Some(f) = s.frames.front() {
                let stale = newest - f.timestamp_us > KEPT_US || s.frames.len() > KEPT_FRAMES;
                if f.seq > s.durable_seq || !stale {
                    break;
                }
                s.frames.pop_front();
                dropped += 1;
            }
            s.base += dropped;
        }
        self.changed.notify_waiters();
    }

    /// The session's stream here has ended: `record` is its final save.
    pub fn end(&self, status: SessionStatus, record: Option<SessionRecord>) {
        let mut s = self.lock();
        s.streaming_here = false;
        self.end_locked(s, status, record);
    }

    /// The end of a session streamed elsewhere, as a relay read it from the
    /// store. Nothing changes, and `false`, while a session streams here:
    /// it tells its own end, with figures the store may not hold yet.
    pub fn end_relayed(&self, status: SessionStatus, record: Option<SessionRecord>) -> bool {
        let s = self.lock();
        if s.streaming_here {
            return false;
        }
        self.end_locked(s, status, record);
        true
    }

    fn end_locked(
        &self,
        mut s: MutexGuard<'_, TapState>,
        status: SessionStatus,
        record: Option<SessionRecord>,
    ) {
        let record = record.map(Arc::new);
        if let Some(last) = record.as_ref().and_then(|r| r.state.gate.seen().last()) {
            // The final save stored every accepted frame.
            s.durable_seq = s.durable_seq.max(last);
        }
        s.phase = match (status, record) {
            (SessionStatus::Completed, Some(r)) => Phase::Completed(r),
            (_, r) => Phase::Interrupted(r),
        };
        drop(s);
        self.changed.notify_waiters();
    }

    /// A session starts (or resumes) streaming here.
    pub fn stream_here(&self) {
        let mut s = self.lock();
        s.phase = Phase::Live;
        s.streaming_here = true;
    }
}

/// A live session's side of its tap: the frames of the batch in hand,
/// and the end, told to the watchers however the session ends.
#[derive(Debug)]
pub struct Publisher {
    tap: Arc<Tap>,
    fresh: Vec<StoredFrame>,
    ended: bool,
}

impl Publisher {
    pub fn new(tap: Arc<Tap>) -> Publisher {
        Publisher {
            tap,
            fresh: Vec::new(),
            ended: false,
        }
    }

    /// An accepted frame of the batch in hand.
    pub fn push(&mut self, frame: StoredFrame) {
        self.fresh.push(frame);
    }

    /// The batch's end: see [`Tap::publish`].
    pub fn publish(
        &mut self,
        counts: Counts,
        heading: Option<&[JointHeading; 6]>,
        durable_seq: u64,
    ) {
        self.tap.publish(&self.fresh, counts, heading, durable_seq);
        self.fresh.clear();
    }

    /// The final save is done: `record` is what it saved. An interrupted
    /// session is told twice, at its save and with its figures; the second
    /// only amends the record, and only while no resume has taken the tap.
    pub fn end(&mut self, status: SessionStatus, record: SessionRecord) {
        if !self.ended {
            self.ended = true;
            self.tap.end(status, Some(record));
            return;
        }
        let mut s = self.tap.lock();
        if let Phase::Interrupted(Some(r)) = &mut s.phase
            && r.ended_at_us == record.ended_at_us
        {
            *r = Arc::new(record);
        }
    }
}

impl Drop for Publisher {
    /// A session that ends without its final save (it failed) is
    /// interrupted; its watchers read it from the store.
    fn drop(&mut self) {
        if !self.ended {
            self.tap.end(SessionStatus::Interrupted, None);
        }
    }
}

impl Drop for Tap {
    fn drop(&mut self) {
        let mut map = self.taps.lock();
        if map.get(&self.key).is_some_and(|w| w.strong_count() == 0) {
            map.remove(&self.key);
        }
    }
}

/// The taps of this server's sessions, by (clinic, session id). A tap
/// lives while its session streams or someone watches it.
#[derive(Clone, Debug, Default)]
pub struct Taps(Arc<Mutex<TapMap>>);

/// (clinic, session id) to the session's tap.
type TapMap = HashMap<(String, String), Weak<Tap>>;

impl Taps {
    fn lock(&self) -> MutexGuard<'_, TapMap> {
        self.0.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The tap of a session streaming here, or watched here.
    pub fn find(&self, tenant: &str, session_id: &str) -> Option<Arc<Tap>> {
        self.lock()
            .get(&(tenant.to_owned(), session_id.to_owned()))
            .and_then(Weak::upgrade)
    }

    /// The session's tap, made if there is none (`phase` is then the
    /// session's as the caller knows it).
    pub fn attach(
        &self,
        tenant: &str,
        session_id: &str,
        phase: impl FnOnce() -> Phase,
    ) -> Arc<Tap> {
        let key = (tenant.to_owned(), session_id.to_owned());
        let mut map = self.lock();
        if let Some(t) = map.get(&key).and_then(Weak::upgrade) {
            return t;
        }
        let tap = Arc::new(Tap {
            state: Mutex::new(TapState {
                frames: VecDeque::new(),
                base: 0,
                counts: Counts::default(),
                heading: None,
                heading_version: 0,
                durable_seq: 0,
                phase: phase(),
                relayed: false,
                streaming_here: false,
            }),
            changed: Notify::new(),
            key: key.clone(),
            taps: self.clone(),
        });
        map.insert(key, Arc::downgrade(&tap));
        tap
    }

    /// How many sessions have a tap here now.
    pub fn len(&self) -> usize {
        self.lock()
            .values()
            .filter(|w| w.strong_count() > 0)
            .count()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::FrameAngles;

    fn frame(seq: u64, ms: i64) -> StoredFrame {
        StoredFrame::new(seq, ms * 1000, &FrameAngles::default(), &[None; 7])
    }

    #[test]
    fn keeps_what_is_unsaved_and_the_last_two_seconds() {
        let taps = Taps::default();
        let tap = taps.attach("c", "s", || Phase::Live);
        let frames: Vec<_> = (1..=500).map(|i| frame(i, 10 * i as i64)).collect();
        // 5 s at 100 Hz, nothing stored: all 500 kept.
        tap.publish(&frames, Counts::default(), None, 0);
        let (base, kept) = {
            let s = tap.lock();
            (s.base, s.frames.len())
        };
        assert_eq!((base, kept), (0, 500));
        // Stored up to 400: the last 2 s (201 frames) kept, 300..=500.
        tap.publish(&[], Counts::default(), None, 400);
        let s = tap.lock();
        assert_eq!(s.frames.len(), 201);
        assert_eq!(s.frames[0].seq, 300);
        assert_eq!((s.base, s.end(), s.durable_seq), (299, 500, 400));
        drop(s);
        // Stored only up to 250 (a lower figure never counts): 2 s kept.
        tap.publish(&[], Counts::default(), None, 250);
        assert_eq!(tap.lock().durable_seq, 400);
        // Time stamps that stand still, all stored: KEPT_FRAMES kept.
        let same: Vec<_> = (501..=3000).map(|i| frame(i, 5000)).collect();
        tap.publish(&same, Counts::default(), None, 3000);
        let s = tap.lock();
        assert_eq!(s.frames.len(), KEPT_FRAMES);
        assert_eq!(s.frames.back().map(|f| f.seq), Some(3000));
    }

    #[test]
    fn a_tap_leaves_the_map_with_its_last_holder() {
        let taps = Taps::default();
        let a = taps.attach("c", "s", || Phase::Live);
        let b = taps.attach("c", "s", || unreachable!("found, not made"));
        assert!(Arc::ptr_eq(&a, &b));
        assert!(taps.find("other clinic", "s").is_none());
        drop(a);
        assert!(taps.find("c", "s").is_some());
        drop(b);
        assert!(taps.find("c", "s").is_none());
        assert!(taps.0.lock().unwrap().is_empty());
    }

    /// An interrupted session resumed here: its end is told by its own
    /// stream, with its figures, never by a relay that read the store
    /// while the figures were being computed; and the first stream's late
    /// figures do not bring back its interruption.
    #[test]
    fn a_session_streaming_here_tells_its_own_end() {
        let taps = Taps::default();
        let tap = taps.attach("c", "s", || Phase::Live);
        let record = |status, ended_at_us| SessionRecord {
            session_id: "s".into(),
            patient_id: "p".into(),
            calibration_id: "k".into(),
            label: String::new(),
            status,
            started_at_us: 1,
            ended_at_us: Some(ended_at_us),
            lease_expires_us: 0,
            frames_expired_at_us: None,
            state: Default::default(),
        };
        let mut first = Publisher::new(tap.clone());
        tap.stream_here();
        first.end(
            SessionStatus::Interrupted,
            record(SessionStatus::Interrupted, 10),
        );
        assert!(matches!(tap.lock().phase, Phase::Interrupted(Some(_))));

        let mut resumed = Publisher::new(tap.clone());
        tap.stream_here();
        let stale = record(SessionStatus::Completed, 20);
        assert!(!tap.end_relayed(SessionStatus::Completed, Some(stale)));
        first.end(
            SessionStatus::Interrupted,
            record(SessionStatus::Interrupted, 10),
        );
        assert!(matches!(tap.lock().phase, Phase::Live));

        resumed.end(
            SessionStatus::Completed,
            record(SessionStatus::Completed, 20),
        );
        assert!(matches!(&tap.lock().phase, Phase::Completed(r) if r.ended_at_us == Some(20)));
        drop((first, resumed));
        // Streamed elsewhere now: a relay's end counts.
        assert!(tap.end_relayed(SessionStatus::Interrupted, None));
    }
}
