//! A session while it streams: how it opens or resumes (`open`), each
//! frame through the rules and the solver, checkpoints in the background,
//! the leases that hold it (`lease`), and the final save with the gait
//! figures. The transport decides when a session ends; this decides what
//! is saved. Above the storage; no protobuf.

mod decimate;
mod figures;
mod lease;
pub mod open;
pub mod retention;
pub mod tap;
pub mod watch;

use crate::kinematics::{FrameAngles, StreamSolver};
use crate::session::{FrameOutcome, RawFrame, SessionRecord, SessionStatus};
use crate::storage::{
    Action, AuditEvent, CheckpointResult, CheckpointWriter, PendingCheckpoint, StorageError, Store,
    StoredFrame,
};
use crate::sys::clock::{Clock, now_us};
use crate::sys::metrics::Metrics;
use lease::{LiveSet, Registered, Renewer, renew_leases};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tap::{Counts, Phase, Publisher, Taps};
use tokio::sync::Semaphore;
use tracing::{Span, info, warn};

/// What every live session of a server shares: the checkpoint writer and
/// the turns for computing the figures of ending sessions.
#[derive(Clone, Debug)]
pub struct Sessions {
    checkpoints: CheckpointWriter,
    /// Renews the leases of this server's live sessions until dropped.
    _renewer: Arc<Renewer>,
    /// The sessions streaming here now: only their leases are renewed.
    live: LiveSet,
    /// One turn per core for the gait figures of ending sessions.
    figures: Arc<Semaphore>,
    limits: Limits,
    /// What this server's sessions show their watchers.
    taps: Taps,
    /// What sessions are dated by.
    clock: Clock,
}

/// When a live session checkpoints, and how much it may hold unsaved.
#[derive(Clone, Copy, Debug)]
pub struct Limits {
    /// A checkpoint at least this often while frames arrive.
    pub checkpoint_every: Duration,
    /// A checkpoint as soon as this many frames are unsaved (also the
    /// largest stored chunk).
    pub checkpoint_frames: usize,
    /// While the database fails, a stream goes on answering until this
    /// many accepted frames are unsaved; then it ends with UNAVAILABLE.
    pub max_unsaved_frames: usize,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            checkpoint_every: Duration::from_secs(5),
            checkpoint_frames: 8192,
            // Five minutes at 100 Hz, 3.6 MB (120 bytes a frame).
            max_unsaved_frames: 30_000,
        }
    }
}

impl Sessions {
    /// Must run inside a Tokio runtime: it starts the checkpoint writer on
    /// `store`'s database, and the task that renews leases and says where
    /// this server is (`advertise`: its address for other servers).
    pub fn start(
        store: Store,
        metrics: Arc<Metrics>,
        limits: Limits,
        advertise: Option<String>,
        clock: Clock,
    ) -> Sessions {
        // Sessions spread their checkpoints over the interval, so a round
        // gathers about a twentieth of the open sessions.
        let linger = (limits.checkpoint_every / 20).min(Duration::from_millis(250));
        let cores = std::thread::available_parallelism().map_or(1, usize::from);
        let live = LiveSet::default();
        let renewer = Renewer(tokio::spawn(renew_leases(
            store.clone(),
            live.clone(),
            advertise,
        )));
        Sessions {
            _renewer: Arc::new(renewer),
            live,
            checkpoints: CheckpointWriter::spawn(store, linger, metrics),
            figures: Arc::new(Semaphore::new(cores)),
            limits,
            taps: Taps::default(),
            clock,
        }
    }

    /// What this server's sessions are dated by.
    pub fn clock(&self) -> &Clock {
        &self.clock
    }

    /// The taps of the sessions streaming (or watched) here.
    pub fn taps(&self) -> &Taps {
        &self.taps
    }

    /// A live session over `record`, saved in `store` (the caller's
    /// tenant); `close_audit` is the template of the row its final save
    /// writes.
    pub fn live(
        &self,
        store: Store,
        record: SessionRecord,
        solver: StreamSolver,
        span: Span,
        close_audit: Option<AuditEvent>,
    ) -> Live {
        // Sessions that start together spread their first checkpoints.
        let next_checkpoint = self
            .limits
            .checkpoint_every
            .mul_f64(0.5 + spread(&record.session_id));
        // Whatever was accepted before (a resumed session) is stored.
        let durable_seq = record.state.gate.seen().last().unwrap_or(0);
        let registered = Registered::new(&self.live, &record.session_id);
        // A session resumed here keeps the tap its watchers wait on.
        let tap = self
            .taps
            .attach(store.tenant(), &record.session_id, || Phase::Live);
        tap.stream_here();
        Live {
            _registered: registered,
            publisher: Publisher::new(tap),
            durable_seq,
            in_flight_upto: durable_seq,
            shared: self.clone(),
            store,
            record,
            solver,
            span,
            close_audit,
            pending: Vec::new(),
            checkpoint: None,
            last_checkpoint: Instant::now(),
            next_checkpoint,
        }
    }
}

