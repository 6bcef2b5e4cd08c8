//! Opening a session: a new one on the patient's calibration, or an
//! interrupted one resumed. A "no such …" message never repeats the id: an
//! id of another clinic gets the very answer of an id that does not exist. Everything is checked and the calibration is
//! resolved before anything is written, so a refused open changes nothing.

use crate::kinematics::StreamSolver;
use crate::kinematics::gait::Exercise;
use crate::model::PatientId;
use crate::session::{SessionRecord, SessionState, SessionStatus};
use crate::storage::{AuditEvent, StorageError, Store, StoredCalibration};
use crate::sys::clock::{Clock, now_us};

/// What a stream asks for when it opens a session.
#[derive(Clone, Debug, Default)]
pub struct OpenRequest<'a> {
    pub patient_id: &'a str,
    pub label: &'a str,
    /// The calibration to use; `None` (or empty): the patient's newest.
    pub calibration_id: Option<&'a str>,
    /// An interrupted session to resume instead of a new one.
    pub resume_session_id: Option<&'a str>,
    /// What the patient does (`None`: detected from the movement). A
    /// resume may repeat its session's exercise, not change it.
    pub exercise: Option<Exercise>,
    /// What a new session's start is dated by.
    pub clock: Clock,
}

/// Why a session could not be opened. `field` names the request field at
/// fault, as [`OpenRequest`] spells it.
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    #[error("{field}: {message}")]
    Invalid {
        field: &'static str,
        message: String,
    },
    #[error("patient_id: no such patient: register it or calibrate first")]
    UnknownPatient(String),
    #[error("calibration_id: no such calibration of this patient")]
    UnknownCalibration {
        patient_id: String,
        calibration_id: String,
    },
    #[error("calibration_id: patient `{0}` has no calibration: run Calibrate first")]
    NoCalibration(String),
    #[error("resume_session_id: no such session of this patient")]
    UnknownSession {
        patient_id: String,
        session_id: String,
    },
    #[error("calibration_id: `{asked}` is not the calibration of the resumed session ({actual})")]
    CalibrationMismatch { asked: String, actual: String },
    #[error(
        "resume_session_id: session `{session_id}` is {}; only an interrupted session can be resumed",
        status.as_str()
    )]
    NotResumable {
        session_id: String,
        status: SessionStatus,
    },
    #[error(
        "resume_session_id: session `{session_id}` is open on a server whose lease on it runs until {}; retry after that, or resume it there",
        crate::sys::clock::rfc3339(*until_us)
    )]
    Held { session_id: String, until_us: i64 },
    #[error(
        "resume_session_id: session `{session_id}`'s frames were deleted by the retention policy: it cannot be resumed"
    )]
    FramesExpired { session_id: String },
    #[error(transparent)]
    Storage(#[from] StorageError),
}

/// Labels longer than this are refused.
pub const MAX_LABEL_CHARS: usize = 200;

/// The patient id is well formed and registered.
pub async fn known_patient(store: &Store, patient_id: &str) -> Result<(), OpenError> {
    PatientId::parse(patient_id).map_err(|message| OpenError::Invalid {
        field: "patient_id",
        message,
    })?;
    if store.patient_exists(patient_id).await? {
        Ok(())
    } else {
        Err(OpenError::UnknownPatient(patient_id.to_owned()))
    }
}

/// The calibration a stream uses: the one named, or the patient's newest.
pub async fn resolve_calibration(
    store: &Store,
    patient_id: &str,
    calibration_id: Option<&str>,
) -> Result<StoredCalibration, OpenError> {
    match calibration_id.filter(|id| !id.is_empty()) {
        Some(id) => store
            .get_calibration(id)
            .await?
            .filter(|c| c.patient_id == patient_id)
            .ok_or_else(|| OpenError::UnknownCalibration {
                patient_id: patient_id.to_owned(),
                calibration_id: id.to_owned(),
            }),
        None => match store.latest_calibration(patient_id).await? {
            Some(c) => Ok(c),
            // Erased since it was found: gone, not uncalibrated.
            None if !store.patient_exists(patient_id).await? => {
                Err(OpenError::UnknownPatient(patient_id.to_owned()))
            }
            None => Err(OpenError::NoCalibration(patient_id.to_owned())),
        },
    }
}

/// Creates the session `req` asks for, or reopens the interrupted one it
/// resumes, and the solver for its calibration. `audit` (its session and
/// calibration ids filled in here) is written in the same transaction.
pub async fn open(
    store: &Store,
    req: &OpenRequest<'_>,
    audit: Option<&AuditEvent>,
) -> Result<(SessionRecord, StreamSolver), OpenError> {
    known_patient(store, req.patient_id).await?;
    if req.label.chars().count() > MAX_LABEL_CHARS {
        return Err(OpenError::Invalid {
            field: "label",
            message: format!("longer than {MAX_LABEL_CHARS} characters"),
        });
    }
    match req.resume_session_id {
        Some(id) => resume(store, req, id, audit).await,
        None => create(store, req, audit).await,
    }
}

/// `audit` with the session's ids.
fn row_of(audit: Option<&AuditEvent>, record: &SessionRecord) -> Option<AuditEvent> {
    audit.map(|e| AuditEvent {
        session_id: record.session_id.clone(),
        calibration_id: record.calibration_id.clone(),
        ..e.clone()
    })
}

