//! Watches of a session that streams on another server: one relay per
//! session on this server, a `WatchSession` call to the session's owner
//! (the lease names it; the `servers` table has its address) at full
//! rate, from the frame after the stored ones. Its updates go into this
//! server's tap of the session, which this server's watchers read as a
//! local session's. When the owner's stream breaks (the owner died), the
//! relay follows the session: to the server that resumes it, from the
//! frame after the last it got; to this server's own stream, which then
//! feeds the same tap; or to its end.
//!
//! Between servers without authentication: plaintext, no credentials.
//! With TLS and client certificates: mutual TLS, each server presenting
//! its own certificate, whose SPIFFE id (`spiffe://<td>/server/<id>`)
//! the owner accepts for this call alone, for the clinic and caller this
//! server authorized (in the call's metadata); the owner audits it as
//! that caller via this server. A server with authentication but without
//! both does not relay (its watchers are told `UNAVAILABLE`).

use super::auth::{Principal, RELAY_CALLER, RELAY_TENANT};
use super::context::Context;
use super::error::ServiceError;
use crate::grpc::api::convert;
use crate::grpc::pb;
use crate::grpc::pb::gait_service_client::GaitServiceClient;
use crate::live::tap::{Phase, Tap};
use crate::storage::Store;
use crate::sys::metrics::Metrics;
use std::sync::{Arc, Weak};
use std::time::Duration;
use tokio::time::{Instant, timeout};
use tonic::Streaming;
use tracing::{info, warn};

/// Marks a relay's `WatchSession` call: the owner's watcher then reads
/// what it fell behind on from the store instead of skipping it.
pub(super) const RELAY_HEADER: &str = "x-gaitq-relay";

/// How long reaching an owner may take before a watcher is told it is
/// unreachable.
const REACH: Duration = Duration::from_secs(2);

/// How often a relay whose owner went away looks for the session's next
/// server.
const FOLLOW_EVERY: Duration = Duration::from_millis(250);

/// Makes sure this server relays session `session_id`: from `owner` now
/// (with the owner's first update in the tap before this returns), or,
/// with no owner (the session is interrupted), from whichever server
/// resumes it. Does nothing when the session's tap here is fed already,
/// by a relay or by this server's own stream. Returns the tap, which the
/// caller holds until its watcher does (the relay holds it only weakly).
pub(super) async fn ensure(
    ctx: &Context,
    store: &Store,
    session_id: &str,
    owner: Option<&str>,
    caller: &Principal,
) -> Result<Option<Arc<Tap>>, ServiceError> {
    let taps = ctx.sessions.taps();
    if let Some(t) = taps.find(store.tenant(), session_id) {
        let fed = {
            let s = t.lock();
            s.relayed || matches!(s.phase, Phase::Live)
        };
        if fed {
            return Ok(Some(t));
        }
    }
    let Some(how) = Reach::of(ctx, caller) else {
        return match owner {
            None => Ok(None),
            Some(o) => Err(ServiceError::owner_unreachable(format!(
                "session {session_id} streams on server {o}; this server relays watches only with TLS and --client-ca (mutual TLS between servers): watch on that server"
            ))),
        };
    };
    let record = store.get_session(session_id).await?;
    let from = record
        .and_then(|r| r.state.gate.seen().last())
        .map_or(1, |l| l + 1);
    let reached = match owner {
        Some(o) => Some(reach(&how, store, session_id, o, from).await?),
        None => None,
    };
    let tap = taps.attach(store.tenant(), session_id, || Phase::Interrupted(None));
    let mut last = from - 1;
    {
        let mut s = tap.lock();
        if s.relayed || matches!(s.phase, Phase::Live) {
            // Another watcher's relay, or the session itself, got there first.
            drop(s);
            return Ok(Some(tap));
        }
        s.relayed = true;
    }
    let stream = reached.map(|(stream, first)| {
        last = publish(&tap, &first).unwrap_or(last);
        stream
    });
    let relay = Relay {
        tap: Arc::downgrade(&tap),
        store: store.clone(),
        session_id: session_id.to_owned(),
        last_seq: last,
        resume_wait: ctx.config.watch_resume_wait,
        metrics: ctx.config.metrics.clone(),
        how,
    };
    info!(session_id, owner, from, "relaying a watch");
    // The relay holds the tap only weakly, and stops when no watcher is
    // left.
    tokio::spawn(relay.run(stream));
    Ok(Some(tap))
}

