//! The server: GaitService, health and reflection on one listener, and the
//! shutdown sequence.
//!
//! Shutdown, when the `shutdown` future resolves: health goes NOT_SERVING and
//! new streams are refused; open streams get `drain` to finish by
//! themselves; then every stream still open is told to stop, which saves
//! its session as `interrupted`; when the last one has saved, the server
//! stops and `serve` returns.

use super::pb::{self, gait_service_server::GaitServiceServer};
use super::service::GaitServiceImpl;
use crate::storage::Store;
use std::future::Future;
use std::sync::Arc;
use std::time::Duration;
use tokio::net::TcpListener;
use tokio::sync::watch;
use tracing::info;

/// Limits and timings of the service.
#[derive(Clone, Debug)]
pub struct ServerConfig {
    /// Most frames in one `FrameBatch`.
    pub max_batch_frames: usize,
    /// Most frames in one calibration stream.
    pub max_calibration_frames: usize,
    /// How long open streams may run on after a shutdown signal.
    pub drain: Duration,
    /// How often an open session's counts are saved while it streams.
    pub checkpoint_interval: Duration,
}

impl Default for ServerConfig {
    fn default() -> Self {
        ServerConfig {
            max_batch_frames: 1000,
            max_calibration_frames: 60_000,
            drain: Duration::from_secs(3),
            checkpoint_interval: Duration::from_secs(5),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    #[error("gRPC transport: {0}")]
    Transport(#[from] tonic::transport::Error),
    #[error("reflection service: {0}")]
    Reflection(#[from] tonic_reflection::server::Error),
}

/// What the streams see of the server's life: whether it is draining,
/// the signal to stop now, and a count of open streams.
#[derive(Clone, Debug)]
pub struct Lifecycle {
    draining: watch::Receiver<bool>,
    stop: watch::Receiver<bool>,
    open: Arc<watch::Sender<usize>>,
}

/// Counts one open stream until dropped.
#[derive(Debug)]
pub struct StreamGuard(Arc<watch::Sender<usize>>);

impl Drop for StreamGuard {
    fn drop(&mut self) {
        self.0.send_modify(|n| *n -= 1);
    }
}

impl Lifecycle {
    pub fn is_draining(&self) -> bool {
        *self.draining.borrow()
    }

    pub fn stop_signal(&self) -> watch::Receiver<bool> {
        self.stop.clone()
    }

    pub fn track(&self) -> StreamGuard {
        self.open.send_modify(|n| *n += 1);
        StreamGuard(self.open.clone())
    }
}

/// Serves on `listener` until `shutdown` resolves, then shuts down as the
/// module doc says. The store must be migrated.
pub async fn serve(
    listener: TcpListener,
    store: Store,
    config: ServerConfig,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), ServeError> {
    let (draining_tx, draining) = watch::channel(false);
    let (stop_tx, stop) = watch::channel(false);
    let open = Arc::new(watch::channel(0usize).0);
    let lifecycle = Lifecycle {
        draining,
        stop,
        open: open.clone(),
    };
    let drain = config.drain;

    let (health, health_service) = tonic_health::server::health_reporter();
    health
        .set_serving::<GaitServiceServer<GaitServiceImpl>>()
        .await;
    let reflection = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(pb::FILE_DESCRIPTOR_SET)
        .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
        .build_v1()?;
    let service = GaitServiceServer::new(GaitServiceImpl::new(store, config, lifecycle))
        .max_decoding_message_size(64 * 1024 * 1024);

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
        let _ = draining_tx.send(true);
        let mut count = open.subscribe();
        if tokio::time::timeout(drain, count.wait_for(|n| *n == 0))
            .await
            .is_err()
        {
            info!(
                open = *count.borrow(),
                "drain period over: interrupting open streams"
            );
        }
        let _ = stop_tx.send(true);
        let _ = count.wait_for(|n| *n == 0).await;
        info!("every stream closed and saved");
    };
    tonic::transport::Server::builder()
        .max_concurrent_streams(Some(4096))
        // Larger flow-control windows: fewer WINDOW_UPDATE frames when many
        // small messages share a connection.
        .initial_connection_window_size(Some(8 * 1024 * 1024))
        .initial_stream_window_size(Some(1024 * 1024))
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
