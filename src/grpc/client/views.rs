//! What the client returns: its own types, not the wire's.

use crate::grpc::pb;
use crate::kinematics::gait::SideEvents;
use crate::session::SessionStatus;

/// A calibration as the server stored it.
#[derive(Clone, Debug, PartialEq)]
pub struct CalibrationInfo {
    pub calibration_id: String,
    pub patient_id: String,
    pub version: u32,
    /// `N_POSE`, …
    pub method: String,
    pub heading_deg: f64,
    pub window_frames: u32,
    pub pelvis_forward_axis: String,
    pub created_at: String,
    /// Per sensor: segment, stillness in degrees, samples.
    pub sensors: Vec<(String, f64, usize)>,
    /// A walking calibration's fit, a line per figure.
    pub fit: Vec<String>,
    pub warnings: Vec<String>,
}

/// One angle's figures over a session.
#[derive(Clone, Debug, PartialEq)]
pub struct AngleRange {
    pub angle: String,
    pub min: f64,
    pub max: f64,
    pub mean: f64,
    pub range_of_motion: f64,
}

/// One side's gait figures of a session.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SideGaitInfo {
    pub strides: u32,
    pub stride_time_mean_s: f64,
    pub stride_time_cv_pct: f64,
    pub stance_fraction: Option<f64>,
    pub events: SideEvents,
}

#[derive(Clone, Debug, PartialEq)]
pub struct GaitInfo {
    pub cadence_steps_per_min: f64,
    /// Left, right.
    pub sides: [SideGaitInfo; 2],
}

/// A session's summary as the server keeps it.
#[derive(Clone, Debug, PartialEq)]
pub struct SessionInfo {
    pub session_id: String,
    pub patient_id: String,
    pub calibration_id: String,
    pub label: String,
    /// `None` if the server sent a status this client does not know.
    pub status: Option<SessionStatus>,
    pub frames_accepted: u64,
    pub frames_rejected: u64,
    pub frames_duplicate: u64,
    pub duration_s: f64,
    pub angles: Vec<AngleRange>,
    pub gait: Option<GaitInfo>,
    /// The angle counted and the count, for a session that is not walking.
    pub repetitions: Option<(String, u32)>,
}

/// One joint's heading correction, as a watcher is told it.
#[derive(Clone, Debug, PartialEq)]
pub struct HeadingInfo {
    /// `left_hip`, …
    pub joint: String,
    /// `TRACKING`, `UNDETERMINED`, …
    pub state: String,
    pub rating: f64,
    pub offset_deg: f64,
}

/// What a watcher of a session is sent.
#[derive(Clone, Debug, PartialEq)]
pub enum WatchEvent {
    Update(WatchUpdateInfo),
    /// The last event: the session ended.
    Summary(Box<SessionInfo>),
}

/// One update of a watched session.
#[derive(Clone, Debug, PartialEq)]
pub struct WatchUpdateInfo {
    /// The frames' seqs, and their angles (time from `timestamp_us`).
    pub seqs: Vec<u64>,
    pub angles: crate::model::AngleSeries,
    /// Empty unless the server reported the headings with this update.
    pub heading: Vec<HeadingInfo>,
    pub frames_accepted: u64,
    pub frames_rejected: u64,
    pub frames_duplicate: u64,
    /// Frames skipped so far because the watcher fell behind.
    pub frames_skipped: u64,
    pub status: Option<SessionStatus>,
}

/// A frame the server refused, and why.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Rejected {
    pub seq: u64,
    pub reason: String,
}

/// A status as the wire spells it: `COMPLETED`, …; `?` for none.
pub fn status_name(status: Option<SessionStatus>) -> &'static str {
    status.map_or("?", |s| pb::SessionStatus::from(s).as_str_name())
}
