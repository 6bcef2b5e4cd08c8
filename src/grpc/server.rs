//! The server: GaitService, health and reflection on one listener, and the
//! shutdown sequence.
//!
//! Shutdown, when the `shutdown` future resolves: health goes NOT_SERVING and
//! new streams are refused; open streams get `drain` to finish by
//! themselves; then every stream still open is told to stop, which saves
//! its session as `interrupted`; when the last one has saved, the server
//! stops and `serve` returns.

use super::context::{Context, ServerConfig};
use super::lifecycle::Lifecycle;
use super::pb::{self, gait_service_server::GaitServiceServer};
use super::service::GaitServiceImpl;
use super::{CONNECTION_WINDOW_BYTES, MAX_MESSAGE_BYTES, STREAM_WINDOW_BYTES};
use crate::storage::Store;
use std::future::Future;
use tokio::net::TcpListener;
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
    let (lifecycle, control) = Lifecycle::new();
    let drain = config.drain;

    let (health, health_service) = tonic_health::server::health_reporter();
    health
        .set_serving::<GaitServiceServer<GaitServiceImpl>>()
        .await;
    let reflection = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(pb::FILE_DESCRIPTOR_SET)
        .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
        .build_v1()?;
    let service =
        GaitServiceServer::new(GaitServiceImpl::new(Context::new(store, config, lifecycle)))
            .max_decoding_message_size(MAX_MESSAGE_BYTES);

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
    tonic::transport::Server::builder()
        .max_concurrent_streams(Some(4096))
        .initial_connection_window_size(Some(CONNECTION_WINDOW_BYTES))
        .initial_stream_window_size(Some(STREAM_WINDOW_BYTES))
        .add_service(health_service)
        .add_service(reflection)
        .add_service(service)
        .serve_with_incoming_shutdown(
            tonic::transport::server::TcpIncoming::from(listener).with_nodelay(Some(true)),
            sequence,
        )
        .await?;
    info!("gaitq stopped");
    Ok(())
}
