//! The options of `gaitq serve`: where it listens and stores, how it
//! checkpoints and leases, and its security.

use super::args::DatabaseArgs;
use clap::{Args, ValueEnum};
use std::net::SocketAddr;
use std::path::PathBuf;

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum LogFormat {
    Text,
    Json,
}

#[derive(Debug, Args)]
pub struct ServeArgs {
    /// A TOML file with any of these options (names with underscores); the
    /// command line and the GAITQ_* variables win over it.
    #[arg(long, env = "GAITQ_CONFIG", value_name = "TOML")]
    pub config: Option<PathBuf>,
    /// Print the options as resolved (secrets hidden) and exit.
    #[arg(long)]
    pub print_config: bool,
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
    /// Save an open session as soon as this many of its frames are unsaved.
    #[arg(long, env = "GAITQ_CHECKPOINT_FRAMES", default_value_t = 8192)]
    pub checkpoint_frames: usize,
    /// While the database fails, streams go on until this many of their frames are unsaved.
    #[arg(long, env = "GAITQ_MAX_UNSAVED_FRAMES", default_value_t = 30_000)]
    pub max_unsaved_frames: usize,
    /// Seconds a watcher of an interrupted session waits for it to be resumed before it gets the summary.
    #[arg(long, env = "GAITQ_WATCH_RESUME_WAIT_SECONDS", default_value_t = 60.0)]
    pub watch_resume_wait_seconds: f64,
    /// Delete the stored frames of sessions that ended more than N days ago (their summaries stay); default: keep them for ever.
    #[arg(long, env = "GAITQ_RETAIN_FRAMES_DAYS", value_name = "N")]
    pub retain_frames_days: Option<u32>,
    /// How often the retention job looks for frames to let go.
    #[arg(
        long,
        env = "GAITQ_RETENTION_INTERVAL_SECONDS",
        default_value_t = 3600.0
    )]
    pub retention_interval_seconds: f64,
    /// A JSON file of FHIR codes over the built-in ones (see docs/API.md, "FHIR export").
    #[arg(long, env = "GAITQ_FHIR_CODES", value_name = "FILE")]
    pub fhir_codes: Option<PathBuf>,
    /// The FHIR export's patient identifier system; {tenant} is the clinic.
    #[arg(long, env = "GAITQ_FHIR_PATIENT_SYSTEM", default_value = gaitq::fhir::DEFAULT_PATIENT_SYSTEM)]
    pub fhir_patient_system: String,
    /// The address other servers reach this one at, to relay watches of its sessions (default: --listen; in Kubernetes the pod's IP and port).
    #[arg(long, env = "GAITQ_ADVERTISE_ADDR", value_name = "HOST:PORT")]
    pub advertise_addr: Option<String>,
    /// With TLS: the name every server's certificate carries, which relays check (default: the host of the advertised address; in Kubernetes the Service's DNS name, pod IPs being in no certificate).
    #[arg(long, env = "GAITQ_RELAY_SERVER_NAME", value_name = "NAME")]
    pub relay_server_name: Option<String>,
    /// This server's id, which holds its sessions' leases (default: host name and port).
    #[arg(long, env = "GAITQ_SERVER_ID")]
    pub server_id: Option<String>,
    /// Seconds a session's lease lasts unless its server renews it.
    #[arg(long, env = "GAITQ_LEASE_SECONDS", default_value_t = 30.0)]
    pub lease_seconds: f64,
    /// Seconds after which a connection is closed once its streams end (spreads gateways over new servers).
    #[arg(long, env = "GAITQ_MAX_CONNECTION_AGE")]
    pub max_connection_age: Option<f64>,
    /// Export spans (one per RPC and stream, one per checkpoint round) over OTLP/gRPC to this collector.
    #[arg(long, env = "GAITQ_OTLP_ENDPOINT", value_name = "URL")]
    pub otlp_endpoint: Option<String>,
    /// Serve Prometheus text at http://ADDR/metrics (plaintext; no patient or session ids in it).
    #[arg(long, env = "GAITQ_METRICS_LISTEN", value_name = "ADDR")]
    pub metrics_listen: Option<SocketAddr>,
    /// Also answer grpc-web calls over HTTP/1.1, for browser front ends (unary and server-streaming RPCs).
    #[arg(long, env = "GAITQ_GRPC_WEB")]
    pub grpc_web: bool,
    /// A browser origin allowed to call with grpc-web (repeat it; `*` for any).
    #[arg(
        long = "cors-origin",
        env = "GAITQ_CORS_ORIGINS",
        value_delimiter = ',',
        requires = "grpc_web"
    )]
    pub cors_origins: Vec<String>,
    #[command(flatten)]
    pub security: SecurityArgs,
}

/// TLS, authentication and what logs may say.
#[derive(Debug, Args)]
pub struct SecurityArgs {
    /// The server's certificate chain (PEM); serves gRPC over TLS, with --tls-key.
    #[arg(long, env = "GAITQ_TLS_CERT", requires = "tls_key", value_name = "PEM")]
    pub tls_cert: Option<PathBuf>,
    /// The server's private key (PEM).
    #[arg(long, env = "GAITQ_TLS_KEY", requires = "tls_cert", value_name = "PEM")]
    pub tls_key: Option<PathBuf>,
    /// Verify client certificates against this CA (PEM); a gateway's SPIFFE id names its clinic.
    #[arg(
        long,
        env = "GAITQ_CLIENT_CA",
        requires = "tls_cert",
        value_name = "PEM"
    )]
    pub client_ca: Option<PathBuf>,
    /// Refuse connections without a client certificate.
    #[arg(long, env = "GAITQ_REQUIRE_CLIENT_CERT", requires = "client_ca")]
    pub require_client_cert: bool,
    /// Also serve grpc.health.v1 alone, in plaintext, here (for the kubelet's probes).
    #[arg(long, env = "GAITQ_OPS_LISTEN", value_name = "ADDR")]
    pub ops_listen: Option<SocketAddr>,
    /// Bearer tokens: the JWKS document with the keys that sign them (reloaded when it changes).
    #[arg(long, env = "GAITQ_JWKS_FILE", value_name = "PATH")]
    pub jwks_file: Option<PathBuf>,
    /// Bearer tokens: a JWKS URL, fetched at start and every five minutes.
    #[arg(long, env = "GAITQ_JWKS_URL", value_name = "URL")]
    pub jwks_url: Option<String>,
    /// The tokens' required `iss`.
    #[arg(long, env = "GAITQ_JWT_ISSUER", value_name = "ISS")]
    pub jwt_issuer: Option<String>,
    /// The tokens' required `aud`.
    #[arg(
        long,
        env = "GAITQ_JWT_AUDIENCE",
        default_value = "gaitq",
        value_name = "AUD"
    )]
    pub jwt_audience: String,
    /// Key of the patient references in logs (a keyed hash; without it, logs carry none).
    #[arg(
        long,
        env = "GAITQ_LOG_KEY",
        value_name = "SECRET",
        hide_env_values = true
    )]
    pub log_key: Option<String>,
    /// Listen on a non-loopback address without TLS or without authentication anyway.
    #[arg(long, env = "GAITQ_INSECURE")]
    pub insecure: bool,
}
