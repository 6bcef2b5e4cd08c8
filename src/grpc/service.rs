//! `GaitService`: the stream rules around the kinematics core.
//!
//! Every client stream opens with a `start` message, checked before the
//! response starts. Frames then go through the session rules
//! ([`crate::session`]); a batch's results go back as one response. A
//! spawned task per stream reads the client, and ends on the client's
//! half-close, an error, the client leaving, or the server stopping; a
//! joint-angle session is persisted in every one of those cases.

use super::convert;
use super::error::ServiceError;
use super::pb::{self, gait_service_server::GaitService};
use super::server::{Lifecycle, ServerConfig, StreamGuard};
use crate::clock::{now_us, rfc3339};
use crate::kinematics::{
    Calibration, CalibrationError, CalibrationMethod, CalibrationOptions, ForwardAxis, Solver,
};
use crate::session::{Admission, FrameGate, RawFrame, SessionState};
use crate::storage::{
    CheckpointWriter, Cursor, SessionRecord, SessionStatus, Store, StoredCalibration,
};
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::{Semaphore, mpsc};
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Request, Response, Status, Streaming};
use tracing::{Instrument, info};

pub struct GaitServiceImpl {
    store: Store,
    checkpoints: CheckpointWriter,
    /// One turn per core for the gait figures of ending sessions.
    figures: Arc<Semaphore>,
    config: ServerConfig,
    lifecycle: Lifecycle,
}

impl GaitServiceImpl {
    /// Must run inside a Tokio runtime: it starts the checkpoint writer.
    pub fn new(store: Store, config: ServerConfig, lifecycle: Lifecycle) -> Self {
        // Sessions spread their checkpoints over the interval, so a round
        // gathers about a twentieth of the open sessions.
        let linger = (config.checkpoint_interval / 20).min(Duration::from_millis(250));
        let cores = std::thread::available_parallelism().map_or(1, usize::from);
        GaitServiceImpl {
            checkpoints: CheckpointWriter::spawn(store.clone(), linger),
            figures: Arc::new(Semaphore::new(cores)),
            store,
            config,
            lifecycle,
        }
    }

    fn admit_stream(&self) -> Result<StreamGuard, ServiceError> {
        if self.lifecycle.is_draining() {
            return Err(ServiceError::Unavailable(
                "the server is shutting down; retry on another instance or later".into(),
            ));
        }
        Ok(self.lifecycle.track())
    }

    async fn known_patient(&self, patient_id: &str, field: &str) -> Result<(), ServiceError> {
        validate_patient_id(patient_id, field)?;
        if self.store.patient_exists(patient_id).await? {
            Ok(())
        } else {
            Err(ServiceError::not_found(
                field,
                format!("unknown patient `{patient_id}`: register it or calibrate first"),
            ))
        }
    }

    /// The calibration a stream uses: the one named, or the patient's newest.
    async fn resolve_calibration(
        &self,
        patient_id: &str,
        calibration_id: Option<&str>,
    ) -> Result<StoredCalibration, ServiceError> {
        match calibration_id.filter(|id| !id.is_empty()) {
            Some(id) => self
                .store
                .get_calibration(id)
                .await?
                .filter(|c| c.patient_id == patient_id)
                .ok_or_else(|| {
                    ServiceError::not_found(
                        "start.calibration_id",
                        format!("no calibration `{id}` for patient `{patient_id}`"),
                    )
                }),
            None => self
                .store
                .latest_calibration(patient_id)
                .await?
                .ok_or_else(|| {
                    ServiceError::precondition(
                        "start.calibration_id",
                        format!("patient `{patient_id}` has no calibration: run Calibrate first"),
                    )
                }),
        }
    }

