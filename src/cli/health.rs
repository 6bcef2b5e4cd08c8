//! `gaitq health`: asks a server's grpc.health.v1 whether it serves, for
//! container health checks; exit 0 only when it does.

use anyhow::{Context, Result, bail};
use clap::Args;

#[derive(Debug, Args)]
pub struct HealthArgs {
    /// The server (its plaintext ops port, say).
    #[arg(long, default_value = "http://127.0.0.1:8081")]
    pub server: String,
    /// The service to ask about ("" for the whole server).
    #[arg(long, default_value = "gaitq.v1.GaitService")]
    pub service: String,
}

pub fn health(a: HealthArgs) -> Result<()> {
    let status = gaitq::sys::runtime()?
        .block_on(gaitq::grpc::client::health(&a.server, &a.service))
        .with_context(|| format!("asking {} about `{}`", a.server, a.service))?;
    println!("{status}");
    if status != "SERVING" {
        bail!("{} does not serve `{}`", a.server, a.service);
    }
    Ok(())
}
