//! `AlignStream`: segment orientations per frame, nothing stored. A spawned
//! task reads the client and answers through a bounded channel; a failed
//! send means the client left.

use crate::grpc::api::convert;
use crate::grpc::pb;
use crate::grpc::server::auth::Scope;
use crate::grpc::server::context::Access;
use crate::grpc::server::context::Context;
use crate::grpc::server::error::ServiceError;
use crate::grpc::server::inbound::{Batches, first_start};
use crate::grpc::server::lifecycle::{SHUTDOWN_MESSAGE, StreamGuard};
use crate::grpc::server::method::Rpc;
use crate::kinematics::StreamSolver;
use crate::live::open::{known_patient, resolve_calibration};
use crate::session::{Admission, FrameGate, RawFrame};
use crate::storage::{Action, AuditEvent, Store, StoredCalibration};
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Request, Response, Status, Streaming};
use tracing::{Instrument, info};

pub type AlignResponses = ReceiverStream<Result<pb::AlignResponse, Status>>;

/// How the stream ended.
enum End {
    /// The client half-closed.
    Completed,
    /// The client went away (cancelled, disconnected, stopped reading).
    ClientGone(String),
    /// A stream rule was broken.
    Error(ServiceError),
    /// The server is stopping.
    Shutdown,
}

#[tracing::instrument(skip_all, fields(patient_ref = tracing::field::Empty, calibration_id = tracing::field::Empty))]
pub(in crate::grpc::server) async fn align_stream(
    svc: &Context,
    request: Request<Streaming<pb::AlignRequest>>,
) -> Result<Response<AlignResponses>, Status> {
    let access = svc
        .authorize(&request, Rpc::AlignStream, Action::Execute, Scope::Stream)
        .await?;
    let mut event = access.event();
    let opened = open_stream(svc, &access, request.into_inner(), &mut event).await;
    // The open row goes in before the first answer; the close row at the end.
    let (inbound, cal, guard) = access.finish(event.clone(), false, opened).await?;
    let close = CloseAudit {
        store: access.store.clone(),
        event,
    };
    Ok(Response::new(answer(svc, inbound, cal, guard, close)))
}

/// The `start`, the patient and the calibration.
async fn open_stream(
    svc: &Context,
    access: &Access,
    mut inbound: Streaming<pb::AlignRequest>,
    event: &mut AuditEvent,
) -> Result<(Streaming<pb::AlignRequest>, StoredCalibration, StreamGuard), Status> {
    let guard = svc.lifecycle.admit()?;
    let store = &access.store;
    let start = first_start(&mut inbound).await?;
    event.patient_id = start.patient_id.clone();
    let open_error = |e| ServiceError::from_open(e, "start.");
    known_patient(store, &start.patient_id)
        .await
        .map_err(open_error)?;
    access.record_patient(&start.patient_id);
    let cal = resolve_calibration(store, &start.patient_id, start.calibration_id.as_deref())
        .await
        .map_err(open_error)?;
    event.calibration_id = cal.calibration_id.clone();
    tracing::Span::current().record("calibration_id", cal.calibration_id.as_str());
    Ok((inbound, cal, guard))
}

/// The row written when an align stream ends.
struct CloseAudit {
    store: Store,
    event: AuditEvent,
}

/// The stream's answers, from a task of its own.
fn answer(
    svc: &Context,
    mut inbound: Streaming<pb::AlignRequest>,
    cal: StoredCalibration,
    guard: StreamGuard,
    close: CloseAudit,
) -> AlignResponses {
    let mut solver = StreamSolver::new(&cal.calibration);
    let (tx, rx) = mpsc::channel(16);
    let stopped = svc.lifecycle.stopped();
    let mut batches = Batches::new(svc.config.max_batch_frames);
    tokio::spawn(
        async move {
            let _guard = guard;
            let mut gate = FrameGate::default();
            // Aligned, rejected, duplicate.
            let mut counts = (0u64, 0u64, 0u64);
            tokio::pin!(stopped);
            let end = loop {
                let msg = tokio::select! {
                    biased;
                    _ = &mut stopped => break End::Shutdown,
                    m = inbound.message() => m,
                };
                let batch = match msg {
                    Err(status) => break End::ClientGone(status.to_string()),
                    Ok(None) => break End::Completed,
                    Ok(Some(m)) => match batches.next(m) {
                        Ok(b) => b,
                        Err(e) => break End::Error(e),
                    },
                };
                let mut out = pb::AlignResponse {
                    frames: Vec::with_capacity(batch.frames.len()),
                    calibration_id: if batches.message_no() == 2 {
                        cal.calibration_id.clone()
                    } else {
                        String::new()
                    },
                    ..Default::default()
                };
                for f in &batch.frames {
                    let raw = RawFrame::from(f);
                    match gate.admit(&raw) {
                        Admission::Accept(frame) => {
                            counts.0 += 1;
                            let frame = solver.corrected(raw.timestamp_us as f64 / 1e6, &frame);
                            out.frames.push(convert::aligned_frame(
                                &raw,
                                &solver.solver().level_orientations(&frame),
                            ))
                        }
                        Admission::Duplicate => {
                            counts.2 += 1;
                            out.duplicates += 1
                        }
                        Admission::Reject(reason) => {
                            counts.1 += 1;
                            out.rejected.push(pb::RejectedFrame {
                                seq: raw.seq,
                                reason,
                            })
                        }
                    }
                }
                if tx.send(Ok(out)).await.is_err() {
                    break End::ClientGone("stopped reading responses".into());
                }
            };
            let status: Option<Status> = match end {
                End::Completed => None,
                End::ClientGone(why) => {
                    info!(%why, "client left");
                    Some(Status::cancelled(why))
                }
                End::Error(e) => Some(e.into()),
                End::Shutdown => Some(ServiceError::shutting_down(SHUTDOWN_MESSAGE).into()),
            };
            let mut event = close.event;
            event.event_id = uuid::Uuid::new_v4().to_string();
            event.recorded_at_us = crate::sys::clock::now_us();
            event.outcome = status.as_ref().map_or(0, |s| s.code() as i32);
            event.reason = format!(
                "closed: {} frames aligned, {} rejected, {} duplicate",
                counts.0, counts.1, counts.2
            );
            if let Err(e) = close.store.append_audit(&event).await {
                tracing::error!(error = %e, "the audit row of a closing align stream was not written");
            }
            if let Some(s) = status
                && s.code() != tonic::Code::Cancelled
            {
                let _ = tx.send(Err(s)).await;
            }
        }
        .instrument(tracing::Span::current()),
    );
    ReceiverStream::new(rx)
}
