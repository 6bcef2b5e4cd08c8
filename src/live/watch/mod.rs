//! One watcher of a session: what it is sent next. The stored frames from
//! where it asked to start, then the session's tap ([`super::tap`]) with
//! no gap and no duplicate (seqs only go up); frames at most one per
//! `1/max_rate_hz` of frame time; the heading reports, the counts and the
//! session's status; finally the summary. A watcher that falls behind the
//! tap skips ahead and counts what it skipped.

mod items;

pub use items::{Update, WatchError, WatchItem, WatchOptions};

use super::decimate::Decimator;
use super::tap::{Counts, Phase, Tap, TapState, Taps};
use crate::kinematics::heading::JointHeading;
use crate::session::{SessionRecord, SessionStatus};
use crate::storage::{Store, StoredFrame};
use std::collections::VecDeque;
use std::sync::Arc;
use std::time::Duration;
use tokio::time::Instant;

/// Frame time one update covers at most.
pub const UPDATE_SPAN_US: i64 = 100_000;

/// A watcher that keeps up sends at most one update this often (frames
/// wait for the next), which bounds its messages to 10 a second however
/// the gateway batches; one that is behind sends full updates at once.
/// Each message costs the transport about as much as a gateway's frame
/// (callgrind: `benches/watch-instructions.sh`), so this is what a
/// watcher costs the server: 50 ms made one per stream +18 %.
pub const PACE: Duration = Duration::from_millis(100);

/// How often a watcher waiting for frames to be stored looks again (it is
/// also woken by each batch).
const STORED_POLL: Duration = Duration::from_millis(250);

/// One watcher's place in a session.
pub struct Watcher {
    store: Store,
    record: Arc<SessionRecord>,
    /// The session's tap here; `None` for a completed session.
    tap: Option<Arc<Tap>>,
    options: WatchOptions,
    /// The lowest seq not yet sent (or passed over).
    next_seq: u64,
    /// The watcher's position in the tap, once it reads from it.
    cursor: Option<u64>,
    /// Stored frames read and not yet sent.
    backlog: VecDeque<StoredFrame>,
    /// Every stored frame before the tap's has been read.
    stored_done: bool,
    rate: Decimator,
    skipped: u64,
    heading_seen: u64,
    sent_status: Option<SessionStatus>,
    last_sent: Instant,
    interrupted_since: Option<Instant>,
    /// Every frame with a seq up to this is stored, as last known.
    durable_seq: u64,
}

impl Watcher {
    /// A watcher of `session_id` in `store`'s clinic: the session is read
    /// (a session of another clinic is not found, as a missing one),
    /// `from_seq` checked, the tap found or, for an interrupted session,
    /// made (a resume here then joins it).
    pub async fn open(
        store: &Store,
        taps: &Taps,
        session_id: &str,
        options: WatchOptions,
    ) -> Result<Watcher, WatchError> {
        let record = store
            .get_session(session_id)
            .await?
            .ok_or(WatchError::NotFound)?;
        if record.frames_expired_at_us.is_some() {
            return Err(WatchError::FramesExpired(session_id.to_owned()));
        }
        let tenant = store.tenant();
        let tap = match (taps.find(tenant, session_id), record.status) {
            (Some(t), _) => Some(t),
            (None, SessionStatus::Completed) => None,
            (None, SessionStatus::Interrupted) => Some(taps.attach(tenant, session_id, || {
                Phase::Interrupted(Some(Arc::new(record.clone())))
            })),
            (None, SessionStatus::Open) => match store.session_owner(session_id).await? {
                // Opening here this moment: its tap is about to be fed.
                Some(owner) if owner == store.server_id() => {
                    Some(taps.attach(tenant, session_id, || Phase::Live))
                }
                Some(owner) => {
                    return Err(WatchError::Elsewhere {
                        session_id: session_id.to_owned(),
                        owner,
                    });
                }
                // Its lease ran out since: interrupted.
                None => Some(taps.attach(tenant, session_id, || Phase::Interrupted(None))),
            },
        };
        let stored_last = record.state.gate.seen().last();
        let (live_last, start) = match &tap {
            Some(t) => {
                let s = t.lock();
                // A session saved as ended whose stream is still winding
                // down (its figures) starts from its first frame too.
                let live = record.status == SessionStatus::Open;
                (
                    s.frames.back().map(|f| f.seq),
                    live.then(|| s.live_start()).flatten(),
                )
            }
            None => (None, None),
        };
        // Only a completed session's frames are all known; a live or an
        // interrupted one may yet reach any seq.
        let next = stored_last.max(live_last).map_or(1, |l| l + 1);
        let ended = tap.is_none() && record.status == SessionStatus::Completed;
        let (next_seq, cursor) = match (options.from_seq, start) {
            (Some(from), _) if ended && from > next => {
                return Err(WatchError::OutOfRange {
                    from_seq: from,
                    next,
                });
            }
            (Some(from), _) => (from, None),
            (None, Some((position, seq))) => (seq, Some(position)),
            (None, None) => (0, None),
        };
        Ok(Watcher {
            store: store.clone(),
            record: Arc::new(record),
            tap,
            options,
            next_seq,
            cursor,
            backlog: VecDeque::new(),
            stored_done: false,
            rate: Decimator::new(options.max_rate_hz),
            skipped: 0,
            heading_seen: 0,
            sent_status: None,
            last_sent: Instant::now(),
            interrupted_since: None,
            durable_seq: stored_last.unwrap_or(0),
        })
    }

