//! Bearer tokens: JWTs signed with ES256 or RS256 (nothing else: `none`,
//! HS* and every other `alg` are refused before any key is looked at),
//! verified against a JWKS from a file (reloaded when it changes) and/or a
//! URL (fetched again every few minutes). `iss`, `aud` and `exp` are always
//! checked, with 30 s of leeway.

use super::Refusal;
use base64::Engine;
use jsonwebtoken::errors::ErrorKind;
use jsonwebtoken::jwk::{AlgorithmParameters, EllipticCurve, JwkSet};
use jsonwebtoken::{Algorithm, DecodingKey, Validation};
use std::path::PathBuf;
use std::sync::{Arc, RwLock};
use std::time::{Duration, SystemTime};

/// Seconds of clock skew a token's `exp` and `nbf` are given.
const LEEWAY_S: u64 = 30;
/// How often the JWKS file is looked at for changes.
const FILE_POLL: Duration = Duration::from_secs(1);
/// How often the JWKS URL is fetched again.
const URL_REFRESH: Duration = Duration::from_secs(300);

/// Where the keys come from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum JwksSource {
    File(PathBuf),
    Url(String),
}

#[derive(Clone, Debug)]
pub struct JwtConfig {
    pub sources: Vec<JwksSource>,
    pub issuer: String,
    pub audience: String,
}

/// The claims gaitq reads.
#[derive(Debug, serde::Deserialize)]
pub struct Claims {
    pub sub: String,
    /// The clinic.
    pub tenant: String,
    /// Space-separated scopes.
    #[serde(default)]
    pub scope: String,
}

#[derive(Clone)]
struct Key {
    kid: Option<String>,
    alg: Algorithm,
    key: DecodingKey,
}

/// Verifies tokens with the current keys; clones share them.
#[derive(Clone)]
pub struct JwtVerifier {
    keys: Arc<RwLock<Arc<Vec<Key>>>>,
    validation: [Validation; 2],
}

impl std::fmt::Debug for JwtVerifier {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let n = self.keys.read().map_or(0, |k| k.len());
        write!(f, "JwtVerifier({n} keys)")
    }
}

impl JwtVerifier {
    /// Loads the keys now (a file that cannot be read or parsed is an
    /// error; a URL that cannot be fetched yet is retried) and keeps them
    /// fresh in a background task on the current runtime.
    pub async fn start(config: JwtConfig) -> Result<JwtVerifier, String> {
        if config.issuer.is_empty() || config.audience.is_empty() {
            return Err("a JWT issuer and audience are required".into());
        }
        let validation = [Algorithm::ES256, Algorithm::RS256].map(|alg| {
            let mut v = Validation::new(alg);
            v.set_issuer(&[&config.issuer]);
            v.set_audience(&[&config.audience]);
            v.set_required_spec_claims(&["exp", "iss", "aud", "sub"]);
            v.leeway = LEEWAY_S;
            v.validate_nbf = true;
            v
        });
        let mut sets = Vec::new();
        let mut stamps = Vec::new();
        for source in &config.sources {
            stamps.push(match source {
                JwksSource::File(path) => stamp(path),
                JwksSource::Url(_) => None,
            });
            sets.push(match source {
                JwksSource::File(path) => load_file(path)?.1,
                JwksSource::Url(url) => match fetch(url).await {
                    Ok(keys) => keys,
                    Err(e) => {
                        tracing::warn!(%url, error = %e, "JWKS URL not fetched yet; retrying");
                        Vec::new()
                    }
                },
            });
        }
        let all: Vec<Key> = sets.iter().flatten().cloned().collect();
        let verifier = JwtVerifier {
            keys: Arc::new(RwLock::new(Arc::new(all))),
            validation,
        };
        tokio::spawn(refresh(config.sources, sets, stamps, verifier.keys.clone()));
        Ok(verifier)
    }

    /// The token's claims, or why it is refused.
    pub fn verify(&self, token: &str) -> Result<Claims, Refusal> {
        let (alg, kid) = header(token)?;
        let keys = self
            .keys
            .read()
            .map(|k| k.clone())
            .map_err(|_| Refusal::UnknownKey)?;
        let candidates: Vec<&Key> = keys
            .iter()
            .filter(|k| k.alg == alg && (kid.is_none() || k.kid == kid))
            .collect();
        // A token without `kid` is accepted only when one key could sign it.
        let key = match (kid.as_ref(), candidates.as_slice()) {
            (_, [k]) => *k,
            (Some(_), [k, ..]) => *k,
            _ => return Err(Refusal::UnknownKey),
        };
        let validation = &self.validation[usize::from(alg == Algorithm::RS256)];
        jsonwebtoken::decode::<Claims>(token, &key.key, validation)
            .map(|d| d.claims)
            .map_err(|e| match e.kind() {
                ErrorKind::ExpiredSignature => Refusal::Expired,
                ErrorKind::InvalidIssuer => Refusal::WrongIssuer,
                ErrorKind::InvalidAudience => Refusal::WrongAudience,
                ErrorKind::InvalidSignature => Refusal::BadSignature,
                ErrorKind::InvalidAlgorithm | ErrorKind::InvalidAlgorithmName => {
                    Refusal::RefusedAlgorithm
                }
                _ => Refusal::MalformedToken,
            })
            .and_then(|c| {
                if c.tenant.is_empty() || c.sub.is_empty() {
                    Err(Refusal::MalformedToken)
                } else {
                    Ok(c)
                }
            })
    }
}

