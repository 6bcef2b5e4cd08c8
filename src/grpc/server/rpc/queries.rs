//! The unary RPCs: registering a patient, reading calibrations, sessions
//! and the audit log, with one way of paging through lists. Each is
//! authorized first and audited before its answer goes out.

use crate::grpc::api::Reason;
use crate::grpc::api::convert;
use crate::grpc::pb;
use crate::grpc::server::auth::Scope;
use crate::grpc::server::context::{Access, Context};
use crate::grpc::server::error::ServiceError;
use crate::grpc::server::method::Rpc;
use crate::live::open::known_patient;
use crate::model::PatientId;
use crate::storage::{Action, AuditEvent, AuditFilter, Cursor};
use crate::sys::clock::{parse_rfc3339, rfc3339};
use tonic::{Request, Response, Status};

/// Frames per message of `GetSessionAngles`.
const ANGLE_BATCH_FRAMES: usize = 1000;

pub type SessionAngles = tokio_stream::Iter<std::vec::IntoIter<Result<pb::AngleBatch, Status>>>;

#[tracing::instrument(skip_all, fields(patient_ref = tracing::field::Empty))]
pub(in crate::grpc::server) async fn register_patient(
    ctx: &Context,
    request: Request<pb::RegisterPatientRequest>,
) -> Result<Response<pb::Patient>, Status> {
    let access = ctx
        .authorize(
            &request,
            Rpc::RegisterPatient,
            Action::Create,
            Scope::PatientsWrite,
        )
        .await?;
    let r = request.into_inner();
    let mut event = access.event();
    event.patient_id = r.patient_id.clone();
    access.record_patient(&r.patient_id);
    let result = async {
        let id =
            PatientId::parse(&r.patient_id).map_err(|m| ServiceError::invalid("patient_id", m))?;
        let created = access
            .store
            .register_patient(id.as_str(), Some(&event))
            .await?;
        Ok::<_, ServiceError>(pb::Patient {
            patient_id: r.patient_id.clone(),
            created_at: rfc3339(created),
        })
    }
    .await;
    access
        .finish(event, true, result.map_err(Status::from))
        .await
        .map(Response::new)
}

#[tracing::instrument(skip_all, fields(calibration_id = %request.get_ref().calibration_id, patient_ref = tracing::field::Empty))]
pub(in crate::grpc::server) async fn get_calibration(
    ctx: &Context,
    request: Request<pb::GetCalibrationRequest>,
) -> Result<Response<pb::Calibration>, Status> {
    let access = ctx
        .authorize(&request, Rpc::GetCalibration, Action::Read, Scope::Read)
        .await?;
    let r = request.into_inner();
    let mut event = access.event();
    event.calibration_id = r.calibration_id.clone();
    let result = async {
        let id = required("calibration_id", &r.calibration_id)?;
        let c = access.store.get_calibration(id).await?.ok_or_else(|| {
            ServiceError::not_found(
                Reason::CalibrationNotFound,
                "calibration_id",
                "no such calibration",
            )
        })?;
        event.patient_id = c.patient_id.clone();
        access.record_patient(&c.patient_id);
        Ok::<_, ServiceError>(convert::calibration(&c))
    }
    .await;
    access
        .finish(event, false, result.map_err(Status::from))
        .await
        .map(Response::new)
}

#[tracing::instrument(skip_all, fields(patient_ref = tracing::field::Empty))]
pub(in crate::grpc::server) async fn list_calibrations(
    ctx: &Context,
    request: Request<pb::ListCalibrationsRequest>,
) -> Result<Response<pb::ListCalibrationsResponse>, Status> {
    let access = ctx
        .authorize(&request, Rpc::ListCalibrations, Action::Read, Scope::Read)
        .await?;
    let r = request.into_inner();
    let mut event = access.event();
    event.patient_id = r.patient_id.clone();
    access.record_patient(&r.patient_id);
    let store = &access.store;
    let result = async {
        known_patient(store, &r.patient_id)
            .await
            .map_err(|e| ServiceError::from_open(e, ""))?;
        let page = Page::new(&r.page_token, r.page_size, |t| {
            t.strip_prefix('v')?.parse().ok().map(Cursor::Version)
        })?;
        let rows = store
            .list_calibrations(&r.patient_id, page.limit + 1, page.cursor.as_ref())
            .await?;
        let (rows, next_page_token) = page.cut(rows, |c| format!("v{}", c.version));
        Ok::<_, ServiceError>(pb::ListCalibrationsResponse {
            calibrations: rows.iter().map(convert::calibration).collect(),
            next_page_token,
        })
    }
    .await;
    access
        .finish(event, false, result.map_err(Status::from))
        .await
        .map(Response::new)
}

#[tracing::instrument(skip_all, fields(session_id = %request.get_ref().session_id, patient_ref = tracing::field::Empty, calibration_id = tracing::field::Empty))]
pub(in crate::grpc::server) async fn get_session(
    ctx: &Context,
    request: Request<pb::GetSessionRequest>,
) -> Result<Response<pb::SessionSummary>, Status> {
    let access = ctx
        .authorize(&request, Rpc::GetSession, Action::Read, Scope::Read)
        .await?;
    let r = request.into_inner();
    let mut event = access.event();
    let result = existing_session(&access, &r.session_id, &mut event)
        .await
        .map(|s| convert::session_summary(&s));
    access
        .finish(event, false, result.map_err(Status::from))
        .await
        .map(Response::new)
}

