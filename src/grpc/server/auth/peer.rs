//! A gateway's identity from its client certificate: the URI SAN
//! `spiffe://<trust domain>/tenant/<clinic>/gateway/<gateway id>`. TLS has
//! already verified the certificate against the client CA; this only reads
//! who it names.

use x509_parser::extensions::GeneralName;
use x509_parser::prelude::{FromDer, X509Certificate};

/// The clinic and gateway a certificate names.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SpiffeIdentity {
    /// The whole SPIFFE id, as the audit log records the actor.
    pub uri: String,
    pub trust_domain: String,
    pub clinic: String,
    pub gateway: String,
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
    match parts.as_slice() {
        ["tenant", clinic, "gateway", gateway] if ok(trust_domain) && ok(clinic) && ok(gateway) => {
            Some(SpiffeIdentity {
                uri: uri.to_owned(),
                trust_domain: trust_domain.to_owned(),
                clinic: (*clinic).to_owned(),
                gateway: (*gateway).to_owned(),
            })
        }
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spiffe_ids_name_clinic_and_gateway() {
        let id = parse("spiffe://clinics.example/tenant/clinic-a/gateway/gw-7").unwrap();
        assert_eq!(
            (
                id.trust_domain.as_str(),
                id.clinic.as_str(),
                id.gateway.as_str()
            ),
            ("clinics.example", "clinic-a", "gw-7")
        );
        for bad in [
            "https://clinics.example/tenant/a/gateway/b",
            "spiffe://clinics.example/tenant/a",
            "spiffe://clinics.example/tenant//gateway/b",
            "spiffe://clinics.example/tenant/a/gateway/b/extra",
            "spiffe://clinics.example/tenant/a b/gateway/c",
        ] {
            assert_eq!(parse(bad), None, "{bad}");
        }
    }
}
