//! `gaitq serve` and `gaitq migrate`.

use super::args::DatabaseArgs;
use anyhow::{Context, Result, bail};
use gaitq::grpc::server::auth::{JwksSource, JwtConfig, JwtVerifier, exposure};
use gaitq::grpc::server::{Listeners, LogKey, ServerConfig, TlsConfig, serve_with};
use gaitq::storage::{DatabaseUrl, Lease, Store};
use std::path::PathBuf;
use std::time::Duration;

pub use super::serve_args::{LogFormat, ServeArgs};

pub fn init_logging(format: LogFormat) {
    let _ = init_telemetry(format, None);
}

/// Logs to stderr and, given an OTLP endpoint, spans to it; must run in
/// the async runtime when there is an endpoint (its exporter lives there).
/// The provider returned is shut down (flushed) by the caller.
fn init_telemetry(
    format: LogFormat,
    otlp: Option<&str>,
) -> Result<Option<opentelemetry_sdk::trace::SdkTracerProvider>> {
    use opentelemetry::trace::TracerProvider;
    use tracing_subscriber::EnvFilter;
    use tracing_subscriber::layer::SubscriberExt;
    use tracing_subscriber::util::SubscriberInitExt;
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    // Colours only on a terminal: a file or a pipe gets plain text.
    let ansi = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let fmt = tracing_subscriber::fmt::layer()
        .with_ansi(ansi)
        .with_writer(std::io::stderr);
    let fmt: Box<dyn tracing_subscriber::Layer<_> + Send + Sync> = match format {
        LogFormat::Text => Box::new(fmt),
        LogFormat::Json => Box::new(fmt.event_format(super::json_log::TracedJson)),
    };
    let provider = match otlp {
        None => None,
        Some(endpoint) => {
            use opentelemetry_otlp::WithExportConfig;
            let exporter = opentelemetry_otlp::SpanExporter::builder()
                .with_tonic()
                .with_endpoint(endpoint)
                .with_timeout(Duration::from_secs(3))
                .build()
                .with_context(|| format!("the OTLP exporter to {endpoint}"))?;
            Some(
                opentelemetry_sdk::trace::SdkTracerProvider::builder()
                    .with_resource(
                        opentelemetry_sdk::Resource::builder()
                            .with_service_name("gaitq")
                            .build(),
                    )
                    .with_batch_exporter(exporter)
                    .build(),
            )
        }
    };
    let otel = provider
        .as_ref()
        .map(|p| tracing_opentelemetry::layer().with_tracer(p.tracer("gaitq")));
    let _ = tracing_subscriber::registry()
        .with(filter)
        .with(fmt)
        .with(otel)
        .try_init();
    Ok(provider)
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
    if args.print_config {
        print!("{}", resolved(&args));
        return Ok(());
    }
    let seconds = |s: f64, name: &str| -> Result<Duration> {
        Duration::try_from_secs_f64(s)
            .with_context(|| format!("--{name} must be a non-negative number of seconds"))
    };
    let sec = &args.security;
    let read = |p: &PathBuf| std::fs::read(p).with_context(|| format!("reading {}", p.display()));
    let tls = match (&sec.tls_cert, &sec.tls_key) {
        (Some(cert), Some(key)) => Some(TlsConfig {
            cert_pem: read(cert)?,
            key_pem: read(key)?,
            client_ca_pem: sec.client_ca.as_ref().map(read).transpose()?,
            require_client_cert: sec.require_client_cert,
        }),
        _ => None,
    };
    let mut sources = Vec::new();
    sources.extend(sec.jwks_file.clone().map(JwksSource::File));
    sources.extend(sec.jwks_url.clone().map(JwksSource::Url));
    if !sources.is_empty() && sec.jwt_issuer.is_none() {
        bail!(
            "--jwt-issuer is required with --jwks-file or --jwks-url: every token's issuer is checked"
        );
    }
    let authenticated = !sources.is_empty() || sec.client_ca.is_some();
    let tls_on = tls.is_some();
    let mut config = ServerConfig {
        max_batch_frames: args.max_batch_frames.max(1),
        drain: seconds(args.drain_seconds, "drain-seconds")?,
        checkpoint_interval: seconds(args.checkpoint_seconds, "checkpoint-seconds")?,
        checkpoint_frames: args.checkpoint_frames.max(1),
        max_unsaved_frames: args.max_unsaved_frames,
        advertise_addr: args.advertise_addr.clone(),
        relay_server_name: args.relay_server_name.clone(),
        watch_resume_wait: seconds(args.watch_resume_wait_seconds, "watch-resume-wait-seconds")?,
        max_connection_age: args
            .max_connection_age
            .map(|s| seconds(s, "max-connection-age"))
            .transpose()?,
        tls,
        grpc_web_origins: args.grpc_web.then(|| args.cors_origins.clone()),
        log_key: sec.log_key.as_deref().map(LogKey::new),
        retention: args
            .retain_frames_days
            .map(|days| {
                Ok::<_, anyhow::Error>(gaitq::live::retention::Retention {
                    days,
                    interval: seconds(
                        args.retention_interval_seconds,
                        "retention-interval-seconds",
                    )?,
                })
            })
            .transpose()?,
        fhir: gaitq::fhir::ExportConfig {
            codes: std::sync::Arc::new(super::export::code_map(args.fhir_codes.as_deref())?),
            patient_system: args.fhir_patient_system.clone(),
        },
        ..ServerConfig::default()
    };
    let lease = Lease {
        owner: args
            .server_id
            .clone()
            .unwrap_or_else(|| format!("{}:{}", host_name(), args.listen.port()))
            .into(),
        duration: seconds(args.lease_seconds, "lease-seconds")?,
    };
    let runtime = runtime()?;
    let traces = runtime
        .block_on(async { init_telemetry(args.log_format, args.otlp_endpoint.as_deref()) })?;
    match exposure(args.listen, tls_on, authenticated, sec.insecure) {
        Ok(Some(warning)) => tracing::warn!("{warning}"),
        Ok(None) => {}
        Err(refusal) => bail!("{refusal}"),
    }
    let served = runtime.block_on(async move {
        if !sources.is_empty() {
            let jwt = JwtVerifier::start(JwtConfig {
                sources,
                issuer: sec.jwt_issuer.clone().unwrap_or_default(),
                audience: sec.jwt_audience.clone(),
            })
            .await
            .map_err(anyhow::Error::msg)
            .context("loading the JWKS")?;
            config.auth.jwt = Some(jwt);
        }
        config.auth.client_certificates = sec.client_ca.is_some();
        let store = open_store(&args.database.database).await?.with_lease(lease);
        let listener = tokio::net::TcpListener::bind(args.listen)
            .await
            .with_context(|| format!("listening on {}", args.listen))?;
        let ops = match sec.ops_listen {
            Some(addr) => Some(
                tokio::net::TcpListener::bind(addr)
                    .await
                    .with_context(|| format!("listening on {addr} (ops)"))?,
            ),
            None => None,
        };
        tracing::info!(
            listen = %args.listen,
            database = %args.database.database,
            tls = config.tls.is_some(),
            tokens = config.auth.jwt.is_some(),
            client_certificates = config.auth.client_certificates,
            "starting"
        );
        let shutdown = shutdown_signal()?;
        let metrics = match args.metrics_listen {
            Some(addr) => Some(
                tokio::net::TcpListener::bind(addr)
                    .await
                    .with_context(|| format!("listening on {addr} (metrics)"))?,
            ),
            None => None,
        };
        let listeners = Listeners {
            main: listener,
            ops,
            metrics,
        };
        serve_with(listeners, store.clone(), config, shutdown).await?;
        store.close().await;
        anyhow::Ok(())
    });
    // The spans are flushed after the drain, before the process ends.
    if let Some(provider) = traces
        && let Err(e) = runtime
            .block_on(async { tokio::task::spawn_blocking(move || provider.shutdown()).await })?
    {
        eprintln!("gaitq: the last spans were not exported: {e}");
    }
    served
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

/// The machine's name, for the default server id.
fn host_name() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|h| h.trim().to_owned())
        .ok()
        .filter(|h| !h.is_empty())
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_else(|| "gaitq".to_owned())
}

