//! The response stream of `ComputeJointAngles`, driven by the transport
//! itself: each time hyper asks for the next response, the stream reads the
//! next request batch, solves it and answers. There is no task or channel
//! in between (which cost a sixth of the server's time at 1,000 streams).
//!
//! The session is saved however the stream ends: on a half-close as
//! `completed` (then the summary is sent), on an error, a second `start` or
//! shutdown as `interrupted` (then the status is sent); and when the client
//! goes away the transport drops the stream, whose drop saves the session as
//! `interrupted` in the background. Final saves run in their own task, so a
//! drop in the middle of one cannot cut it short.

use super::convert;
use super::error::ServiceError;
use super::pb::{self, joint_angles_request::Msg};
use super::server::StreamGuard;
use crate::clock::now_us;
use crate::kinematics::Solver;
use crate::kinematics::gait::SessionFigures;
use crate::session::{FrameOutcome, RawFrame};
use crate::storage::{
    CheckpointResult, CheckpointWriter, PendingCheckpoint, SessionRecord, SessionStatus,
    StorageError, Store, StoredFrame,
};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::{Semaphore, watch};
use tonic::{Status, Streaming};
use tracing::{Span, info, warn};

/// Frames per stored chunk at most (128 bytes each).
const CHUNK_FRAMES: usize = 8192;

/// The gait figures cover at most the last this many frames of a session
/// (an hour at 100 Hz), which bounds the memory and time they take.
const MAX_ANALYSIS_FRAMES: usize = 360_000;

/// A session that is streaming.
pub struct Live {
    pub store: Store,
    pub checkpoints: CheckpointWriter,
    /// Turns for computing the gait figures of ending sessions.
    pub figures: Arc<Semaphore>,
    pub record: SessionRecord,
    pub solver: Solver,
    pub checkpoint_every: Duration,
    pub max_batch: usize,
    pub span: Span,
    /// Counts this stream as open until the session is saved.
    _guard: StreamGuard,
    pending: Vec<StoredFrame>,
    checkpoint: Option<PendingCheckpoint>,
    last_checkpoint: Instant,
    next_checkpoint: Duration,
}

