//! What every handler shares, and the one place a request's caller is
//! checked and its store chosen ([`Context::authorize`]).

use super::auth::{AuthConfig, Authentication, Principal, Refusal, Scope};
use super::error::ServiceError;
use super::lifecycle::Lifecycle;
use super::method::Rpc;
use crate::grpc::api::Reason;
use crate::live::retention::{Retention, RetentionJob};
use crate::live::{Limits, Sessions};
use crate::model::ActorKind;
use crate::storage::{Action, AuditEvent, Store};
use crate::sys::clock::{Clock, now_us};
use crate::sys::metrics::{Method as MethodLabel, MethodCode, Metrics, RefusalReason};
use std::sync::Arc;
use std::time::Duration;
use tonic::{Request, Status};

/// Limits and timings of the service.
#[derive(Clone, Debug)]
pub struct ServerConfig {
    /// Most frames in one `FrameBatch`.
    pub max_batch_frames: usize,
    /// Most frames in one calibration stream.
    pub max_calibration_frames: usize,
    /// How long open streams may run on after a shutdown signal.
    pub drain: Duration,
    /// How often an open session's counts are saved while it streams.
    pub checkpoint_interval: Duration,
    /// A session checkpoints as soon as this many frames are unsaved.
    pub checkpoint_frames: usize,
    /// While the database fails, a stream goes on until this many frames
    /// are unsaved.
    pub max_unsaved_frames: usize,
    /// Close connections this old (after their streams end), so long-lived
    /// gateway connections spread over new servers; `None`: never.
    pub max_connection_age: Option<Duration>,
    /// How callers authenticate; the default is none (loopback only).
    pub auth: AuthConfig,
    /// TLS for the gRPC port; `None`: plaintext.
    pub tls: Option<TlsConfig>,
    /// Also answer grpc-web (HTTP/1.1) calls from these browser origins
    /// (`*` for any); `None`: HTTP/2 gRPC only.
    pub grpc_web_origins: Option<Vec<String>>,
    /// The key of the patient references in logs.
    pub log_key: Option<LogKey>,
    /// The address other servers reach this one at (for relayed
    /// watches); `None`: the address it listens on.
    pub advertise_addr: Option<String>,
    /// How long a watcher of an interrupted session waits for it to be
    /// resumed before it is sent the summary.
    pub watch_resume_wait: Duration,
    /// This server's metrics (a registry of its own).
    pub metrics: Arc<Metrics>,
    /// What sessions are dated by, and what "now" is to the reads; the
    /// system clock but in tests.
    pub clock: Clock,
    /// The FHIR export's codes and patient identifier system.
    pub fhir: crate::fhir::ExportConfig,
    /// With TLS: the name the other servers' certificates are checked for
    /// when this one relays their watches; `None`: the host of the
    /// address each advertises.
    pub relay_server_name: Option<String>,
    /// Let go of the stored frames of sessions that ended this long ago;
    /// `None`: keep them for ever.
    pub retention: Option<Retention>,
}

/// The server's certificate and key, and the CA of the client
/// certificates it accepts (PEM).
#[derive(Clone)]
pub struct TlsConfig {
    pub cert_pem: Vec<u8>,
    pub key_pem: Vec<u8>,
    pub client_ca_pem: Option<Vec<u8>>,
    /// Refuse connections without a client certificate.
    pub require_client_cert: bool,
}

impl std::fmt::Debug for TlsConfig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TlsConfig")
            .field("client_ca", &self.client_ca_pem.is_some())
            .field("require_client_cert", &self.require_client_cert)
            .finish_non_exhaustive()
    }
}

impl Default for ServerConfig {
    fn default() -> Self {
        ServerConfig {
            max_batch_frames: 1000,
            max_calibration_frames: 60_000,
            drain: Duration::from_secs(3),
            checkpoint_interval: Limits::default().checkpoint_every,
            checkpoint_frames: Limits::default().checkpoint_frames,
            max_unsaved_frames: Limits::default().max_unsaved_frames,
            max_connection_age: None,
            auth: AuthConfig::default(),
            tls: None,
            grpc_web_origins: None,
            log_key: None,
            watch_resume_wait: Duration::from_secs(60),
            advertise_addr: None,
            metrics: Arc::new(Metrics::new()),
            clock: Clock::system(),
            fhir: Default::default(),
            retention: None,
            relay_server_name: None,
        }
    }
}

/// What every handler shares: the store, the live sessions, the limits,
/// the server's lifecycle and the key that hides patient ids in logs.
pub struct Context {
    store: Store,
    pub sessions: Sessions,
    pub config: ServerConfig,
    pub lifecycle: Lifecycle,
    _retention: Option<RetentionJob>,
}

