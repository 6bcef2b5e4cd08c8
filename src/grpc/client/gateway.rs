//! The reference edge gateway: streams a recording to a gaitq server,
//! calibrating first, and survives transient failures by reconnecting
//! with backoff and resuming the session from the last acknowledged
//! `seq`, so that the server ends with every frame exactly once.

use super::{
    CalibrationInfo, CalibrationRequest, Credentials, GaitClient, Rejected, ReplayError,
    SessionInfo, connect, decode, requests,
};
use crate::grpc::api::Reason;
use crate::grpc::pb::{self, joint_angles_response::Msg as Out};
use crate::model::Recording;
use std::time::Duration;
use tokio::sync::mpsc;
use tokio_stream::StreamExt;
use tokio_stream::wrappers::ReceiverStream;
use tonic::Code;
use tonic_types::StatusExt;

#[derive(Clone, Debug)]
pub struct ReplayOptions {
    pub server: String,
    pub credentials: Credentials,
    pub patient_id: String,
    pub label: String,
    pub batch: usize,
    /// Playback speed: 1 = real time, 0 = as fast as the server takes it.
    pub speed: f64,
    /// Calibrate on these frames first; `None` uses the stored calibration.
    pub calibration_frames: Option<std::ops::Range<usize>>,
    /// How to calibrate on them.
    pub calibration: CalibrationRequest,
    pub max_retries: u32,
    /// What the patient does (`None`: the server detects the movement).
    pub exercise: Option<crate::kinematics::gait::Exercise>,
}

/// What a replay produced.
#[derive(Debug, Default)]
pub struct ReplayOutcome {
    pub calibration: Option<CalibrationInfo>,
    pub summary: Option<SessionInfo>,
    /// Angle frames received (a frame accepted just before a cut whose
    /// answer was lost is counted by the server but not here).
    pub frames_answered: u64,
    pub rejected: Vec<Rejected>,
    pub reconnects: u32,
}

/// Whether a failed stream is worth another try.
fn transient(s: &tonic::Status, resuming: bool) -> bool {
    matches!(s.code(), Code::Unavailable | Code::Cancelled | Code::Unknown | Code::Aborted | Code::DeadlineExceeded)
        // Right after a cut the server may not have seen the session end yet.
        || (resuming && Reason::of(s) == Some(Reason::SessionStillOpen))
}

/// Streams `rec`; `progress` is told the number of acknowledged frames.
pub async fn replay(
    opt: &ReplayOptions,
    rec: &Recording,
    mut progress: impl FnMut(u64) + Send,
) -> Result<ReplayOutcome, ReplayError> {
    let mut out = ReplayOutcome::default();
    let mut client = connect(&opt.server, &opt.credentials).await?;
    if let Some(range) = opt.calibration_frames.clone() {
        let start = requests::calibration_start_for(&opt.patient_id, &opt.calibration);
        let frames = requests::recording_frames(rec, range);
        let reqs = requests::calibrate_requests(start, &frames, opt.batch);
        out.calibration = client
            .calibrate(tokio_stream::iter(reqs))
            .await?
            .into_inner()
            .calibration
            .as_ref()
            .map(decode::calibration_info);
    }

    let total = rec.len();
    // Frames [0, durable) are committed on the server: after a failure the
    // stream resumes there (seq = index + 1).
    let mut durable = 0usize;
    let mut session: Option<String> = None;
    let mut failures = 0u32;
    loop {
        let resuming = session.is_some();
        match stream_once(
            opt,
            rec,
            &mut client,
            durable,
            session.clone(),
            &mut out,
            &mut progress,
        )
        .await
        {
            Ok(summary) => {
                out.summary = Some(decode::session_info(&summary));
                return Ok(out);
            }
            Err((e, new_durable, sid)) => {
                if let Some(s) = sid {
                    session = Some(s);
                }
                if new_durable > durable {
                    failures = 0;
                }
                durable = new_durable.max(durable);
                // The server saved the session as completed but the
                // summary was lost on the way (it stopped right after):
                // the half-close came after every frame, so it is done.
                if let (ReplayError::Status(st), Some(sid)) = (&e, &session)
                    && Reason::of(st) == Some(Reason::SessionCompleted)
                    && out.summary.is_none()
                    && resuming
                    && let Ok(s) = client
                        .get_session(pb::GetSessionRequest {
                            session_id: sid.clone(),
                        })
                        .await
                {
                    out.summary = Some(decode::session_info(&s.into_inner()));
                    return Ok(out);
                }
                let retry = match &e {
                    ReplayError::Status(s) => transient(s, resuming || session.is_some()),
                    ReplayError::Connect { .. } => true,
                    ReplayError::GaveUp(_) => false,
                };
                if !retry || failures >= opt.max_retries {
                    return Err(if retry {
                        ReplayError::GaveUp(failures)
                    } else {
                        e
                    });
                }
                failures += 1;
                out.reconnects += 1;
                let mut backoff = Duration::from_millis((100u64 << failures.min(6)).min(5_000));
                // A server that says when to retry (a lease that runs out) is believed.
                if let ReplayError::Status(st) = &e
                    && let Some(d) = st.get_details_retry_info().and_then(|r| r.retry_delay)
                {
                    backoff = backoff.max(d.min(Duration::from_secs(60)));
                }
                tracing::warn!(error = %e, durable, total, ?backoff, "stream failed; reconnecting");
                tokio::time::sleep(backoff).await;
                if let Ok(c) = connect(&opt.server, &opt.credentials).await {
                    client = c;
                }
            }
        }
    }
}

