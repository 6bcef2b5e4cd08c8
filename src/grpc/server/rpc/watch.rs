//! `WatchSession`: a task per watcher makes its messages ([`Watcher`]) and
//! hands them to the transport through a queue of [`QUEUE`] messages. The
//! task reserves a place before it makes the next message, so a watcher
//! that reads slowly is sent the newest frames (skipping the rest), and
//! one whose queue has not drained for [`TOO_SLOW`] is ended with
//! `RESOURCE_EXHAUSTED`. Nothing here waits for a watcher on the
//! session's path: the session only publishes into its tap.

use crate::grpc::api::convert;
use crate::grpc::pb;
use crate::grpc::server::auth::Scope;
use crate::grpc::server::context::Context;
use crate::grpc::server::error::ServiceError;
use crate::grpc::server::method::Rpc;
use crate::grpc::server::relay;
use crate::live::watch::{WatchError, WatchItem, WatchOptions, Watcher};
use crate::storage::{Action, Backend};
use crate::sys::metrics::Metrics;
use std::pin::Pin;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::{mpsc, oneshot};
use tonic::{Request, Response, Status};

/// Messages a watcher's queue holds (each at most 100 ms of frames).
const QUEUE: usize = 4;

/// A watcher whose queue has had no room for this long is ended.
pub const TOO_SLOW: Duration = Duration::from_secs(10);

/// The rate of a watch that does not ask for one.
const DEFAULT_RATE_HZ: u32 = 30;

/// An empty update after this long without one, so that proxies do not
/// cut a quiet stream.
const HEARTBEAT: Duration = Duration::from_secs(15);

pub type WatchResponses = Pin<
    Box<dyn tokio_stream::Stream<Item = Result<pb::WatchSessionResponse, Status>> + Send + 'static>,
>;

#[tracing::instrument(skip_all, fields(session_id = %request.get_ref().session_id, patient_ref = tracing::field::Empty))]
pub(in crate::grpc::server) async fn watch_session(
    ctx: &Context,
    request: Request<pb::WatchSessionRequest>,
) -> Result<Response<WatchResponses>, Status> {
    // Another server's relay: it must not miss frames its watchers did
    // not see (a reader that only slows itself down). Only a server's
    // identity (or anyone on a server without authentication) makes it.
    let relayed = request.metadata().contains_key(relay::RELAY_HEADER);
    let scope = if relayed { Scope::Relay } else { Scope::Read };
    let access = ctx
        .authorize(&request, Rpc::WatchSession, Action::Read, scope)
        .await?;
    let r = request.into_inner();
    let mut event = access.event();
    event.session_id = r.session_id.clone();
    let result = async {
        if r.session_id.is_empty() {
            return Err(ServiceError::invalid("session_id", "is required"));
        }
        let max_rate_hz = match r.max_rate_hz {
            None => DEFAULT_RATE_HZ,
            Some(n @ 1..=1000) => n,
            Some(n) => {
                return Err(ServiceError::invalid(
                    "max_rate_hz",
                    format!("{n} is not 1 to 1000 frames per second"),
                ));
            }
        };
        let options = WatchOptions {
            max_rate_hz,
            from_seq: r.from_seq,
            resume_wait: ctx.config.watch_resume_wait,
            heartbeat: HEARTBEAT,
            backfill: relayed,
        };
        let (store, taps) = (&access.store, ctx.sessions.taps());
        let w = match Watcher::open(store, taps, &r.session_id, options).await {
            // Streaming on another server: relayed from it, then read here.
            Err(WatchError::Elsewhere { owner, .. }) => {
                let _fed =
                    relay::ensure(ctx, store, &r.session_id, Some(&owner), &access.principal)
                        .await?;
                Watcher::open(store, taps, &r.session_id, options).await
            }
            w => w,
        }
        .map_err(watch_error)?;
        // An interrupted session may be resumed on another server: followed
        // there (one server on SQLite: nothing to follow).
        if w.waits_for_resume() && store.backend() == Backend::Postgres {
            relay::ensure(ctx, store, &r.session_id, None, &access.principal).await?;
        }
        event.patient_id = w.record().patient_id.clone();
        event.calibration_id = w.record().calibration_id.clone();
        access.record_patient(&w.record().patient_id);
        Ok(w)
    }
    .await;
    let watcher = access
        .finish(event, false, result.map_err(Status::from))
        .await?;
    let metrics = ctx.config.metrics.clone();
    let (tx, rx) = mpsc::channel(QUEUE);
    let (last_tx, last_rx) = oneshot::channel();
    tokio::spawn(pump(watcher, tx, last_tx, metrics.clone()));
    Ok(Response::new(Box::pin(outlet(rx, last_rx, metrics))))
}

