//! Checkpoints of open sessions, written together.
//!
//! A thousand streaming sessions that each checkpoint every few seconds
//! would be hundreds of small transactions a second, each paying for a
//! connection, `BEGIN`, `COMMIT` and (on SQLite) the write lock that the
//! others then wait for. Instead every session hands its checkpoint to one
//! writer task, which gathers what arrives within a short linger and saves
//! it in one transaction (on PostgreSQL, up to four such rounds at once).
//! Each session learns how its own checkpoint went; a failed one gives its
//! frames back, so nothing accepted is lost.

use super::{Backend, StorageError, Store, StoredFrame};
use crate::session::SessionRecord;
use crate::sys::metrics::Metrics;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::{Semaphore, mpsc, oneshot};
use tracing::{Instrument, warn};

/// At most this many checkpoints in one transaction.
const MAX_PER_TRANSACTION: usize = 256;

/// How a checkpoint ended: saved, or the error and the frames it held.
pub type CheckpointResult = Result<(), (StorageError, Vec<StoredFrame>)>;

struct Job {
    /// The session's tenant: one round may hold several.
    tenant: String,
    record: SessionRecord,
    frames: Vec<StoredFrame>,
    /// A stream is waiting on it (a flood has filled its buffer): the round
    /// starts without lingering.
    urgent: bool,
    done: oneshot::Sender<CheckpointResult>,
}

/// The way to the writer task; clones share it. The task ends when the
/// last clone is dropped, after saving what was handed to it.
#[derive(Clone, Debug)]
pub struct CheckpointWriter {
    jobs: mpsc::UnboundedSender<Job>,
}

/// A checkpoint in flight.
#[derive(Debug)]
pub struct PendingCheckpoint(oneshot::Receiver<CheckpointResult>);

impl PendingCheckpoint {
    /// The result if the checkpoint has ended, without waiting.
    pub fn try_result(&mut self) -> Option<CheckpointResult> {
        match self.0.try_recv() {
            Ok(r) => Some(r),
            Err(oneshot::error::TryRecvError::Empty) => None,
            Err(oneshot::error::TryRecvError::Closed) => Some(Err((writer_gone(), Vec::new()))),
        }
    }

    /// Waits for the result.
    pub async fn result(self) -> CheckpointResult {
        self.0
            .await
            .unwrap_or_else(|_| Err((writer_gone(), Vec::new())))
    }
}

fn writer_gone() -> StorageError {
    StorageError::NotSaved {
        what: "a checkpoint".into(),
        reason: "the checkpoint writer stopped".into(),
        retryable: false,
    }
}

impl CheckpointWriter {
    /// Starts the writer task on the current runtime. It gathers the
    /// checkpoints that arrive within `linger` of the first one.
    pub fn spawn(store: Store, linger: Duration, metrics: Arc<Metrics>) -> CheckpointWriter {
        let (jobs, rx) = mpsc::unbounded_channel();
        tokio::spawn(write_rounds(store, rx, linger, metrics));
        CheckpointWriter { jobs }
    }

    /// Hands a session's state and new frames to the writer. An `urgent`
    /// checkpoint (one whose stream will soon wait for it) ends the linger
    /// of its round.
    pub fn submit(
        &self,
        store: &Store,
        record: SessionRecord,
        frames: Vec<StoredFrame>,
        urgent: bool,
    ) -> PendingCheckpoint {
        let (done, result) = oneshot::channel();
        if let Err(mpsc::error::SendError(job)) = self.jobs.send(Job {
            tenant: store.tenant().to_owned(),
            record,
            frames,
            urgent,
            done,
        }) {
            let _ = job.done.send(Err((writer_gone(), job.frames)));
        }
        PendingCheckpoint(result)
    }
}

async fn write_rounds(
    store: Store,
    mut rx: mpsc::UnboundedReceiver<Job>,
    linger: Duration,
    metrics: Arc<Metrics>,
) {
    // SQLite has one writer at a time anyway; PostgreSQL writes rounds side
    // by side, so that a remote database's round trips do not add up.
    let parallel = match store.backend() {
        Backend::Sqlite => 1,
        Backend::Postgres => 4,
    };
    let slots = Arc::new(Semaphore::new(parallel));
    while let Some(first) = rx.recv().await {
        let mut round = vec![first];
        let mut urgent = round[0].urgent;
        let until = tokio::time::Instant::now() + linger;
        while round.len() < MAX_PER_TRANSACTION && !urgent {
            tokio::select! {
                job = rx.recv() => match job {
                    Some(job) => {
                        urgent |= job.urgent;
                        round.push(job);
                    }
                    None => break,
                },
                _ = tokio::time::sleep_until(until) => break,
            }
        }
        let Ok(slot) = slots.clone().acquire_owned().await else {
            return;
        };
        // Whatever else is queued by now goes along.
        while round.len() < MAX_PER_TRANSACTION
            && let Ok(job) = rx.try_recv()
        {
            round.push(job);
        }
        let (store, metrics) = (store.clone(), metrics.clone());
        // One span per round (never per frame).
        let span = tracing::info_span!("checkpoint_round", checkpoints = round.len());
        tokio::spawn(
            async move {
                write_round(&store, round, &metrics).await;
                drop(slot);
            }
            .instrument(span),
        );
    }
    // Let the rounds in flight finish before the writer is gone.
    let _ = slots.acquire_many(parallel as u32).await;
}

/// Saves one round and tells each checkpoint how it went.
async fn write_round(store: &Store, round: Vec<Job>, metrics: &Metrics) {
    let started = std::time::Instant::now();
    metrics.checkpoint_round_size.observe(round.len() as f64);
    let items: Vec<(&str, &SessionRecord, &[StoredFrame])> = round
        .iter()
        .map(|j| (j.tenant.as_str(), &j.record, j.frames.as_slice()))
        .collect();
    let saved = store.save_sessions_with_frames(&items).await;
    drop(items);
    metrics
        .checkpoint_round_seconds
        .observe(started.elapsed().as_secs_f64());
    if saved.is_err() {
        metrics.storage_error("checkpoint");
    }
    match saved {
        Ok(held) => {
            for (job, held) in round.into_iter().zip(held) {
                let result = if held {
                    Ok(())
                } else {
                    let e = StorageError::LeaseLost {
                        session_id: job.record.session_id.clone(),
                    };
                    Err((e, job.frames))
                };
                let _ = job.done.send(result);
            }
        }
        Err(e) => {
            warn!(error = %e, checkpoints = round.len(), "a checkpoint round failed; its frames go back to their sessions");
            let (reason, retryable) = (e.to_string(), e.is_retryable());
            for job in round {
                let e = StorageError::NotSaved {
                    what: format!("the checkpoint of session {}", job.record.session_id),
                    reason: reason.clone(),
                    retryable,
                };
                let _ = job.done.send(Err((e, job.frames)));
            }
        }
    }
}
