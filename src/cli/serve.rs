//! `gaitq serve` and `gaitq migrate`.

use super::args::DatabaseArgs;
use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use gaitq::grpc::{ServerConfig, serve as run_server};
use gaitq::storage::{DatabaseUrl, Store};
use std::net::SocketAddr;
use std::time::Duration;

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum LogFormat {
    Text,
    Json,
}

#[derive(Debug, Args)]
pub struct ServeArgs {
    /// Address to listen on.
    #[arg(long, env = "GAITQ_LISTEN", default_value = "127.0.0.1:50051")]
    pub listen: SocketAddr,
    #[command(flatten)]
    pub database: DatabaseArgs,
    /// Log as human-readable text or as JSON lines (RUST_LOG filters).
    #[arg(long, env = "GAITQ_LOG_FORMAT", value_enum, default_value = "text")]
    pub log_format: LogFormat,
    /// Most frames in one FrameBatch; more is RESOURCE_EXHAUSTED.
    #[arg(long, env = "GAITQ_MAX_BATCH_FRAMES", default_value_t = 1000)]
    pub max_batch_frames: usize,
    /// Seconds open streams may go on after SIGINT/SIGTERM before they are interrupted.
    #[arg(long, env = "GAITQ_DRAIN_SECONDS", default_value_t = 3.0)]
    pub drain_seconds: f64,
    /// Seconds between saves of an open session's counts.
    #[arg(long, env = "GAITQ_CHECKPOINT_SECONDS", default_value_t = 5.0)]
    pub checkpoint_seconds: f64,
}

pub fn init_logging(format: LogFormat) {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    let _ = match format {
        LogFormat::Text => builder.try_init(),
        LogFormat::Json => builder.json().try_init(),
    };
}

fn runtime() -> Result<tokio::runtime::Runtime> {
    gaitq::sys::runtime().context("starting the async runtime")
}

pub async fn open_store(url: &DatabaseUrl) -> Result<Store> {
    let store = Store::connect(url)
        .await
        .with_context(|| format!("connecting to {url}"))?;
    store
        .migrate()
        .await
        .with_context(|| format!("migrating {url}"))?;
    Ok(store)
}

pub fn serve(args: ServeArgs) -> Result<()> {
    init_logging(args.log_format);
    let seconds = |s: f64, name: &str| -> Result<Duration> {
        Duration::try_from_secs_f64(s)
            .with_context(|| format!("--{name} must be a non-negative number of seconds"))
    };
    let config = ServerConfig {
        max_batch_frames: args.max_batch_frames.max(1),
        drain: seconds(args.drain_seconds, "drain-seconds")?,
        checkpoint_interval: seconds(args.checkpoint_seconds, "checkpoint-seconds")?,
        ..ServerConfig::default()
    };
    runtime()?.block_on(async move {
        let store = open_store(&args.database.database).await?;
        let listener = tokio::net::TcpListener::bind(args.listen)
            .await
            .with_context(|| format!("listening on {}", args.listen))?;
        tracing::info!(listen = %args.listen, database = %args.database.database, "starting");
        let shutdown = shutdown_signal()?;
        run_server(listener, store.clone(), config, shutdown).await?;
        store.close().await;
        Ok(())
    })
}

pub fn migrate(args: DatabaseArgs) -> Result<()> {
    init_logging(LogFormat::Text);
    runtime()?.block_on(async move {
        let store = open_store(&args.database).await?;
        store.close().await;
        eprintln!("migrated {}", args.database);
        Ok(())
    })
}

/// Resolves on SIGINT or SIGTERM. The handlers are installed now, before
/// the server announces itself, so that an early signal is never lost to
/// the default action (which would kill the process without saving).
fn shutdown_signal() -> Result<impl std::future::Future<Output = ()> + Send + 'static> {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{SignalKind, signal};
        let mut int = signal(SignalKind::interrupt()).context("installing the SIGINT handler")?;
        let mut term = signal(SignalKind::terminate()).context("installing the SIGTERM handler")?;
        Ok(async move {
            tokio::select! {
                _ = int.recv() => {}
                _ = term.recv() => {}
            }
        })
    }
    #[cfg(not(unix))]
    {
        Ok(async move {
            let _ = tokio::signal::ctrl_c().await;
        })
    }
}
