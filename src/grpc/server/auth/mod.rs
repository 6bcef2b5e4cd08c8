//! Who is calling: a bearer token (a JWT verified against the clinic's
//! JWKS) or a gateway's client certificate (a SPIFFE id naming the clinic),
//! and what they may do (scopes).
//!
//! The [`Authenticator`] runs on every `gaitq.v1` request (health and
//! reflection stay open) and puts its finding, an [`Authentication`], in
//! the request's extensions; it never refuses by itself, so that the
//! handler can audit a refusal before answering it (see
//! `Context::authorize`).

mod jwt;
mod peer;

pub use crate::grpc::api::Refusal;
pub use jwt::{JwksSource, JwtConfig, JwtVerifier};
pub use peer::{Role, SpiffeIdentity, spiffe_identity};

/// Metadata of the relay's `WatchSession` from another server: the clinic
/// its caller belongs to, and who that caller is (`<kind>:<id>`).
pub const RELAY_TENANT: &str = "x-gaitq-relay-tenant";
pub const RELAY_CALLER: &str = "x-gaitq-relay-caller";

pub use crate::model::ActorKind;
use crate::storage::DEFAULT_TENANT;
use std::sync::Arc;
use tonic::Request;

/// What a caller may do.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scope {
    /// Calibrate, AlignStream, ComputeJointAngles.
    Stream,
    /// Get*, List*, GetSessionAngles.
    Read,
    /// RegisterPatient.
    PatientsWrite,
    /// ListAuditEvents.
    AuditRead,
    /// ErasePatient: never in a token unless asked for.
    PatientsErase,
    /// The relay's WatchSession from another server (its certificate's
    /// SPIFFE id): no token carries it.
    Relay,
}

impl Scope {
    pub const ALL: [Scope; 5] = [
        Scope::Stream,
        Scope::Read,
        Scope::PatientsWrite,
        Scope::AuditRead,
        Scope::PatientsErase,
    ];

    /// What `gaitq dev-credentials` tokens carry: all but erasure.
    pub const DEV: [Scope; 4] = [
        Scope::Stream,
        Scope::Read,
        Scope::PatientsWrite,
        Scope::AuditRead,
    ];

    pub const fn as_str(self) -> &'static str {
        match self {
            Scope::Stream => "gaitq.stream",
            Scope::Read => "gaitq.read",
            Scope::PatientsWrite => "gaitq.patients.write",
            Scope::AuditRead => "gaitq.audit.read",
            Scope::PatientsErase => "gaitq.patients.erase",
            Scope::Relay => "gaitq.internal.relay",
        }
    }

    const fn bit(self) -> u8 {
        1 << self as u8
    }

    /// The scopes named in a space-separated `scope` claim (others ignored).
    fn parse_list(s: &str) -> u8 {
        s.split_whitespace()
            .filter_map(|w| Scope::ALL.into_iter().find(|x| x.as_str() == w))
            .fold(0, |acc, x| acc | x.bit())
    }
}

/// An authenticated caller.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Principal {
    /// The clinic whose data it may touch.
    pub tenant: String,
    pub kind: ActorKind,
    /// The token's `sub`, or the certificate's SPIFFE id.
    pub actor_id: String,
    scopes: u8,
}

impl Principal {
    /// The caller of a server without authentication.
    pub fn anonymous() -> Principal {
        Principal {
            tenant: DEFAULT_TENANT.to_owned(),
            kind: ActorKind::Anonymous,
            actor_id: String::new(),
            scopes: Scope::ALL
                .iter()
                .fold(Scope::Relay.bit(), |acc, s| acc | s.bit()),
        }
    }

    pub fn allows(&self, scope: Scope) -> bool {
        self.scopes & scope.bit() != 0
    }
}

/// What the authenticator found, in the request's extensions.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Authentication {
    Authenticated(Principal),
    Refused(Refusal),
}

/// How callers authenticate.
#[derive(Clone, Debug, Default)]
pub struct AuthConfig {
    /// Bearer tokens, verified with these keys.
    pub jwt: Option<JwtVerifier>,
    /// Client certificates (verified by TLS) name their clinic.
    pub client_certificates: bool,
}

impl AuthConfig {
    /// No authentication: every caller is the default tenant's.
    pub fn is_open(&self) -> bool {
        self.jwt.is_none() && !self.client_certificates
    }
}

/// Whether a server may listen on `listen` as configured: on a loopback
/// address anything goes (without TLS and authentication, with a
/// warning); elsewhere only with TLS and an authentication method, unless
/// `insecure` (then with a warning at every start).
pub fn exposure(
    listen: std::net::SocketAddr,
    tls: bool,
    authenticated: bool,
    insecure: bool,
) -> Result<Option<String>, String> {
    let loopback = listen.ip().is_loopback();
    match (tls && authenticated, loopback, insecure) {
        (true, _, _) => Ok(None),
        (false, true, _) => Ok(Some(format!(
            "serving {listen} without {}: loopback only; every caller is the tenant `{DEFAULT_TENANT}`",
            missing(tls, authenticated)
        ))),
        (false, false, true) => Ok(Some(format!(
            "INSECURE: serving {listen} without {} (--insecure): anyone who reaches this port {}",
            missing(tls, authenticated),
            if authenticated {
                "can read the traffic"
            } else {
                "can read and write every patient's data"
            }
        ))),
        (false, false, false) => Err(format!(
            "refusing to serve {listen} without {}: give --tls-cert and --tls-key, and --jwks-file, --jwks-url or --client-ca (or --insecure)",
            missing(tls, authenticated)
        )),
    }
}

