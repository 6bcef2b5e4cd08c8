//! What the streams see of the server's life: whether it is draining, the
//! signal to stop now, and a count of open streams that the shutdown
//! sequence waits on.

use super::error::ServiceError;
use prometheus_client::metrics::gauge::Gauge;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use tokio::sync::watch;

/// What a stream is told when the server stops under it.
pub const SHUTDOWN_MESSAGE: &str = "the server is shutting down";

#[derive(Clone, Debug)]
pub struct Lifecycle {
    /// The metrics' count of open streams.
    gauge: Gauge,
    draining: watch::Receiver<bool>,
    stop: watch::Receiver<bool>,
    /// Set with `stop`, for the per-message check.
    stopping: Arc<AtomicBool>,
    open: Arc<watch::Sender<usize>>,
}

/// The server's side of a [`Lifecycle`]: it starts the drain, then stops
/// the streams, and waits for them.
#[derive(Debug)]
pub struct LifecycleControl {
    draining: watch::Sender<bool>,
    stop: watch::Sender<bool>,
    stopping: Arc<AtomicBool>,
    open: Arc<watch::Sender<usize>>,
}

/// Counts one open stream until dropped.
#[derive(Debug)]
pub struct StreamGuard(Arc<watch::Sender<usize>>, Gauge);

impl Drop for StreamGuard {
    fn drop(&mut self) {
        self.0.send_modify(|n| *n -= 1);
        self.1.dec();
    }
}

impl Lifecycle {
    pub fn new(gauge: Gauge) -> (Lifecycle, LifecycleControl) {
        let (draining_tx, draining) = watch::channel(false);
        let (stop_tx, stop) = watch::channel(false);
        let open = Arc::new(watch::channel(0usize).0);
        let stopping = Arc::new(AtomicBool::new(false));
        (
            Lifecycle {
                gauge,
                draining,
                stop,
                stopping: stopping.clone(),
                open: open.clone(),
            },
            LifecycleControl {
                draining: draining_tx,
                stop: stop_tx,
                stopping,
                open,
            },
        )
    }

    /// Counts a new stream as open, unless the server is draining.
    pub fn admit(&self) -> Result<StreamGuard, ServiceError> {
        if *self.draining.borrow() {
            return Err(ServiceError::shutting_down(
                "the server is shutting down; retry on another instance or later",
            ));
        }
        self.open.send_modify(|n| *n += 1);
        self.gauge.inc();
        Ok(StreamGuard(self.open.clone(), self.gauge.clone()))
    }

    /// Whether the server has told its streams to stop: one atomic load, for
    /// a check per message.
    pub fn stop_flag(&self) -> StopFlag {
        StopFlag(self.stopping.clone())
    }

    /// Resolves when the server tells its streams to stop. Made once per
    /// stream: a new wait per message would register with the channel
    /// every time.
    pub fn stopped(&self) -> impl Future<Output = ()> + Send + 'static {
        let mut stop = self.stop.clone();
        async move {
            // An error means the sender is gone: the server stopped.
            let _ = stop.wait_for(|s| *s).await;
        }
    }
}

impl LifecycleControl {
    pub fn start_draining(&self) {
        let _ = self.draining.send(true);
    }

    pub fn stop_streams(&self) {
        self.stopping.store(true, Ordering::Release);
        let _ = self.stop.send(true);
    }

    /// A view of the open-stream count.
    pub fn open_streams(&self) -> watch::Receiver<usize> {
        self.open.subscribe()
    }
}

impl Drop for LifecycleControl {
    /// A server gone stops its streams, as [`Lifecycle::stopped`] does.
    fn drop(&mut self) {
        self.stopping.store(true, Ordering::Release);
    }
}

/// A cheap check of the stop signal (see [`Lifecycle::stop_flag`]).
#[derive(Clone, Debug)]
pub struct StopFlag(Arc<AtomicBool>);

impl StopFlag {
    /// True once the server stops its streams (or is gone).
    pub fn is_set(&self) -> bool {
        self.0.load(Ordering::Acquire)
    }
}