/// How this server calls the owner for one relay.
#[derive(Clone)]
struct Reach {
    /// With TLS: the CA of the other servers' certificates (the client
    /// CA), and this server's certificate and key as its identity.
    tls: Option<(Vec<u8>, Vec<u8>, Vec<u8>)>,
    /// The name the owner's certificate is checked for (else the host of
    /// its address).
    server_name: Option<String>,
    /// For the owner to audit: the clinic, and the caller as
    /// `<kind>:<id>`.
    tenant: String,
    caller: String,
}

impl Reach {
    /// `None` when this server cannot relay: it has authentication, but
    /// not TLS with a client CA.
    fn of(ctx: &Context, caller: &Principal) -> Option<Reach> {
        let tls = match (&ctx.config.tls, ctx.config.auth.is_open()) {
            (None, true) => None,
            (Some(t), _) => {
                let ca = t.client_ca_pem.clone()?;
                Some((ca, t.cert_pem.clone(), t.key_pem.clone()))
            }
            (None, false) => return None,
        };
        Some(Reach {
            tls,
            server_name: ctx.config.relay_server_name.clone(),
            tenant: caller.tenant.clone(),
            caller: format!("{}:{}", caller.kind.as_str(), caller.actor_id),
        })
    }

    async fn channel(&self, address: &str) -> Result<tonic::transport::Channel, String> {
        use tonic::transport::{Certificate, ClientTlsConfig, Endpoint, Identity};
        let scheme = if self.tls.is_some() { "https" } else { "http" };
        let mut endpoint = Endpoint::from_shared(format!("{scheme}://{address}"))
            .map_err(|e| e.to_string())?
            .connect_timeout(REACH);
        if let Some((ca, cert, key)) = &self.tls {
            // The owner's certificate is checked for the name all servers'
            // certificates carry, or the host it advertises (a name, or an
            // IP address SAN).
            let host = self.server_name.as_deref().unwrap_or_else(|| {
                address
                    .rsplit_once(':')
                    .map_or(address, |(h, _)| h)
                    .trim_start_matches('[')
                    .trim_end_matches(']')
            });
            let tls = ClientTlsConfig::new()
                .ca_certificate(Certificate::from_pem(ca))
                .identity(Identity::from_pem(cert, key))
                .domain_name(host);
            endpoint = endpoint.tls_config(tls).map_err(|e| e.to_string())?;
        }
        endpoint.connect().await.map_err(|e| e.to_string())
    }
}

/// Calls `WatchSession` on `owner` from `from_seq` and waits for its first
/// update, all within [`REACH`].
async fn reach(
    how: &Reach,
    store: &Store,
    session_id: &str,
    owner: &str,
    from_seq: u64,
) -> Result<(Streaming<pb::WatchSessionResponse>, pb::WatchUpdate), ServiceError> {
    let unreachable = |why: String| {
        ServiceError::owner_unreachable(format!(
            "session {session_id} streams on server {owner}, which cannot be reached from here ({why}); retry"
        ))
    };
    let (address, _) = store
        .server_address(owner)
        .await?
        .ok_or_else(|| unreachable("it has not said where it is".into()))?;
    let call = async {
        let channel = how.channel(&address).await?;
        let mut request = tonic::Request::new(pb::WatchSessionRequest {
            session_id: session_id.to_owned(),
            max_rate_hz: Some(1000),
            from_seq: Some(from_seq),
        });
        let meta = request.metadata_mut();
        meta.insert(
            RELAY_HEADER,
            tonic::metadata::MetadataValue::from_static("1"),
        );
        for (key, value) in [(RELAY_TENANT, &how.tenant), (RELAY_CALLER, &how.caller)] {
            let value = value.parse().map_err(|_| format!("{key} is not ASCII"))?;
            meta.insert(key, value);
        }
        let mut stream = GaitServiceClient::new(channel)
            .max_decoding_message_size(crate::grpc::api::MAX_MESSAGE_BYTES)
            .watch_session(request)
            .await
            .map_err(|s| s.message().to_owned())?
            .into_inner();
        match stream.message().await {
            Ok(Some(pb::WatchSessionResponse {
                msg: Some(pb::watch_session_response::Msg::Update(u)),
            })) => Ok((stream, u)),
            Ok(_) => Err("the watch ended at once".to_owned()),
            Err(s) => Err(s.message().to_owned()),
        }
    };
    match timeout(REACH, call).await {
        Ok(Ok(reached)) => Ok(reached),
        Ok(Err(why)) => Err(unreachable(why)),
        Err(_) => Err(unreachable(format!("no answer in {} s", REACH.as_secs()))),
    }
}