impl Context {
    /// Must run inside a Tokio runtime: it starts the checkpoint writer.
    pub fn new(store: Store, config: ServerConfig, lifecycle: Lifecycle) -> Self {
        Context {
            sessions: Sessions::start(
                store.clone(),
                config.metrics.clone(),
                Limits {
                    checkpoint_every: config.checkpoint_interval,
                    checkpoint_frames: config.checkpoint_frames.max(1),
                    max_unsaved_frames: config.max_unsaved_frames,
                },
                config.advertise_addr.clone(),
                config.clock.clone(),
            ),
            _retention: config.retention.map(|policy| {
                RetentionJob::spawn(
                    store.clone(),
                    policy,
                    config.clock.clone(),
                    config.metrics.clone(),
                )
            }),
            store,
            config,
            lifecycle,
        }
    }

    /// Lets a request go ahead if its caller is authenticated and holds
    /// `scope`: the one place a handler gets its store (its caller's
    /// clinic's). A refusal is audited, then answered: `UNAUTHENTICATED`
    /// without a valid identity, `PERMISSION_DENIED` without the scope.
    pub async fn authorize<T>(
        &self,
        request: &Request<T>,
        rpc: Rpc,
        action: Action,
        scope: Scope,
    ) -> Result<Access, Status> {
        let found = request
            .extensions()
            .get::<Authentication>()
            .cloned()
            .unwrap_or(Authentication::Refused(Refusal::NoCredentials));
        let mut event = AuditEvent {
            tenant_id: String::new(),
            event_id: String::new(),
            recorded_at_us: 0,
            actor_kind: ActorKind::None,
            actor_id: String::new(),
            client_addr: request
                .remote_addr()
                .map(|a| a.to_string())
                .unwrap_or_default(),
            rpc: rpc.as_str().to_owned(),
            action,
            patient_id: String::new(),
            session_id: String::new(),
            calibration_id: String::new(),
            outcome: 0,
            reason: String::new(),
        };
        let principal = match found {
            Authentication::Refused(refusal) => {
                let e = ServiceError::Unauthenticated(refusal);
                return Err(self.refuse(event, e).await);
            }
            Authentication::Authenticated(p) => p,
        };
        event.tenant_id = principal.tenant.clone();
        event.actor_kind = principal.kind;
        event.actor_id = principal.actor_id.clone();
        if !principal.allows(scope) {
            return Err(self
                .refuse(event, ServiceError::PermissionDenied(scope))
                .await);
        }
        Ok(Access {
            store: self.store.for_tenant(principal.tenant.as_str()),
            principal,
            template: event,
            log_key: self.config.log_key.clone(),
        })
    }

    /// Runs a handler and counts its outcome by method and code (and, for
    /// a unary RPC, its time). A stream counts how its opening went.
    pub async fn observe<R>(
        &self,
        rpc: Rpc,
        call: impl Future<Output = Result<R, Status>>,
    ) -> Result<R, Status> {
        let method = rpc.as_str();
        let started = std::time::Instant::now();
        let result = call.await;
        let m = &self.config.metrics;
        let code = match &result {
            Ok(_) => tonic::Code::Ok,
            Err(s) => s.code(),
        };
        m.handled
            .get_or_create(&MethodCode {
                method,
                code: code_name(code),
            })
            .inc();
        if rpc.is_unary() {
            m.handling_seconds
                .get_or_create(&MethodLabel { method })
                .observe(started.elapsed().as_secs_f64());
        }
        result
    }

    async fn refuse(&self, mut event: AuditEvent, e: ServiceError) -> Status {
        let reason = match &e {
            ServiceError::Unauthenticated(r) => Reason::Unauthenticated(*r),
            _ => Reason::MissingScope,
        }
        .as_str();
        self.config
            .metrics
            .auth_refusals
            .get_or_create(&RefusalReason { reason })
            .inc();
        let status: Status = e.into();
        stamp(&mut event);
        event.outcome = status.code() as i32;
        event.reason = reason_name(&status).unwrap_or_default();
        if let Err(e) = self.store.append_audit(&event).await {
            tracing::error!(error = %e, rpc = %event.rpc, "the audit row of a refused call was not written");
        }
        status
    }
}

/// A call that may go ahead: its caller, the store of the caller's clinic,
/// and the audit row its outcome will fill.
pub struct Access {
    pub store: Store,
    pub principal: Principal,
    template: AuditEvent,
    log_key: Option<LogKey>,
}

