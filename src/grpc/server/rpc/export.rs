//! ExportSessionFhir: an ended session as a FHIR R4 Bundle, built by the
//! pure `fhir` module from the stored summary (and, with curves, the
//! stored frames).

use super::queries::existing_session;
use crate::fhir::resources::Resource;
use crate::fhir::{self, BundleKind};
use crate::grpc::api::Reason;
use crate::grpc::pb;
use crate::grpc::server::auth::Scope;
use crate::grpc::server::context::Context;
use crate::grpc::server::error::ServiceError;
use crate::grpc::server::method::Rpc;
use crate::model::AngleSeries;
use crate::session::{fhir_results, fhir_session};
use crate::storage::{Action, StorageError, StoredFrame};
use tonic::{Request, Response, Status};

#[tracing::instrument(skip_all, fields(session_id = %request.get_ref().session_id, patient_ref = tracing::field::Empty, calibration_id = tracing::field::Empty))]
pub(in crate::grpc::server) async fn export_session_fhir(
    ctx: &Context,
    request: Request<pb::ExportSessionFhirRequest>,
) -> Result<Response<pb::FhirBundle>, Status> {
    let access = ctx
        .authorize(&request, Rpc::ExportSessionFhir, Action::Read, Scope::Read)
        .await?;
    let r = request.into_inner();
    let mut event = access.event();
    let now_us = ctx.sessions.clock().now_us();
    let result = async {
        let kind = match pb::FhirBundleType::try_from(r.bundle_type) {
            Ok(pb::FhirBundleType::Unspecified | pb::FhirBundleType::Transaction) => {
                BundleKind::Transaction
            }
            Ok(pb::FhirBundleType::Collection) => BundleKind::Collection,
            Err(_) => {
                return Err(ServiceError::invalid(
                    "bundle_type",
                    format!("{} is not a bundle type", r.bundle_type),
                ));
            }
        };
        let s = existing_session(&access, &r.session_id, &mut event).await?;
        let store = &access.store;
        let method = store
            .get_calibration(&s.calibration_id)
            .await?
            .map_or("unrecorded", |c| c.calibration.method.name());
        let session = fhir_session(store.tenant(), &s, method).ok_or_else(|| {
            ServiceError::precondition(
                Reason::SessionStillOpen,
                "session_id",
                "the session is still live: only an ended session is exported",
            )
        })?;
        if r.curves && s.frames_expired_at_us.is_some() {
            return Err(ServiceError::frames_expired(&s.session_id));
        }
        let curves = if r.curves {
            let frames = store.load_frames(&s.session_id).await?;
            Some(AngleSeries {
                times: frames.iter().map(|f| f.timestamp_us as f64 / 1e6).collect(),
                frames: frames.iter().map(StoredFrame::angles).collect(),
            })
        } else {
            None
        };
        let fhir = &ctx.config.fhir;
        let results = fhir_results(&s);
        let bundle = fhir::bundle(
            session,
            &results,
            fhir::Options {
                kind,
                codes: &fhir.codes,
                patient_system: &fhir.patient_system,
                curves: curves.as_ref(),
                now_us,
            },
        )
        .map_err(|e| corrupt(&s.session_id, e.to_string()))?;
        let (mut observations, mut absent) = (0, 0);
        for e in &bundle.entry {
            if let Resource::Observation(o) = &e.resource {
                observations += 1;
                absent += u32::from(o.data_absent_reason.is_some());
            }
        }
        let json =
            serde_json::to_vec(&bundle).map_err(|e| corrupt(&s.session_id, e.to_string()))?;
        Ok::<_, ServiceError>(pb::FhirBundle {
            json,
            observations,
            absent,
        })
    }
    .await;
    access
        .finish(event, false, result.map_err(Status::from))
        .await
        .map(Response::new)
}

/// The Bundle could not be built: a gaitq bug (a figure without a code),
/// logged, never sent.
fn corrupt(session_id: &str, reason: String) -> ServiceError {
    ServiceError::Storage(StorageError::Corrupt {
        what: "session's FHIR export",
        id: session_id.to_owned(),
        reason,
    })
}
