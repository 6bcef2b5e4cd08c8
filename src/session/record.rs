//! A session as the service keeps it: its ids, status and running state.

use super::rules::SessionState;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SessionStatus {
    Open,
    Completed,
    Interrupted,
}

impl SessionStatus {
    pub const fn as_str(self) -> &'static str {
        match self {
            SessionStatus::Open => "open",
            SessionStatus::Completed => "completed",
            SessionStatus::Interrupted => "interrupted",
        }
    }

    pub fn parse(s: &str) -> Option<SessionStatus> {
        [
            SessionStatus::Open,
            SessionStatus::Completed,
            SessionStatus::Interrupted,
        ]
        .into_iter()
        .find(|x| x.as_str() == s)
    }
}

/// A session as stored.
#[derive(Clone, Debug)]
pub struct SessionRecord {
    pub session_id: String,
    pub patient_id: String,
    pub calibration_id: String,
    pub label: String,
    pub status: SessionStatus,
    pub started_at_us: i64,
    pub ended_at_us: Option<i64>,
    /// While a server streams it: when its lease expires unless renewed
    /// (µs since the epoch); 0 otherwise.
    pub lease_expires_us: i64,
    /// When retention let the session's stored frames go (its summary
    /// stays); `None` while they are kept.
    pub frames_expired_at_us: Option<i64>,
    pub state: SessionState,
}
