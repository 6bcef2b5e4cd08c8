//! A stored session for the FHIR export: what it measured, and who and
//! when it was.

use super::{SessionRecord, SessionStatus};
use crate::fhir;

/// What the session measured.
pub fn fhir_results(s: &SessionRecord) -> fhir::Results<'_> {
    fhir::Results {
        stats: &s.state.stats,
        figures: s.state.figures.as_ref(),
        undetermined: fhir::undetermined(s.state.heading.as_ref()),
        exercise_mismatch: s.state.exercise_mismatch.as_deref(),
    }
}

/// Who and when; `None` while the session is live (only an ended
/// session is exported).
pub fn fhir_session<'a>(
    tenant: &'a str,
    s: &'a SessionRecord,
    calibration_method: &'a str,
) -> Option<fhir::Session<'a>> {
    let completed = match s.status {
        SessionStatus::Open => return None,
        SessionStatus::Completed => true,
        SessionStatus::Interrupted => false,
    };
    Some(fhir::Session {
        tenant,
        session_id: &s.session_id,
        patient_id: &s.patient_id,
        completed,
        period_us: s.ended_at_us.map(|end| (s.started_at_us, end)),
        calibration_id: Some(&s.calibration_id),
        calibration_method,
    })
}