impl Access {
    /// A new audit row for this call (ids to be filled in by the handler).
    pub fn event(&self) -> AuditEvent {
        let mut e = self.template.clone();
        stamp(&mut e);
        e
    }

    /// A keyed hash of a patient id for logs (never the id itself); `None`
    /// without a `--log-key`.
    pub fn patient_ref(&self, patient_id: &str) -> Option<String> {
        let key = self.log_key.as_ref()?;
        Some(key.patient_ref(&self.principal.tenant, patient_id))
    }

    /// Records `patient_ref` on the current span, when there is a key.
    pub fn record_patient(&self, patient_id: &str) {
        if let Some(r) = self.patient_ref(patient_id) {
            tracing::Span::current().record("patient_ref", r.as_str());
        }
    }

    /// Ends a call: unless its row went in with the data (`written`), the
    /// audit row is written with the outcome first, and an answer goes out
    /// only if it was (else `UNAVAILABLE`); an error goes out either way.
    pub async fn finish<R>(
        &self,
        mut event: AuditEvent,
        written: bool,
        result: Result<R, Status>,
    ) -> Result<R, Status> {
        if written && result.is_ok() {
            return result;
        }
        if let Err(s) = &result {
            event.outcome = s.code() as i32;
            event.reason = reason_name(s).unwrap_or_else(|| s.message().to_owned());
        }
        match self.store.append_audit(&event).await {
            Ok(()) => result,
            // A refusal carries no data: it goes out as it is.
            Err(e) if result.is_err() => {
                tracing::error!(error = %e, rpc = %event.rpc, "the audit row of a failed call was not written");
                result
            }
            Err(e) => {
                tracing::error!(error = %e, rpc = %event.rpc, "audit row not written; the call fails");
                Err(ServiceError::audit_unavailable().into())
            }
        }
    }
}

/// A status code as gRPC names it.
fn code_name(code: tonic::Code) -> &'static str {
    use tonic::Code::*;
    match code {
        Ok => "OK",
        Cancelled => "CANCELLED",
        Unknown => "UNKNOWN",
        InvalidArgument => "INVALID_ARGUMENT",
        DeadlineExceeded => "DEADLINE_EXCEEDED",
        NotFound => "NOT_FOUND",
        AlreadyExists => "ALREADY_EXISTS",
        PermissionDenied => "PERMISSION_DENIED",
        ResourceExhausted => "RESOURCE_EXHAUSTED",
        FailedPrecondition => "FAILED_PRECONDITION",
        Aborted => "ABORTED",
        OutOfRange => "OUT_OF_RANGE",
        Unimplemented => "UNIMPLEMENTED",
        Internal => "INTERNAL",
        Unavailable => "UNAVAILABLE",
        DataLoss => "DATA_LOSS",
        Unauthenticated => "UNAUTHENTICATED",
    }
}

/// The reason a status carries, as the audit log spells it.
fn reason_name(status: &Status) -> Option<String> {
    Reason::of(status).map(|r| r.as_str().to_owned())
}

fn stamp(e: &mut AuditEvent) {
    e.event_id = uuid::Uuid::new_v4().to_string();
    e.recorded_at_us = now_us();
}

/// The key of the patient references in logs: `HMAC-SHA256(key, tenant |
/// patient id)`, the first 16 hex digits.
#[derive(Clone)]
pub struct LogKey(Vec<u8>);

impl LogKey {
    pub fn new(key: impl Into<Vec<u8>>) -> LogKey {
        LogKey(key.into())
    }

    pub fn patient_ref(&self, tenant: &str, patient_id: &str) -> String {
        use hmac::{Hmac, Mac};
        let mut mac =
            Hmac::<sha2::Sha256>::new_from_slice(&self.0).expect("HMAC takes a key of any length");
        mac.update(tenant.as_bytes());
        mac.update(b"|");
        mac.update(patient_id.as_bytes());
        let bytes = mac.finalize().into_bytes();
        bytes[..8].iter().map(|b| format!("{b:02x}")).collect()
    }
}

impl std::fmt::Debug for LogKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("LogKey(***)")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn patient_refs_are_keyed_and_per_clinic() {
        let k = LogKey::new("k1");
        let a = k.patient_ref("clinic-a", "PT-1");
        assert_eq!(a.len(), 16);
        assert_eq!(a, LogKey::new("k1").patient_ref("clinic-a", "PT-1"));
        assert_ne!(a, LogKey::new("k2").patient_ref("clinic-a", "PT-1"));
        assert_ne!(a, k.patient_ref("clinic-b", "PT-1"));
        assert!(!a.contains("PT"));
        assert_eq!(format!("{k:?}"), "LogKey(***)");
    }
}
