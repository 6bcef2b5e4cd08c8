//! The report of a stored session: its stored frames, and its gait events
//! as the server found them.

use super::{CalibrationView, Report};
use crate::kinematics::Joint;
use crate::kinematics::gait::{SideEvents, from_events};
use crate::model::AngleSeries;

/// What the report of a stored session is made from.
pub struct StoredSession {
    pub session_id: String,
    pub label: String,
    /// `COMPLETED`, `INTERRUPTED`, …
    pub status: String,
    /// Where it came from, e.g. the server's address.
    pub origin: String,
    pub patient_id: String,
    pub calibration_id: String,
    pub frames_accepted: u64,
    pub frames_rejected: u64,
    pub frames_duplicate: u64,
    pub duration_s: f64,
    pub angles: AngleSeries,
    /// Left and right gait events, for a walking session.
    pub events: Option<[SideEvents; 2]>,
    /// The joint counted and the count, for a session that is not walking.
    pub repetitions: Option<(Joint, usize)>,
    pub calibration: CalibrationView,
}

impl StoredSession {
    /// The HTML report; `notes` follow the session's counts.
    pub fn render(self, generated_at: String, notes: Vec<String>) -> String {
        let gait = self.events.and_then(|[left, right]| {
            from_events(&self.angles.times, &self.angles.frames, left, right)
        });
        let mut all_notes = vec![format!(
            "{} frames accepted, {} rejected, {} duplicate, {:.1} s; patient {}, calibration {}",
            self.frames_accepted,
            self.frames_rejected,
            self.frames_duplicate,
            self.duration_s,
            self.patient_id,
            self.calibration_id
        )];
        all_notes.extend(notes);
        Report {
            title: format!("gaitq session: {}", self.label),
            source: format!(
                "session {} ({}) on {}",
                self.session_id, self.status, self.origin
            ),
            generated_at,
            angles: Some(&self.angles),
            summary_rows: Vec::new(),
            calibration: Some(self.calibration),
            gait: gait.as_ref(),
            repetitions: self.repetitions,
            notes: all_notes,
        }
        .render()
    }
}
