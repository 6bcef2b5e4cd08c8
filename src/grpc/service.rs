//! `GaitService`: the table of RPCs. Each one is handled in the file of its
//! family (`calibrate`, `align`, `joint_angles`, `queries`) with the
//! [`Context`] they share.

use super::context::Context;
use super::pb::{self, gait_service_server::GaitService};
use super::{align, calibrate, joint_angles, queries, telemetry};
use tonic::{Request, Response, Status, Streaming};
use tracing::Instrument;

/// The service: a thin table over the handlers.
pub struct GaitServiceImpl(Context);

impl GaitServiceImpl {
    pub fn new(context: Context) -> Self {
        GaitServiceImpl(context)
    }
}

#[tonic::async_trait]
impl GaitService for GaitServiceImpl {
    async fn calibrate(
        &self,
        request: Request<Streaming<pb::CalibrateRequest>>,
    ) -> Result<Response<pb::CalibrateResponse>, Status> {
        let span = telemetry::rpc_span(request.metadata(), "Calibrate");
        self.0
            .observe("Calibrate", false, calibrate::calibrate(&self.0, request))
            .instrument(span)
            .await
    }

    type AlignStreamStream = align::AlignResponses;

    async fn align_stream(
        &self,
        request: Request<Streaming<pb::AlignRequest>>,
    ) -> Result<Response<Self::AlignStreamStream>, Status> {
        let span = telemetry::rpc_span(request.metadata(), "AlignStream");
        self.0
            .observe("AlignStream", false, align::align_stream(&self.0, request))
            .instrument(span)
            .await
    }

    type ComputeJointAnglesStream = joint_angles::JointAnglesResponses;

    async fn compute_joint_angles(
        &self,
        request: Request<Streaming<pb::JointAnglesRequest>>,
    ) -> Result<Response<Self::ComputeJointAnglesStream>, Status> {
        let span = telemetry::rpc_span(request.metadata(), "ComputeJointAngles");
        self.0
            .observe(
                "ComputeJointAngles",
                false,
                joint_angles::compute_joint_angles(&self.0, request),
            )
            .instrument(span)
            .await
    }

    async fn register_patient(
        &self,
        request: Request<pb::RegisterPatientRequest>,
    ) -> Result<Response<pb::Patient>, Status> {
        let span = telemetry::rpc_span(request.metadata(), "RegisterPatient");
        self.0
            .observe(
                "RegisterPatient",
                true,
                queries::register_patient(&self.0, request),
            )
            .instrument(span)
            .await
    }

    async fn get_calibration(
        &self,
        request: Request<pb::GetCalibrationRequest>,
    ) -> Result<Response<pb::Calibration>, Status> {
        let span = telemetry::rpc_span(request.metadata(), "GetCalibration");
        self.0
            .observe(
                "GetCalibration",
                true,
                queries::get_calibration(&self.0, request),
            )
            .instrument(span)
            .await
    }

    async fn list_calibrations(
        &self,
        request: Request<pb::ListCalibrationsRequest>,
    ) -> Result<Response<pb::ListCalibrationsResponse>, Status> {
        let span = telemetry::rpc_span(request.metadata(), "ListCalibrations");
        self.0
            .observe(
                "ListCalibrations",
                true,
                queries::list_calibrations(&self.0, request),
            )
            .instrument(span)
            .await
    }

    async fn get_session(
        &self,
        request: Request<pb::GetSessionRequest>,
    ) -> Result<Response<pb::SessionSummary>, Status> {
        let span = telemetry::rpc_span(request.metadata(), "GetSession");
        self.0
            .observe("GetSession", true, queries::get_session(&self.0, request))
            .instrument(span)
            .await
    }

    type GetSessionAnglesStream = queries::SessionAngles;

    async fn get_session_angles(
        &self,
        request: Request<pb::GetSessionAnglesRequest>,
    ) -> Result<Response<Self::GetSessionAnglesStream>, Status> {
        let span = telemetry::rpc_span(request.metadata(), "GetSessionAngles");
        self.0
            .observe(
                "GetSessionAngles",
                true,
                queries::get_session_angles(&self.0, request),
            )
            .instrument(span)
            .await
    }

    async fn list_sessions(
        &self,
        request: Request<pb::ListSessionsRequest>,
    ) -> Result<Response<pb::ListSessionsResponse>, Status> {
        let span = telemetry::rpc_span(request.metadata(), "ListSessions");
        self.0
            .observe(
                "ListSessions",
                true,
                queries::list_sessions(&self.0, request),
            )
            .instrument(span)
            .await
    }

    async fn list_audit_events(
        &self,
        request: Request<pb::ListAuditEventsRequest>,
    ) -> Result<Response<pb::ListAuditEventsResponse>, Status> {
        let span = telemetry::rpc_span(request.metadata(), "ListAuditEvents");
        self.0
            .observe(
                "ListAuditEvents",
                true,
                queries::list_audit_events(&self.0, request),
            )
            .instrument(span)
            .await
    }
}
