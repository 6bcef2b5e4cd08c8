//! `ComputeJointAngles`: the response stream is driven by the transport
//! itself. Each time hyper asks for the next response, the stream reads
//! the next request batch, solves it and answers; there is no task or
//! channel in between.
//!
//! The session is saved however the stream ends: on a half-close as
//! `completed` (then the summary is sent), on an error, a second `start` or
//! shutdown as `interrupted` (then the status is sent); and when the client
//! goes away the transport drops the stream, whose drop saves the session as
//! `interrupted` in the background. Final saves run in their own task, so a
//! drop in the middle of one cannot cut it short.

use crate::grpc::api::convert;
use crate::grpc::pb;
use crate::grpc::server::auth::Scope;
use crate::grpc::server::context::Access;
use crate::grpc::server::context::Context;
use crate::grpc::server::error::ServiceError;
use crate::grpc::server::inbound::{Batches, first_start};
use crate::grpc::server::lifecycle::{SHUTDOWN_MESSAGE, StreamGuard};
use crate::grpc::server::method::Rpc;
use crate::live::open::{OpenRequest, open};
use crate::live::{Ingested, Live};
use crate::session::{RawFrame, SessionRecord, SessionStatus};
use crate::storage::{Action, AuditEvent, StorageError};
use crate::sys::metrics::Metrics;
use std::pin::Pin;
use std::sync::Arc;
use tonic::{Request, Response, Status, Streaming};
use tracing::{info, warn};

pub type JointAnglesResponses = Pin<
    Box<dyn tokio_stream::Stream<Item = Result<pb::JointAnglesResponse, Status>> + Send + 'static>,
>;

#[tracing::instrument(skip_all, fields(patient_ref = tracing::field::Empty, session_id = tracing::field::Empty, calibration_id = tracing::field::Empty))]
pub(in crate::grpc::server) async fn compute_joint_angles(
    svc: &Context,
    request: Request<Streaming<pb::JointAnglesRequest>>,
) -> Result<Response<JointAnglesResponses>, Status> {
    let access = svc
        .authorize(
            &request,
            Rpc::ComputeJointAngles,
            Action::Create,
            Scope::Stream,
        )
        .await?;
    let mut event = access.event();
    let opened = open_session(svc, &access, request.into_inner(), &mut event).await;
    // The open row went in with the session; a refused open gets its own.
    let state = access.finish(event, true, opened).await?;
    Ok(Response::new(Box::pin(responses(state))))
}

/// The `start`, then the session it opens or resumes, with its audit row.
async fn open_session(
    svc: &Context,
    access: &Access,
    mut inbound: Streaming<pb::JointAnglesRequest>,
    event: &mut AuditEvent,
) -> Result<State, Status> {
    let guard = svc.lifecycle.admit()?;
    let start = first_start(&mut inbound).await?;
    event.patient_id = start.patient_id.clone();
    if start.resume_session_id.is_some() {
        event.action = Action::Update;
    }
    let exercise = match start.exercise.map(convert::exercise) {
        None => None,
        Some(Ok(e)) => e,
        Some(Err(v)) => {
            return Err(
                ServiceError::invalid("start.exercise", format!("unknown exercise {v}")).into(),
            );
        }
    };
    let span = tracing::Span::current();
    let (record, solver) = open(
        &access.store,
        &OpenRequest {
            patient_id: &start.patient_id,
            label: &start.label,
            calibration_id: start.calibration_id.as_deref(),
            resume_session_id: start.resume_session_id.as_deref(),
            exercise,
            clock: svc.sessions.clock().clone(),
        },
        Some(&*event),
    )
    .await
    .map_err(|e| ServiceError::from_open(e, "start."))?;
    access.record_patient(&record.patient_id);
    event.session_id = record.session_id.clone();
    event.calibration_id = record.calibration_id.clone();
    span.record("session_id", record.session_id.as_str());
    span.record("calibration_id", record.calibration_id.as_str());
    info!(resumed = start.resume_session_id.is_some(), "session open");
    let live = svc.sessions.live(
        access.store.clone(),
        record,
        solver,
        span,
        Some(event.clone()),
    );
    let state = State {
        slot: Slot(Some(Open {
            live: Box::new(live),
            guard,
        })),
        inbound,
        stopped: svc.lifecycle.stopped(),
        batches: Batches::new(svc.config.max_batch_frames),
        metrics: svc.config.metrics.clone(),
    };
    Ok(state)
}

/// A session being streamed, and the count that keeps the server from
/// stopping before it is saved.
struct Open {
    /// Boxed: the stream's state moves with every message, and a session
    /// is well over a kilobyte.
    live: Box<Live>,
    guard: StreamGuard,
}

/// Holds the open session; dropping it unsaved saves it as interrupted.
struct Slot(Option<Open>);

impl Drop for Slot {
    fn drop(&mut self) {
        if let Some(open) = self.0.take() {
            let span = open.live.span().clone();
            warn!(parent: &span, "client left mid-session");
            if let Ok(rt) = tokio::runtime::Handle::try_current() {
                rt.spawn(async move {
                    if let Err(e) = finish(open, SessionStatus::Interrupted).await {
                        tracing::error!(parent: &span, error = %e, "could not save an interrupted session");
                    }
                });
            }
        }
    }
}