#[tracing::instrument(skip_all, fields(session_id = %request.get_ref().session_id, patient_ref = tracing::field::Empty, calibration_id = tracing::field::Empty))]
pub(in crate::grpc::server) async fn get_session_angles(
    ctx: &Context,
    request: Request<pb::GetSessionAnglesRequest>,
) -> Result<Response<SessionAngles>, Status> {
    let access = ctx
        .authorize(&request, Rpc::GetSessionAngles, Action::Read, Scope::Read)
        .await?;
    let r = request.into_inner();
    let mut event = access.event();
    let result = async {
        let s = existing_session(&access, &r.session_id, &mut event).await?;
        if s.frames_expired_at_us.is_some() {
            return Err(ServiceError::frames_expired(&s.session_id));
        }
        let frames = access.store.load_frames(&s.session_id).await?;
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
        Ok::<_, ServiceError>(tokio_stream::iter(batches))
    }
    .await;
    access
        .finish(event, false, result.map_err(Status::from))
        .await
        .map(Response::new)
}

#[tracing::instrument(skip_all, fields(patient_ref = tracing::field::Empty))]
pub(in crate::grpc::server) async fn list_sessions(
    ctx: &Context,
    request: Request<pb::ListSessionsRequest>,
) -> Result<Response<pb::ListSessionsResponse>, Status> {
    let access = ctx
        .authorize(&request, Rpc::ListSessions, Action::Read, Scope::Read)
        .await?;
    let r = request.into_inner();
    let mut event = access.event();
    event.patient_id = r.patient_id.clone();
    access.record_patient(&r.patient_id);
    let store = &access.store;
    let result = async {
        known_patient(store, &r.patient_id)
            .await
            .map_err(|e| ServiceError::from_open(e, ""))?;
        let page = Page::new(&r.page_token, r.page_size, |t| {
            let (ts, id) = t.split_once(':')?;
            Some(Cursor::Started(ts.parse().ok()?, id.to_owned()))
        })?;
        let rows = store
            .list_sessions(&r.patient_id, page.limit + 1, page.cursor.as_ref())
            .await?;
        let (rows, next_page_token) =
            page.cut(rows, |s| format!("{}:{}", s.started_at_us, s.session_id));
        Ok::<_, ServiceError>(pb::ListSessionsResponse {
            sessions: rows.iter().map(convert::session_summary).collect(),
            next_page_token,
        })
    }
    .await;
    access
        .finish(event, false, result.map_err(Status::from))
        .await
        .map(Response::new)
}

#[tracing::instrument(skip_all)]
pub(in crate::grpc::server) async fn list_audit_events(
    ctx: &Context,
    request: Request<pb::ListAuditEventsRequest>,
) -> Result<Response<pb::ListAuditEventsResponse>, Status> {
    let access = ctx
        .authorize(
            &request,
            Rpc::ListAuditEvents,
            Action::Read,
            Scope::AuditRead,
        )
        .await?;
    let r = request.into_inner();
    let mut event = access.event();
    event.patient_id = r.patient_id.clone();
    let result = async {
        let time = |field: &str, s: &str| -> Result<Option<i64>, ServiceError> {
            match s {
                "" => Ok(None),
                s => parse_rfc3339(s).map(Some).ok_or_else(|| {
                    ServiceError::invalid(field, format!("`{s}` is not an RFC 3339 time"))
                }),
            }
        };
        let filter = AuditFilter {
            patient_id: r.patient_id.clone(),
            since_us: time("since", &r.since)?,
            until_us: time("until", &r.until)?,
        };
        let page = Page::new(&r.page_token, r.page_size, |t| {
            let (ts, id) = t.split_once(':')?;
            Some((ts.parse().ok()?, id.to_owned()))
        })?;
        let rows = access
            .store
            .list_audit(&filter, page.limit + 1, page.cursor.as_ref())
            .await?;
        let (rows, next_page_token) =
            page.cut(rows, |e| format!("{}:{}", e.recorded_at_us, e.event_id));
        Ok::<_, ServiceError>(pb::ListAuditEventsResponse {
            events: rows.iter().map(convert::audit_event).collect(),
            next_page_token,
        })
    }
    .await;
    access
        .finish(event, false, result.map_err(Status::from))
        .await
        .map(Response::new)
}

/// The session named, its ids recorded on the current span and in the
/// audit row.
pub(super) async fn existing_session(
    access: &Access,
    session_id: &str,
    event: &mut AuditEvent,
) -> Result<crate::session::SessionRecord, ServiceError> {
    event.session_id = session_id.to_owned();
    let id = required("session_id", session_id)?;
    let s = access
        .store
        .get_session(id)
        .await?
        .ok_or_else(ServiceError::session_not_found)?;
    tracing::Span::current().record("calibration_id", s.calibration_id.as_str());
    access.record_patient(&s.patient_id);
    event.patient_id = s.patient_id.clone();
    event.calibration_id = s.calibration_id.clone();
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
pub(super) struct Page<C> {
    pub(super) cursor: Option<C>,
    pub(super) limit: i64,
}

impl<C> Page<C> {
    /// `token` is empty for the first page, else one this service issued
    /// (`parse` reads it back); a size of 0 is 20, and at most 100.
    pub(super) fn new(
        token: &str,
        size: u32,
        parse: impl Fn(&str) -> Option<C>,
    ) -> Result<Page<C>, ServiceError> {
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
    pub(super) fn cut<T>(
        &self,
        mut rows: Vec<T>,
        token: impl Fn(&T) -> String,
    ) -> (Vec<T>, String) {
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
        let page = Page::<()>::new("", 2, |_| None).unwrap();
        let (rows, next) = page.cut(vec![5, 4, 3], |n| format!("v{n}"));
        assert_eq!((rows, next.as_str()), (vec![5, 4], "v4"));
        let (rows, next) = page.cut(vec![2, 1], |n| format!("v{n}"));
        assert_eq!((rows, next.as_str()), (vec![2, 1], ""));
        assert!(Page::<()>::new("bogus", 0, |_| None).is_err());
    }
}