    pub fn record(&self) -> &SessionRecord {
        &self.record
    }

    /// Whether the session is interrupted here now (its watchers wait for
    /// a resume, which may come on another server).
    pub fn waits_for_resume(&self) -> bool {
        self.tap
            .as_ref()
            .is_some_and(|t| matches!(t.lock().phase, Phase::Interrupted(_)))
    }

    /// The next item; after a [`WatchItem::Summary`] there is none.
    pub async fn next(&mut self) -> Result<WatchItem, WatchError> {
        loop {
            if !self.backlog.is_empty() {
                let mut frames = Vec::new();
                while let Some(&f) = self.backlog.front() {
                    if !self.take(&mut frames, &f) {
                        break;
                    }
                    self.backlog.pop_front();
                }
                if !frames.is_empty() {
                    let status = self.sent_status.unwrap_or(self.record.status);
                    return Ok(self.update(frames, None, None, status));
                }
                continue;
            }
            let Some(tap) = self.tap.clone() else {
                if self.read_stored(u64::MAX).await? {
                    continue;
                }
                return Ok(WatchItem::Summary(self.record.clone()));
            };
            let changed = tap.changed.notified();
            tokio::pin!(changed);
            changed.as_mut().enable();
            let step = self.look(&tap.lock());
            match step {
                Step::Send(item) => return Ok(item),
                Step::ReadStored { before } => {
                    self.read_stored(before).await?;
                }
                Step::Ended(Some(record)) => return Ok(WatchItem::Summary(record)),
                Step::Ended(None) => {
                    let record = self
                        .store
                        .get_session(&self.record.session_id)
                        .await?
                        .ok_or(WatchError::NotFound)?;
                    return Ok(WatchItem::Summary(Arc::new(record)));
                }
                Step::Wait(until) => {
                    tokio::select! {
                        _ = changed => {}
                        _ = tokio::time::sleep_until(until) => {}
                    }
                }
                Step::Pause(until) => tokio::time::sleep_until(until).await,
            }
        }
    }