async fn finish(open: Open, status: SessionStatus) -> Result<SessionRecord, StorageError> {
    let record = open.live.finish(status).await;
    drop(open.guard);
    record
}

/// Saves in a task of its own, so that dropping the caller cannot cut the
/// save short.
async fn finish_detached(open: Open, status: SessionStatus) -> Result<SessionRecord, StorageError> {
    match tokio::spawn(finish(open, status)).await {
        Ok(r) => r,
        Err(join) => Err(StorageError::NotSaved {
            what: "the session".into(),
            reason: join.to_string(),
            retryable: false,
        }),
    }
}

struct State {
    slot: Slot,
    inbound: Streaming<pb::JointAnglesRequest>,
    /// Resolves when the server stops; made once for the whole stream.
    stopped: crate::grpc::server::lifecycle::Stopped,
    batches: Batches,
    metrics: Arc<Metrics>,
}

/// The angles of one batch, as the answer to it.
fn answer(live: &mut Live, batch: &pb::FrameBatch, first: bool) -> pb::AngleBatch {
    live.prefetch();
    let mut out = pb::AngleBatch {
        frames: Vec::with_capacity(batch.frames.len()),
        session_id: if first {
            live.record().session_id.clone()
        } else {
            String::new()
        },
        ..Default::default()
    };
    for f in &batch.frames {
        let raw = RawFrame::from(f);
        match live.ingest(&raw) {
            Ingested::Angles(a) => out.frames.push(convert::angle_frame(&raw, &a)),
            Ingested::Duplicate => out.duplicates += 1,
            Ingested::Rejected(reason) => out.rejected.push(pb::RejectedFrame {
                seq: raw.seq,
                reason,
            }),
        }
    }
    if let Some(h) = live.end_batch() {
        out.heading = convert::joint_headings(&h);
    }
    out
}

/// The response stream of one session.
fn responses(
    state: State,
) -> impl tokio_stream::Stream<Item = Result<pb::JointAnglesResponse, Status>> + Send + 'static {
    futures_util::stream::unfold(state, |mut st| async move {
        st.slot.0.as_ref()?;
        // A message that is there is taken before `stopped` is polled; the
        // flag still stops a client that always has one.
        let msg = if st.stopped.is_set() {
            None
        } else {
            tokio::select! {
                biased;
                m = st.inbound.message() => Some(m),
                _ = &mut st.stopped => None,
            }
        };
        let ended = |st: &mut State| st.slot.0.take().expect("checked at the top");
        let response = match msg {
            None => {
                let open = ended(&mut st);
                let id = open.live.record().session_id.clone();
                Err(match finish_detached(open, SessionStatus::Interrupted).await {
                    Ok(_) => ServiceError::shutting_down(format!(
                        "{SHUTDOWN_MESSAGE}: session {id} was saved as interrupted and can be resumed"
                    ))
                    .into(),
                    Err(e) => ServiceError::from(e).into(),
                })
            }
            Some(Err(status)) => {
                let open = ended(&mut st);
                warn!(parent: open.live.span(), why = %status, "client left mid-session");
                let _ = finish_detached(open, SessionStatus::Interrupted).await;
                return None;
            }
            Some(Ok(None)) => match finish_detached(ended(&mut st), SessionStatus::Completed).await
            {
                Ok(record) => Ok(pb::JointAnglesResponse {
                    msg: Some(pb::joint_angles_response::Msg::Summary(Box::new(
                        convert::session_summary(&record),
                    ))),
                }),
                Err(e) => Err(ServiceError::from(e).into()),
            },
            Some(Ok(Some(req))) => {
                // A batch is answered here; anything else ends the stream.
                let failure: ServiceError = match st.batches.next(req) {
                    Err(e) => e,
                    Ok(batch) => {
                        let first = st.batches.message_no() == 2;
                        let started = std::time::Instant::now();
                        let open = st.slot.0.as_mut().expect("checked at the top");
                        let mut out = answer(&mut open.live, &batch, first);
                        let m = &st.metrics;
                        m.frames_accepted.inc_by(out.frames.len() as u64);
                        m.frames_rejected.inc_by(out.rejected.len() as u64);
                        m.frames_duplicate.inc_by(out.duplicates);
                        match open.live.maybe_checkpoint().await {
                            Ok(()) => {
                                out.durable_seq = open.live.durable_seq();
                                if let Some(last) = out.frames.last() {
                                    m.durable_lag_frames
                                        .observe(last.seq.saturating_sub(out.durable_seq) as f64);
                                }
                                m.angle_batch_seconds
                                    .observe(started.elapsed().as_secs_f64());
                                let angles = pb::joint_angles_response::Msg::Angles(out);
                                return Some((
                                    Ok(pb::JointAnglesResponse { msg: Some(angles) }),
                                    st,
                                ));
                            }
                            Err(e) => e.into(),
                        }
                    }
                };
                let status: Status = failure.into();
                match finish_detached(ended(&mut st), SessionStatus::Interrupted).await {
                    Ok(_) => Err(status),
                    Err(e) => Err(ServiceError::from(e).into()),
                }
            }
        };
        Some((response, st))
    })
}
