//! What every handler shares, and the one place a request's store is chosen.

use super::lifecycle::Lifecycle;
use crate::session::Sessions;
use crate::storage::Store;
use std::time::Duration;
use tonic::Request;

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

/// The tenant (clinic) a request acts for, set on the request's extensions
/// by whatever authenticated it. A request without one is the default
/// tenant's: the server has no authentication yet.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Tenant(pub String);

/// What every handler shares: the store, the live sessions, the limits
/// and the server's lifecycle.
pub struct Context {
    store: Store,
    pub sessions: Sessions,
    pub config: ServerConfig,
    pub lifecycle: Lifecycle,
}

impl Context {
    /// Must run inside a Tokio runtime: it starts the checkpoint writer.
    pub fn new(store: Store, config: ServerConfig, lifecycle: Lifecycle) -> Self {
        Context {
            sessions: Sessions::start(store.clone(), config.checkpoint_interval),
            store,
            config,
            lifecycle,
        }
    }

    /// The store a request may use: its tenant's. Every handler gets its
    /// store here and nowhere else.
    pub fn store_for<T>(&self, request: &Request<T>) -> Store {
        match request.extensions().get::<Tenant>() {
            Some(Tenant(t)) => self.store.for_tenant(t.as_str()),
            None => self.store.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::storage::{DEFAULT_TENANT, DatabaseUrl};

    #[tokio::test]
    async fn a_request_gets_the_store_of_its_tenant() {
        let store = Store::connect(&DatabaseUrl::new("sqlite::memory:"))
            .await
            .unwrap();
        let (lifecycle, _control) = Lifecycle::new();
        let svc = Context::new(store, ServerConfig::default(), lifecycle);
        let plain = Request::new(());
        assert_eq!(svc.store_for(&plain).tenant(), DEFAULT_TENANT);
        let mut tagged = Request::new(());
        tagged.extensions_mut().insert(Tenant("clinic-a".into()));
        assert_eq!(svc.store_for(&tagged).tenant(), "clinic-a");
    }
}
