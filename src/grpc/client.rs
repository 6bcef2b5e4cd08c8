//! The reference edge gateway and the read calls of a client: streams a
//! recording to a gaitq server, calibrating first, and survives transient
//! failures by reconnecting with backoff and resuming the session from the
//! last acknowledged `seq`, so that the server ends with every frame
//! exactly once. Its results are this module's own types, not wire types.

use super::error::{Reason, reason_of};
use super::pb::{self, gait_service_client::GaitServiceClient, joint_angles_response::Msg as Out};
use super::{MAX_MESSAGE_BYTES, convert, requests};
use crate::kinematics::gait::SideEvents;
use crate::model::{AngleSeries, Recording};
use crate::session::SessionStatus;
use std::time::Duration;
use tokio::sync::mpsc;
use tokio_stream::StreamExt;
use tokio_stream::wrappers::ReceiverStream;
use tonic::Code;
use tonic::transport::Channel;

#[derive(Clone, Debug)]
pub struct ReplayOptions {
    pub server: String,
    pub patient_id: String,
    pub label: String,
    pub batch: usize,
    /// Playback speed: 1 = real time, 0 = as fast as the server takes it.
    pub speed: f64,
    /// Calibrate on these frames first; `None` uses the stored calibration.
    pub calibration_frames: Option<std::ops::Range<usize>>,
    pub pelvis_forward_axis: String,
    pub max_retries: u32,
}

#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error("{0}")]
    Status(#[from] tonic::Status),
    #[error("cannot reach {server}: {source}")]
    Connect {
        server: String,
        #[source]
        source: tonic::transport::Error,
    },
    #[error("gave up after {0} reconnects")]
    GaveUp(u32),
}

/// A calibration as the server stored it.
#[derive(Clone, Debug, PartialEq)]
pub struct CalibrationInfo {
    pub calibration_id: String,
    pub patient_id: String,
    pub version: u32,
    /// `N_POSE`, …
    pub method: String,
    pub heading_deg: f64,
    pub window_frames: u32,
    pub pelvis_forward_axis: String,
    pub created_at: String,
    /// Per sensor: segment, stillness in degrees, samples.
    pub sensors: Vec<(String, f64, usize)>,
    pub warnings: Vec<String>,
}

/// One angle's figures over a session.
#[derive(Clone, Debug, PartialEq)]
pub struct AngleRange {
    pub angle: String,
    pub min: f64,
    pub max: f64,
    pub mean: f64,
    pub range_of_motion: f64,
}

/// One side's gait figures of a session.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SideGaitInfo {
    pub strides: u32,
    pub stride_time_mean_s: f64,
    pub stride_time_cv_pct: f64,
    pub stance_fraction: Option<f64>,
    pub events: SideEvents,
}

#[derive(Clone, Debug, PartialEq)]
pub struct GaitInfo {
    pub cadence_steps_per_min: f64,
    /// Left, right.
    pub sides: [SideGaitInfo; 2],
}

/// A session's summary as the server keeps it.
#[derive(Clone, Debug, PartialEq)]
pub struct SessionInfo {
    pub session_id: String,
    pub patient_id: String,
    pub calibration_id: String,
    pub label: String,
    /// `None` if the server sent a status this client does not know.
    pub status: Option<SessionStatus>,
    pub frames_accepted: u64,
    pub frames_rejected: u64,
    pub frames_duplicate: u64,
    pub duration_s: f64,
    pub angles: Vec<AngleRange>,
    pub gait: Option<GaitInfo>,
    /// The angle counted and the count, for a session that is not walking.
    pub repetitions: Option<(String, u32)>,
}

/// A frame the server refused, and why.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Rejected {
    pub seq: u64,
    pub reason: String,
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

/// A channel to `server` with the settings every gaitq client uses.
pub async fn connect(server: &str) -> Result<GaitServiceClient<Channel>, ReplayError> {
    let channel = Channel::from_shared(server.to_owned())
        .map_err(|e| tonic::Status::invalid_argument(format!("server: {e}")))?
        .connect_timeout(Duration::from_secs(5))
        .connect()
        .await
        .map_err(|source| ReplayError::Connect {
            server: server.to_owned(),
            source,
        })?;
    Ok(GaitServiceClient::new(channel).max_decoding_message_size(MAX_MESSAGE_BYTES))
}

/// Whether a failed stream is worth another try.
fn transient(s: &tonic::Status, resuming: bool) -> bool {
    matches!(s.code(), Code::Unavailable | Code::Cancelled | Code::Unknown | Code::Aborted | Code::DeadlineExceeded)
        // Right after a cut the server may not have seen the session end yet.
        || (resuming && reason_of(s).as_deref() == Some(Reason::SessionStillOpen.as_str()))
}

/// Streams `rec`; `progress` is told the number of acknowledged frames.
pub async fn replay(
    opt: &ReplayOptions,
    rec: &Recording,
    mut progress: impl FnMut(u64) + Send,
) -> Result<ReplayOutcome, ReplayError> {
    let mut out = ReplayOutcome::default();
    let mut client = connect(&opt.server).await?;
    if let Some(range) = opt.calibration_frames.clone() {
        let start = requests::calibration_start(&opt.patient_id, &opt.pelvis_forward_axis);
        let frames = requests::recording_frames(rec, range);
        let reqs = requests::calibrate_requests(start, &frames, opt.batch);
        out.calibration = client
            .calibrate(tokio_stream::iter(reqs))
            .await?
            .into_inner()
            .calibration
            .as_ref()
            .map(convert::calibration_info);
    }

    let total = rec.len();
    let mut acked = 0usize; // frames [0, acked) are acknowledged
    let mut session: Option<String> = None;
    let mut failures = 0u32;
    loop {
        let resuming = session.is_some();
        match stream_once(
            opt,
            rec,
            &mut client,
            acked,
            session.clone(),
            &mut out,
            &mut progress,
        )
        .await
        {
            Ok(summary) => {
                out.summary = Some(convert::session_info(&summary));
                return Ok(out);
            }
            Err((e, new_acked, sid)) => {
                if let Some(s) = sid {
                    session = Some(s);
                }
                if new_acked > acked {
                    failures = 0;
                }
                acked = new_acked.max(acked);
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
                let backoff = Duration::from_millis((100u64 << failures.min(6)).min(5_000));
                tracing::warn!(error = %e, acked, total, ?backoff, "stream failed; reconnecting");
                tokio::time::sleep(backoff).await;
                if let Ok(c) = connect(&opt.server).await {
                    client = c;
                }
            }
        }
    }
}

