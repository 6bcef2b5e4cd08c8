//! The server: GaitService (behind the authenticator), health and
//! reflection on one listener, over TLS when configured; optionally health
//! alone in plaintext on an ops listener (for the kubelet's probes),
//! reporting the same status; and the shutdown sequence.
//!
//! Shutdown, when the `shutdown` future resolves: health goes NOT_SERVING and
//! new streams are refused; open streams get `drain` to finish by
//! themselves; then every stream still open is told to stop, which saves
//! its session as `interrupted`; when the last one has saved, the server
//! stops and `serve` returns.

use super::auth::Authenticator;
use super::context::{Context, ServerConfig};
use super::dispatch::Dispatch;
use super::lifecycle::Lifecycle;
use super::pb::{self, gait_service_server::GaitServiceServer};
use super::service::GaitServiceImpl;
use super::{CONNECTION_WINDOW_BYTES, MAX_MESSAGE_BYTES, STREAM_WINDOW_BYTES};
use crate::storage::Store;
use std::future::Future;
use tokio::net::TcpListener;
use tonic::transport::server::TcpIncoming;
use tonic::transport::{Certificate, Identity, ServerTlsConfig};
use tower::util::option_layer;
use tracing::info;

#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    #[error("gRPC transport: {0}")]
    Transport(#[from] tonic::transport::Error),
    #[error("reflection service: {0}")]
    Reflection(#[from] tonic_reflection::server::Error),
}

/// Serves on `listener` until `shutdown` resolves, then shuts down as the
/// module doc says. The store must be migrated.
pub async fn serve(
    listener: TcpListener,
    store: Store,
    config: ServerConfig,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), ServeError> {
    let listeners = Listeners {
        main: listener,
        ops: None,
        metrics: None,
    };
    serve_with(listeners, store, config, shutdown).await
}

/// Where a server listens: gRPC; health alone in plaintext (ops); the
/// metrics' HTTP page.
#[derive(Debug)]
pub struct Listeners {
    pub main: TcpListener,
    pub ops: Option<TcpListener>,
    pub metrics: Option<TcpListener>,
}

/// Installs ring as the process's rustls crypto provider (the only one
/// in the build); later calls do nothing.
pub fn install_crypto_provider() {
    #[allow(deprecated)] // the new default adds post-quantum key exchange, not in ring
    let provider = rustls::crypto::ring::default_provider();
    let _ = provider.install_default();
}

/// [`serve`] on all of `listeners`: health alone in plaintext on `ops`,
/// Prometheus text at `/metrics` on `metrics`.
pub async fn serve_with(
    listeners: Listeners,
    store: Store,
    config: ServerConfig,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), ServeError> {
    install_crypto_provider();
    // The sessions this server held when it last stopped (killed, say) are
    // resumable at once, by any server.
    match store.interrupt_owned().await {
        Ok(0) => {}
        Ok(n) => tracing::warn!(
            sessions = n,
            "sessions left open by this server's last run are now interrupted"
        ),
        Err(e) => {
            tracing::error!(error = %e, "could not mark this server's earlier sessions interrupted")
        }
    }
    let metrics = config.metrics.clone();
    let (lifecycle, control) = Lifecycle::new(metrics.open_streams.clone());
    let drain = config.drain;

    let (health, health_service) = tonic_health::server::health_reporter();
    health
        .set_serving::<GaitServiceServer<GaitServiceImpl>>()
        .await;
    let reflection = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(pb::FILE_DESCRIPTOR_SET)
        .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
        .build_v1()?;
    let authenticator = Authenticator::new(config.auth.clone());
    let max_connection_age = config.max_connection_age;
    let grpc_web_origins = config.grpc_web_origins.clone();
    let tls = config.tls.clone();
    let service =
        GaitServiceServer::new(GaitServiceImpl::new(Context::new(store, config, lifecycle)))
            .max_decoding_message_size(MAX_MESSAGE_BYTES);
    let Listeners {
        main: listener,
        ops,
        metrics: metrics_listener,
    } = listeners;
    let (metrics_stop, metrics_stopped) = tokio::sync::oneshot::channel::<()>();
    let metrics_task = metrics_listener.map(|l| {
        info!(address = ?l.local_addr().ok(), "metrics at /metrics");
        tokio::spawn(serve_metrics(l, metrics.clone(), async {
            let _ = metrics_stopped.await;
        }))
    });
    let (ops_stop, ops_stopped) = tokio::sync::oneshot::channel::<()>();
    let ops_task = ops.map(|ops| {
        info!(address = ?ops.local_addr().ok(), "health in plaintext on the ops listener");
        tokio::spawn(
            tonic::transport::Server::builder()
                .add_service(health_service.clone())
                .serve_with_incoming_shutdown(TcpIncoming::from(ops), async {
                    let _ = ops_stopped.await;
                }),
        )
    });

    let local = listener.local_addr().ok();
    info!(address = ?local, "gaitq serving");
    let sequence = async move {
        shutdown.await;
        info!("shutdown: health NOT_SERVING, draining open streams");
        health
            .set_not_serving::<GaitServiceServer<GaitServiceImpl>>()
            .await;
        health
            .set_service_status("", tonic_health::ServingStatus::NotServing)
            .await;
        control.start_draining();
        let mut count = control.open_streams();
        if tokio::time::timeout(drain, count.wait_for(|n| *n == 0))
            .await
            .is_err()
        {
            info!(
                open = *count.borrow(),
                "drain period over: interrupting open streams"
            );
        }
        control.stop_streams();
        let _ = count.wait_for(|n| *n == 0).await;
        info!("every stream closed and saved");
    };
    let web = config_web(&grpc_web_origins);
    let mut builder = tonic::transport::Server::builder().accept_http1(web.is_some());
    if let Some(tls) = &tls {
        let mut t = ServerTlsConfig::new()
            .identity(Identity::from_pem(&tls.cert_pem, &tls.key_pem))
            .timeout(std::time::Duration::from_secs(10));
        if let Some(ca) = &tls.client_ca_pem {
            t = t
                .client_ca_root(Certificate::from_pem(ca))
                .client_auth_optional(!tls.require_client_cert);
        }
        builder = builder.tls_config(t)?;
    }
    // GOAWAY after this long: a gateway's connection moves to new servers
    // after a scale-up; streams in flight finish (no grace cut-off).
    if let Some(age) = max_connection_age {
        builder = builder.max_connection_age(age);
    }
    let served = builder
        .layer(option_layer(web.as_ref().map(|w| w.cors.clone())))
        .layer(option_layer(web.map(|_| tonic_web::GrpcWebLayer::new())))
        .max_concurrent_streams(Some(4096))
        .initial_connection_window_size(Some(CONNECTION_WINDOW_BYTES))
        .initial_stream_window_size(Some(STREAM_WINDOW_BYTES))
        .serve_with_incoming_shutdown(
            Dispatch::new(
                service,
                authenticator,
                tonic::service::Routes::new(health_service).add_service(reflection),
            ),
            TcpIncoming::from(listener).with_nodelay(Some(true)),
            sequence,
        )
        .await;
    let _ = ops_stop.send(());
    let _ = metrics_stop.send(());
    if let Some(task) = metrics_task {
        let _ = task.await;
    }
    if let Some(task) = ops_task
        && let Ok(Err(e)) = task.await
    {
        tracing::error!(error = %e, "the ops listener failed");
    }
    served?;
    info!("gaitq stopped");
    Ok(())
}

/// grpc-web for browsers: the CORS answer of the allowed origins.
struct GrpcWeb {
    cors: tower_http::cors::CorsLayer,
}

fn config_web(origins: &Option<Vec<String>>) -> Option<GrpcWeb> {
    use tower_http::cors::{AllowOrigin, CorsLayer};
    let origins = origins.as_ref()?;
    let allow = if origins.iter().any(|o| o == "*") {
        AllowOrigin::any()
    } else {
        AllowOrigin::list(origins.iter().filter_map(|o| o.parse().ok()))
    };
    let header = |h: &'static str| http::HeaderName::from_static(h);
    let cors = CorsLayer::new()
        .allow_origin(allow)
        .allow_methods([http::Method::POST, http::Method::OPTIONS])
        .allow_headers([
            header("content-type"),
            header("x-grpc-web"),
            header("x-user-agent"),
            header("grpc-timeout"),
            header("authorization"),
        ])
        .expose_headers([
            header("grpc-status"),
            header("grpc-message"),
            header("grpc-status-details-bin"),
        ])
        .max_age(std::time::Duration::from_secs(600));
    Some(GrpcWeb { cors })
}

/// The metrics' page: `GET /metrics`, OpenMetrics text.
async fn serve_metrics(
    listener: TcpListener,
    metrics: std::sync::Arc<crate::sys::metrics::Metrics>,
    stop: impl Future<Output = ()> + Send + 'static,
) {
    let page = axum::routing::get(move || {
        let metrics = metrics.clone();
        async move {
            (
                [(
                    http::header::CONTENT_TYPE,
                    "application/openmetrics-text; version=1.0.0; charset=utf-8",
                )],
                metrics.render(),
            )
        }
    });
    let router = axum::Router::new().route("/metrics", page);
    if let Err(e) = axum::serve(listener, router)
        .with_graceful_shutdown(stop)
        .await
    {
        tracing::error!(error = %e, "the metrics listener failed");
    }
}