/// A session that is streaming.
pub struct Live {
    /// Keeps the lease renewed while this lives.
    _registered: Registered,
    shared: Sessions,
    store: Store,
    record: SessionRecord,
    solver: StreamSolver,
    span: Span,
    close_audit: Option<AuditEvent>,
    /// Every accepted frame up to this seq is committed.
    durable_seq: u64,
    /// The last accepted seq when the checkpoint in flight was handed over.
    in_flight_upto: u64,
    /// Accepted frames not yet handed to a checkpoint.
    pending: Vec<StoredFrame>,
    checkpoint: Option<PendingCheckpoint>,
    last_checkpoint: Instant,
    next_checkpoint: Duration,
    publisher: Publisher,
}

impl Live {
    pub fn record(&self) -> &SessionRecord {
        &self.record
    }

    pub fn span(&self) -> &Span {
        &self.span
    }

    /// Asks for the memory a frame touches (the seq set, counts and
    /// statistics, the solver, the end of the unsaved frames) at once,
    /// before a batch: see [`crate::sys::prefetch`].
    pub fn prefetch(&self) {
        use crate::sys::prefetch::{prefetch, prefetch_bytes};
        prefetch(&self.record.state.gate, 64);
        prefetch(&self.record.state.stats, 512);
        prefetch(&self.solver, 512);
        let end = self.pending.as_ptr().wrapping_add(self.pending.len());
        prefetch_bytes(end.cast(), size_of::<StoredFrame>());
    }

    /// One frame through the session's rules; an accepted one is kept
    /// for the next checkpoint.
    pub fn ingest(&mut self, raw: &RawFrame) -> Ingested {
        match self.record.state.ingest(&mut self.solver, raw) {
            FrameOutcome::Angles(a, segments) => {
                let frame = StoredFrame::new(raw.seq, raw.timestamp_us, &a, &segments);
                self.pending.push(frame);
                self.publisher.push(frame);
                Ingested::Angles(a)
            }
            FrameOutcome::Duplicate => Ingested::Duplicate,
            FrameOutcome::Rejected(reason) => Ingested::Rejected(reason),
        }
    }

    /// The end of a batch: its frames, the counts and the heading report
    /// go to the session's watchers. Returns every joint's heading
    /// correction when it is news: the first time, on a change of state,
    /// else once a second (walking calibrations only).
    pub fn end_batch(&mut self) -> Option<[crate::kinematics::heading::JointHeading; 6]> {
        let heading = self.solver.heading_report();
        let s = &self.record.state;
        let counts = Counts {
            accepted: s.accepted,
            rejected: s.rejected,
            duplicate: s.duplicate,
        };
        self.publisher
            .publish(counts, heading.as_ref(), self.durable_seq);
        heading
    }

    /// Every accepted frame up to this seq is committed to the database.
    pub fn durable_seq(&self) -> u64 {
        self.durable_seq
    }

    /// Checkpoints in the background, one at a time, by time or by size; a
    /// stream that outruns the storage waits for the write in flight. A
    /// failed checkpoint gives its frames back to be saved with the next
    /// one; while the failure may pass (the database unreachable, say) the
    /// stream goes on until `max_unsaved_frames` are unsaved.
    pub async fn maybe_checkpoint(&mut self) -> Result<(), StorageError> {
        let limits = self.shared.limits;
        if let Some(p) = self.checkpoint.as_mut()
            && let Some(r) = p.try_result()
        {
            self.checkpoint = None;
            self.settled(r)?;
        }
        if self.pending.len() >= 4 * limits.checkpoint_frames
            && let Some(p) = self.checkpoint.take()
        {
            self.settled(p.result().await)?;
        }
        let due = self.last_checkpoint.elapsed() >= self.next_checkpoint
            || self.pending.len() >= limits.checkpoint_frames;
        if !due || self.checkpoint.is_some() {
            return Ok(());
        }
        self.last_checkpoint = Instant::now();
        self.next_checkpoint = limits.checkpoint_every;
        // The next checkpoint will hold about as many frames as this one.
        let urgent = self.pending.len() >= limits.checkpoint_frames;
        let next = Vec::with_capacity(self.pending.len());
        let frames = std::mem::replace(&mut self.pending, next);
        self.in_flight_upto = self.record.state.gate.seen().last().unwrap_or(0);
        self.record.state.heading = self.solver.heading();
        self.checkpoint = Some(self.shared.checkpoints.submit(
            &self.store,
            self.record.clone(),
            frames,
            urgent,
        ));
        Ok(())
    }

