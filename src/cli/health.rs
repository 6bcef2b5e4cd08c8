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
    gaitq::sys::runtime()?.block_on(async {
        let channel = tonic::transport::Endpoint::from_shared(a.server.clone())?
            .connect_timeout(std::time::Duration::from_secs(2))
            .timeout(std::time::Duration::from_secs(2))
            .connect()
            .await
            .with_context(|| format!("reaching {}", a.server))?;
        let status = tonic_health::pb::health_client::HealthClient::new(channel)
            .check(tonic_health::pb::HealthCheckRequest {
                service: a.service.clone(),
            })
            .await
            .with_context(|| format!("asking {} about `{}`", a.server, a.service))?
            .into_inner()
            .status();
        println!("{}", status.as_str_name());
        if status != tonic_health::pb::health_check_response::ServingStatus::Serving {
            bail!("{} does not serve `{}`", a.server, a.service);
        }
        Ok(())
    })
}
