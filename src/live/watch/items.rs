//! What a watcher asks for and is sent, and why a watch is refused.

use crate::kinematics::heading::JointHeading;
use crate::live::tap::Counts;
use crate::session::{SessionRecord, SessionStatus};
use crate::storage::{StorageError, StoredFrame};
use std::sync::Arc;
use std::time::Duration;

/// How a watcher is sent the session.
#[derive(Clone, Copy, Debug)]
pub struct WatchOptions {
    /// Frames per second of frame time, 1 to 1,000.
    pub max_rate_hz: u32,
    /// The first seq to send; `None`: a live session's last 2 s, an ended
    /// session's first frame.
    pub from_seq: Option<u64>,
    /// How long an interrupted session is waited for to resume.
    pub resume_wait: Duration,
    /// An empty update after this long without one.
    pub heartbeat: Duration,
    /// Never skip: frames a slow watcher lost from the tap are read from
    /// the store instead (they are stored: the tap keeps unsaved frames).
    /// For relays, whose watchers must not miss what they did not see.
    pub backfill: bool,
}

/// What a watcher is sent.
#[derive(Clone, Debug)]
pub enum WatchItem {
    Update(Box<Update>),
    /// The last item: the session as it ended (or as it was when the wait
    /// for a resume ran out).
    Summary(Arc<SessionRecord>),
}

#[derive(Clone, Debug, PartialEq)]
pub struct Update {
    pub frames: Vec<StoredFrame>,
    /// Set in the first update and whenever the session reports it.
    pub heading: Option<[JointHeading; 6]>,
    pub counts: Counts,
    /// Frames skipped so far because this watcher fell behind.
    pub skipped: u64,
    pub status: SessionStatus,
    /// Every frame with a seq up to this is stored.
    pub durable_seq: u64,
}

#[derive(Debug, thiserror::Error)]
pub enum WatchError {
    #[error("no such session")]
    NotFound,
    #[error("from_seq {from_seq} is beyond the session's frames (its next seq is {next})")]
    OutOfRange { from_seq: u64, next: u64 },
    /// Streaming on another server (a lease that has not expired).
    #[error("session {session_id} streams on server {owner}")]
    Elsewhere { session_id: String, owner: String },
    /// Retention let its stored frames go.
    #[error("session {0}'s frames were deleted by the retention policy")]
    FramesExpired(String),
    #[error(transparent)]
    Storage(#[from] StorageError),
}
