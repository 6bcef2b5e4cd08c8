//! A client of gaitq: how it connects (`connect`, [`Credentials`]), the
//! reference edge gateway (`gateway`: streams a recording, calibrating
//! first, and resumes after failures so that the server ends with every
//! frame exactly once), the read calls (`reads`) and the load generator
//! (`load`). Its results are its own types (`views`), not wire types.
//! **Invariant:** nothing here names the server; what it shares with it
//! comes from `api`.

mod decode;
mod gateway;
pub mod load;
mod patients;
mod progress;
mod reads;
pub mod requests;
mod views;

pub use gateway::{ReplayOptions, ReplayOutcome, replay};
pub use patients::{ErasedCounts, erase_patient, list_patients};
pub use progress::{
    PeriodInfo, ProgressQuery, ProgressReport, ProgressRowInfo, TrendInfo, fetch_progress,
};
pub use reads::{
    export_fhir, fetch_calibration, fetch_session, fetch_session_angles, health, stored_session,
    watch_session,
};
pub use requests::CalibrationRequest;
pub use views::{
    AngleRange, CalibrationInfo, GaitInfo, HeadingInfo, Rejected, SessionInfo, SideGaitInfo,
    WatchEvent, WatchUpdateInfo, status_name,
};

use super::api::{MAX_MESSAGE_BYTES, install_crypto_provider};
use super::pb::gait_service_client::GaitServiceClient;
use std::time::Duration;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::{Certificate, Channel, ClientTlsConfig, Endpoint, Identity};

/// How a client proves who it is: TLS (the server's CA, and a client
/// certificate for mTLS) and a bearer token. All empty: plaintext, no
/// identity (a loopback server without authentication).
#[derive(Clone, Default)]
pub struct Credentials {
    /// The CA that signed the server's certificate (PEM); needed for `https://`.
    pub ca_pem: Option<Vec<u8>>,
    /// A client certificate and its key (PEM).
    pub identity: Option<(Vec<u8>, Vec<u8>)>,
    pub token: Option<String>,
}

impl std::fmt::Debug for Credentials {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Credentials")
            .field("ca", &self.ca_pem.is_some())
            .field("certificate", &self.identity.is_some())
            .field("token", &self.token.as_ref().map(|_| "***"))
            .finish()
    }
}

/// Adds the bearer token, if any, to every request.
#[derive(Clone, Debug)]
pub struct BearerToken(Option<tonic::metadata::AsciiMetadataValue>);

impl tonic::service::Interceptor for BearerToken {
    fn call(&mut self, mut req: tonic::Request<()>) -> Result<tonic::Request<()>, tonic::Status> {
        if let Some(t) = &self.0 {
            req.metadata_mut().insert("authorization", t.clone());
        }
        Ok(req)
    }
}

/// A client of the gaitq service with its credentials.
pub type GaitClient = GaitServiceClient<InterceptedService<Channel, BearerToken>>;

#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error("{0}")]
    Status(#[from] tonic::Status),
    #[error("cannot reach {server}: {source}")]
    Connect {
        server: String,
        #[source]
        source: tonic::transport::Error,
    },
    #[error("gave up after {0} reconnects")]
    GaveUp(u32),
}

/// The endpoint of `server` (`http://` or, with a CA, `https://`).
pub fn endpoint(server: &str, credentials: &Credentials) -> Result<Endpoint, ReplayError> {
    let invalid = |e: String| ReplayError::Status(tonic::Status::invalid_argument(e));
    let mut endpoint = Channel::from_shared(server.to_owned())
        .map_err(|e| invalid(format!("server: {e}")))?
        .connect_timeout(Duration::from_secs(5));
    let https = server.starts_with("https://");
    if https || credentials.ca_pem.is_some() || credentials.identity.is_some() {
        install_crypto_provider();
        let ca = credentials.ca_pem.as_ref().ok_or_else(|| {
            invalid("an https:// server needs the CA of its certificate (--ca)".into())
        })?;
        let mut tls = ClientTlsConfig::new().ca_certificate(Certificate::from_pem(ca));
        if let Some((cert, key)) = &credentials.identity {
            tls = tls.identity(Identity::from_pem(cert, key));
        }
        endpoint = endpoint
            .tls_config(tls)
            .map_err(|e| invalid(format!("TLS: {e}")))?;
    }
    Ok(endpoint)
}

/// The bearer-token interceptor of `credentials`.
pub fn bearer(credentials: &Credentials) -> Result<BearerToken, ReplayError> {
    match &credentials.token {
        None => Ok(BearerToken(None)),
        Some(t) => format!("Bearer {}", t.trim())
            .parse()
            .map(|v| BearerToken(Some(v)))
            .map_err(|_| {
                ReplayError::Status(tonic::Status::invalid_argument(
                    "the token is not valid header text",
                ))
            }),
    }
}

/// Connects `endpoint` (of `server`), naming the server in the error.
pub(super) async fn open_channel(server: &str, endpoint: Endpoint) -> Result<Channel, ReplayError> {
    endpoint
        .connect()
        .await
        .map_err(|source| ReplayError::Connect {
            server: server.to_owned(),
            source,
        })
}

/// A client of `server` with the settings every gaitq client uses.
pub async fn connect(server: &str, credentials: &Credentials) -> Result<GaitClient, ReplayError> {
    let channel = open_channel(server, endpoint(server, credentials)?).await?;
    Ok(
        GaitServiceClient::with_interceptor(channel, bearer(credentials)?)
            .max_decoding_message_size(MAX_MESSAGE_BYTES),
    )
}
