//! `AlignStream`: segment orientations per frame, nothing stored. A spawned
//! task reads the client and answers through a bounded channel; a failed
//! send means the client left.

use super::context::Context;
use super::convert;
use super::error::ServiceError;
use super::inbound::{Batches, first_start};
use super::lifecycle::SHUTDOWN_MESSAGE;
use super::pb;
use crate::kinematics::Solver;
use crate::session::open::{known_patient, resolve_calibration};
use crate::session::{Admission, FrameGate, RawFrame};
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

#[tracing::instrument(skip_all, fields(rpc = "AlignStream", patient_id = tracing::field::Empty, calibration_id = tracing::field::Empty))]
pub(super) async fn align_stream(
    svc: &Context,
    request: Request<Streaming<pb::AlignRequest>>,
) -> Result<Response<AlignResponses>, Status> {
    let guard = svc.lifecycle.admit()?;
    let store = svc.store_for(&request);
    let mut inbound = request.into_inner();
    let start = first_start(&mut inbound).await?;
    tracing::Span::current().record("patient_id", start.patient_id.as_str());
    let open_error = |e| ServiceError::from_open(e, "start.");
    known_patient(&store, &start.patient_id)
        .await
        .map_err(open_error)?;
    let cal = resolve_calibration(&store, &start.patient_id, start.calibration_id.as_deref())
        .await
        .map_err(open_error)?;
    tracing::Span::current().record("calibration_id", cal.calibration_id.as_str());
    let solver = Solver::new(&cal.calibration);
    let (tx, rx) = mpsc::channel(16);
    let stopped = svc.lifecycle.stopped();
    let mut batches = Batches::new(svc.config.max_batch_frames);
    tokio::spawn(
        async move {
            let _guard = guard;
            let mut gate = FrameGate::default();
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
                        Admission::Accept(frame) => out.frames.push(convert::aligned_frame(
                            &raw,
                            &solver.level_orientations(&frame),
                        )),
                        Admission::Duplicate => out.duplicates += 1,
                        Admission::Reject(reason) => out.rejected.push(pb::RejectedFrame {
                            seq: raw.seq,
                            reason,
                        }),
                    }
                }
                if tx.send(Ok(out)).await.is_err() {
                    break End::ClientGone("stopped reading responses".into());
                }
            };
            match end {
                End::Completed => {}
                End::ClientGone(why) => info!(%why, "client left"),
                End::Error(e) => {
                    let _ = tx.send(Err(e.into())).await;
                }
                End::Shutdown => {
                    let _ = tx
                        .send(Err(ServiceError::shutting_down(SHUTDOWN_MESSAGE).into()))
                        .await;
                }
            }
        }
        .instrument(tracing::Span::current()),
    );
    Ok(Response::new(ReceiverStream::new(rx)))
}