/// The token's `alg` (ES256 or RS256 only) and `kid`, read from its header
/// before anything else.
fn header(token: &str) -> Result<(Algorithm, Option<String>), Refusal> {
    let mut parts = token.split('.');
    let (Some(h), Some(_), Some(_), None) =
        (parts.next(), parts.next(), parts.next(), parts.next())
    else {
        return Err(Refusal::MalformedToken);
    };
    let bytes = base64::engine::general_purpose::URL_SAFE_NO_PAD
        .decode(h)
        .map_err(|_| Refusal::MalformedToken)?;
    let header: serde_json::Value =
        serde_json::from_slice(&bytes).map_err(|_| Refusal::MalformedToken)?;
    let alg = match header.get("alg").and_then(|a| a.as_str()) {
        Some("ES256") => Algorithm::ES256,
        Some("RS256") => Algorithm::RS256,
        Some(_) => return Err(Refusal::RefusedAlgorithm),
        None => return Err(Refusal::MalformedToken),
    };
    let kid = header
        .get("kid")
        .and_then(|k| k.as_str())
        .map(str::to_owned);
    Ok((alg, kid))
}

/// The usable keys of a JWKS document: P-256 keys for ES256, RSA keys for
/// RS256; any other key is left out with a warning.
fn keys_of(text: &str) -> Result<Vec<Key>, String> {
    let set: JwkSet = serde_json::from_str(text).map_err(|e| format!("not a JWKS: {e}"))?;
    let mut keys = Vec::new();
    for jwk in &set.keys {
        let alg = match &jwk.algorithm {
            AlgorithmParameters::EllipticCurve(p) if p.curve == EllipticCurve::P256 => {
                Algorithm::ES256
            }
            AlgorithmParameters::RSA(_) => Algorithm::RS256,
            _ => {
                tracing::warn!(kid = ?jwk.common.key_id, "JWKS key left out: neither P-256 nor RSA");
                continue;
            }
        };
        if let Some(declared) = jwk.common.key_algorithm
            && format!("{declared:?}") != format!("{alg:?}")
        {
            tracing::warn!(kid = ?jwk.common.key_id, ?declared, "JWKS key left out: its alg is not ES256 or RS256");
            continue;
        }
        let key = DecodingKey::from_jwk(jwk).map_err(|e| format!("JWKS key: {e}"))?;
        keys.push(Key {
            kid: jwk.common.key_id.clone(),
            alg,
            key,
        });
    }
    Ok(keys)
}

/// The file's keys and what identifies this version of it.
fn load_file(path: &PathBuf) -> Result<(FileStamp, Vec<Key>), String> {
    let stamp = stamp(path).ok_or_else(|| format!("{}: cannot be read", path.display()))?;
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let keys = keys_of(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    Ok((stamp, keys))
}

type FileStamp = (SystemTime, u64);

fn stamp(path: &PathBuf) -> Option<FileStamp> {
    let m = std::fs::metadata(path).ok()?;
    Some((m.modified().ok()?, m.len()))
}

async fn fetch(url: &str) -> Result<Vec<Key>, String> {
    let client = reqwest::Client::builder()
        .timeout(Duration::from_secs(10))
        .build()
        .map_err(|e| e.to_string())?;
    let text = client
        .get(url)
        .send()
        .await
        .and_then(|r| r.error_for_status())
        .map_err(|e| e.to_string())?
        .text()
        .await
        .map_err(|e| e.to_string())?;
    keys_of(&text)
}

/// Keeps the keys fresh: the files when they change, the URLs every few
/// minutes. A source that fails keeps its last good keys.
async fn refresh(
    sources: Vec<JwksSource>,
    mut current: Vec<Vec<Key>>,
    mut stamps: Vec<Option<FileStamp>>,
    keys: Arc<RwLock<Arc<Vec<Key>>>>,
) {
    let mut fetched_at = tokio::time::Instant::now();
    loop {
        tokio::time::sleep(FILE_POLL).await;
        let url_due = fetched_at.elapsed() >= URL_REFRESH;
        let mut changed = false;
        for (i, s) in sources.iter().enumerate() {
            match s {
                JwksSource::File(p) if stamp(p) != stamps[i] => match load_file(p) {
                    Ok((st, k)) => {
                        stamps[i] = Some(st);
                        current[i] = k;
                        changed = true;
                        tracing::info!(file = %p.display(), keys = current[i].len(), "JWKS reloaded");
                    }
                    Err(e) => {
                        stamps[i] = stamp(p);
                        tracing::error!(error = %e, "JWKS file not reloaded; keeping its last keys");
                    }
                },
                JwksSource::Url(u) if url_due => match fetch(u).await {
                    Ok(k) => {
                        current[i] = k;
                        changed = true;
                    }
                    Err(e) => {
                        tracing::warn!(url = %u, error = %e, "JWKS not fetched; keeping its last keys")
                    }
                },
                _ => {}
            }
        }
        if url_due {
            fetched_at = tokio::time::Instant::now();
        }
        if changed && let Ok(mut slot) = keys.write() {
            *slot = Arc::new(current.iter().flatten().cloned().collect());
        }
    }
}