    /// Creates the session a `SessionStart` asks for, or reopens the
    /// interrupted one it resumes.
    async fn open_session(
        &self,
        start: &pb::SessionStart,
    ) -> Result<(SessionRecord, Solver), ServiceError> {
        let patient_id = start.patient_id.as_str();
        self.known_patient(patient_id, "start.patient_id").await?;
        if start.label.chars().count() > 200 {
            return Err(ServiceError::invalid(
                "start.label",
                "longer than 200 characters",
            ));
        }
        if let Some(resume) = start.resume_session_id.as_deref() {
            let mut record = self
                .store
                .get_session(resume)
                .await?
                .filter(|s| s.patient_id == patient_id)
                .ok_or_else(|| {
                    ServiceError::not_found(
                        "start.resume_session_id",
                        format!("no session `{resume}` for patient `{patient_id}`"),
                    )
                })?;
            if let Some(c) = start.calibration_id.as_deref().filter(|c| !c.is_empty())
                && c != record.calibration_id
            {
                return Err(ServiceError::invalid(
                    "start.calibration_id",
                    format!(
                        "`{c}` is not the calibration of the resumed session ({})",
                        record.calibration_id
                    ),
                ));
            }
            if record.status != SessionStatus::Interrupted
                || !self.store.reopen_session(resume).await?
            {
                return Err(ServiceError::precondition(
                    "start.resume_session_id",
                    format!(
                        "session `{resume}` is {}; only an interrupted session can be resumed",
                        record.status.as_str()
                    ),
                ));
            }
            let cal = self
                .resolve_calibration(patient_id, Some(&record.calibration_id))
                .await?;
            record.status = SessionStatus::Open;
            record.ended_at_us = None;
            return Ok((record, Solver::new(&cal.calibration)));
        }
        let cal = self
            .resolve_calibration(patient_id, start.calibration_id.as_deref())
            .await?;
        let record = SessionRecord {
            session_id: uuid::Uuid::new_v4().to_string(),
            patient_id: patient_id.to_owned(),
            calibration_id: cal.calibration_id.clone(),
            label: start.label.clone(),
            status: SessionStatus::Open,
            started_at_us: now_us(),
            ended_at_us: None,
            state: SessionState::default(),
        };
        self.store.create_session(&record).await?;
        Ok((record, Solver::new(&cal.calibration)))
    }
}

/// A batch over the limit is RESOURCE_EXHAUSTED, naming the message.
pub(super) fn check_batch(
    batch: &pb::FrameBatch,
    max: usize,
    message_no: u64,
) -> Result<(), ServiceError> {
    if batch.frames.len() > max {
        return Err(ServiceError::ResourceExhausted {
            field: "frames".into(),
            message: format!(
                "message {message_no} carries {} frames, more than the limit of {max} per batch",
                batch.frames.len()
            ),
        });
    }
    Ok(())
}

/// `[A-Za-z0-9._:-]{1,128}`: an opaque pseudonymous id.
fn validate_patient_id(id: &str, field: &str) -> Result<(), ServiceError> {
    let ok = !id.is_empty()
        && id.len() <= 128
        && id
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"._:-".contains(&b));
    if ok {
        Ok(())
    } else if id.is_empty() {
        Err(ServiceError::invalid(field, "is required"))
    } else {
        Err(ServiceError::invalid(
            field,
            "must be 1 to 128 characters of A-Z a-z 0-9 . _ : - (an opaque pseudonymous id, never a name)",
        ))
    }
}

fn first_message_error(rpc: &str) -> ServiceError {
    ServiceError::invalid("msg", format!("the first message of {rpc} must be `start`"))
}

fn no_start_error(rpc: &str) -> ServiceError {
    ServiceError::invalid(
        "msg",
        format!("the {rpc} stream ended before its `start` message"),
    )
}

pub(super) fn second_start(message_no: u64) -> ServiceError {
    ServiceError::invalid("start", format!("message {message_no} is a second `start`"))
}

pub(super) fn empty_message(message_no: u64) -> ServiceError {
    ServiceError::invalid(
        "msg",
        format!("message {message_no} sets neither `start` nor `frames`"),
    )
}

fn page_size(requested: u32) -> i64 {
    match requested {
        0 => 20,
        n => i64::from(n.min(100)),
    }
}

