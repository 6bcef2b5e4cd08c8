//! The server: GaitService (behind the authenticator), health and
//! reflection on one listener, over TLS when configured; optionally health
//! alone in plaintext on an ops listener (for the kubelet's probes),
//! reporting the same status, and the metrics' page; and the shutdown
//! sequence.
//!
//! Shutdown, when the `shutdown` future resolves: health goes NOT_SERVING and
//! new streams are refused; open streams get `drain` to finish by
//! themselves; then every stream still open is told to stop, which saves
//! its session as `interrupted`; when the last one has saved, the server
//! stops and `serve` returns.
//!
//! **Invariant:** every `gaitq.v1` call passes the authenticator
//! (`dispatch`), then `Context::authorize` in its handler (`rpc/`), which
//! audits a refusal before answering it; nothing here names the client.

pub mod auth;
mod context;
mod dispatch;
mod error;
mod inbound;
mod lifecycle;
mod method;
mod metrics_page;
mod relay;
mod rpc;
mod service;
mod telemetry;
mod web;

pub use context::{LogKey, ServerConfig, TlsConfig};
pub use error::ServiceError;
pub use method::Rpc;

use super::api::{
    CONNECTION_WINDOW_BYTES, MAX_MESSAGE_BYTES, STREAM_WINDOW_BYTES, install_crypto_provider,
};
use super::pb::{self, gait_service_server::GaitServiceServer};
use auth::Authenticator;
use context::Context;
use dispatch::Dispatch;
use lifecycle::Lifecycle;
use service::GaitServiceImpl;
use std::future::Future;
use tokio::net::TcpListener;
use tokio::sync::oneshot;
use tokio::task::JoinHandle;
use tonic::transport::server::TcpIncoming;
use tonic::transport::{Certificate, Identity, Server, ServerTlsConfig};
use tonic_health::server::HealthReporter;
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
    store: crate::storage::Store,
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

/// [`serve`] on all of `listeners`: health alone in plaintext on `ops`,
/// Prometheus text at `/metrics` on `metrics`.
pub async fn serve_with(
    listeners: Listeners,
    store: crate::storage::Store,
    mut config: ServerConfig,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), ServeError> {
    install_crypto_provider();
    interrupt_sessions_of_last_run(&store).await;
    let (lifecycle, control) = Lifecycle::new(config.metrics.open_streams.clone());
    let (health, health_service) = tonic_health::server::health_reporter();
    health
        .set_serving::<GaitServiceServer<GaitServiceImpl>>()
        .await;
    let reflection = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(pb::FILE_DESCRIPTOR_SET)
        .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
        .build_v1()?;

    let Listeners { main, ops, metrics } = listeners;
    if config.advertise_addr.is_none() {
        config.advertise_addr = main.local_addr().ok().map(|a| a.to_string());
    }
    let sidecars = Sidecars {
        ops: ops.map(|l| Sidecar::spawn_ops(l, health_service.clone())),
        metrics: metrics.map(|l| Sidecar::spawn_metrics(l, config.metrics.clone())),
    };
    let builder = transport(&config)?;
    let web = web::config_web(&config.grpc_web_origins);
    let authenticator = Authenticator::new(config.auth.clone());
    let drain = config.drain;
    let service =
        GaitServiceServer::new(GaitServiceImpl::new(Context::new(store, config, lifecycle)))
            .max_decoding_message_size(MAX_MESSAGE_BYTES);
    let sequence = async move {
        shutdown.await;
        info!("shutdown: health NOT_SERVING, draining open streams");
        not_serving(&health).await;
        control.shut_down_streams(drain).await;
    };

    info!(address = ?main.local_addr().ok(), "gaitq serving");
    let served = builder
        .accept_http1(web.is_some())
        .layer(option_layer(web.as_ref().map(|w| w.cors.clone())))
        .layer(option_layer(web.map(|_| tonic_web::GrpcWebLayer::new())))
        .serve_with_incoming_shutdown(
            Dispatch::new(
                service,
                authenticator,
                tonic::service::Routes::new(health_service).add_service(reflection),
            ),
            TcpIncoming::from(main).with_nodelay(Some(true)),
            sequence,
        )
        .await;
    sidecars.stop().await;
    served?;
    info!("gaitq stopped");
    Ok(())
}

/// The sessions this server held when it last stopped (killed, say) are
/// resumable at once, by any server.
async fn interrupt_sessions_of_last_run(store: &crate::storage::Store) {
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
}

async fn not_serving(health: &HealthReporter) {
    health
        .set_not_serving::<GaitServiceServer<GaitServiceImpl>>()
        .await;
    health
        .set_service_status("", tonic_health::ServingStatus::NotServing)
        .await;
}

/// The gRPC transport as configured: TLS (and client certificates),
/// the connection age, and the HTTP/2 settings of many small messages.
fn transport(config: &ServerConfig) -> Result<Server, ServeError> {
    let mut builder = Server::builder();
    if let Some(tls) = &config.tls {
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
    if let Some(age) = config.max_connection_age {
        builder = builder.max_connection_age(age);
    }
    Ok(builder
        .max_concurrent_streams(Some(4096))
        .initial_connection_window_size(Some(CONNECTION_WINDOW_BYTES))
        .initial_stream_window_size(Some(STREAM_WINDOW_BYTES)))
}

/// A listener served beside the gRPC port until the server stops.
struct Sidecar<E> {
    stop: oneshot::Sender<()>,
    task: JoinHandle<Result<(), E>>,
}

impl Sidecar<tonic::transport::Error> {
    /// Health alone, in plaintext (the kubelet's probes).
    fn spawn_ops(
        listener: TcpListener,
        health: tonic_health::pb::health_server::HealthServer<
            impl tonic_health::pb::health_server::Health,
        >,
    ) -> Self {
        info!(address = ?listener.local_addr().ok(), "health in plaintext on the ops listener");
        let (stop, stopped) = oneshot::channel::<()>();
        let task = tokio::spawn(
            Server::builder()
                .add_service(health)
                .serve_with_incoming_shutdown(TcpIncoming::from(listener), async {
                    let _ = stopped.await;
                }),
        );
        Sidecar { stop, task }
    }
}

impl Sidecar<std::convert::Infallible> {
    fn spawn_metrics(
        listener: TcpListener,
        metrics: std::sync::Arc<crate::sys::metrics::Metrics>,
    ) -> Self {
        info!(address = ?listener.local_addr().ok(), "metrics at /metrics");
        let (stop, stopped) = oneshot::channel::<()>();
        let task = tokio::spawn(async move {
            metrics_page::serve_metrics(listener, metrics, async {
                let _ = stopped.await;
            })
            .await;
            Ok(())
        });
        Sidecar { stop, task }
    }
}

/// The listeners beside the gRPC port.
struct Sidecars {
    ops: Option<Sidecar<tonic::transport::Error>>,
    metrics: Option<Sidecar<std::convert::Infallible>>,
}

impl Sidecars {
    async fn stop(self) {
        if let Some(m) = self.metrics {
            let _ = m.stop.send(());
            let _ = m.task.await;
        }
        if let Some(o) = self.ops {
            let _ = o.stop.send(());
            if let Ok(Err(e)) = o.task.await {
                tracing::error!(error = %e, "the ops listener failed");
            }
        }
    }
}
