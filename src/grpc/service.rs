//! `GaitService`: the table of RPCs. Each one is handled in the file of its
//! family (`calibrate`, `align`, `joint_angles`, `queries`); what they share
//! is here: the store of the caller's tenant, the live sessions, the
//! limits and the server's lifecycle.

use super::lifecycle::Lifecycle;
use super::pb::{self, gait_service_server::GaitService};
use super::server::ServerConfig;
use super::{align, calibrate, joint_angles, queries};
use crate::session::Sessions;
use crate::storage::Store;
use tonic::{Request, Response, Status, Streaming};

/// The tenant (clinic) a request acts for, set on the request's extensions
/// by whatever authenticated it. A request without one is the default
/// tenant's: the server has no authentication yet.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Tenant(pub String);

pub struct GaitServiceImpl {
    store: Store,
    pub(super) sessions: Sessions,
    pub(super) config: ServerConfig,
    pub(super) lifecycle: Lifecycle,
}

impl GaitServiceImpl {
    /// Must run inside a Tokio runtime: it starts the checkpoint writer.
    pub fn new(store: Store, config: ServerConfig, lifecycle: Lifecycle) -> Self {
        GaitServiceImpl {
            sessions: Sessions::start(store.clone(), config.checkpoint_interval),
            store,
            config,
            lifecycle,
        }
    }

    /// The store a request may use: its tenant's. Every handler gets its
    /// store here and nowhere else.
    pub(super) fn store_for<T>(&self, request: &Request<T>) -> Store {
        match request.extensions().get::<Tenant>() {
            Some(Tenant(t)) => self.store.for_tenant(t.as_str()),
            None => self.store.clone(),
        }
    }
}

#[tonic::async_trait]
impl GaitService for GaitServiceImpl {
    async fn calibrate(
        &self,
        request: Request<Streaming<pb::CalibrateRequest>>,
    ) -> Result<Response<pb::CalibrateResponse>, Status> {
        calibrate::calibrate(self, request).await
    }

    type AlignStreamStream = align::AlignResponses;

    async fn align_stream(
        &self,
        request: Request<Streaming<pb::AlignRequest>>,
    ) -> Result<Response<Self::AlignStreamStream>, Status> {
        align::align_stream(self, request).await
    }

    type ComputeJointAnglesStream = joint_angles::JointAnglesResponses;

    async fn compute_joint_angles(
        &self,
        request: Request<Streaming<pb::JointAnglesRequest>>,
    ) -> Result<Response<Self::ComputeJointAnglesStream>, Status> {
        joint_angles::compute_joint_angles(self, request).await
    }

    async fn register_patient(
        &self,
        request: Request<pb::RegisterPatientRequest>,
    ) -> Result<Response<pb::Patient>, Status> {
        queries::register_patient(&self.store_for(&request), request.into_inner()).await
    }

    async fn get_calibration(
        &self,
        request: Request<pb::GetCalibrationRequest>,
    ) -> Result<Response<pb::Calibration>, Status> {
        queries::get_calibration(&self.store_for(&request), request.into_inner()).await
    }

    async fn list_calibrations(
        &self,
        request: Request<pb::ListCalibrationsRequest>,
    ) -> Result<Response<pb::ListCalibrationsResponse>, Status> {
        queries::list_calibrations(&self.store_for(&request), request.into_inner()).await
    }

    async fn get_session(
        &self,
        request: Request<pb::GetSessionRequest>,
    ) -> Result<Response<pb::SessionSummary>, Status> {
        queries::get_session(&self.store_for(&request), request.into_inner()).await
    }

    type GetSessionAnglesStream = queries::SessionAngles;

    async fn get_session_angles(
        &self,
        request: Request<pb::GetSessionAnglesRequest>,
    ) -> Result<Response<Self::GetSessionAnglesStream>, Status> {
        queries::get_session_angles(&self.store_for(&request), request.into_inner()).await
    }

    async fn list_sessions(
        &self,
        request: Request<pb::ListSessionsRequest>,
    ) -> Result<Response<pb::ListSessionsResponse>, Status> {
        queries::list_sessions(&self.store_for(&request), request.into_inner()).await
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::storage::{DEFAULT_TENANT, DatabaseUrl};

    #[tokio::test]
    async fn a_request_gets_the_store_of_its_tenant() {
        let store = Store::connect(&DatabaseUrl::new("sqlite::memory:"))
            .await
            .unwrap();
        let (lifecycle, _control) = Lifecycle::new();
        let svc = GaitServiceImpl::new(store, ServerConfig::default(), lifecycle);
        let plain = Request::new(());
        assert_eq!(svc.store_for(&plain).tenant(), DEFAULT_TENANT);
        let mut tagged = Request::new(());
        tagged.extensions_mut().insert(Tenant("clinic-a".into()));
        assert_eq!(svc.store_for(&tagged).tenant(), "clinic-a");
    }
}
