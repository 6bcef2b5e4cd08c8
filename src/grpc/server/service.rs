//! `GaitService`: the table of RPCs. Each one is handled in the file of its
//! family under `rpc/` with the [`Context`] they share; this table gives
//! each its span (a child of the caller's `traceparent`) and counts its
//! outcome.

use super::context::Context;
use super::method::Rpc;
use super::rpc::{align, calibrate, export, joint_angles, patients, progress, queries, watch};
use super::telemetry;
use crate::grpc::pb::{self, gait_service_server::GaitService};
use tonic::{Request, Response, Status, Streaming};
use tracing::Instrument;

/// The service: a thin table over the handlers.
pub struct GaitServiceImpl(Context);

impl GaitServiceImpl {
    pub fn new(context: Context) -> Self {
        GaitServiceImpl(context)
    }
}

/// Runs `$handler` for `$rpc` in the RPC's span, counting its outcome.
macro_rules! handle {
    ($self:ident, $rpc:expr, $request:ident, $handler:path) => {{
        let span = telemetry::rpc_span($request.metadata(), $rpc.as_str());
        $self
            .0
            .observe($rpc, $handler(&$self.0, $request))
            .instrument(span)
            .await
    }};
}

#[tonic::async_trait]
impl GaitService for GaitServiceImpl {
    async fn calibrate(
        &self,
        request: Request<Streaming<pb::CalibrateRequest>>,
    ) -> Result<Response<pb::CalibrateResponse>, Status> {
        handle!(self, Rpc::Calibrate, request, calibrate::calibrate)
    }

    type AlignStreamStream = align::AlignResponses;

    async fn align_stream(
        &self,
        request: Request<Streaming<pb::AlignRequest>>,
    ) -> Result<Response<Self::AlignStreamStream>, Status> {
        handle!(self, Rpc::AlignStream, request, align::align_stream)
    }

    type ComputeJointAnglesStream = joint_angles::JointAnglesResponses;

    async fn compute_joint_angles(
        &self,
        request: Request<Streaming<pb::JointAnglesRequest>>,
    ) -> Result<Response<Self::ComputeJointAnglesStream>, Status> {
        handle!(
            self,
            Rpc::ComputeJointAngles,
            request,
            joint_angles::compute_joint_angles
        )
    }

    async fn register_patient(
        &self,
        request: Request<pb::RegisterPatientRequest>,
    ) -> Result<Response<pb::Patient>, Status> {
        handle!(
            self,
            Rpc::RegisterPatient,
            request,
            queries::register_patient
        )
    }

    async fn get_calibration(
        &self,
        request: Request<pb::GetCalibrationRequest>,
    ) -> Result<Response<pb::Calibration>, Status> {
        handle!(self, Rpc::GetCalibration, request, queries::get_calibration)
    }

    async fn list_calibrations(
        &self,
        request: Request<pb::ListCalibrationsRequest>,
    ) -> Result<Response<pb::ListCalibrationsResponse>, Status> {
        handle!(
            self,
            Rpc::ListCalibrations,
            request,
            queries::list_calibrations
        )
    }

    async fn get_session(
        &self,
        request: Request<pb::GetSessionRequest>,
    ) -> Result<Response<pb::SessionSummary>, Status> {
        handle!(self, Rpc::GetSession, request, queries::get_session)
    }

    type GetSessionAnglesStream = queries::SessionAngles;

    async fn get_session_angles(
        &self,
        request: Request<pb::GetSessionAnglesRequest>,
    ) -> Result<Response<Self::GetSessionAnglesStream>, Status> {
        handle!(
            self,
            Rpc::GetSessionAngles,
            request,
            queries::get_session_angles
        )
    }

    type WatchSessionStream = watch::WatchResponses;

    async fn watch_session(
        &self,
        request: Request<pb::WatchSessionRequest>,
    ) -> Result<Response<Self::WatchSessionStream>, Status> {
        handle!(self, Rpc::WatchSession, request, watch::watch_session)
    }

    async fn list_sessions(
        &self,
        request: Request<pb::ListSessionsRequest>,
    ) -> Result<Response<pb::ListSessionsResponse>, Status> {
        handle!(self, Rpc::ListSessions, request, queries::list_sessions)
    }

    async fn get_patient_progress(
        &self,
        request: Request<pb::GetPatientProgressRequest>,
    ) -> Result<Response<pb::PatientProgress>, Status> {
        handle!(
            self,
            Rpc::GetPatientProgress,
            request,
            progress::get_patient_progress
        )
    }

    async fn list_patients(
        &self,
        request: Request<pb::ListPatientsRequest>,
    ) -> Result<Response<pb::ListPatientsResponse>, Status> {
        handle!(self, Rpc::ListPatients, request, patients::list_patients)
    }

    async fn erase_patient(
        &self,
        request: Request<pb::ErasePatientRequest>,
    ) -> Result<Response<pb::ErasePatientResponse>, Status> {
        handle!(self, Rpc::ErasePatient, request, patients::erase_patient)
    }

    async fn export_session_fhir(
        &self,
        request: Request<pb::ExportSessionFhirRequest>,
    ) -> Result<Response<pb::FhirBundle>, Status> {
        handle!(
            self,
            Rpc::ExportSessionFhir,
            request,
            export::export_session_fhir
        )
    }

    async fn list_audit_events(
        &self,
        request: Request<pb::ListAuditEventsRequest>,
    ) -> Result<Response<pb::ListAuditEventsResponse>, Status> {
        handle!(
            self,
            Rpc::ListAuditEvents,
            request,
            queries::list_audit_events
        )
    }
}