fn calibration_options(start: &pb::CalibrationStart) -> Result<CalibrationOptions, ServiceError> {
    let method = match pb::CalibrationMethod::try_from(start.method) {
        Ok(pb::CalibrationMethod::Unspecified | pb::CalibrationMethod::NPose) => {
            CalibrationMethod::NPose
        }
        Err(_) => {
            return Err(ServiceError::invalid(
                "start.method",
                format!("unknown calibration method {}", start.method),
            ));
        }
    };
    let pelvis_forward_axis = match start.pelvis_forward_axis.trim() {
        "" => ForwardAxis::plus_z(),
        s => s
            .parse()
            .map_err(|e: crate::kinematics::calibration::BadForwardAxis| {
                ServiceError::invalid("start.pelvis_forward_axis", e.to_string())
            })?,
    };
    let stillness_limit_deg = match start.stillness_limit_deg {
        0.0 => CalibrationOptions::DEFAULT_STILLNESS_LIMIT_DEG,
        x if x.is_finite() && x > 0.0 => x,
        x => {
            return Err(ServiceError::invalid(
                "start.stillness_limit_deg",
                format!("must be a positive number of degrees, got {x}"),
            ));
        }
    };
    let reference_pose = match &start.reference_pose {
        Some(p) => convert::reference_pose(p)?,
        None => Default::default(),
    };
    Ok(CalibrationOptions {
        method,
        pelvis_forward_axis,
        stillness_limit_deg,
        reference_pose,
    })
}

fn calibration_error(e: CalibrationError) -> ServiceError {
    let message = e.to_string();
    match e {
        CalibrationError::EmptyWindow => {
            ServiceError::invalid("frames", "no usable frames: send the still N-pose window")
        }
        CalibrationError::NoSamples { segment } | CalibrationError::SensorMoved { segment, .. } => {
            ServiceError::precondition(format!("frames.{segment}"), message)
        }
        CalibrationError::ForwardAxisVertical { .. } => {
            ServiceError::precondition("start.pelvis_forward_axis", message)
        }
        CalibrationError::InvalidOption { field, reason } => {
            ServiceError::invalid(format!("start.{field}"), reason)
        }
    }
}

/// How a stream ended.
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

const SHUTDOWN_MESSAGE: &str = "the server is shutting down";

#[tonic::async_trait]
impl GaitService for GaitServiceImpl {
    #[tracing::instrument(skip_all, fields(rpc = "Calibrate", patient_id = tracing::field::Empty, calibration_id = tracing::field::Empty))]
    async fn calibrate(
        &self,
        request: Request<Streaming<pb::CalibrateRequest>>,
    ) -> Result<Response<pb::CalibrateResponse>, Status> {
        use pb::calibrate_request::Msg;
        let _guard = self.admit_stream()?;
        let mut inbound = request.into_inner();
        let start = match inbound.message().await? {
            Some(pb::CalibrateRequest {
                msg: Some(Msg::Start(s)),
            }) => s,
            Some(_) => return Err(first_message_error("Calibrate").into()),
            None => return Err(no_start_error("Calibrate").into()),
        };
        validate_patient_id(&start.patient_id, "start.patient_id")?;
        tracing::Span::current().record("patient_id", start.patient_id.as_str());
        let options = calibration_options(&start)?;

        let mut gate = FrameGate::default();
        let mut frames = Vec::new();
        let (mut rejected, mut first_rejection) = (0u64, None);
        let mut stop = self.lifecycle.stop_signal();
        let mut message_no = 1;
        loop {
            let msg = tokio::select! {
                biased;
                _ = stop.wait_for(|s| *s) => return Err(ServiceError::Unavailable(SHUTDOWN_MESSAGE.into()).into()),
                m = inbound.message() => m?,
            };
            message_no += 1;
            match msg {
                None => break,
                Some(pb::CalibrateRequest { msg: None }) => {
                    return Err(empty_message(message_no).into());
                }
                Some(pb::CalibrateRequest {
                    msg: Some(Msg::Start(_)),
                }) => return Err(second_start(message_no).into()),
                Some(pb::CalibrateRequest {
                    msg: Some(Msg::Frames(batch)),
                }) => {
                    check_batch(&batch, self.config.max_batch_frames, message_no)?;
                    if frames.len() + batch.frames.len() > self.config.max_calibration_frames {
                        return Err(ServiceError::ResourceExhausted {
                            field: "frames".into(),
                            message: format!(
                                "more than {} frames in one calibration: send only the still window",
                                self.config.max_calibration_frames
                            ),
                        }
                        .into());
                    }
                    for f in &batch.frames {
                        match gate.admit(&RawFrame::from(f)) {
                            Admission::Accept(frame) => frames.push(frame),
                            Admission::Duplicate => {}
                            Admission::Reject(reason) => {
                                rejected += 1;
                                first_rejection.get_or_insert(format!("seq {}: {reason}", f.seq));
                            }
                        }
                    }
                }
            }
        }
        let mut calibration = Calibration::n_pose(&frames, &options).map_err(calibration_error)?;
        if let Some(first) = first_rejection {
            calibration.warnings.push(format!(
                "{rejected} frames were rejected and left out (first: {first})"
            ));
        }
        let stored = self
            .store
            .insert_calibration(
                &start.patient_id,
                calibration,
                options.stillness_limit_deg,
                rejected,
            )
            .await
            .map_err(ServiceError::from)?;
        tracing::Span::current().record("calibration_id", stored.calibration_id.as_str());
        info!(
            version = stored.version,
            frames = frames.len(),
            rejected,
            "calibration stored"
        );
        Ok(Response::new(pb::CalibrateResponse {
            calibration: Some(convert::calibration(&stored)),
        }))
    }