/// An update of the owner's into the tap; the last seq it carried.
fn publish(tap: &Tap, u: &pb::WatchUpdate) -> Option<u64> {
    let u = match convert::relayed_update(u) {
        Ok(u) => u,
        Err(v) => {
            warn!(
                value = v,
                "a relayed update with an unknown heading state was dropped"
            );
            return None;
        }
    };
    tap.publish(&u.frames, u.counts, u.heading.as_ref(), u.durable_seq);
    u.frames.last().map(|f| f.seq)
}

/// One session's relay on this server.
struct Relay {
    tap: Weak<Tap>,
    store: Store,
    session_id: String,
    /// The last seq put into the tap.
    last_seq: u64,
    resume_wait: Duration,
    metrics: Arc<Metrics>,
    how: Reach,
}

impl Relay {
    async fn run(mut self, mut stream: Option<Streaming<pb::WatchSessionResponse>>) {
        self.metrics.relays_open.inc();
        loop {
            if let Some(s) = stream.as_mut() {
                self.forward(s).await;
            }
            stream = self.follow().await;
            if stream.is_none() {
                break;
            }
        }
        if let Some(t) = self.tap.upgrade() {
            t.lock().relayed = false;
        }
        self.metrics.relays_open.dec();
    }

    /// The owner's updates into the tap until its stream ends.
    async fn forward(&mut self, stream: &mut Streaming<pb::WatchSessionResponse>) {
        loop {
            let msg = stream.message().await;
            let Some(tap) = self.tap.upgrade() else {
                return;
            };
            match msg {
                Ok(Some(pb::WatchSessionResponse {
                    msg: Some(pb::watch_session_response::Msg::Update(u)),
                })) => {
                    if let Some(last) = publish(&tap, &u) {
                        self.last_seq = last;
                    }
                }
                // The summary, or the end without one: the session's state
                // is read from the store in `follow`.
                Ok(_) => return,
                Err(status) => {
                    warn!(session_id = %self.session_id, %status, "the relayed watch broke");
                    return;
                }
            }
        }
    }

    /// After the owner's stream ended: the stream of the session's next
    /// server, or `None` when the relay is done (the tap then knows how
    /// the session ended, or that it is streaming here).
    async fn follow(&mut self) -> Option<Streaming<pb::WatchSessionResponse>> {
        let since = Instant::now();
        // Said once per server that cannot be reached, not every try.
        let mut unreachable: Option<String> = None;
        loop {
            let tap = self.tap.upgrade()?;
            let record = match self.store.get_session(&self.session_id).await {
                Ok(r) => r,
                Err(e) => {
                    warn!(session_id = %self.session_id, error = %e, "a relay could not read its session");
                    None
                }
            };
            let owner = self
                .store
                .session_owner(&self.session_id)
                .await
                .ok()
                .flatten();
            match (record, owner) {
                // Ended; unless it streamed here since, and tells its end
                // itself.
                (Some(r), _) if r.status == crate::session::SessionStatus::Completed => {
                    tap.end_relayed(r.status, Some(r));
                    return None;
                }
                // Streaming here now: this server's session feeds the tap.
                (_, Some(o)) if o == self.store.server_id() => return None,
                (_, Some(o)) => {
                    match reach(
                        &self.how,
                        &self.store,
                        &self.session_id,
                        &o,
                        self.last_seq + 1,
                    )
                    .await
                    {
                        Ok((stream, first)) => {
                            info!(session_id = %self.session_id, owner = %o, from = self.last_seq + 1, "the relay follows the session");
                            if let Some(last) = publish(&tap, &first) {
                                self.last_seq = last;
                            }
                            return Some(stream);
                        }
                        Err(e) if unreachable.as_deref() != Some(o.as_str()) => {
                            warn!(session_id = %self.session_id, error = %e, "the session's server is not reachable; trying again");
                            unreachable = Some(o);
                        }
                        Err(_) => {}
                    }
                }
                (r, None) => {
                    if !matches!(tap.lock().phase, Phase::Interrupted(_)) {
                        tap.end_relayed(crate::session::SessionStatus::Interrupted, r.clone());
                    }
                    if since.elapsed() >= self.resume_wait {
                        return None;
                    }
                }
            }
            drop(tap);
            tokio::time::sleep(FOLLOW_EVERY).await;
        }
    }
}
