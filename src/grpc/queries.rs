//! The unary RPCs: registering a patient, and reading calibrations and
//! sessions, with one way of paging through lists.

use super::convert;
use super::error::{Reason, ServiceError};
use super::pb;
use crate::session::open::{known_patient, validate_patient_id};
use crate::storage::{Cursor, Store};
use crate::sys::clock::rfc3339;
use tonic::{Response, Status};

/// Frames per message of `GetSessionAngles`.
const ANGLE_BATCH_FRAMES: usize = 1000;

pub type SessionAngles = tokio_stream::Iter<std::vec::IntoIter<Result<pb::AngleBatch, Status>>>;

#[tracing::instrument(skip_all, fields(rpc = "RegisterPatient", patient_id = %r.patient_id))]
pub(super) async fn register_patient(
    store: &Store,
    r: pb::RegisterPatientRequest,
) -> Result<Response<pb::Patient>, Status> {
    validate_patient_id(&r.patient_id).map_err(|m| ServiceError::invalid("patient_id", m))?;
    let created = store
        .register_patient(&r.patient_id)
        .await
        .map_err(ServiceError::from)?;
    Ok(Response::new(pb::Patient {
        patient_id: r.patient_id,
        created_at: rfc3339(created),
    }))
}

#[tracing::instrument(skip_all, fields(rpc = "GetCalibration", calibration_id = %r.calibration_id, patient_id = tracing::field::Empty))]
pub(super) async fn get_calibration(
    store: &Store,
    r: pb::GetCalibrationRequest,
) -> Result<Response<pb::Calibration>, Status> {
    let id = required("calibration_id", &r.calibration_id)?;
    let c = store
        .get_calibration(id)
        .await
        .map_err(ServiceError::from)?
        .ok_or_else(|| {
            ServiceError::not_found(
                Reason::CalibrationNotFound,
                "calibration_id",
                format!("no calibration `{id}`"),
            )
        })?;
    tracing::Span::current().record("patient_id", c.patient_id.as_str());
    Ok(Response::new(convert::calibration(&c)))
}

#[tracing::instrument(skip_all, fields(rpc = "ListCalibrations", patient_id = %r.patient_id))]
pub(super) async fn list_calibrations(
    store: &Store,
    r: pb::ListCalibrationsRequest,
) -> Result<Response<pb::ListCalibrationsResponse>, Status> {
    known_patient(store, &r.patient_id)
        .await
        .map_err(|e| ServiceError::from_open(e, ""))?;
    let page = Page::new(&r.page_token, r.page_size, |t| {
        t.strip_prefix('v')?.parse().ok().map(Cursor::Version)
    })?;
    let rows = store
        .list_calibrations(&r.patient_id, page.limit + 1, page.cursor.as_ref())
        .await
        .map_err(ServiceError::from)?;
    let (rows, next_page_token) = page.cut(rows, |c| format!("v{}", c.version));
    Ok(Response::new(pb::ListCalibrationsResponse {
        calibrations: rows.iter().map(convert::calibration).collect(),
        next_page_token,
    }))
}

#[tracing::instrument(skip_all, fields(rpc = "GetSession", session_id = %r.session_id, patient_id = tracing::field::Empty, calibration_id = tracing::field::Empty))]
pub(super) async fn get_session(
    store: &Store,
    r: pb::GetSessionRequest,
) -> Result<Response<pb::SessionSummary>, Status> {
    let s = existing_session(store, &r.session_id).await?;
    Ok(Response::new(convert::session_summary(&s)))
}

#[tracing::instrument(skip_all, fields(rpc = "GetSessionAngles", session_id = %r.session_id, patient_id = tracing::field::Empty, calibration_id = tracing::field::Empty))]
pub(super) async fn get_session_angles(
    store: &Store,
    r: pb::GetSessionAnglesRequest,
) -> Result<Response<SessionAngles>, Status> {
    let s = existing_session(store, &r.session_id).await?;
    let frames = store
        .load_frames(&s.session_id)
        .await
        .map_err(ServiceError::from)?;
    let batches: Vec<Result<pb::AngleBatch, Status>> = frames
        .chunks(ANGLE_BATCH_FRAMES)
        .enumerate()
        .map(|(i, c)| {
            Ok(pb::AngleBatch {
                frames: c.iter().map(convert::stored_angle_frame).collect(),
                session_id: if i == 0 {
                    s.session_id.clone()
                } else {
                    String::new()
                },
                ..Default::default()
            })
        })
        .collect();
    Ok(Response::new(tokio_stream::iter(batches)))
}

