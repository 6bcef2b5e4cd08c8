//! GetPatientProgress: a page of a patient's sessions as rows, and over the
//! whole range the figures' trends and the adherence. Two queries a page
//! (the page, and every session of the range for the aggregates), both on
//! stored summaries.

use super::queries::Page;
use crate::grpc::api::convert;
use crate::grpc::pb;
use crate::grpc::server::auth::Scope;
use crate::grpc::server::context::Context;
use crate::grpc::server::error::ServiceError;
use crate::grpc::server::method::Rpc;
use crate::live::open::OpenError;
use crate::model::PatientId;
use crate::session::progress::{self, day_of};
use crate::storage::Action;
use crate::sys::clock::{parse_rfc3339, rfc3339};
use jiff::civil::Date;
use jiff::tz::TimeZone;
use tonic::{Request, Response, Status};

/// Adherence's default: 16 days with data in 30 (CPT 98977).
const DEFAULT_THRESHOLD_DAYS: u32 = 16;

#[tracing::instrument(skip_all, fields(patient_ref = tracing::field::Empty))]
pub(in crate::grpc::server) async fn get_patient_progress(
    ctx: &Context,
    request: Request<pb::GetPatientProgressRequest>,
) -> Result<Response<pb::PatientProgress>, Status> {
    let access = ctx
        .authorize(&request, Rpc::GetPatientProgress, Action::Read, Scope::Read)
        .await?;
    let r = request.into_inner();
    let mut event = access.event();
    event.patient_id = r.patient_id.clone();
    access.record_patient(&r.patient_id);
    let store = &access.store;
    let now = ctx.sessions.clock().now_us();
    let result = async {
        PatientId::parse(&r.patient_id).map_err(|m| ServiceError::invalid("patient_id", m))?;
        let (tz_name, tz) = time_zone(r.time_zone.as_deref())?;
        let threshold = r.adherence_threshold_days.unwrap_or(DEFAULT_THRESHOLD_DAYS);
        if !(1..=30).contains(&threshold) {
            return Err(ServiceError::invalid(
                "adherence_threshold_days",
                format!("{threshold}: from 1 to 30 days"),
            ));
        }
        let since = r
            .since
            .as_deref()
            .map(|s| instant("since", s, &tz, false))
            .transpose()?;
        let until = match r.until.as_deref() {
            Some(s) => instant("until", s, &tz, true)?,
            None => now,
        };
        if since.is_some_and(|s| until < s) {
            return Err(ServiceError::invalid(
                "until",
                format!("{} is before since", rfc3339(until)),
            ));
        }
        // The aggregate query first: it also says whether the patient is
        // there (another clinic's reads as missing).
        let all = store
            .progress_sessions(&r.patient_id, (since.unwrap_or(i64::MIN), until))
            .await?
            .ok_or_else(|| {
                ServiceError::from_open(OpenError::UnknownPatient(r.patient_id.clone()), "")
            })?;
        let since = since.unwrap_or_else(|| all.first().map_or(until, |s| s.started_at_us));
        let page = Page::new(&r.page_token, r.page_size, |t| {
            let (ts, id) = t.split_once(':')?;
            Some((ts.parse::<i64>().ok()?, id.to_owned()))
        })?;
        let after = page.cursor.as_ref().map(|(t, id)| (*t, id.as_str()));
        let rows = store
            .progress_page(&r.patient_id, (since, until), after, page.limit + 1)
            .await?;
        let (rows, next_page_token) = page.cut(rows, |(s, _)| {
            format!("{}:{}", s.started_at_us, s.session_id)
        });
        let adherence = if until > since {
            let (first, last) = (day_of(since, &tz), day_of(until - 1, &tz));
            progress::adherence(&all, &tz, first, last, threshold as usize)
        } else {
            Vec::new()
        };
        Ok::<_, ServiceError>(pb::PatientProgress {
            rows: rows
                .iter()
                .map(|(s, q)| convert::progress_row(s, q, &tz))
                .collect(),
            next_page_token,
            trends: progress::trends(&all)
                .iter()
                .map(convert::figure_trend)
                .collect(),
            adherence: adherence.iter().map(convert::adherence_period).collect(),
            since: rfc3339(since),
            until: rfc3339(until),
            time_zone: tz_name,
            sessions: all.len() as u32,
            counted_sessions: all.iter().filter(|s| progress::counted(s)).count() as u32,
        })
    }
    .await;
    access
        .finish(event, false, result.map_err(Status::from))
        .await
        .map(Response::new)
}

/// The IANA zone asked for (UTC when unset), and its name.
fn time_zone(name: Option<&str>) -> Result<(String, TimeZone), ServiceError> {
    match name.filter(|n| !n.is_empty()) {
        None => Ok(("UTC".into(), TimeZone::UTC)),
        Some(n) => jiff::tz::db()
            .get(n)
            .map(|tz| (n.to_owned(), tz))
            .map_err(|_| {
                ServiceError::invalid(
                    "time_zone",
                    format!("`{n}` is not an IANA time zone (such as Europe/Berlin)"),
                )
            }),
    }
}

/// An RFC 3339 time, or a date in `tz`: its start, or (`end`) the start
/// of the day after it.
fn instant(field: &str, text: &str, tz: &TimeZone, end: bool) -> Result<i64, ServiceError> {
    if let Some(us) = parse_rfc3339(text) {
        return Ok(us);
    }
    let bad = || {
        ServiceError::invalid(
            field,
            format!("`{text}` is neither an RFC 3339 time nor a date (YYYY-MM-DD)"),
        )
    };
    let date: Date = text.parse().map_err(|_| bad())?;
    let day = if end {
        date.tomorrow().map_err(|_| bad())?
    } else {
        date
    };
    let start = day.to_zoned(tz.clone()).map_err(|_| bad())?;
    Ok(start.timestamp().as_microsecond())
}