impl Live {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        store: Store,
        checkpoints: CheckpointWriter,
        figures: Arc<Semaphore>,
        record: SessionRecord,
        solver: Solver,
        checkpoint_every: Duration,
        max_batch: usize,
        span: Span,
        guard: StreamGuard,
    ) -> Live {
        // Sessions that start together spread their first checkpoint over
        // the interval instead of writing all at once.
        let next_checkpoint = checkpoint_every.mul_f64(0.5 + spread(&record.session_id));
        Live {
            store,
            checkpoints,
            figures,
            record,
            solver,
            checkpoint_every,
            max_batch,
            span,
            _guard: guard,
            pending: Vec::new(),
            checkpoint: None,
            last_checkpoint: Instant::now(),
            next_checkpoint,
        }
    }

    fn ingest(&mut self, batch: &pb::FrameBatch, first: bool) -> pb::AngleBatch {
        let mut out = pb::AngleBatch {
            frames: Vec::with_capacity(batch.frames.len()),
            session_id: if first {
                self.record.session_id.clone()
            } else {
                String::new()
            },
            ..Default::default()
        };
        for f in &batch.frames {
            let raw = RawFrame::from(f);
            match self.record.state.ingest(&self.solver, &raw) {
                FrameOutcome::Angles(a, segments) => {
                    out.frames.push(convert::angle_frame(&raw, &a));
                    self.pending
                        .push(StoredFrame::new(raw.seq, raw.timestamp_us, a, &segments));
                }
                FrameOutcome::Duplicate => out.duplicates += 1,
                FrameOutcome::Rejected(reason) => out.rejected.push(pb::RejectedFrame {
                    seq: raw.seq,
                    reason,
                }),
            }
        }
        out
    }

    /// Checkpoints in the background, one at a time, by time or by size; a
    /// stream that outruns the storage waits for the write in flight.
    async fn maybe_checkpoint(&mut self) -> Result<(), StorageError> {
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
        self.next_checkpoint = self.checkpoint_every;
        // The next checkpoint will hold about as many frames as this one.
        let urgent = self.pending.len() >= CHUNK_FRAMES;
        let next = Vec::with_capacity(self.pending.len());
        let frames = std::mem::replace(&mut self.pending, next);
        self.checkpoint = Some(self.checkpoints.submit(self.record.clone(), frames, urgent));
        Ok(())
    }

    /// The final save, with the session's gait figures.
    async fn finish(mut self, status: SessionStatus) -> Result<SessionRecord, StorageError> {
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
        self.store
            .save_session_with_frames(&self.record, &self.pending)
            .await?;
        // Gait figures: CPU over the whole session, off the async threads,
        // and a few sessions at a time (each may hold an hour of frames
        // while it is analysed; a thousand ending at once must not).
        let figures = {
            let _turn = self.figures.acquire().await;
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

/// Saves in a task of its own, so that dropping the caller cannot cut the
/// save short.
async fn finish_detached(
    live: Box<Live>,
    status: SessionStatus,
) -> Result<SessionRecord, StorageError> {
    match tokio::spawn(live.finish(status)).await {
        Ok(r) => r,
        Err(join) => Err(StorageError::NotSaved {
            what: "the session".into(),
            reason: join.to_string(),
        }),
    }
}

/// Holds the live session; dropping it unsaved saves it as interrupted.
/// Boxed: the stream's state moves with every message, and a session is
/// well over a kilobyte.
struct Slot(Option<Box<Live>>);

impl Drop for Slot {
    fn drop(&mut self) {
        if let Some(live) = self.0.take() {
            let span = live.span.clone();
            warn!(parent: &span, "client left mid-session");
            if let Ok(rt) = tokio::runtime::Handle::try_current() {
                rt.spawn(async move {
                    if let Err(e) = live.finish(SessionStatus::Interrupted).await {
                        tracing::error!(parent: &span, error = %e, "could not save an interrupted session");
                    }
                });
            }
        }
    }
}

struct State {
    slot: Slot,
    inbound: Streaming<pb::JointAnglesRequest>,
    /// Resolves when the server stops; made once for the whole stream (a
    /// new wait per message would register with the channel every time).
    stopped: std::pin::Pin<Box<dyn std::future::Future<Output = ()> + Send>>,
    message_no: u64,
}

const SHUTDOWN_MESSAGE: &str = "the server is shutting down";

/// The response stream of one session.
pub fn stream(
    live: Live,
    inbound: Streaming<pb::JointAnglesRequest>,
    stop: watch::Receiver<bool>,
) -> impl tokio_stream::Stream<Item = Result<pb::JointAnglesResponse, Status>> + Send + 'static {
    let mut stop = stop;
    let state = State {
        slot: Slot(Some(Box::new(live))),
        inbound,
        stopped: Box::pin(async move {
            // An error means the sender is gone: the server stopped.
            let _ = stop.wait_for(|s| *s).await;
        }),
        message_no: 1,
    };
    futures_util::stream::unfold(state, |mut st| async move {
        st.slot.0.as_ref()?;
        let msg = tokio::select! {
            biased;
            _ = &mut st.stopped => None,
            m = st.inbound.message() => Some(m),
        };
        st.message_no += 1;
        let n = st.message_no;
        let ended = |st: &mut State| st.slot.0.take().expect("checked at the top");
        let response = match msg {
            None => {
                let live = ended(&mut st);
                let id = live.record.session_id.clone();
                Err(
                    match finish_detached(live, SessionStatus::Interrupted).await {
                        Ok(_) => Status::unavailable(format!(
                            "{SHUTDOWN_MESSAGE}: session {id} was saved as interrupted and can be resumed"
                        )),
                        Err(e) => ServiceError::from(e).into(),
                    },
                )
            }
            Some(Err(status)) => {
                let live = ended(&mut st);
                warn!(parent: &live.span, why = %status, "client left mid-session");
                let _ = finish_detached(live, SessionStatus::Interrupted).await;
                return None;
            }
            Some(Ok(None)) => match finish_detached(ended(&mut st), SessionStatus::Completed).await
            {
                Ok(record) => Ok(pb::JointAnglesResponse {
                    msg: Some(pb::joint_angles_response::Msg::Summary(
                        convert::session_summary(&record),
                    )),
                }),
                Err(e) => Err(ServiceError::from(e).into()),
            },
            Some(Ok(Some(req))) => {
                let live = st.slot.0.as_mut().expect("checked at the top");
                // A batch is answered here; anything else ends the stream.
                let failure: ServiceError = match req.msg {
                    None => super::service::empty_message(n),
                    Some(Msg::Start(_)) => super::service::second_start(n),
                    Some(Msg::Frames(batch)) => {
                        match super::service::check_batch(&batch, live.max_batch, n) {
                            Err(e) => e,
                            Ok(()) => {
                                let out = live.ingest(&batch, n == 2);
                                match live.maybe_checkpoint().await {
                                    Ok(()) => {
                                        let angles = pb::joint_angles_response::Msg::Angles(out);
                                        return Some((
                                            Ok(pb::JointAnglesResponse { msg: Some(angles) }),
                                            st,
                                        ));
                                    }
                                    Err(e) => e.into(),
                                }
                            }
                        }
                    }
                };
                let status: Status = failure.into();
                match finish_detached(ended(&mut st), SessionStatus::Interrupted).await {
                    Ok(_) => Err(status),
                    Err(e) => Err(ServiceError::from(e).into()),
                }
            }
        };
        Some((response, st))
    })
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
    let angles: Vec<crate::kinematics::FrameAngles> = frames.iter().map(|f| f.angles).collect();
    let left: Vec<_> = frames.iter().map(|f| f.shanks[0]).collect();
    let right: Vec<_> = frames.iter().map(|f| f.shanks[1]).collect();
    SessionFigures::of(&times, [&left, &right], &angles)
}