#[tracing::instrument(skip_all, fields(rpc = "ListSessions", patient_id = %r.patient_id))]
pub(super) async fn list_sessions(
    store: &Store,
    r: pb::ListSessionsRequest,
) -> Result<Response<pb::ListSessionsResponse>, Status> {
    known_patient(store, &r.patient_id)
        .await
        .map_err(|e| ServiceError::from_open(e, ""))?;
    let page = Page::new(&r.page_token, r.page_size, |t| {
        let (ts, id) = t.split_once(':')?;
        Some(Cursor::Started(ts.parse().ok()?, id.to_owned()))
    })?;
    let rows = store
        .list_sessions(&r.patient_id, page.limit + 1, page.cursor.as_ref())
        .await
        .map_err(ServiceError::from)?;
    let (rows, next_page_token) =
        page.cut(rows, |s| format!("{}:{}", s.started_at_us, s.session_id));
    Ok(Response::new(pb::ListSessionsResponse {
        sessions: rows.iter().map(convert::session_summary).collect(),
        next_page_token,
    }))
}

/// The session named, recording its ids on the current span.
async fn existing_session(
    store: &Store,
    session_id: &str,
) -> Result<crate::session::SessionRecord, ServiceError> {
    let id = required("session_id", session_id)?;
    let s = store.get_session(id).await?.ok_or_else(|| {
        ServiceError::not_found(
            Reason::SessionNotFound,
            "session_id",
            format!("no session `{id}`"),
        )
    })?;
    let span = tracing::Span::current();
    span.record("patient_id", s.patient_id.as_str());
    span.record("calibration_id", s.calibration_id.as_str());
    Ok(s)
}

fn required<'a>(field: &str, value: &'a str) -> Result<&'a str, ServiceError> {
    if value.is_empty() {
        Err(ServiceError::invalid(field, "is required"))
    } else {
        Ok(value)
    }
}

/// One page of a list: where it starts and how long it is at most.
struct Page {
    cursor: Option<Cursor>,
    limit: i64,
}

impl Page {
    /// `token` is empty for the first page, else one this service issued
    /// (`parse` reads it back); a size of 0 is 20, and at most 100.
    fn new(
        token: &str,
        size: u32,
        parse: impl Fn(&str) -> Option<Cursor>,
    ) -> Result<Page, ServiceError> {
        let cursor = match token {
            "" => None,
            t => Some(parse(t).ok_or_else(|| {
                ServiceError::invalid("page_token", "not a token this service issued")
            })?),
        };
        Ok(Page {
            cursor,
            limit: page_size(size),
        })
    }

    /// The page of `rows` (fetched with one more than the limit) and the
    /// token of the next page, empty on the last.
    fn cut<T>(&self, mut rows: Vec<T>, token: impl Fn(&T) -> String) -> (Vec<T>, String) {
        let more = rows.len() as i64 > self.limit;
        rows.truncate(self.limit as usize);
        let next = match rows.last() {
            Some(last) if more => token(last),
            _ => String::new(),
        };
        (rows, next)
    }
}

fn page_size(requested: u32) -> i64 {
    match requested {
        0 => 20,
        n => i64::from(n.min(100)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn page_sizes() {
        assert_eq!(page_size(0), 20);
        assert_eq!(page_size(7), 7);
        assert_eq!(page_size(1000), 100);
    }

    #[test]
    fn a_page_cuts_at_its_limit_and_names_the_next() {
        let page = Page::new("", 2, |_| None).unwrap();
        let (rows, next) = page.cut(vec![5, 4, 3], |n| format!("v{n}"));
        assert_eq!((rows, next.as_str()), (vec![5, 4], "v4"));
        let (rows, next) = page.cut(vec![2, 1], |n| format!("v{n}"));
        assert_eq!((rows, next.as_str()), (vec![2, 1], ""));
        assert!(Page::new("bogus", 0, |_| None).is_err());
    }
}