    /// A checkpoint's end: its frames are durable, or back in `pending`.
    fn settled(&mut self, result: CheckpointResult) -> Result<(), StorageError> {
        match settle(result, &mut self.pending) {
            Ok(()) => {
                self.durable_seq = self.in_flight_upto;
                Ok(())
            }
            Err(e)
                if e.is_retryable()
                    && self.pending.len() < self.shared.limits.max_unsaved_frames =>
            {
                warn!(parent: &self.span, error = %e, unsaved = self.pending.len(), "a checkpoint failed; its frames wait for the next one");
                Ok(())
            }
            Err(e) => Err(e),
        }
    }

    /// The final save, with the session's gait figures.
    pub async fn finish(mut self, status: SessionStatus) -> Result<SessionRecord, StorageError> {
        // The final save must not be overtaken by a checkpoint; a failed
        // checkpoint's frames go into the final save.
        if let Some(p) = self.checkpoint.take()
            && let Err(e) = settle(p.result().await, &mut self.pending)
        {
            warn!(parent: &self.span, error = %e, "a checkpoint failed; its frames go with the final save");
        }
        self.record.status = status;
        self.record.ended_at_us = Some(self.shared.clock.now_us());
        self.record.state.heading = self.solver.heading();
        // Everything accepted is saved first: a process killed while the
        // figures are computed loses the figures, never frames or counts.
        let audit = self.close_audit.take().map(|mut e| {
            let s = &self.record.state;
            e.event_id = uuid::Uuid::new_v4().to_string();
            e.recorded_at_us = now_us();
            e.action = Action::Update;
            e.session_id = self.record.session_id.clone();
            e.calibration_id = self.record.calibration_id.clone();
            e.reason = format!(
                "closed {}: {} frames accepted, {} rejected, {} duplicate",
                status.as_str(),
                s.accepted,
                s.rejected,
                s.duplicate
            );
            e
        });
        // A database down for a moment gets a few seconds to come back.
        let mut delay = Duration::from_millis(500);
        loop {
            match self
                .store
                .save_session_with_frames(&self.record, &self.pending, audit.as_ref())
                .await
            {
                Ok(()) => break,
                Err(e) if e.is_retryable() && delay <= Duration::from_secs(2) => {
                    warn!(parent: &self.span, error = %e, ?delay, "the final save failed; trying again");
                    tokio::time::sleep(delay).await;
                    delay *= 2;
                }
                Err(e) => return Err(e),
            }
        }
        // Resumable from now on: its watchers learn of the end now.
        if status != SessionStatus::Completed {
            self.publisher.end(status, self.record.clone());
        }
        let figures =
            figures::of_stored(&self.shared.figures, &self.store, &self.record, &self.span).await;
        if let Some(f) = figures {
            self.record.state.figures = f.figures;
            self.record.state.exercise_mismatch = f.mismatch;
            if !self.store.save_ended_state(&self.record).await? {
                info!(parent: &self.span, "resumed before its gait figures were saved; the resumed stream's end computes them");
                return Ok(self.record);
            }
        }
        let s = &self.record.state;
        info!(parent: &self.span, status = status.as_str(), accepted = s.accepted, rejected = s.rejected, duplicate = s.duplicate, "session saved");
        self.publisher.end(status, self.record.clone());
        Ok(self.record)
    }
}

/// What became of one frame of a live session.
#[derive(Clone, Debug, PartialEq)]
pub enum Ingested {
    Angles(FrameAngles),
    /// A resend of an accepted `seq`: dropped, counted.
    Duplicate,
    /// Not usable; the reason names the problem.
    Rejected(String),
}

/// A checkpoint's result; if it failed, its frames go back to `pending`.
fn settle(result: CheckpointResult, pending: &mut Vec<StoredFrame>) -> Result<(), StorageError> {
    result.map_err(|(e, mut frames)| {
        frames.append(pending);
        *pending = frames;
        e
    })
}

/// A number in [0, 1) that differs from session to session.
fn spread(id: &str) -> f64 {
    use std::hash::{BuildHasher, BuildHasherDefault, DefaultHasher};
    let h = BuildHasherDefault::<DefaultHasher>::default().hash_one(id);
    (h >> 11) as f64 / (1u64 << 53) as f64
}
