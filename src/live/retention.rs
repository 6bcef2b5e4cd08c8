//! The retention job: every `interval`, the server that holds the job's
//! lease lets go of the stored frames of sessions that ended more than
//! `days` ago (their summaries stay), a small batch per transaction so
//! that live sessions' checkpoints are never held up long. Idempotent:
//! a run that stops half way leaves sessions marked, and the next run
//! deletes what is left of their frames.

use crate::storage::{Expired, Store};
use crate::sys::clock::Clock;
use crate::sys::metrics::Metrics;
use std::sync::Arc;
use std::time::Duration;
use tracing::{info, warn};

const JOB: &str = "retention";
const DAY_US: i64 = 86_400_000_000;

/// How long frames are kept, and how often the job looks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Retention {
    pub days: u32,
    pub interval: Duration,
}

/// The running job; it stops when dropped.
#[derive(Debug)]
pub struct RetentionJob(tokio::task::JoinHandle<()>);

impl Drop for RetentionJob {
    fn drop(&mut self) {
        self.0.abort();
    }
}

impl RetentionJob {
    /// Must run inside a Tokio runtime.
    pub fn spawn(store: Store, policy: Retention, clock: Clock, metrics: Arc<Metrics>) -> Self {
        RetentionJob(tokio::spawn(async move {
            let mut tick = tokio::time::interval(policy.interval);
            tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
            loop {
                tick.tick().await;
                match run_once(&store, policy, &clock, &metrics).await {
                    Ok(Some(e)) if e != Expired::default() => info!(
                        sessions = e.sessions,
                        frames = e.frames,
                        days = policy.days,
                        "retention: stored frames let go"
                    ),
                    Ok(_) => {}
                    Err(e) => warn!(error = %e, "retention: this run failed; the next one goes on"),
                }
            }
        }))
    }
}

/// One run, if this server holds (or takes) the job's lease: `None` while
/// another server runs it.
pub async fn run_once(
    store: &Store,
    policy: Retention,
    clock: &Clock,
    metrics: &Metrics,
) -> Result<Option<Expired>, crate::storage::StorageError> {
    let now = clock.now_us();
    // The lease outlasts a run's batches; each batch renews it.
    let hold = |now: i64| now + 4 * policy.interval.as_micros().max(1_000_000) as i64;
    if !store.take_job(JOB, now, hold(now)).await? {
        return Ok(None);
    }
    let cutoff = now - i64::from(policy.days) * DAY_US;
    let mut expired = Expired {
        sessions: store.expire_sessions(cutoff, now).await?,
        frames: 0,
    };
    metrics.retention_sessions_expired.inc_by(expired.sessions);
    loop {
        let frames = store.delete_expired_frames().await?;
        if frames == 0 {
            break;
        }
        expired.frames += frames;
        metrics.retention_frames_deleted.inc_by(frames);
        let now = clock.now_us();
        if !store.take_job(JOB, now, hold(now)).await? {
            // Another server took over (this one was too slow): it goes on.
            return Ok(Some(expired));
        }
    }
    if expired.frames > 0 {
        store.give_back_space().await?;
    }
    store.release_job(JOB).await?;
    Ok(Some(expired))
}
