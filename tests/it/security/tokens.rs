//! Bearer tokens: every way a token is refused, and the JWKS from a file
//! (reloaded) or a URL.
use super::*;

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
    let rsa_pem = std::fs::read(common::offline::data("keys/rsa-test-key.pem")).unwrap();
    let rsa_jwk: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(common::offline::data("keys/rsa-test.jwk.json")).unwrap(),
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