async fn create(
    store: &Store,
    req: &OpenRequest<'_>,
    audit: Option<&AuditEvent>,
) -> Result<(SessionRecord, StreamSolver), OpenError> {
    let cal = resolve_calibration(store, req.patient_id, req.calibration_id).await?;
    let record = SessionRecord {
        session_id: uuid::Uuid::new_v4().to_string(),
        patient_id: req.patient_id.to_owned(),
        calibration_id: cal.calibration_id.clone(),
        label: req.label.to_owned(),
        status: SessionStatus::Open,
        started_at_us: req.clock.now_us(),
        ended_at_us: None,
        lease_expires_us: now_us() + store.lease().duration.as_micros() as i64,
        frames_expired_at_us: None,
        state: SessionState {
            exercise: req.exercise,
            ..SessionState::default()
        },
    };
    if !store
        .create_session(&record, row_of(audit, &record).as_ref())
        .await?
    {
        // Its patient is being erased.
        return Err(OpenError::UnknownPatient(req.patient_id.to_owned()));
    }
    Ok((record, StreamSolver::new(&cal.calibration)))
}

async fn resume(
    store: &Store,
    req: &OpenRequest<'_>,
    session_id: &str,
    audit: Option<&AuditEvent>,
) -> Result<(SessionRecord, StreamSolver), OpenError> {
    let mut record = store
        .get_session(session_id)
        .await?
        .filter(|s| s.patient_id == req.patient_id)
        .ok_or_else(|| OpenError::UnknownSession {
            patient_id: req.patient_id.to_owned(),
            session_id: session_id.to_owned(),
        })?;
    if let Some(asked) = req.calibration_id.filter(|c| !c.is_empty())
        && asked != record.calibration_id
    {
        return Err(OpenError::CalibrationMismatch {
            asked: asked.to_owned(),
            actual: record.calibration_id,
        });
    }
    let not_resumable = |status| OpenError::NotResumable {
        session_id: session_id.to_owned(),
        status,
    };
    if record.status == SessionStatus::Open {
        return Err(OpenError::Held {
            session_id: session_id.to_owned(),
            until_us: record.lease_expires_us,
        });
    }
    if record.status != SessionStatus::Interrupted {
        return Err(not_resumable(record.status));
    }
    if record.frames_expired_at_us.is_some() {
        return Err(OpenError::FramesExpired {
            session_id: session_id.to_owned(),
        });
    }
    if let Some(asked) = req.exercise
        && Some(asked) != record.state.exercise
    {
        return Err(OpenError::Invalid {
            field: "exercise",
            message: format!(
                "{asked}: the session was started for {}",
                record.state.exercise.map_or("no exercise", |e| e.name())
            ),
        });
    }
    // The calibration first: a failure here leaves the session interrupted,
    // and so still resumable.
    let cal = resolve_calibration(store, req.patient_id, Some(&record.calibration_id)).await?;
    if !store
        .reopen_session(session_id, row_of(audit, &record).as_ref())
        .await?
    {
        // Another stream reopened it in between.
        return Err(not_resumable(SessionStatus::Open));
    }
    record.status = SessionStatus::Open;
    record.ended_at_us = None;
    record.lease_expires_us = now_us() + store.lease().duration.as_micros() as i64;
    let solver = StreamSolver::resumed(&cal.calibration, record.state.heading.as_ref());
    Ok((record, solver))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::{Calibration, CalibrationOptions, Quat, SensorFrame};
    use crate::storage::DatabaseUrl;

    /// A store with patient `p` calibrated and an interrupted session `s`.
    async fn store_with_interrupted_session() -> Store {
        let store = Store::connect(&DatabaseUrl::new("sqlite::memory:"))
            .await
            .unwrap();
        store.migrate().await.unwrap();
        // Every sensor level and lateral: the pelvis +x points forward.
        let frame = SensorFrame {
            orientations: [Some(Quat::identity()); 7],
        };
        let options = CalibrationOptions {
            pelvis_forward_axis: "+x".parse().unwrap(),
            ..CalibrationOptions::default()
        };
        let cal = Calibration::compute(&[frame; 10], &options).unwrap();
        let stored = store
            .insert_calibration("p", cal, 3.0, 0, None)
            .await
            .unwrap();
        let record = SessionRecord {
            session_id: "s".into(),
            patient_id: "p".into(),
            calibration_id: stored.calibration_id,
            label: String::new(),
            status: SessionStatus::Interrupted,
            started_at_us: 0,
            ended_at_us: Some(1),
            lease_expires_us: 0,
            frames_expired_at_us: None,
            state: SessionState::default(),
        };
        store.create_session(&record, None).await.unwrap();
        store
    }

    fn resume_of(session: &str) -> OpenRequest<'_> {
        OpenRequest {
            patient_id: "p",
            resume_session_id: Some(session),
            ..OpenRequest::default()
        }
    }

    #[tokio::test]
    async fn a_resume_whose_calibration_cannot_be_read_leaves_the_session_resumable() {
        let store = store_with_interrupted_session().await;
        sqlx::query("UPDATE calibrations SET body = 'not json'")
            .execute(store.pool())
            .await
            .unwrap();
        let e = open(&store, &resume_of("s"), None).await.unwrap_err();
        assert!(
            matches!(e, OpenError::Storage(StorageError::Corrupt { .. })),
            "{e}"
        );
        let s = store.get_session("s").await.unwrap().unwrap();
        assert_eq!(s.status, SessionStatus::Interrupted);
        assert_eq!(s.ended_at_us, Some(1));
    }

    #[tokio::test]
    async fn a_resume_reopens_once() {
        let store = store_with_interrupted_session().await;
        let (record, _) = open(&store, &resume_of("s"), None).await.unwrap();
        assert_eq!(record.status, SessionStatus::Open);
        let stored = store.get_session("s").await.unwrap().unwrap();
        assert_eq!(
            (stored.status, stored.ended_at_us),
            (SessionStatus::Open, None)
        );
        match open(&store, &resume_of("s"), None).await {
            Err(OpenError::Held { until_us, .. }) => assert!(until_us > now_us()),
            other => panic!("{:?}", other.map(|(r, _)| r.status)),
        }
    }
}