fn missing(tls: bool, authenticated: bool) -> &'static str {
    match (tls, authenticated) {
        (false, false) => "TLS and authentication",
        (false, true) => "TLS",
        (true, false) => "authentication",
        (true, true) => "nothing",
    }
}

/// The interceptor that authenticates every `gaitq.v1` call.
#[derive(Clone, Debug)]
pub struct Authenticator(Arc<AuthConfig>);

impl Authenticator {
    pub fn new(config: AuthConfig) -> Authenticator {
        Authenticator(Arc::new(config))
    }

    fn authenticate<T>(&self, req: &Request<T>) -> Authentication {
        let config = &self.0;
        if config.is_open() {
            return Authentication::Authenticated(Principal::anonymous());
        }
        let certificate = if config.client_certificates {
            match req.peer_certs() {
                Some(certs) => match certs.first().map(|c| spiffe_identity(c.as_ref())) {
                    Some(Some(SpiffeIdentity {
                        uri,
                        role: Role::Gateway { clinic, .. },
                        ..
                    })) => Some(Principal {
                        tenant: clinic,
                        kind: ActorKind::Certificate,
                        actor_id: uri,
                        scopes: Scope::Stream.bit(),
                    }),
                    // Another server relays a watch for a caller it has
                    // authorized: that caller's clinic, and only the relay.
                    Some(Some(SpiffeIdentity {
                        uri,
                        role: Role::Server { .. },
                        ..
                    })) => {
                        let meta = |k: &str| {
                            req.metadata()
                                .get(k)
                                .and_then(|v| v.to_str().ok())
                                .filter(|v| !v.is_empty())
                        };
                        return match (meta(RELAY_TENANT), meta(RELAY_CALLER)) {
                            (Some(tenant), Some(caller)) => {
                                Authentication::Authenticated(Principal {
                                    tenant: tenant.to_owned(),
                                    kind: ActorKind::Server,
                                    actor_id: format!("{caller} via {uri}"),
                                    scopes: Scope::Relay.bit(),
                                })
                            }
                            _ => Authentication::Refused(Refusal::BadCertificate),
                        };
                    }
                    _ => return Authentication::Refused(Refusal::BadCertificate),
                },
                None => None,
            }
        } else {
            None
        };
        let token = match (&config.jwt, bearer(req)) {
            (Some(verifier), Some(token)) => match verifier.verify(token) {
                Ok(claims) => Some(Principal {
                    tenant: claims.tenant,
                    kind: ActorKind::Token,
                    actor_id: claims.sub,
                    scopes: Scope::parse_list(&claims.scope),
                }),
                Err(refusal) => return Authentication::Refused(refusal),
            },
            // A token where none is accepted proves nothing.
            (None, Some(_)) => return Authentication::Refused(Refusal::UnknownKey),
            (_, None) => None,
        };
        match (token, certificate) {
            (Some(t), Some(c)) if t.tenant != c.tenant => {
                Authentication::Refused(Refusal::ClinicMismatch)
            }
            (Some(t), _) => Authentication::Authenticated(t),
            (None, Some(c)) => Authentication::Authenticated(c),
            (None, None) => Authentication::Refused(Refusal::NoCredentials),
        }
    }
}

/// The token of an `authorization: Bearer …` header; a malformed header
/// counts as a token, so it is refused rather than ignored.
fn bearer<T>(req: &Request<T>) -> Option<&str> {
    let value = req.metadata().get("authorization")?;
    let text = value.to_str().unwrap_or("\u{0}");
    Some(
        text.strip_prefix("Bearer ")
            .or_else(|| text.strip_prefix("bearer "))
            .unwrap_or(text)
            .trim(),
    )
}

impl tonic::service::Interceptor for Authenticator {
    fn call(&mut self, mut req: Request<()>) -> Result<Request<()>, tonic::Status> {
        let found = self.authenticate(&req);
        req.extensions_mut().insert(found);
        Ok(req)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scopes_are_read_from_a_space_separated_claim() {
        let p = Principal {
            tenant: "a".into(),
            kind: ActorKind::Token,
            actor_id: "u".into(),
            scopes: Scope::parse_list("openid gaitq.read  gaitq.audit.read gaitq.readx"),
        };
        assert!(p.allows(Scope::Read) && p.allows(Scope::AuditRead));
        assert!(!p.allows(Scope::Stream) && !p.allows(Scope::PatientsWrite));
        assert!(Scope::ALL.iter().all(|s| Principal::anonymous().allows(*s)));
    }

    #[test]
    fn only_loopback_may_go_without_tls_and_authentication() {
        let lo: std::net::SocketAddr = "127.0.0.1:50051".parse().unwrap();
        let any: std::net::SocketAddr = "0.0.0.0:50051".parse().unwrap();
        assert!(exposure(lo, false, false, false).unwrap().is_some());
        assert_eq!(exposure(any, true, true, false), Ok(None));
        for (tls, auth) in [(false, false), (true, false), (false, true)] {
            let e = exposure(any, tls, auth, false).unwrap_err();
            assert!(e.starts_with("refusing to serve 0.0.0.0:50051"), "{e}");
            assert!(
                exposure(any, tls, auth, true)
                    .unwrap()
                    .unwrap()
                    .starts_with("INSECURE")
            );
        }
    }

    #[test]
    fn an_open_server_makes_everyone_the_default_tenant() {
        let a = Authenticator::new(AuthConfig::default());
        let mut req = Request::new(());
        req.metadata_mut()
            .insert("authorization", "Bearer whatever".parse().unwrap());
        assert_eq!(
            a.authenticate(&req),
            Authentication::Authenticated(Principal::anonymous())
        );
    }
}