/// A message in a watcher's queue, on the queue's gauge until it is
/// dropped: taken by the transport, or left in the queue of a watcher that
/// went away.
struct Queued {
    /// Boxed: the channel's blocks hold 32 slots from the start, and a
    /// response inline (a summary is one of its variants) made them about
    /// 47 KB a watcher (massif), the most of what a watcher took.
    msg: Option<Box<pb::WatchSessionResponse>>,
    frames: usize,
    m: Arc<Metrics>,
}

impl Queued {
    fn new(msg: pb::WatchSessionResponse, frames: usize, m: &Arc<Metrics>) -> Queued {
        m.watch_queued_frames.inc_by(frames as i64);
        Queued {
            msg: Some(Box::new(msg)),
            frames,
            m: m.clone(),
        }
    }
}

impl Drop for Queued {
    fn drop(&mut self) {
        self.m.watch_queued_frames.dec_by(self.frames as i64);
    }
}

/// Makes the watcher's messages as the queue takes them; an error that
/// ends the watch goes out after the queue's messages.
async fn pump(
    mut w: Watcher,
    tx: mpsc::Sender<Queued>,
    last: oneshot::Sender<Status>,
    m: Arc<Metrics>,
) {
    m.watchers_open.inc();
    let _open = Decrement(&m);
    let mut skipped = 0;
    loop {
        let permit = match tokio::time::timeout(TOO_SLOW, tx.reserve()).await {
            Ok(Ok(p)) => p,
            // The watcher has gone.
            Ok(Err(_)) => return,
            Err(_) => {
                m.watchers_too_slow.inc();
                let _ = last.send(
                    ServiceError::watcher_too_slow(format!(
                        "the watch did not read for {} s; watch again from the next seq",
                        TOO_SLOW.as_secs()
                    ))
                    .into(),
                );
                return;
            }
        };
        let item = tokio::select! {
            item = w.next() => item,
            _ = tx.closed() => return,
        };
        let msg = match item {
            Ok(WatchItem::Update(u)) => {
                m.watch_frames_skipped.inc_by(u.skipped - skipped);
                skipped = u.skipped;
                pb::watch_session_response::Msg::Update(convert::watch_update(&u))
            }
            Ok(WatchItem::Summary(r)) => {
                pb::watch_session_response::Msg::Summary(convert::session_summary(&r))
            }
            Err(e) => {
                let _ = last.send(watch_error(e).into());
                return;
            }
        };
        let frames = match &msg {
            pb::watch_session_response::Msg::Update(u) => u.frames.len(),
            pb::watch_session_response::Msg::Summary(_) => 0,
        };
        let end = matches!(msg, pb::watch_session_response::Msg::Summary(_));
        permit.send(Queued::new(
            pb::WatchSessionResponse { msg: Some(msg) },
            frames,
            &m,
        ));
        if end {
            return;
        }
    }
}

struct Decrement<'a>(&'a Metrics);

impl Drop for Decrement<'_> {
    fn drop(&mut self) {
        self.0.watchers_open.dec();
    }
}

/// What the transport reads: the queue, then the error that ended the
/// watch, if one did.
fn outlet(
    rx: mpsc::Receiver<Queued>,
    last: oneshot::Receiver<Status>,
    m: Arc<Metrics>,
) -> impl tokio_stream::Stream<Item = Result<pb::WatchSessionResponse, Status>> + Send + 'static {
    futures_util::stream::unfold((rx, Some(last)), move |(mut rx, mut last)| {
        let m = m.clone();
        async move {
            if let Some(mut q) = rx.recv().await {
                m.watch_frames_sent.inc_by(q.frames as u64);
                let msg = *q.msg.take().expect("taken once");
                return Some((Ok(msg), (rx, last)));
            }
            let status = last.take()?.await.ok()?;
            Some((Err(status), (rx, last)))
        }
    })
}

fn watch_error(e: WatchError) -> ServiceError {
    match e {
        WatchError::NotFound => ServiceError::session_not_found(),
        e @ WatchError::OutOfRange { .. } => ServiceError::out_of_range("from_seq", e.to_string()),
        e @ WatchError::Elsewhere { .. } => ServiceError::owner_unreachable(e.to_string()),
        WatchError::FramesExpired(id) => ServiceError::frames_expired(&id),
        WatchError::Storage(e) => ServiceError::Storage(e),
    }
}
