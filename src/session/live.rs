//! A session while it streams: each frame through the rules and the
//! solver, checkpoints in the background, and the final save with the gait
//! figures. The transport decides when a session ends; this decides what
//! is saved.

use super::{FrameOutcome, RawFrame, SessionRecord, SessionStatus};
use crate::kinematics::gait::SessionFigures;
use crate::kinematics::{FrameAngles, Solver};
use crate::storage::{
    Action, AuditEvent, CheckpointResult, CheckpointWriter, PendingCheckpoint, StorageError, Store,
    StoredFrame,
};
use crate::sys::clock::now_us;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::Semaphore;
use tracing::{Span, info, warn};

/// Frames per stored chunk at most (128 bytes each).
const CHUNK_FRAMES: usize = 8192;

/// The gait figures cover at most the last this many frames of a session
/// (an hour at 100 Hz), which bounds the memory and time they take.
const MAX_ANALYSIS_FRAMES: usize = 360_000;

/// What every live session of a server shares: the checkpoint writer and
/// the turns for computing the figures of ending sessions.
#[derive(Clone, Debug)]
pub struct Sessions {
    checkpoints: CheckpointWriter,
    /// One turn per core for the gait figures of ending sessions.
    figures: Arc<Semaphore>,
    checkpoint_every: Duration,
}

impl Sessions {
    /// Must run inside a Tokio runtime: it starts the checkpoint writer on
    /// `store`'s database.
    pub fn start(store: Store, checkpoint_every: Duration) -> Sessions {
        // Sessions spread their checkpoints over the interval, so a round
        // gathers about a twentieth of the open sessions.
        let linger = (checkpoint_every / 20).min(Duration::from_millis(250));
        let cores = std::thread::available_parallelism().map_or(1, usize::from);
        Sessions {
            checkpoints: CheckpointWriter::spawn(store, linger),
            figures: Arc::new(Semaphore::new(cores)),
            checkpoint_every,
        }
    }

    /// A live session over `record`, saved in `store` (the caller's
    /// tenant); `close_audit` is the template of the row its final save
    /// writes.
    pub fn live(
        &self,
        store: Store,
        record: SessionRecord,
        solver: Solver,
        span: Span,
        close_audit: Option<AuditEvent>,
    ) -> Live {
        // Sessions that start together spread their first checkpoint over
        // the interval instead of writing all at once.
        let next_checkpoint = self
            .checkpoint_every
            .mul_f64(0.5 + spread(&record.session_id));
        Live {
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
    shared: Sessions,
    store: Store,
    record: SessionRecord,
    solver: Solver,
    span: Span,
    close_audit: Option<AuditEvent>,
    /// Accepted frames not yet handed to a checkpoint.
    pending: Vec<StoredFrame>,
    checkpoint: Option<PendingCheckpoint>,
    last_checkpoint: Instant,
    next_checkpoint: Duration,
}

impl Live {
    pub fn record(&self) -> &SessionRecord {
        &self.record
    }

    pub fn span(&self) -> &Span {
        &self.span
    }

    /// One frame through the session's rules; an accepted one is kept
    /// for the next checkpoint.
    pub fn ingest(&mut self, raw: &RawFrame) -> Ingested {
        match self.record.state.ingest(&self.solver, raw) {
            FrameOutcome::Angles(a, segments) => {
                self.pending
                    .push(StoredFrame::new(raw.seq, raw.timestamp_us, a, &segments));
                Ingested::Angles(a)
            }
            FrameOutcome::Duplicate => Ingested::Duplicate,
            FrameOutcome::Rejected(reason) => Ingested::Rejected(reason),
        }
    }

    /// Checkpoints in the background, one at a time, by time or by size; a
    /// stream that outruns the storage waits for the write in flight.
    pub async fn maybe_checkpoint(&mut self) -> Result<(), StorageError> {
        if self.pending.len() >= 4 * CHUNK_FRAMES
            && let Some(p) = self.checkpoint.take()
        {
            settle(p.result().await, &mut self.pending)?;
        }
        let due = self.last_checkpoint.elapsed() >= self.next_checkpoint
            || self.pending.len() >= CHUNK_FRAMES;
        if !due {
            return Ok(());
        }
        if let Some(p) = self.checkpoint.as_mut() {
            match p.try_result() {
                // Still in flight: the next batch asks again.
                None => return Ok(()),
                Some(r) => {
                    self.checkpoint = None;
                    settle(r, &mut self.pending)?;
                }
            }
        }
        self.last_checkpoint = Instant::now();
        self.next_checkpoint = self.shared.checkpoint_every;
        // The next checkpoint will hold about as many frames as this one.
        let urgent = self.pending.len() >= CHUNK_FRAMES;
        let next = Vec::with_capacity(self.pending.len());
        let frames = std::mem::replace(&mut self.pending, next);
        self.checkpoint = Some(self.shared.checkpoints.submit(
            &self.store,
            self.record.clone(),
            frames,
            urgent,
        ));
        Ok(())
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
        self.record.ended_at_us = Some(now_us());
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
        self.store
            .save_session_with_frames(&self.record, &self.pending, audit.as_ref())
            .await?;
        // Gait figures: CPU over the whole session, off the async threads,
        // and a few sessions at a time (each may hold an hour of frames
        // while it is analysed; a thousand ending at once must not).
        let figures = {
            let _turn = self.shared.figures.acquire().await;
            match self
                .store
                .load_frames_tail(&self.record.session_id, MAX_ANALYSIS_FRAMES)
                .await
            {
                Ok(mut frames) => {
                    let excess = frames.len().saturating_sub(MAX_ANALYSIS_FRAMES);
                    frames.drain(..excess);
                    tokio::task::spawn_blocking(move || session_figures(&frames))
                        .await
                        .unwrap_or(None)
                }
                Err(e) => {
                    warn!(parent: &self.span, error = %e, "stored frames unreadable; the summary has no gait figures");
                    None
                }
            }
        };
        if figures.is_some() {
            self.record.state.figures = figures;
            self.store.save_session(&self.record).await?;
        }
        let s = &self.record.state;
        info!(parent: &self.span, status = status.as_str(), accepted = s.accepted, rejected = s.rejected, duplicate = s.duplicate, "session saved");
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

/// The session's gait figures, or repetitions, from its frames.
fn session_figures(frames: &[StoredFrame]) -> Option<SessionFigures> {
    let times: Vec<f64> = frames.iter().map(|f| f.timestamp_us as f64 / 1e6).collect();
    if times.windows(2).any(|w| w[1] <= w[0]) {
        // Time stamps that do not increase cannot give durations.
        return None;
    }
    let angles: Vec<FrameAngles> = frames.iter().map(|f| f.angles).collect();
    let left: Vec<_> = frames.iter().map(|f| f.shanks[0]).collect();
    let right: Vec<_> = frames.iter().map(|f| f.shanks[1]).collect();
    SessionFigures::of(&times, [&left, &right], &angles)
}
