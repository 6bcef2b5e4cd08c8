//! What the streams see of the server's life: whether it is draining, the
//! signal to stop now, and a count of open streams that the shutdown
//! sequence waits on.

use super::error::ServiceError;
use futures_util::task::AtomicWaker;
use prometheus_client::metrics::gauge::Gauge;
use std::collections::HashMap;
use std::pin::Pin;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll};
use tokio::sync::watch;

/// What a stream is told when the server stops under it.
pub const SHUTDOWN_MESSAGE: &str = "the server is shutting down";

#[derive(Clone, Debug)]
pub struct Lifecycle {
    /// The metrics' count of open streams.
    gauge: Gauge,
    draining: watch::Receiver<bool>,
    stop: Arc<Stop>,
    open: Arc<watch::Sender<usize>>,
}

/// The signal to stop now, and the streams waiting on it.
#[derive(Debug, Default)]
struct Stop {
    set: AtomicBool,
    next_id: AtomicU64,
    waiting: Mutex<HashMap<u64, Arc<AtomicWaker>>>,
}

impl Stop {
    fn raise(&self) {
        self.set.store(true, Ordering::Release);
        let waiting = self.waiting.lock().unwrap_or_else(|e| e.into_inner());
        for w in waiting.values() {
            w.wake();
        }
    }
}

/// The server's side of a [`Lifecycle`]: it starts the drain, then stops
/// the streams, and waits for them.
#[derive(Debug)]
pub struct LifecycleControl {
    draining: watch::Sender<bool>,
    stop: Arc<Stop>,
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
        let stop = Arc::new(Stop::default());
        let open = Arc::new(watch::channel(0usize).0);
        (
            Lifecycle {
                gauge,
                draining,
                stop: stop.clone(),
                open: open.clone(),
            },
            LifecycleControl {
                draining: draining_tx,
                stop,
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

    /// Resolves when the server tells its streams to stop (or is gone).
    /// Made once per stream: it registers there, and a poll after that is
    /// an atomic load and a waker comparison, no lock.
    pub fn stopped(&self) -> Stopped {
        let waker = Arc::new(AtomicWaker::new());
        let id = self.stop.next_id.fetch_add(1, Ordering::Relaxed);
        self.stop
            .waiting
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .insert(id, waker.clone());
        Stopped {
            stop: self.stop.clone(),
            id,
            waker,
            registered: None,
        }
    }
}

impl LifecycleControl {
    pub fn start_draining(&self) {
        let _ = self.draining.send(true);
    }

    pub fn stop_streams(&self) {
        self.stop.raise();
    }

    /// A view of the open-stream count.
    pub fn open_streams(&self) -> watch::Receiver<usize> {
        self.open.subscribe()
    }

    /// The streams' part of a shutdown: new streams are refused, open ones
    /// get `drain` to finish by themselves, then every stream still open
    /// is told to stop (it saves its session as interrupted); returns when
    /// the last one has ended.
    pub async fn shut_down_streams(&self, drain: std::time::Duration) {
        self.start_draining();
        let mut count = self.open_streams();
        if tokio::time::timeout(drain, count.wait_for(|n| *n == 0))
            .await
            .is_err()
        {
            tracing::info!(
                open = *count.borrow(),
                "drain period over: interrupting open streams"
            );
        }
        self.stop_streams();
        let _ = count.wait_for(|n| *n == 0).await;
        tracing::info!("every stream closed and saved");
    }
}

impl Drop for LifecycleControl {
    /// A server gone stops its streams.
    fn drop(&mut self) {
        self.stop.raise();
    }
}

/// One stream's wait for the stop signal (see [`Lifecycle::stopped`]).
#[derive(Debug)]
pub struct Stopped {
    stop: Arc<Stop>,
    id: u64,
    waker: Arc<AtomicWaker>,
    /// The waker last registered, kept here so that a poll with the same
    /// one (a task's waker does not change) compares two pointers and
    /// leaves the shared `AtomicWaker`, a cache miss at thousands of
    /// streams, untouched.
    registered: Option<std::task::Waker>,
}

impl Stopped {
    /// True once the server stops its streams (or is gone): one atomic
    /// load, for a check per message.
    pub fn is_set(&self) -> bool {
        self.stop.set.load(Ordering::Acquire)
    }
}

impl Future for Stopped {
    type Output = ();

    fn poll(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<()> {
        // Registered before the check, so that a stop raised in between
        // still wakes this task. Only a stop takes the waker out again,
        // and after it the check answers.
        if !self
            .registered
            .as_ref()
            .is_some_and(|w| w.will_wake(cx.waker()))
        {
            self.waker.register(cx.waker());
            self.registered = Some(cx.waker().clone());
        }
        if self.is_set() {
            Poll::Ready(())
        } else {
            Poll::Pending
        }
    }
}

impl Drop for Stopped {
    fn drop(&mut self) {
        self.stop
            .waiting
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .remove(&self.id);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;
    use tokio::time::timeout;

    fn lifecycle() -> (Lifecycle, LifecycleControl) {
        Lifecycle::new(Gauge::default())
    }

    #[tokio::test]
    async fn a_waiting_stream_wakes_when_the_streams_are_stopped() {
        let (life, control) = lifecycle();
        let mut stopped = life.stopped();
        let waiting = tokio::spawn(async move {
            (&mut stopped).await;
            stopped.is_set()
        });
        tokio::time::sleep(Duration::from_millis(20)).await;
        assert!(!waiting.is_finished(), "resolved before the stop");
        control.stop_streams();
        let set = timeout(Duration::from_secs(5), waiting).await;
        assert!(set.expect("woken").unwrap());
    }

    #[tokio::test]
    async fn a_stream_opened_after_the_stop_sees_it_at_once() {
        let (life, control) = lifecycle();
        control.stop_streams();
        let stopped = life.stopped();
        assert!(stopped.is_set());
        timeout(Duration::from_millis(100), stopped).await.unwrap();
    }

    #[tokio::test]
    async fn a_server_gone_stops_its_streams_and_ended_waits_unregister() {
        let (life, control) = lifecycle();
        let ended = life.stopped();
        let stopped = life.stopped();
        assert_eq!(life.stop.waiting.lock().unwrap().len(), 2);
        drop(ended);
        assert_eq!(life.stop.waiting.lock().unwrap().len(), 1);
        drop(control);
        timeout(Duration::from_secs(5), stopped).await.unwrap();
        assert_eq!(life.stop.waiting.lock().unwrap().len(), 0);
    }
}
