//! TLS, mutual TLS, tokens, scopes, clinics and the audit log, against the
//! real server with certificates minted and tokens signed per test.

mod audit;
mod clinics;
mod erasure;
mod relay;
mod tls;
mod tokens;

use common::app::*;
use common::both_backends;
use common::wire::*;
use gaitq::devtools::credentials::{CertifiedKey, DevCa, SigningKey, claims, jwks};
use gaitq::grpc::api::Reason;
use gaitq::grpc::client::requests;
use gaitq::grpc::client::{Credentials, GaitClient, connect};
use gaitq::grpc::pb;
use gaitq::grpc::server::auth::{AuthConfig, JwksSource, JwtConfig, JwtVerifier};
use gaitq::grpc::server::{ServerConfig, TlsConfig};
use gaitq::model::Recording;
use gaitq::session::SessionStatus;
use tokio_stream::StreamExt;
use tonic::Code;

pub const ISSUER: &str = "https://idp.test.invalid";
const AUDIENCE: &str = "gaitq";
const GATEWAY_A: &str = "spiffe://clinics.test/tenant/clinic-a/gateway/gw-1";
const ALL_SCOPES: &str = "gaitq.stream gaitq.read gaitq.patients.write gaitq.audit.read";

/// A CA, a server certificate, a token key and the JWKS file, fresh for
/// one test.
pub struct Pki {
    pub ca: DevCa,
    pub server: CertifiedKey,
    pub key: SigningKey,
    pub dir: std::path::PathBuf,
}

impl Pki {
    pub fn new() -> Pki {
        let dir = std::env::temp_dir().join(format!("gaitq-pki-{}", uuid::Uuid::new_v4().simple()));
        std::fs::create_dir_all(&dir).unwrap();
        let ca = DevCa::new("test CA").unwrap();
        let server = ca
            .server(
                &["localhost", "127.0.0.1"],
                Some("spiffe://clinics.test/server/node"),
            )
            .unwrap();
        let key = SigningKey::new("k1").unwrap();
        std::fs::write(dir.join("jwks.json"), jwks(&[key.jwk()])).unwrap();
        Pki {
            ca,
            server,
            key,
            dir,
        }
    }

    pub async fn config(&self, require_client_cert: bool) -> ServerConfig {
        let jwt = JwtVerifier::start(JwtConfig {
            sources: vec![JwksSource::File(self.dir.join("jwks.json"))],
            issuer: ISSUER.into(),
            audience: AUDIENCE.into(),
        })
        .await
        .unwrap();
        ServerConfig {
            tls: Some(TlsConfig {
                cert_pem: self.server.cert_pem.clone().into_bytes(),
                key_pem: self.server.key_pem.clone().into_bytes(),
                client_ca_pem: Some(self.ca.cert_pem.clone().into_bytes()),
                require_client_cert,
            }),
            auth: AuthConfig {
                jwt: Some(jwt),
                client_certificates: true,
            },
            ..ServerConfig::default()
        }
    }

    /// A token of `tenant` with `scope`, valid for `ttl_s` seconds.
    pub fn token(&self, tenant: &str, scope: &str, ttl_s: i64) -> String {
        self.key
            .sign(&claims(ISSUER, AUDIENCE, "user-1", tenant, scope, ttl_s))
            .unwrap()
    }

    pub fn credentials(&self, token: Option<String>, cert: Option<&CertifiedKey>) -> Credentials {
        Credentials {
            ca_pem: Some(self.ca.cert_pem.clone().into_bytes()),
            identity: cert.map(|c| {
                (
                    c.cert_pem.clone().into_bytes(),
                    c.key_pem.clone().into_bytes(),
                )
            }),
            token,
        }
    }
}

impl Drop for Pki {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

pub fn https(app: &TestApp) -> String {
    format!("https://localhost:{}", app.addr.port())
}

pub async fn client(app: &TestApp, creds: &Credentials) -> GaitClient {
    connect(&https(app), creds).await.expect("connect")
}

fn rec() -> Recording {
    fixture("synthetic/gait_noisefree.csv")
}

/// Calibrates `patient` and streams 200 frames; the completed summary.
async fn stream_session(
    client: &mut GaitClient,
    patient: &str,
    label: &str,
) -> Result<pb::SessionSummary, tonic::Status> {
    let rec = rec();
    let start = requests::calibration_start(patient, "");
    let frames = requests::recording_frames(&rec, rec.window(0.0, 2.0));
    client
        .calibrate(tokio_stream::iter(requests::calibrate_requests(
            start, &frames, 40,
        )))
        .await?;
    let mut reqs = vec![requests::session_start(patient, label, None)];
    reqs.extend(
        requests::recording_frames(&rec, 0..200)
            .chunks(50)
            .map(|c| requests::session_frames(c.to_vec())),
    );
    let mut stream = client
        .compute_joint_angles(tokio_stream::iter(reqs))
        .await?
        .into_inner();
    while let Some(m) = stream.next().await {
        if let Some(pb::joint_angles_response::Msg::Summary(s)) = m?.msg {
            return Ok(*s);
        }
    }
    Err(tonic::Status::unknown("no summary"))
}

/// Nothing of `patient` was stored in any clinic, and no call came in
/// (no audit row without a patient either).
async fn nothing_stored(app: &TestApp, patient: &str) {
    for tenant in ["clinic-a", "clinic-b", "default", ""] {
        let store = app.store.for_tenant(tenant);
        assert!(!store.patient_exists(patient).await.unwrap(), "{tenant}");
        let rows = store
            .list_audit(&Default::default(), 10, None)
            .await
            .unwrap();
        assert!(
            rows.iter().all(|r| r.patient_id == "p-gw"),
            "{tenant}: {rows:?}"
        );
    }
}

/// A server with tokens only (client certificates optional).
async fn token_app(b: Backend, pki: &Pki) -> Option<TestApp> {
    spawn_app_with(b, pki.config(false).await).await
}

/// A unary call with `token`: its status code and reason.
async fn get_session_with(app: &TestApp, pki: &Pki, token: Option<String>) -> tonic::Status {
    let mut c = client(app, &pki.credentials(token, None)).await;
    c.get_session(pb::GetSessionRequest {
        session_id: uuid::Uuid::new_v4().to_string(),
    })
    .await
    .unwrap_err()
}

/// A TLS channel to the app (for health).
pub async fn tonic_channel(app: &TestApp, pki: &Pki) -> tonic::transport::Channel {
    gaitq::grpc::client::endpoint(&https(app), &pki.credentials(None, None))
        .unwrap()
        .connect()
        .await
        .unwrap()
}
