//! TLS, mutual TLS, tokens, scopes, clinics and the audit log, against the
//! real server with certificates minted and tokens signed per test.

use crate::app::*;
use crate::both_backends;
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
        let server = ca.server(&["localhost", "127.0.0.1"]).unwrap();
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

async fn mutual_tls_works_and_what_fails_stores_nothing(b: Backend) {
    let pki = Pki::new();
    let Some(app) = spawn_app_with(b, pki.config(true).await).await else {
        return;
    };
    // A gateway with its clinic's certificate streams a session.
    let gateway = pki.ca.client(GATEWAY_A, None).unwrap();
    let mut c = client(&app, &pki.credentials(None, Some(&gateway))).await;
    let s = stream_session(&mut c, "p-gw", "walk").await.unwrap();
    assert_eq!(s.frames_accepted, 200);
    let stored = app
        .store
        .for_tenant("clinic-a")
        .get_session(&s.session_id)
        .await
        .unwrap()
        .expect("stored under the gateway's clinic");
    assert_eq!(stored.status, SessionStatus::Completed);
    let rows = app
        .store
        .for_tenant("clinic-a")
        .list_audit(&Default::default(), 10, None)
        .await
        .unwrap();
    assert!(
        rows.iter().all(
            |r| r.actor_kind == gaitq::model::ActorKind::Certificate && r.actor_id == GATEWAY_A
        ),
        "{rows:?}"
    );

    // Plaintext, no client certificate, another CA's, an expired one.
    let token = Some(pki.token("clinic-a", ALL_SCOPES, 300));
    let plaintext = connect(&format!("http://{}", app.addr), &Credentials::default()).await;
    if let Ok(mut c) = plaintext {
        assert!(stream_session(&mut c, "p-bad", "x").await.is_err());
    }
    let mut no_cert = client(&app, &pki.credentials(token.clone(), None)).await;
    assert!(stream_session(&mut no_cert, "p-bad", "x").await.is_err());
    let other_ca = DevCa::new("another CA").unwrap();
    let foreign = other_ca.client(GATEWAY_A, None).unwrap();
    if let Ok(mut c) = connect(&https(&app), &pki.credentials(None, Some(&foreign))).await {
        assert!(stream_session(&mut c, "p-bad", "x").await.is_err());
    }
    let expired = pki.ca.client(GATEWAY_A, Some((2020, 2021))).unwrap();
    if let Ok(mut c) = connect(&https(&app), &pki.credentials(None, Some(&expired))).await {
        assert!(stream_session(&mut c, "p-bad", "x").await.is_err());
    }
    nothing_stored(&app, "p-bad").await;
    // The ops port's health needs no certificate: see ops_health_*.
    app.finish().await;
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

async fn expect_unauthenticated(token: Option<String>, reason: &str, pki: &Pki) {
    let Some(app) = token_app(Backend::Sqlite, pki).await else {
        return;
    };
    let s = get_session_with(&app, pki, token).await;
    assert_eq!(s.code(), Code::Unauthenticated, "{s:?}");
    assert_eq!(Reason::of(&s).map(Reason::as_str), Some(reason), "{s:?}");
    // Refused, and audited as refused.
    let rows = app
        .store
        .for_tenant("")
        .list_audit(&Default::default(), 10, None)
        .await
        .unwrap();
    assert_eq!(rows.len(), 1, "{rows:?}");
    assert_eq!((rows[0].outcome, rows[0].reason.as_str()), (16, reason));
    assert_eq!(rows[0].rpc, "GetSession");
    app.finish().await;
}

/// `header.payload.signature` with a header of our choosing.
fn with_header(token: &str, header: &str) -> String {
    use base64::Engine;
    let b64 = base64::engine::general_purpose::URL_SAFE_NO_PAD.encode(header);
    let (_, rest) = token.split_once('.').unwrap();
    format!("{b64}.{rest}")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn no_token_is_unauthenticated() {
    let pki = Pki::new();
    expect_unauthenticated(None, "NO_CREDENTIALS", &pki).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_malformed_token_is_unauthenticated() {
    let pki = Pki::new();
    expect_unauthenticated(Some("not-a-jwt".into()), "MALFORMED_TOKEN", &pki).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_expired_token_is_unauthenticated() {
    let pki = Pki::new();
    // Past the 30 s leeway.
    let t = pki.token("clinic-a", ALL_SCOPES, -60);
    expect_unauthenticated(Some(t), "TOKEN_EXPIRED", &pki).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_wrong_issuer_is_unauthenticated() {
    let pki = Pki::new();
    let t = pki
        .key
        .sign(&claims(
            "https://evil.invalid",
            AUDIENCE,
            "u",
            "clinic-a",
            ALL_SCOPES,
            300,
        ))
        .unwrap();
    expect_unauthenticated(Some(t), "WRONG_ISSUER", &pki).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_wrong_audience_is_unauthenticated() {
    let pki = Pki::new();
    let t = pki
        .key
        .sign(&claims(
            ISSUER,
            "another-service",
            "u",
            "clinic-a",
            ALL_SCOPES,
            300,
        ))
        .unwrap();
    expect_unauthenticated(Some(t), "WRONG_AUDIENCE", &pki).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_bad_signature_is_unauthenticated() {
    let pki = Pki::new();
    // Another key that claims the JWKS key's id.
    let impostor = SigningKey::new("k1").unwrap();
    let t = impostor
        .sign(&claims(ISSUER, AUDIENCE, "u", "clinic-a", ALL_SCOPES, 300))
        .unwrap();
    expect_unauthenticated(Some(t), "BAD_SIGNATURE", &pki).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_hs256_token_is_unauthenticated() {
    let pki = Pki::new();
    // Signed with the public JWK's text as an HMAC secret: the classic
    // algorithm confusion.
    let secret = pki.key.jwk().to_string();
    let t = jsonwebtoken::encode(
        &jsonwebtoken::Header::new(jsonwebtoken::Algorithm::HS256),
        &claims(ISSUER, AUDIENCE, "u", "clinic-a", ALL_SCOPES, 300),
        &jsonwebtoken::EncodingKey::from_secret(secret.as_bytes()).unwrap(),
    )
    .unwrap();
    expect_unauthenticated(Some(t), "REFUSED_ALGORITHM", &pki).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_unsigned_token_is_unauthenticated() {
    let pki = Pki::new();
    let t = pki.token("clinic-a", ALL_SCOPES, 300);
    let none = with_header(&t, r#"{"alg":"none","typ":"JWT"}"#);
    let (head_body, _) = none.rsplit_once('.').unwrap();
    expect_unauthenticated(Some(format!("{head_body}.")), "REFUSED_ALGORITHM", &pki).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_token_of_an_unknown_key_is_unauthenticated() {
    let pki = Pki::new();
    let stranger = SigningKey::new("k-unknown").unwrap();
    let t = stranger
        .sign(&claims(ISSUER, AUDIENCE, "u", "clinic-a", ALL_SCOPES, 300))
        .unwrap();
    expect_unauthenticated(Some(t), "UNKNOWN_KEY", &pki).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn rs256_tokens_are_accepted_and_the_jwks_file_is_reloaded() {
    let pki = Pki::new();
    let Some(app) = token_app(Backend::Sqlite, &pki).await else {
        return;
    };
    let rsa_pem = std::fs::read(crate::support::data("keys/rsa-test-key.pem")).unwrap();
    let rsa_jwk: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(crate::support::data("keys/rsa-test.jwk.json")).unwrap(),
    )
    .unwrap();
    let mut header = jsonwebtoken::Header::new(jsonwebtoken::Algorithm::RS256);
    header.kid = Some("rsa-test".into());
    let rs256 = jsonwebtoken::encode(
        &header,
        &claims(ISSUER, AUDIENCE, "u", "clinic-a", "gaitq.read", 300),
        &jsonwebtoken::EncodingKey::from_rsa_pem(&rsa_pem).unwrap(),
    )
    .unwrap();
    // Not in the JWKS yet.
    let s = get_session_with(&app, &pki, Some(rs256.clone())).await;
    assert_eq!(Reason::of(&s).map(Reason::as_str), Some("UNKNOWN_KEY"));
    // Added to the file: the server picks it up by itself.
    std::fs::write(pki.dir.join("jwks.json"), jwks(&[pki.key.jwk(), rsa_jwk])).unwrap();
    let mut reloaded = false;
    for _ in 0..100 {
        let s = get_session_with(&app, &pki, Some(rs256.clone())).await;
        if s.code() == Code::NotFound {
            reloaded = true;
            break;
        }
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    }
    assert!(
        reloaded,
        "the RS256 key was not picked up from the changed JWKS file"
    );
    app.finish().await;
}

async fn another_clinics_ids_are_not_found_like_missing_ones(b: Backend) {
    let pki = Pki::new();
    let Some(app) = token_app(b, &pki).await else {
        return;
    };
    let token_a = pki.token("clinic-a", ALL_SCOPES, 300);
    let token_b = pki.token("clinic-b", ALL_SCOPES, 300);
    let mut b_client = client(&app, &pki.credentials(Some(token_b), None)).await;
    let s = stream_session(&mut b_client, "p-of-b", "walk")
        .await
        .unwrap();
    let mut a = client(&app, &pki.credentials(Some(token_a), None)).await;
    let foreign = a
        .get_session(pb::GetSessionRequest {
            session_id: s.session_id.clone(),
        })
        .await
        .unwrap_err();
    let missing = a
        .get_session(pb::GetSessionRequest {
            session_id: uuid::Uuid::new_v4().to_string(),
        })
        .await
        .unwrap_err();
    assert_eq!(foreign.code(), Code::NotFound);
    assert_eq!(
        (foreign.message(), foreign.details()),
        (missing.message(), missing.details()),
        "the same answer, byte for byte"
    );
    // The same for the frames, the calibration and the patient.
    let angles = a
        .get_session_angles(pb::GetSessionAnglesRequest {
            session_id: s.session_id.clone(),
        })
        .await
        .unwrap_err();
    assert_eq!(
        (angles.code(), angles.message()),
        (missing.code(), missing.message())
    );
    let cal_foreign = a
        .get_calibration(pb::GetCalibrationRequest {
            calibration_id: s.calibration_id.clone(),
        })
        .await
        .unwrap_err();
    let cal_missing = a
        .get_calibration(pb::GetCalibrationRequest {
            calibration_id: "c-none".into(),
        })
        .await
        .unwrap_err();
    assert_eq!(
        (
            cal_foreign.code(),
            cal_foreign.message(),
            cal_foreign.details()
        ),
        (
            cal_missing.code(),
            cal_missing.message(),
            cal_missing.details()
        )
    );
    let list = |patient: &str| pb::ListSessionsRequest {
        patient_id: patient.into(),
        ..Default::default()
    };
    let p_foreign = a.list_sessions(list("p-of-b")).await.unwrap_err();
    let p_missing = a.list_sessions(list("p-nobody")).await.unwrap_err();
    assert_eq!(
        (p_foreign.code(), p_foreign.message(), p_foreign.details()),
        (p_missing.code(), p_missing.message(), p_missing.details())
    );
    // B still sees its own.
    let own = b_client
        .get_session(pb::GetSessionRequest {
            session_id: s.session_id.clone(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(own.frames_accepted, 200);
    app.finish().await;
}

async fn a_read_only_token_cannot_stream_and_stores_nothing(b: Backend) {
    let pki = Pki::new();
    let Some(app) = token_app(b, &pki).await else {
        return;
    };
    let reader = pki.token("clinic-a", "gaitq.read", 300);
    let mut c = client(&app, &pki.credentials(Some(reader), None)).await;
    let e = stream_session(&mut c, "p-ro", "walk").await.unwrap_err();
    assert_eq!(e.code(), Code::PermissionDenied);
    assert_eq!(Reason::of(&e).map(Reason::as_str), Some("MISSING_SCOPE"));
    let mut reqs = vec![requests::session_start("p-ro", "walk", None)];
    reqs.push(requests::session_frames(requests::recording_frames(
        &rec(),
        0..10,
    )));
    let e = c
        .compute_joint_angles(tokio_stream::iter(reqs))
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::PermissionDenied);
    let store = app.store.for_tenant("clinic-a");
    assert!(!store.patient_exists("p-ro").await.unwrap());
    assert!(
        store
            .list_sessions("p-ro", 10, None)
            .await
            .unwrap()
            .is_empty()
    );
    // Only the two refusals are in the log.
    let rows = store
        .list_audit(&Default::default(), 10, None)
        .await
        .unwrap();
    assert_eq!(rows.len(), 2, "{rows:?}");
    assert!(
        rows.iter()
            .all(|r| r.outcome == Code::PermissionDenied as i32)
    );
    assert_eq!(
        rows.iter().map(|r| r.rpc.as_str()).collect::<Vec<_>>(),
        ["ComputeJointAngles", "Calibrate"]
    );
    app.finish().await;
}

async fn reads_streams_and_refusals_are_audited(b: Backend) {
    let pki = Pki::new();
    let Some(app) = token_app(b, &pki).await else {
        return;
    };
    let token = pki.token("clinic-a", ALL_SCOPES, 300);
    let mut c = client(&app, &pki.credentials(Some(token), None)).await;
    let s = stream_session(&mut c, "p-aud", "walk").await.unwrap();
    c.get_session(pb::GetSessionRequest {
        session_id: s.session_id.clone(),
    })
    .await
    .unwrap();
    let refused =
        get_session_with(&app, &pki, Some(pki.token("clinic-a", "gaitq.stream", 300))).await;
    assert_eq!(refused.code(), Code::PermissionDenied);
    let events = c
        .list_audit_events(pb::ListAuditEventsRequest {
            patient_id: "p-aud".into(),
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner()
        .events;
    // Newest first: the read, the session's close and open, the calibration.
    let summary: Vec<(&str, &str, i32)> = events
        .iter()
        .map(|e| (e.rpc.as_str(), e.action.as_str(), e.outcome))
        .collect();
    assert_eq!(
        summary,
        [
            ("GetSession", "read", 0),
            ("ComputeJointAngles", "update", 0),
            ("ComputeJointAngles", "create", 0),
            ("Calibrate", "create", 0),
        ]
    );
    assert!(
        events
            .iter()
            .all(|e| e.actor_kind == "token" && e.actor_id == "user-1")
    );
    assert!(
        events[1].reason.contains("200 frames accepted"),
        "{}",
        events[1].reason
    );
    assert_eq!(events[0].session_id, s.session_id);
    assert_eq!(events[3].calibration_id, s.calibration_id);
    assert!(
        events
            .iter()
            .all(|e| e.client_addr.starts_with("127.0.0.1:"))
    );
    // The refusal has no patient but is in the clinic's log.
    let all = c
        .list_audit_events(pb::ListAuditEventsRequest::default())
        .await
        .unwrap()
        .into_inner()
        .events;
    assert!(all.iter().any(|e| e.rpc == "GetSession"
        && e.outcome == Code::PermissionDenied as i32
        && e.reason == "MISSING_SCOPE"));
    app.finish().await;
}

both_backends!(
    mutual_tls_works_and_what_fails_stores_nothing,
    another_clinics_ids_are_not_found_like_missing_ones,
    a_read_only_token_cannot_stream_and_stores_nothing,
    reads_streams_and_refusals_are_audited,
);

/// The audit table refuses UPDATE and DELETE, on the database itself.
async fn the_audit_log_is_append_only(b: Backend) {
    let file = std::env::temp_dir().join(format!("gaitq-audit-{}.db", uuid::Uuid::new_v4()));
    let Some((url, pg)) = fresh_database(b, &format!("sqlite://{}", file.display())).await else {
        return;
    };
    let store = gaitq::storage::Store::connect(&gaitq::storage::DatabaseUrl::new(url.clone()))
        .await
        .unwrap();
    store.migrate().await.unwrap();
    let event = gaitq::storage::AuditEvent {
        tenant_id: "clinic-a".into(),
        event_id: "e1".into(),
        recorded_at_us: 1,
        actor_kind: gaitq::model::ActorKind::Token,
        actor_id: "u".into(),
        client_addr: "127.0.0.1:1".into(),
        rpc: "GetSession".into(),
        action: gaitq::storage::Action::Read,
        patient_id: "p".into(),
        session_id: "s".into(),
        calibration_id: String::new(),
        outcome: 0,
        reason: String::new(),
    };
    store.append_audit(&event).await.unwrap();
    store.close().await;
    let raw = sqlx::AnyPool::connect(&url).await.unwrap();
    for sql in [
        "UPDATE audit_events SET outcome = 7",
        "DELETE FROM audit_events",
    ] {
        let e = sqlx::query(sqlx::AssertSqlSafe(sql))
            .execute(&raw)
            .await
            .unwrap_err();
        assert!(e.to_string().contains("append-only"), "{sql}: {e}");
    }
    let n: i64 = sqlx::Row::get(
        &sqlx::query("SELECT COUNT(*) FROM audit_events")
            .fetch_one(&raw)
            .await
            .unwrap(),
        0,
    );
    assert_eq!(n, 1);
    raw.close().await;
    if let Some((base, name)) = pg {
        drop_database(&base, &name).await;
    }
}

both_backends!(the_audit_log_is_append_only);

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_thousand_bad_tokens_are_all_unauthenticated() {
    let pki = Pki::new();
    let app = token_app(Backend::Sqlite, &pki).await.unwrap();
    let good = pki.token("clinic-a", ALL_SCOPES, 300);
    let other = SigningKey::new("k1").unwrap();
    let swapped = other
        .sign(&claims(ISSUER, AUDIENCE, "u", "clinic-a", ALL_SCOPES, 300))
        .unwrap();
    let mut rng = gaitq::sim::Rng::new(7);
    let mut tokens = Vec::new();
    let segments: Vec<&str> = good.split('.').collect();
    for i in 0..1000 {
        let t = match i % 8 {
            // Cut short.
            0 => good[..(rng.unit() * good.len() as f64) as usize].to_owned(),
            // One character changed.
            1 => {
                let mut b = good.clone().into_bytes();
                let k = (rng.unit() * b.len() as f64) as usize % b.len();
                b[k] = if b[k] == b'A' { b'B' } else { b'A' };
                String::from_utf8(b).unwrap()
            }
            // Segments swapped, dropped or doubled.
            2 => format!("{}.{}.{}", segments[1], segments[0], segments[2]),
            3 => format!("{}.{}", segments[0], segments[1]),
            4 => format!("{good}.{}", segments[2]),
            // Another key's signature on the same claims.
            5 => format!(
                "{}.{}.{}",
                segments[0],
                segments[1],
                swapped.split('.').nth(2).unwrap()
            ),
            // The header's alg changed.
            6 => {
                let alg = [
                    "none", "HS256", "HS512", "ES384", "RS512", "PS256", "EdDSA", "",
                ][(rng.unit() * 8.0) as usize % 8];
                with_header(&good, &format!(r#"{{"alg":"{alg}","kid":"k1"}}"#))
            }
            // Random bytes, base64url.
            _ => {
                use base64::Engine;
                let bytes: Vec<u8> = (0..(rng.unit() * 300.0) as usize)
                    .map(|_| (rng.unit() * 256.0) as u8)
                    .collect();
                base64::engine::general_purpose::URL_SAFE_NO_PAD.encode(bytes)
            }
        };
        tokens.push(t);
    }
    let mut c = client(&app, &pki.credentials(None, None)).await;
    let mut refused = 0;
    for t in &tokens {
        let mut req = tonic::Request::new(pb::GetSessionRequest {
            session_id: "s".into(),
        });
        // Every mutation above is ASCII, so every one is sent.
        let value = format!("Bearer {t}").parse().expect("header text");
        req.metadata_mut().insert("authorization", value);
        let e = c.get_session(req).await.unwrap_err();
        assert_eq!(e.code(), Code::Unauthenticated, "{t}: {e:?}");
        refused += 1;
    }
    assert_eq!(refused, 1000);
    // Still healthy, and the good token still works.
    assert_eq!(
        health_of(&tonic_channel(&app, &pki).await, "").await,
        tonic_health::pb::health_check_response::ServingStatus::Serving
    );
    let mut good_client = client(&app, &pki.credentials(Some(good), None)).await;
    let e = good_client
        .get_session(pb::GetSessionRequest {
            session_id: "s".into(),
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::NotFound);
    app.finish().await;
}

/// A TLS channel to the app (for health).
pub async fn tonic_channel(app: &TestApp, pki: &Pki) -> tonic::transport::Channel {
    gaitq::grpc::client::endpoint(&https(app), &pki.credentials(None, None))
        .unwrap()
        .connect()
        .await
        .unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_ops_port_answers_health_in_plaintext_with_the_main_ports_status() {
    use tonic_health::pb::health_check_response::ServingStatus;
    let pki = Pki::new();
    let store =
        gaitq::storage::Store::connect(&gaitq::storage::DatabaseUrl::new("sqlite::memory:"))
            .await
            .unwrap();
    store.migrate().await.unwrap();
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let ops = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let (addr, ops_addr) = (listener.local_addr().unwrap(), ops.local_addr().unwrap());
    let mut config = pki.config(true).await;
    config.drain = std::time::Duration::from_secs(5);
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let listeners = gaitq::grpc::server::Listeners {
        main: listener,
        ops: Some(ops),
        metrics: None,
    };
    let server = tokio::spawn(gaitq::grpc::server::serve_with(
        listeners,
        store,
        config,
        async {
            let _ = stopped.await;
        },
    ));
    let ops_channel = tonic::transport::Channel::from_shared(format!("http://{ops_addr}"))
        .unwrap()
        .connect()
        .await
        .unwrap();
    assert_eq!(health_of(&ops_channel, "").await, ServingStatus::Serving);
    assert_eq!(
        health_of(&ops_channel, "gaitq.v1.GaitService").await,
        ServingStatus::Serving
    );
    // The ops port serves nothing else.
    let mut gait = pb::gait_service_client::GaitServiceClient::new(ops_channel.clone());
    let e = gait
        .get_session(pb::GetSessionRequest {
            session_id: "s".into(),
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::Unimplemented);
    // A gateway holds a stream open; during the drain both ports say NOT_SERVING.
    let gateway = pki.ca.client(GATEWAY_A, None).unwrap();
    let mut c = connect(
        &format!("https://localhost:{}", addr.port()),
        &pki.credentials(None, Some(&gateway)),
    )
    .await
    .unwrap();
    let rec = rec();
    let frames = requests::recording_frames(&rec, rec.window(0.0, 2.0));
    c.calibrate(tokio_stream::iter(requests::calibrate_requests(
        requests::calibration_start("p-ops", ""),
        &frames,
        40,
    )))
    .await
    .unwrap();
    let (tx, rx) = tokio::sync::mpsc::channel(4);
    tx.send(requests::session_start("p-ops", "walk", None))
        .await
        .unwrap();
    tx.send(requests::session_frames(requests::recording_frames(
        &rec,
        0..5,
    )))
    .await
    .unwrap();
    let mut responses = c
        .compute_joint_angles(tokio_stream::wrappers::ReceiverStream::new(rx))
        .await
        .unwrap()
        .into_inner();
    responses.next().await.unwrap().unwrap();
    stop.send(()).unwrap();
    eventually("NOT_SERVING on the ops port", || {
        let ch = ops_channel.clone();
        async move { health_of(&ch, "").await == ServingStatus::NotServing }
    })
    .await;
    drop(tx);
    while responses.next().await.is_some() {}
    server.await.unwrap().unwrap();
}

/// The README's secured quick start, as a new user runs it: credentials,
/// a secured server, a gateway with clinic A's token; without a token the
/// same gateway is refused.
#[test]
fn the_three_command_secured_quick_start_works() {
    use std::io::{BufRead, BufReader};
    use std::process::{Command, Stdio};
    let dir = std::env::temp_dir().join(format!("gaitq-quick-{}", uuid::Uuid::new_v4().simple()));
    let gaitq = env!("CARGO_BIN_EXE_gaitq");
    let made = Command::new(gaitq)
        .arg("dev-credentials")
        .arg(&dir)
        .output()
        .unwrap();
    assert!(made.status.success(), "{made:?}");
    let printed = String::from_utf8_lossy(&made.stdout).to_string();
    let serve_line = printed
        .lines()
        .find(|l| l.trim_start().starts_with("gaitq serve"))
        .expect("the serve command is printed")
        .trim()
        .to_owned();
    let mut args: Vec<String> = serve_line
        .split_whitespace()
        .skip(1)
        .map(str::to_owned)
        .collect();
    args.extend(["--listen".into(), "127.0.0.1:0".into(), "--database".into()]);
    args.push(format!("sqlite://{}", dir.join("gaitq.db").display()));
    let mut server = Command::new(gaitq)
        .args(&args)
        .env("RUST_LOG", "info")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(server.stderr.take().unwrap()).lines();
    let serving = lines
        .by_ref()
        .map_while(Result::ok)
        .find(|l| l.contains("gaitq serving"))
        .expect("the secured server came up");
    let at = serving.find("127.0.0.1:").unwrap() + "127.0.0.1:".len();
    let port: String = serving[at..]
        .chars()
        .take_while(char::is_ascii_digit)
        .collect();
    let token = std::fs::read_to_string(dir.join("token-clinic-a.txt")).unwrap();
    let replay = |token: Option<&str>| {
        let mut c = Command::new(gaitq);
        c.args(["replay", "--server", &format!("https://localhost:{port}")])
            .arg("--ca")
            .arg(dir.join("ca.pem"))
            .args(["--patient", "p-quick", "--max-retries", "0"])
            .arg(crate::support::data("synthetic/gait_noisefree.csv"));
        match token {
            Some(t) => c.env("GAITQ_TOKEN", t.trim()),
            None => c.env_remove("GAITQ_TOKEN"),
        };
        c.output().unwrap()
    };
    let ok = replay(Some(&token));
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    assert!(String::from_utf8_lossy(&ok.stdout).contains("frames accepted 720"));
    let refused = replay(None);
    assert!(!refused.status.success());
    assert!(
        String::from_utf8_lossy(&refused.stderr).contains("NO_CREDENTIALS"),
        "{}",
        String::from_utf8_lossy(&refused.stderr)
    );
    let _ = Command::new("kill")
        .args(["-TERM", &server.id().to_string()])
        .status();
    assert!(server.wait().unwrap().success());
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn keys_are_fetched_from_a_jwks_url() {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let key = SigningKey::new("url-key").unwrap();
    let body = jwks(&[key.jwk()]);
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    // A one-route HTTP server on loopback, as an identity provider's.
    let server = tokio::spawn(async move {
        loop {
            let Ok((mut sock, _)) = listener.accept().await else {
                return;
            };
            let body = body.clone();
            tokio::spawn(async move {
                let mut buf = [0u8; 2048];
                let _ = sock.read(&mut buf).await;
                let reply = format!(
                    "HTTP/1.1 200 OK\r\ncontent-type: application/json\r\ncontent-length: {}\r\nconnection: close\r\n\r\n{body}",
                    body.len()
                );
                let _ = sock.write_all(reply.as_bytes()).await;
            });
        }
    });
    let verifier = JwtVerifier::start(JwtConfig {
        sources: vec![JwksSource::Url(format!(
            "http://{addr}/.well-known/jwks.json"
        ))],
        issuer: ISSUER.into(),
        audience: AUDIENCE.into(),
    })
    .await
    .unwrap();
    let token = key
        .sign(&claims(
            ISSUER,
            AUDIENCE,
            "u-9",
            "clinic-z",
            "gaitq.read",
            300,
        ))
        .unwrap();
    let c = verifier.verify(&token).expect("a key from the URL");
    assert_eq!((c.sub.as_str(), c.tenant.as_str()), ("u-9", "clinic-z"));
    server.abort();
}

/// A read whose audit row cannot be written is not answered.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_read_fails_when_its_audit_row_cannot_be_written() {
    let pki = Pki::new();
    let Some(app) = token_app(Backend::Postgres, &pki).await else {
        return;
    };
    let token = pki.token("clinic-a", ALL_SCOPES, 300);
    let mut c = client(&app, &pki.credentials(Some(token), None)).await;
    let s = stream_session(&mut c, "p-closed", "walk").await.unwrap();
    let read = |c: &mut GaitClient| {
        let mut c = c.clone();
        let id = s.session_id.clone();
        async move {
            c.get_session(pb::GetSessionRequest { session_id: id })
                .await
        }
    };
    assert!(read(&mut c).await.is_ok());
    // The audit table goes away under the server.
    let raw = sqlx::AnyPool::connect(&app.postgres_url().unwrap())
        .await
        .unwrap();
    sqlx::query("ALTER TABLE audit_events RENAME TO audit_events_away")
        .execute(&raw)
        .await
        .unwrap();
    let e = read(&mut c).await.unwrap_err();
    assert_eq!(e.code(), Code::Unavailable);
    assert_eq!(
        Reason::of(&e).map(Reason::as_str),
        Some("AUDIT_UNAVAILABLE")
    );
    assert!(!e.message().contains("p-closed"));
    sqlx::query("ALTER TABLE audit_events_away RENAME TO audit_events")
        .execute(&raw)
        .await
        .unwrap();
    raw.close().await;
    assert!(
        read(&mut c).await.is_ok(),
        "answered again once the log is back"
    );
    app.finish().await;
}