    /// What to do next, from the tap as it is.
    fn look(&mut self, s: &TapState) -> Step {
        // A part-filled update waits for the pace; a full one (a watcher
        // behind by 100 ms of frames or more) goes at once.
        if self.sent_status == Some(SessionStatus::Open)
            && matches!(s.phase, Phase::Live)
            && self.last_sent.elapsed() < PACE
            && !self.behind(s)
        {
            return Step::Pause(self.last_sent + PACE);
        }
        let status = match &s.phase {
            Phase::Live => SessionStatus::Open,
            Phase::Interrupted(_) => SessionStatus::Interrupted,
            Phase::Completed(_) => SessionStatus::Completed,
        };
        // Every frame before the tap's first is stored: those from
        // `next_seq` on are read first. Frames of the tap already sent are
        // passed over by seq.
        self.durable_seq = self.durable_seq.max(s.durable_seq);
        let cursor = match (self.cursor, s.frames.front()) {
            (Some(c), _) => c,
            // Stored: read them. Not yet: wait for their checkpoint (the
            // session holds them until then).
            (None, Some(first)) if first.seq > self.next_seq => {
                if self.next_seq > self.durable_seq {
                    return Step::Wait(Instant::now() + STORED_POLL);
                }
                return Step::ReadStored {
                    before: first.seq.min(self.durable_seq + 1),
                };
            }
            (None, None) if !self.stored_done => return Step::ReadStored { before: u64::MAX },
            (None, _) => s.base,
        };
        let mut cursor = cursor;
        if cursor < s.base && self.options.backfill {
            // What it lost from the tap is stored: read it from there.
            self.cursor = None;
            return Step::ReadStored {
                before: s.frames.front().map_or(u64::MAX, |f| f.seq),
            };
        }
        if cursor < s.base {
            self.skipped += s.base - cursor;
            cursor = s.base;
        }
        let mut frames = Vec::new();
        let from = (cursor - s.base) as usize;
        let mut gap = None;
        for f in s.frames.range(from..) {
            // Seqs missing in the tap that may be stored (a session resumed
            // here after its first server stored frames it had not yet
            // relayed): read from the store first, after what is taken.
            if f.seq > self.next_seq && self.next_seq <= self.durable_seq {
                gap = Some(f.seq);
                break;
            }
            if !self.take(&mut frames, f) {
                break;
            }
            cursor += 1;
        }
        self.cursor = Some(cursor);
        if let Some(before) = gap
            && frames.is_empty()
        {
            return Step::ReadStored { before };
        }
        // A tap with a heading has a version above 0: the first look sends it.
        let heading = (s.heading_version > self.heading_seen)
            .then_some(s.heading)
            .flatten();
        let news = !frames.is_empty()
            || heading.is_some()
            || self.sent_status != Some(status)
            || self.last_sent.elapsed() >= self.options.heartbeat;
        if news {
            self.heading_seen = s.heading_version;
            return Step::Send(self.update(frames, heading, Some(s.counts), status));
        }
        let heartbeat = self.last_sent + self.options.heartbeat;
        match &s.phase {
            Phase::Live => {
                self.interrupted_since = None;
                Step::Wait(heartbeat)
            }
            Phase::Completed(r) => Step::Ended(Some(r.clone())),
            Phase::Interrupted(r) => {
                let since = *self.interrupted_since.get_or_insert_with(Instant::now);
                let deadline = since + self.options.resume_wait;
                if Instant::now() >= deadline {
                    Step::Ended(r.clone())
                } else {
                    Step::Wait(heartbeat.min(deadline))
                }
            }
        }
    }

    /// Whether the tap holds an update's span of frames past the cursor.
    fn behind(&self, s: &TapState) -> bool {
        let from = self.cursor.map_or(0, |c| c.saturating_sub(s.base)) as usize;
        match (s.frames.get(from), s.frames.back()) {
            (Some(a), Some(z)) => z.timestamp_us - a.timestamp_us >= UPDATE_SPAN_US,
            _ => false,
        }
    }

    /// Takes `f` into the update being made unless it is a seq already
    /// passed or left out by the rate; false when the update is full (then
    /// `f` is for the next one).
    fn take(&mut self, frames: &mut Vec<StoredFrame>, f: &StoredFrame) -> bool {
        if let Some(first) = frames.first()
            && f.timestamp_us - first.timestamp_us >= UPDATE_SPAN_US
        {
            return false;
        }
        if f.seq >= self.next_seq {
            self.next_seq = f.seq + 1;
            if self.rate.keep(f.timestamp_us) {
                frames.push(*f);
            }
        }
        true
    }

    /// Reads the next stored frames before `before` into the backlog;
    /// false if there are none (then the stored part is done).
    async fn read_stored(&mut self, before: u64) -> Result<bool, WatchError> {
        if self.next_seq < before {
            let frames = self
                .store
                .load_frames_from(&self.record.session_id, self.next_seq, before)
                .await?;
            if !frames.is_empty() {
                self.backlog.extend(frames);
                return Ok(true);
            }
        }
        if before == u64::MAX {
            self.stored_done = true;
        } else {
            self.next_seq = self.next_seq.max(before);
        }
        Ok(false)
    }

    fn update(
        &mut self,
        frames: Vec<StoredFrame>,
        heading: Option<[JointHeading; 6]>,
        counts: Option<Counts>,
        status: SessionStatus,
    ) -> WatchItem {
        self.last_sent = Instant::now();
        self.sent_status = Some(status);
        let s = &self.record.state;
        WatchItem::Update(Box::new(Update {
            frames,
            heading,
            counts: counts.unwrap_or(Counts {
                accepted: s.accepted,
                rejected: s.rejected,
                duplicate: s.duplicate,
            }),
            skipped: self.skipped,
            status,
            durable_seq: self.durable_seq,
        }))
    }
}

/// What [`Watcher::look`] found to do.
enum Step {
    Send(WatchItem),
    /// Read the stored frames from `next_seq` up to this seq first.
    ReadStored {
        before: u64,
    },
    /// The session ended; its record (`None`: read it from the store).
    Ended(Option<Arc<SessionRecord>>),
    Wait(Instant),
    /// Sleep until then, whatever the tap does.
    Pause(Instant),
}
