//! Throwaway credentials for trying a secured server and for tests: a CA,
//! server and gateway certificates signed by it, ES256 signing keys with
//! their JWKS, and tokens. Never for production: the keys are made here
//! and written out in the clear.

use base64::Engine;
use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose, PKCS_ECDSA_P256_SHA256, SanType,
};

/// Any failure of minting.
pub type DevError = Box<dyn std::error::Error + Send + Sync>;

/// A certificate and its private key, PEM.
#[derive(Clone, Debug)]
pub struct CertifiedKey {
    pub cert_pem: String,
    pub key_pem: String,
}

/// A certificate authority.
pub struct DevCa {
    pub cert_pem: String,
    issuer: Issuer<'static, KeyPair>,
}

/// How long a leaf certificate is valid: from `not_before` to `not_after`
/// (years); `None`: rcgen's defaults (valid now and for centuries).
pub type Validity = Option<(i32, i32)>;

impl DevCa {
    pub fn new(name: &str) -> Result<DevCa, DevError> {
        let key = KeyPair::generate_for(&PKCS_ECDSA_P256_SHA256)?;
        let mut params = CertificateParams::new(Vec::<String>::new())?;
        params.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
        params.distinguished_name.push(DnType::CommonName, name);
        params.key_usages = vec![
            KeyUsagePurpose::KeyCertSign,
            KeyUsagePurpose::CrlSign,
            KeyUsagePurpose::DigitalSignature,
        ];
        let cert = params.self_signed(&key)?;
        Ok(DevCa {
            cert_pem: cert.pem(),
            issuer: Issuer::new(params, key),
        })
    }

    /// A server certificate for these DNS names and IP addresses.
    /// A server's certificate for `names`; with `spiffe_id`
    /// (`spiffe://<td>/server/<id>`) also its identity as a client of the
    /// other servers, for relayed watches.
    pub fn server(
        &self,
        names: &[&str],
        spiffe_id: Option<&str>,
    ) -> Result<CertifiedKey, DevError> {
        let mut params =
            CertificateParams::new(names.iter().map(|n| n.to_string()).collect::<Vec<_>>())?;
        params.distinguished_name.push(DnType::CommonName, "gaitq");
        params.extended_key_usages = vec![ExtendedKeyUsagePurpose::ServerAuth];
        if let Some(id) = spiffe_id {
            params.subject_alt_names.push(SanType::URI(id.try_into()?));
            params
                .extended_key_usages
                .push(ExtendedKeyUsagePurpose::ClientAuth);
        }
        self.sign(params, None)
    }

    /// A gateway's client certificate naming `spiffe_id` as its URI SAN.
    pub fn client(&self, spiffe_id: &str, validity: Validity) -> Result<CertifiedKey, DevError> {
        let mut params = CertificateParams::new(Vec::<String>::new())?;
        params
            .distinguished_name
            .push(DnType::CommonName, spiffe_id);
        params.subject_alt_names = vec![SanType::URI(spiffe_id.try_into()?)];
        params.extended_key_usages = vec![ExtendedKeyUsagePurpose::ClientAuth];
        self.sign(params, validity)
    }

    fn sign(
        &self,
        mut params: CertificateParams,
        validity: Validity,
    ) -> Result<CertifiedKey, DevError> {
        if let Some((from, to)) = validity {
            params.not_before = rcgen::date_time_ymd(from, 1, 1);
            params.not_after = rcgen::date_time_ymd(to, 1, 1);
        }
        let key = KeyPair::generate_for(&PKCS_ECDSA_P256_SHA256)?;
        let cert = params.signed_by(&key, &self.issuer)?;
        Ok(CertifiedKey {
            cert_pem: cert.pem(),
            key_pem: key.serialize_pem(),
        })
    }
}

/// An ES256 signing key and its id.
pub struct SigningKey {
    pub kid: String,
    key: KeyPair,
}

impl SigningKey {
    pub fn new(kid: &str) -> Result<SigningKey, DevError> {
        Ok(SigningKey {
            kid: kid.to_owned(),
            key: KeyPair::generate_for(&PKCS_ECDSA_P256_SHA256)?,
        })
    }

    /// The public key as a JWK.
    pub fn jwk(&self) -> serde_json::Value {
        // The uncompressed SEC1 point: 0x04, x, y.
        let raw = self.key.public_key_raw();
        let b64 = |b: &[u8]| base64::engine::general_purpose::URL_SAFE_NO_PAD.encode(b);
        serde_json::json!({
            "kty": "EC", "crv": "P-256", "alg": "ES256", "use": "sig", "kid": self.kid,
            "x": b64(&raw[1..33]), "y": b64(&raw[33..65]),
        })
    }

    /// The private key, PKCS#8 PEM.
    pub fn pem(&self) -> String {
        self.key.serialize_pem()
    }

    /// A token with these claims, signed with this key (header `kid` set).
    pub fn sign(&self, claims: &serde_json::Value) -> Result<String, DevError> {
        let mut header = jsonwebtoken::Header::new(jsonwebtoken::Algorithm::ES256);
        header.kid = Some(self.kid.clone());
        let key = jsonwebtoken::EncodingKey::from_ec_pem(self.pem().as_bytes())?;
        Ok(jsonwebtoken::encode(&header, claims, &key)?)
    }
}

/// A JWKS document of these JWKs.
pub fn jwks(keys: &[serde_json::Value]) -> String {
    serde_json::to_string_pretty(&serde_json::json!({ "keys": keys })).expect("JSON values print")
}

/// The claims of a gaitq token: `sub`, `tenant`, `scope`, `iss`, `aud`,
/// and `exp` `ttl_s` seconds from now (negative: already expired).
pub fn claims(
    issuer: &str,
    audience: &str,
    sub: &str,
    tenant: &str,
    scope: &str,
    ttl_s: i64,
) -> serde_json::Value {
    let now = crate::sys::clock::now_us() / 1_000_000;
    serde_json::json!({
        "iss": issuer, "aud": audience, "sub": sub, "tenant": tenant, "scope": scope,
        "iat": now, "exp": now + ttl_s,
    })
}
