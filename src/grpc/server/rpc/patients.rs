//! ListPatients: the clinic's patients, a page at a time.
//!
//! ErasePatient: the patient marked first (its reads are NOT_FOUND and no
//! session can start for it from then on), its frames deleted in batches,
//! then its rows with the erasure's audit row. A platform that lost the
//! answer retries: an erasure that stopped half way is finished, one that
//! finished is NOT_FOUND.

use super::queries::Page;
use crate::grpc::api::Reason;
use crate::grpc::pb;
use crate::grpc::server::auth::Scope;
use crate::grpc::server::context::Context;
use crate::grpc::server::error::ServiceError;
use crate::grpc::server::method::Rpc;
use crate::live::open::OpenError;
use crate::model::PatientId;
use crate::storage::{Action, Marked};
use crate::sys::clock::rfc3339;
use tonic::{Request, Response, Status};
use tracing::info;

#[tracing::instrument(skip_all)]
pub(in crate::grpc::server) async fn list_patients(
    ctx: &Context,
    request: Request<pb::ListPatientsRequest>,
) -> Result<Response<pb::ListPatientsResponse>, Status> {
    let access = ctx
        .authorize(&request, Rpc::ListPatients, Action::Read, Scope::Read)
        .await?;
    let r = request.into_inner();
    let event = access.event();
    let result = async {
        let page = Page::new(&r.page_token, r.page_size, |t| {
            t.strip_prefix('p').map(str::to_owned)
        })?;
        let after = page.cursor.clone().unwrap_or_default();
        let rows = access.store.list_patients(&after, page.limit + 1).await?;
        let (rows, next_page_token) = page.cut(rows, |(id, _)| format!("p{id}"));
        Ok::<_, ServiceError>(pb::ListPatientsResponse {
            patients: rows
                .into_iter()
                .map(|(patient_id, created)| pb::Patient {
                    patient_id,
                    created_at: rfc3339(created),
                })
                .collect(),
            next_page_token,
        })
    }
    .await;
    access
        .finish(event, false, result.map_err(Status::from))
        .await
        .map(Response::new)
}

#[tracing::instrument(skip_all, fields(patient_ref = tracing::field::Empty))]
pub(in crate::grpc::server) async fn erase_patient(
    ctx: &Context,
    request: Request<pb::ErasePatientRequest>,
) -> Result<Response<pb::ErasePatientResponse>, Status> {
    let access = ctx
        .authorize(
            &request,
            Rpc::ErasePatient,
            Action::Delete,
            Scope::PatientsErase,
        )
        .await?;
    let r = request.into_inner();
    let mut event = access.event();
    event.patient_id = r.patient_id.clone();
    access.record_patient(&r.patient_id);
    let store = &access.store;
    let metrics = &ctx.config.metrics;
    let result = async {
        PatientId::parse(&r.patient_id).map_err(|m| ServiceError::invalid("patient_id", m))?;
        match store.mark_erasing(&r.patient_id).await? {
            Marked::Erasing => {}
            Marked::NotFound => {
                return Err(ServiceError::from_open(
                    OpenError::UnknownPatient(r.patient_id.clone()),
                    "",
                ));
            }
            Marked::Live(session_id) => {
                return Err(ServiceError::precondition(
                    Reason::SessionStillOpen,
                    "patient_id",
                    format!(
                        "session `{session_id}` of this patient is live: erase it once the session has ended"
                    ),
                ));
            }
        }
        let mut frames = 0;
        loop {
            let n = store.erase_frames_batch(&r.patient_id).await?;
            if n == 0 {
                break;
            }
            frames += n;
            metrics.erasure_frames_deleted.inc_by(n);
        }
        let erased = store
            .finish_erasure(&r.patient_id, frames, Some(&event))
            .await?;
        metrics.patients_erased.inc();
        info!(
            calibrations = erased.calibrations,
            sessions = erased.sessions,
            frames = erased.frames,
            "patient erased"
        );
        Ok::<_, ServiceError>(pb::ErasePatientResponse {
            patient_id: r.patient_id.clone(),
            calibrations: erased.calibrations,
            sessions: erased.sessions,
            frames: erased.frames,
        })
    }
    .await;
    access
        .finish(event, true, result.map_err(Status::from))
        .await
        .map(Response::new)
}