/// The options as resolved, as TOML a config file could hold; secrets are
/// replaced by `***`.
fn resolved(a: &ServeArgs) -> String {
    let s = &a.security;
    let opt = |v: &Option<PathBuf>| {
        v.as_ref().map_or("# unset".to_owned(), |p| {
            format!("{:?}", p.display().to_string())
        })
    };
    let mut out = String::new();
    let mut line = |k: &str, v: String| match v.strip_prefix("# ") {
        Some(why) => out.push_str(&format!("# {k}: {why}\n")),
        None => out.push_str(&format!("{k} = {v}\n")),
    };
    line("listen", format!("{:?}", a.listen.to_string()));
    line("database", format!("{:?}", a.database.database.to_string()));
    line(
        "log_format",
        format!("{:?}", format!("{:?}", a.log_format).to_lowercase()),
    );
    line("max_batch_frames", a.max_batch_frames.to_string());
    line("drain_seconds", a.drain_seconds.to_string());
    line("checkpoint_seconds", a.checkpoint_seconds.to_string());
    line("checkpoint_frames", a.checkpoint_frames.to_string());
    line("max_unsaved_frames", a.max_unsaved_frames.to_string());
    line(
        "advertise_addr",
        a.advertise_addr
            .as_ref()
            .map_or("# --listen".to_owned(), |v| format!("{v:?}")),
    );
    line(
        "watch_resume_wait_seconds",
        a.watch_resume_wait_seconds.to_string(),
    );
    line(
        "retain_frames_days",
        a.retain_frames_days
            .map_or("# keep for ever".to_owned(), |d| d.to_string()),
    );
    line(
        "retention_interval_seconds",
        a.retention_interval_seconds.to_string(),
    );
    line("fhir_codes", opt(&a.fhir_codes));
    line(
        "fhir_patient_system",
        format!("{:?}", a.fhir_patient_system),
    );
    line(
        "relay_server_name",
        a.relay_server_name
            .as_ref()
            .map_or("# the advertised host".to_owned(), |v| format!("{v:?}")),
    );
    line(
        "server_id",
        a.server_id
            .as_ref()
            .map_or("# host name and port".to_owned(), |v| format!("{v:?}")),
    );
    line("lease_seconds", a.lease_seconds.to_string());
    line(
        "max_connection_age",
        a.max_connection_age
            .map_or("# unset".to_owned(), |v| v.to_string()),
    );
    line(
        "metrics_listen",
        a.metrics_listen
            .map_or("# unset".to_owned(), |v| format!("{:?}", v.to_string())),
    );
    line(
        "otlp_endpoint",
        a.otlp_endpoint
            .as_ref()
            .map_or("# unset".to_owned(), |v| format!("{v:?}")),
    );
    line("grpc_web", a.grpc_web.to_string());
    line("cors_origins", format!("{:?}", a.cors_origins));
    line("tls_cert", opt(&s.tls_cert));
    line("tls_key", opt(&s.tls_key));
    line("client_ca", opt(&s.client_ca));
    line("require_client_cert", s.require_client_cert.to_string());
    line(
        "ops_listen",
        s.ops_listen
            .map_or("# unset".to_owned(), |v| format!("{:?}", v.to_string())),
    );
    line("jwks_file", opt(&s.jwks_file));
    line(
        "jwks_url",
        s.jwks_url
            .as_ref()
            .map_or("# unset".to_owned(), |v| format!("{v:?}")),
    );
    line(
        "jwt_issuer",
        s.jwt_issuer
            .as_ref()
            .map_or("# unset".to_owned(), |v| format!("{v:?}")),
    );
    line("jwt_audience", format!("{:?}", s.jwt_audience));
    line(
        "log_key",
        s.log_key
            .as_ref()
            .map_or("# unset".to_owned(), |_| "\"***\"".to_owned()),
    );
    line("insecure", s.insecure.to_string());
    out
}
