//! A client certificate's identity, from its URI SAN: a gateway's,
//! `spiffe://<trust domain>/tenant/<clinic>/gateway/<gateway id>`, or
//! another gaitq server's, `spiffe://<trust domain>/server/<server id>`
//! (which relays watches). TLS has already verified the certificate
//! against the client CA; this only reads who it names.

use x509_parser::extensions::GeneralName;
use x509_parser::prelude::{FromDer, X509Certificate};

/// Who a certificate names.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SpiffeIdentity {
    /// The whole SPIFFE id, as the audit log records the actor.
    pub uri: String,
    pub trust_domain: String,
    pub role: Role,
}

#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Role {
    /// A clinic's edge gateway.
    Gateway { clinic: String, gateway: String },
    /// A gaitq server: its only call is the relay's watch, for a clinic
    /// and caller it has authorized.
    Server { server: String },
}

/// The gaitq SPIFFE id in a DER certificate's URI SANs, if it has exactly one.
pub fn spiffe_identity(der: &[u8]) -> Option<SpiffeIdentity> {
    let (_, cert) = X509Certificate::from_der(der).ok()?;
    let san = cert.subject_alternative_name().ok()??;
    let mut found = san.value.general_names.iter().filter_map(|n| match n {
        GeneralName::URI(uri) => parse(uri),
        _ => None,
    });
    let first = found.next()?;
    found.next().is_none().then_some(first)
}

/// Reads `spiffe://<trust domain>/tenant/<clinic>/gateway/<gateway id>`.
fn parse(uri: &str) -> Option<SpiffeIdentity> {
    let rest = uri.strip_prefix("spiffe://")?;
    let (trust_domain, path) = rest.split_once('/')?;
    let parts: Vec<&str> = path.split('/').collect();
    let ok = |s: &str| {
        !s.is_empty()
            && s.bytes()
                .all(|b| b.is_ascii_alphanumeric() || b"._-".contains(&b))
    };
    let role = match parts.as_slice() {
        ["tenant", clinic, "gateway", gateway] if ok(clinic) && ok(gateway) => Role::Gateway {
            clinic: (*clinic).to_owned(),
            gateway: (*gateway).to_owned(),
        },
        ["server", server] if ok(server) => Role::Server {
            server: (*server).to_owned(),
        },
        _ => return None,
    };
    ok(trust_domain).then(|| SpiffeIdentity {
        uri: uri.to_owned(),
        trust_domain: trust_domain.to_owned(),
        role,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spiffe_ids_name_clinic_and_gateway() {
        let id = parse("spiffe://clinics.example/tenant/clinic-a/gateway/gw-7").unwrap();
        assert_eq!(id.trust_domain, "clinics.example");
        assert_eq!(
            id.role,
            Role::Gateway {
                clinic: "clinic-a".into(),
                gateway: "gw-7".into()
            }
        );
        let server = parse("spiffe://clinics.example/server/node-b").unwrap();
        assert_eq!(
            server.role,
            Role::Server {
                server: "node-b".into()
            }
        );
        for bad in [
            "https://clinics.example/tenant/a/gateway/b",
            "spiffe://clinics.example/tenant/a",
            "spiffe://clinics.example/tenant//gateway/b",
            "spiffe://clinics.example/tenant/a/gateway/b/extra",
            "spiffe://clinics.example/tenant/a b/gateway/c",
            "spiffe://clinics.example/server",
            "spiffe://clinics.example/server/a/b",
            "spiffe://bad domain/server/a",
        ] {
            assert_eq!(parse(bad), None, "{bad}");
        }
    }
}
