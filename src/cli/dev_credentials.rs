//! `gaitq dev-credentials DIR`: a throwaway CA, server and gateway
//! certificates, a JWKS and two clinics' tokens, to try a secured server.

use anyhow::{Context, Result, anyhow};
use clap::Args;
use gaitq::devtools::credentials::{DevCa, SigningKey, claims, jwks};
use gaitq::grpc::server::auth::Scope;
use std::path::PathBuf;

/// The issuer the tokens name and the server must be told.
pub const DEV_ISSUER: &str = "https://gaitq.dev.invalid";

#[derive(Debug, Args)]
pub struct DevCredentialsArgs {
    /// The folder to write into (made if missing).
    pub dir: PathBuf,
    /// How many days the tokens are valid.
    #[arg(long, default_value_t = 30)]
    pub days: i64,
}

pub fn dev_credentials(a: DevCredentialsArgs) -> Result<()> {
    let e = |e| anyhow!("{e}");
    std::fs::create_dir_all(&a.dir).with_context(|| format!("creating {}", a.dir.display()))?;
    let ca = DevCa::new("gaitq dev CA").map_err(e)?;
    let server = ca
        .server(
            &["localhost", "127.0.0.1"],
            Some("spiffe://gaitq.dev/server/dev"),
        )
        .map_err(e)?;
    let gateway = ca
        .client("spiffe://gaitq.dev/tenant/clinic-a/gateway/gw-1", None)
        .map_err(e)?;
    let key = SigningKey::new("dev-1").map_err(e)?;
    let scopes: Vec<&str> = Scope::DEV.iter().map(|s| s.as_str()).collect();
    let ttl = a.days * 86_400;
    let token = |clinic: &str| {
        key.sign(&claims(
            DEV_ISSUER,
            "gaitq",
            &format!("dev-user@{clinic}"),
            clinic,
            &scopes.join(" "),
            ttl,
        ))
        .map_err(e)
    };
    let files = [
        ("ca.pem", ca.cert_pem.clone()),
        ("server.pem", server.cert_pem),
        ("server-key.pem", server.key_pem),
        ("gateway.pem", gateway.cert_pem),
        ("gateway-key.pem", gateway.key_pem),
        ("jwks.json", jwks(&[key.jwk()])),
        ("token-clinic-a.txt", token("clinic-a")?),
        ("token-clinic-b.txt", token("clinic-b")?),
    ];
    for (name, text) in files {
        let path = a.dir.join(name);
        std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
    }
    let d = a.dir.display();
    println!("wrote throwaway credentials to {d} (never use them in production):");
    println!("  ca.pem, server.pem + server-key.pem (localhost, 127.0.0.1),");
    println!("  gateway.pem + gateway-key.pem (spiffe://gaitq.dev/tenant/clinic-a/gateway/gw-1),");
    println!(
        "  jwks.json, token-clinic-a.txt and token-clinic-b.txt (every scope, {} days)",
        a.days
    );
    println!("serve with:");
    println!(
        "  gaitq serve --tls-cert {d}/server.pem --tls-key {d}/server-key.pem --client-ca {d}/ca.pem --jwks-file {d}/jwks.json --jwt-issuer {DEV_ISSUER}"
    );
    Ok(())
}