    type AlignStreamStream = ReceiverStream<Result<pb::AlignResponse, Status>>;

    #[tracing::instrument(skip_all, fields(rpc = "AlignStream", patient_id = tracing::field::Empty, calibration_id = tracing::field::Empty))]
    async fn align_stream(
        &self,
        request: Request<Streaming<pb::AlignRequest>>,
    ) -> Result<Response<Self::AlignStreamStream>, Status> {
        use pb::align_request::Msg;
        let guard = self.admit_stream()?;
        let mut inbound = request.into_inner();
        let start = match inbound.message().await? {
            Some(pb::AlignRequest {
                msg: Some(Msg::Start(s)),
            }) => s,
            Some(_) => return Err(first_message_error("AlignStream").into()),
            None => return Err(no_start_error("AlignStream").into()),
        };
        tracing::Span::current().record("patient_id", start.patient_id.as_str());
        self.known_patient(&start.patient_id, "start.patient_id")
            .await?;
        let cal = self
            .resolve_calibration(&start.patient_id, start.calibration_id.as_deref())
            .await?;
        tracing::Span::current().record("calibration_id", cal.calibration_id.as_str());
        let solver = Solver::new(&cal.calibration);
        let (tx, rx) = mpsc::channel(16);
        let mut stop = self.lifecycle.stop_signal();
        let max_batch = self.config.max_batch_frames;
        tokio::spawn(
            async move {
                let _guard = guard;
                let mut gate = FrameGate::default();
                let mut message_no = 1;
                // One wait for the stop signal for the whole stream: a new
                // one per message would register with the channel each time.
                let stopped = stop.wait_for(|s| *s);
                tokio::pin!(stopped);
                let end = loop {
                    let msg = tokio::select! {
                        biased;
                        _ = &mut stopped => break End::Shutdown,
                        m = inbound.message() => m,
                    };
                    message_no += 1;
                    let batch = match msg {
                        Err(status) => break End::ClientGone(status.to_string()),
                        Ok(None) => break End::Completed,
                        Ok(Some(pb::AlignRequest { msg: None })) => {
                            break End::Error(empty_message(message_no));
                        }
                        Ok(Some(pb::AlignRequest {
                            msg: Some(Msg::Start(_)),
                        })) => break End::Error(second_start(message_no)),
                        Ok(Some(pb::AlignRequest {
                            msg: Some(Msg::Frames(b)),
                        })) => b,
                    };
                    if let Err(e) = check_batch(&batch, max_batch, message_no) {
                        break End::Error(e);
                    }
                    let mut out = pb::AlignResponse {
                        frames: Vec::with_capacity(batch.frames.len()),
                        calibration_id: if message_no == 2 {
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
                        let _ = tx.send(Err(Status::unavailable(SHUTDOWN_MESSAGE))).await;
                    }
                }
            }
            .instrument(tracing::Span::current()),
        );
        Ok(Response::new(ReceiverStream::new(rx)))
    }

    type ComputeJointAnglesStream = std::pin::Pin<
        Box<
            dyn tokio_stream::Stream<Item = Result<pb::JointAnglesResponse, Status>>
                + Send
                + 'static,
        >,
    >;

    #[tracing::instrument(skip_all, fields(rpc = "ComputeJointAngles", patient_id = tracing::field::Empty, session_id = tracing::field::Empty, calibration_id = tracing::field::Empty))]
    async fn compute_joint_angles(
        &self,
        request: Request<Streaming<pb::JointAnglesRequest>>,
    ) -> Result<Response<Self::ComputeJointAnglesStream>, Status> {
        use pb::joint_angles_request::Msg;
        let guard = self.admit_stream()?;
        let mut inbound = request.into_inner();
        let start = match inbound.message().await? {
            Some(pb::JointAnglesRequest {
                msg: Some(Msg::Start(s)),
            }) => s,
            Some(_) => return Err(first_message_error("ComputeJointAngles").into()),
            None => return Err(no_start_error("ComputeJointAngles").into()),
        };
        let span = tracing::Span::current();
        span.record("patient_id", start.patient_id.as_str());
        let (record, solver) = self.open_session(&start).await?;
        span.record("session_id", record.session_id.as_str());
        span.record("calibration_id", record.calibration_id.as_str());
        info!(resumed = start.resume_session_id.is_some(), "session open");

        let live = super::session_stream::Live::new(
            self.store.clone(),
            self.checkpoints.clone(),
            self.figures.clone(),
            record,
            solver,
            self.config.checkpoint_interval,
            self.config.max_batch_frames,
            span.clone(),
            guard,
        );
        let stream = super::session_stream::stream(live, inbound, self.lifecycle.stop_signal());
        Ok(Response::new(Box::pin(stream)))
    }

    #[tracing::instrument(skip_all, fields(rpc = "RegisterPatient"))]
    async fn register_patient(
        &self,
        request: Request<pb::RegisterPatientRequest>,
    ) -> Result<Response<pb::Patient>, Status> {
        let r = request.into_inner();
        validate_patient_id(&r.patient_id, "patient_id")?;
        let created = self
            .store
            .register_patient(&r.patient_id)
            .await
            .map_err(ServiceError::from)?;
        Ok(Response::new(pb::Patient {
            patient_id: r.patient_id,
            created_at: rfc3339(created),
        }))
    }

    #[tracing::instrument(skip_all, fields(rpc = "GetCalibration"))]
    async fn get_calibration(
        &self,
        request: Request<pb::GetCalibrationRequest>,
    ) -> Result<Response<pb::Calibration>, Status> {
        let id = request.into_inner().calibration_id;
        if id.is_empty() {
            return Err(ServiceError::invalid("calibration_id", "is required").into());
        }
        let c = self
            .store
            .get_calibration(&id)
            .await
            .map_err(ServiceError::from)?
            .ok_or_else(|| {
                ServiceError::not_found("calibration_id", format!("no calibration `{id}`"))
            })?;
        Ok(Response::new(convert::calibration(&c)))
    }

    #[tracing::instrument(skip_all, fields(rpc = "ListCalibrations"))]
    async fn list_calibrations(
        &self,
        request: Request<pb::ListCalibrationsRequest>,
    ) -> Result<Response<pb::ListCalibrationsResponse>, Status> {
        let r = request.into_inner();
        self.known_patient(&r.patient_id, "patient_id").await?;
        let cursor = match r.page_token.as_str() {
            "" => None,
            t => Some(
                t.strip_prefix('v')
                    .and_then(|v| v.parse().ok())
                    .map(Cursor::Version)
                    .ok_or_else(|| {
                        ServiceError::invalid("page_token", "not a token this service issued")
                    })?,
            ),
        };
        let limit = page_size(r.page_size);
        let mut rows = self
            .store
            .list_calibrations(&r.patient_id, limit + 1, cursor.as_ref())
            .await
            .map_err(ServiceError::from)?;
        let more = rows.len() as i64 > limit;
        rows.truncate(limit as usize);
        let next_page_token = match rows.last() {
            Some(c) if more => format!("v{}", c.version),
            _ => String::new(),
        };
        Ok(Response::new(pb::ListCalibrationsResponse {
            calibrations: rows.iter().map(convert::calibration).collect(),
            next_page_token,
        }))
    }

    #[tracing::instrument(skip_all, fields(rpc = "GetSession"))]
    async fn get_session(
        &self,
        request: Request<pb::GetSessionRequest>,
    ) -> Result<Response<pb::SessionSummary>, Status> {
        let id = request.into_inner().session_id;
        if id.is_empty() {
            return Err(ServiceError::invalid("session_id", "is required").into());
        }
        let s = self
            .store
            .get_session(&id)
            .await
            .map_err(ServiceError::from)?
            .ok_or_else(|| ServiceError::not_found("session_id", format!("no session `{id}`")))?;
        Ok(Response::new(convert::session_summary(&s)))
    }

    type GetSessionAnglesStream =
        tokio_stream::Iter<std::vec::IntoIter<Result<pb::AngleBatch, Status>>>;

    #[tracing::instrument(skip_all, fields(rpc = "GetSessionAngles"))]
    async fn get_session_angles(
        &self,
        request: Request<pb::GetSessionAnglesRequest>,
    ) -> Result<Response<Self::GetSessionAnglesStream>, Status> {
        let id = request.into_inner().session_id;
        if id.is_empty() {
            return Err(ServiceError::invalid("session_id", "is required").into());
        }
        if self
            .store
            .get_session(&id)
            .await
            .map_err(ServiceError::from)?
            .is_none()
        {
            return Err(ServiceError::not_found("session_id", format!("no session `{id}`")).into());
        }
        let frames = self
            .store
            .load_frames(&id)
            .await
            .map_err(ServiceError::from)?;
        let batches: Vec<Result<pb::AngleBatch, Status>> = frames
            .chunks(1000)
            .enumerate()
            .map(|(i, c)| {
                Ok(pb::AngleBatch {
                    frames: c.iter().map(convert::stored_angle_frame).collect(),
                    session_id: if i == 0 { id.clone() } else { String::new() },
                    ..Default::default()
                })
            })
            .collect();
        Ok(Response::new(tokio_stream::iter(batches)))
    }

    #[tracing::instrument(skip_all, fields(rpc = "ListSessions"))]
    async fn list_sessions(
        &self,
        request: Request<pb::ListSessionsRequest>,
    ) -> Result<Response<pb::ListSessionsResponse>, Status> {
        let r = request.into_inner();
        self.known_patient(&r.patient_id, "patient_id").await?;
        let cursor = match r.page_token.as_str() {
            "" => None,
            t => Some(
                t.split_once(':')
                    .and_then(|(ts, id)| Some(Cursor::Started(ts.parse().ok()?, id.to_owned())))
                    .ok_or_else(|| {
                        ServiceError::invalid("page_token", "not a token this service issued")
                    })?,
            ),
        };
        let limit = page_size(r.page_size);
        let mut rows = self
            .store
            .list_sessions(&r.patient_id, limit + 1, cursor.as_ref())
            .await
            .map_err(ServiceError::from)?;
        let more = rows.len() as i64 > limit;
        rows.truncate(limit as usize);
        let next_page_token = match rows.last() {
            Some(s) if more => format!("{}:{}", s.started_at_us, s.session_id),
            _ => String::new(),
        };
        Ok(Response::new(pb::ListSessionsResponse {
            sessions: rows.iter().map(convert::session_summary).collect(),
            next_page_token,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn patient_ids_are_opaque_tokens() {
        assert!(validate_patient_id("p-0042.a:b_c", "f").is_ok());
        assert!(
            validate_patient_id("", "f")
                .unwrap_err()
                .to_string()
                .contains("f: is required")
        );
        assert!(validate_patient_id("Jane Doe", "f").is_err());
        assert!(validate_patient_id(&"x".repeat(129), "f").is_err());
    }

    #[test]
    fn page_sizes() {
        assert_eq!(page_size(0), 20);
        assert_eq!(page_size(7), 7);
        assert_eq!(page_size(1000), 100);
    }
}