type StreamFailure = (ReplayError, usize, Option<String>);

/// One stream: from frame `from`, in a new or resumed session. On failure
/// returns the error, how far the server's durable watermark got (as a
/// frame index), and the session id.
async fn stream_once(
    opt: &ReplayOptions,
    rec: &Recording,
    client: &mut GaitClient,
    from: usize,
    session: Option<String>,
    out: &mut ReplayOutcome,
    progress: &mut (impl FnMut(u64) + Send),
) -> Result<pb::SessionSummary, StreamFailure> {
    let (tx, rx) = mpsc::channel(8);
    let mut start = requests::session_start(&opt.patient_id, &opt.label, session.clone());
    if let Some(pb::joint_angles_request::Msg::Start(s)) = &mut start.msg {
        s.exercise = opt.exercise.map(|e| pb::Exercise::from(e) as i32);
    }
    let _ = tx.send(start).await;
    let mut responses = match client.compute_joint_angles(ReceiverStream::new(rx)).await {
        Ok(r) => r.into_inner(),
        Err(e) => return Err((e.into(), from, session)),
    };
    let batch = opt.batch.max(1);
    let (speed, times) = (opt.speed, rec.times.clone());
    let spans: Vec<(usize, usize)> = (from..rec.len())
        .step_by(batch)
        .map(|s| (s, (s + batch).min(rec.len())))
        .collect();
    let frames: Vec<Vec<pb::ImuFrame>> = spans
        .iter()
        .map(|&(s, e)| requests::recording_frames(rec, s..e))
        .collect();
    let ends: Vec<usize> = spans.iter().map(|&(_, e)| e).collect();
    let sender = tokio::spawn(async move {
        let t0 = tokio::time::Instant::now();
        let base = times.get(from).copied().unwrap_or(0.0);
        for b in frames {
            if speed > 0.0 {
                let last = b.last().map_or(0.0, |f| f.timestamp_us as f64 / 1e6);
                tokio::time::sleep_until(
                    t0 + Duration::from_secs_f64(((last - base) / speed).max(0.0)),
                )
                .await;
            }
            if tx.send(requests::session_frames(b)).await.is_err() {
                return;
            }
        }
    });
    let mut durable = from;
    let mut sid = session;
    let mut pending = ends.into_iter();
    let result = loop {
        match responses.next().await {
            Some(Ok(pb::JointAnglesResponse {
                msg: Some(Out::Angles(b)),
            })) => {
                if !b.session_id.is_empty() {
                    sid = Some(b.session_id.clone());
                }
                if let Some(end) = pending.next() {
                    progress(end as u64);
                }
                durable = durable.max(b.durable_seq as usize);
                out.frames_answered += b.frames.len() as u64;
                out.rejected
                    .extend(b.rejected.into_iter().map(|r| Rejected {
                        seq: r.seq,
                        reason: r.reason,
                    }));
            }
            Some(Ok(pb::JointAnglesResponse {
                msg: Some(Out::Summary(s)),
            })) => break Ok(*s),
            Some(Ok(_)) => {}
            Some(Err(e)) => break Err((e.into(), durable, sid.clone())),
            None => {
                break Err((
                    tonic::Status::unavailable("the stream ended without a summary").into(),
                    durable,
                    sid.clone(),
                ));
            }
        }
    };
    sender.abort();
    result
}