type StreamFailure = (ReplayError, usize, Option<String>);

/// One stream: from frame `from`, in a new or resumed session. On failure
/// returns the error, how far acknowledgements got, and the session id.
async fn stream_once(
    opt: &ReplayOptions,
    rec: &Recording,
    client: &mut GaitServiceClient<Channel>,
    from: usize,
    session: Option<String>,
    out: &mut ReplayOutcome,
    progress: &mut (impl FnMut(u64) + Send),
) -> Result<pb::SessionSummary, StreamFailure> {
    let (tx, rx) = mpsc::channel(8);
    let _ = tx
        .send(requests::session_start(
            &opt.patient_id,
            &opt.label,
            session.clone(),
        ))
        .await;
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
    let mut acked = from;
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
                    acked = end;
                }
                out.frames_answered += b.frames.len() as u64;
                out.rejected
                    .extend(b.rejected.into_iter().map(|r| Rejected {
                        seq: r.seq,
                        reason: r.reason,
                    }));
                progress(acked as u64);
            }
            Some(Ok(pb::JointAnglesResponse {
                msg: Some(Out::Summary(s)),
            })) => break Ok(s),
            Some(Ok(_)) => {}
            Some(Err(e)) => break Err((e.into(), acked, sid.clone())),
            None => {
                break Err((
                    tonic::Status::unavailable("the stream ended without a summary").into(),
                    acked,
                    sid.clone(),
                ));
            }
        }
    };
    sender.abort();
    result
}

/// The stored summary of a session.
pub async fn fetch_session(server: &str, session_id: &str) -> Result<SessionInfo, ReplayError> {
    let mut client = connect(server).await?;
    let s = client
        .get_session(pb::GetSessionRequest {
            session_id: session_id.to_owned(),
        })
        .await?
        .into_inner();
    Ok(convert::session_info(&s))
}

/// Every stored angle frame of a session, as an angle series.
pub async fn fetch_session_angles(
    server: &str,
    session_id: &str,
) -> Result<AngleSeries, ReplayError> {
    let mut client = connect(server).await?;
    let mut stream = client
        .get_session_angles(pb::GetSessionAnglesRequest {
            session_id: session_id.to_owned(),
        })
        .await?
        .into_inner();
    let mut frames = Vec::new();
    while let Some(b) = stream.next().await {
        frames.extend(b?.frames);
    }
    Ok(convert::angle_series(&frames))
}

/// A stored calibration.
pub async fn fetch_calibration(
    server: &str,
    calibration_id: &str,
) -> Result<CalibrationInfo, ReplayError> {
    let mut client = connect(server).await?;
    let c = client
        .get_calibration(pb::GetCalibrationRequest {
            calibration_id: calibration_id.to_owned(),
        })
        .await?
        .into_inner();
    Ok(convert::calibration_info(&c))
}

/// A stored session with everything its report shows: the summary, the
/// stored frames and the calibration, fetched from `server`.
pub async fn stored_session(
    server: &str,
    session_id: &str,
) -> Result<crate::report::session::StoredSession, ReplayError> {
    let s = fetch_session(server, session_id).await?;
    let angles = fetch_session_angles(server, session_id).await?;
    let cal = fetch_calibration(server, &s.calibration_id).await?;
    let calibration = crate::report::CalibrationView {
        headline: format!(
            "{} version {} · {} on {} frames · heading {:.1}° · pelvis forward axis {} · created {}",
            cal.calibration_id,
            cal.version,
            cal.method,
            cal.window_frames,
            cal.heading_deg,
            cal.pelvis_forward_axis,
            cal.created_at
        ),
        sensors: cal.sensors,
        warnings: cal.warnings,
    };
    Ok(crate::report::session::StoredSession {
        status: status_name(s.status).to_owned(),
        origin: server.to_owned(),
        events: s
            .gait
            .as_ref()
            .map(|g| [g.sides[0].events.clone(), g.sides[1].events.clone()]),
        repetitions: s.repetitions.as_ref().and_then(|(angle, count)| {
            let joint: crate::kinematics::Joint =
                angle.trim_end_matches("_flexion").parse().ok()?;
            Some((joint, *count as usize))
        }),
        session_id: s.session_id,
        label: s.label,
        patient_id: s.patient_id,
        calibration_id: s.calibration_id,
        frames_accepted: s.frames_accepted,
        frames_rejected: s.frames_rejected,
        frames_duplicate: s.frames_duplicate,
        duration_s: s.duration_s,
        angles,
        calibration,
    })
}

/// A status as the wire spells it: `COMPLETED`, …; `?` for none.
pub fn status_name(status: Option<SessionStatus>) -> &'static str {
    match status {
        Some(SessionStatus::Open) => "OPEN",
        Some(SessionStatus::Completed) => "COMPLETED",
        Some(SessionStatus::Interrupted) => "INTERRUPTED",
        None => "?",
    }
}
