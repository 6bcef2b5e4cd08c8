//! Leases: a server renews the leases of the sessions streaming on it,
//! and only those, so that the session of a stream that ended (even with
//! a failed final save) or of a server that died is soon resumable
//! elsewhere.

use crate::storage::Store;
use std::sync::Arc;
use tracing::warn;

/// The task that renews leases; it stops with the last clone of its
/// [`Sessions`].
#[derive(Debug)]
pub(super) struct Renewer(pub(super) tokio::task::JoinHandle<()>);

impl Drop for Renewer {
    fn drop(&mut self) {
        self.0.abort();
    }
}

/// The ids of the sessions streaming on this server.
#[derive(Clone, Debug, Default)]
pub(super) struct LiveSet(Arc<std::sync::Mutex<std::collections::HashSet<String>>>);

impl LiveSet {
    fn ids(&self) -> Vec<String> {
        self.0
            .lock()
            .map(|s| s.iter().cloned().collect())
            .unwrap_or_default()
    }
}

/// A session's place in the [`LiveSet`], given up when dropped: a session
/// whose stream has ended (even if its final save failed) is no longer
/// renewed, so its lease expires and another server may resume it.
pub(super) struct Registered {
    set: LiveSet,
    id: String,
}

impl Registered {
    pub(super) fn new(set: &LiveSet, id: &str) -> Registered {
        if let Ok(mut s) = set.0.lock() {
            s.insert(id.to_owned());
        }
        Registered {
            set: set.clone(),
            id: id.to_owned(),
        }
    }
}

impl Drop for Registered {
    fn drop(&mut self) {
        if let Ok(mut s) = self.set.0.lock() {
            s.remove(&self.id);
        }
    }
}

/// Renews the leases of the live sessions three times per lease period,
/// so that an idle stream (no frames, so no checkpoints) keeps its session;
/// and says where this server is (`advertise`), so that others can relay
/// watches of its sessions.
pub(super) async fn renew_leases(store: Store, live: LiveSet, advertise: Option<String>) {
    let period = store.lease().duration / 3;
    loop {
        if let Some(a) = &advertise
            && let Err(e) = store.heartbeat(a).await
        {
            warn!(error = %e, "this server's address was not saved");
        }
        tokio::time::sleep(period).await;
        let ids = live.ids();
        if ids.is_empty() {
            continue;
        }
        if let Err(e) = store.renew_leases(&ids).await {
            warn!(error = %e, "the leases of live sessions were not renewed");
        }
    }
}
