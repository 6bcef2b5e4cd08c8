//! `Calibrate`: a `start` with the method and its options, then the
//! calibration window's frames; the calibration is computed when the client
//! half-closes, stored as the patient's next version, and returned.

use crate::grpc::api::convert;
use crate::grpc::pb;
use crate::grpc::server::auth::Scope;
use crate::grpc::server::context::Access;
use crate::grpc::server::context::Context;
use crate::grpc::server::error::ServiceError;
use crate::grpc::server::inbound::{Batches, first_start};
use crate::grpc::server::lifecycle::SHUTDOWN_MESSAGE;
use crate::grpc::server::method::Rpc;
use crate::kinematics::calibration::window::{WindowClock, npose_seconds};
use crate::kinematics::{Calibration, CalibrationOptions, ForwardAxis, SensorFrame};
use crate::model::PatientId;
use crate::session::{Admission, FrameGate, RawFrame};
use crate::storage::{Action, AuditEvent};
use tonic::{Request, Response, Status, Streaming};
use tracing::info;

#[tracing::instrument(skip_all, fields(patient_ref = tracing::field::Empty, calibration_id = tracing::field::Empty))]
pub(in crate::grpc::server) async fn calibrate(
    svc: &Context,
    request: Request<Streaming<pb::CalibrateRequest>>,
) -> Result<Response<pb::CalibrateResponse>, Status> {
    let access = svc
        .authorize(&request, Rpc::Calibrate, Action::Create, Scope::Stream)
        .await?;
    let mut event = access.event();
    let result = calibrate_stream(svc, &access, request.into_inner(), &mut event).await;
    access.finish(event, true, result).await.map(Response::new)
}

/// The stream after the caller is authorized; the calibration is stored
/// with `event` as its audit row.
async fn calibrate_stream(
    svc: &Context,
    access: &Access,
    mut inbound: Streaming<pb::CalibrateRequest>,
    event: &mut AuditEvent,
) -> Result<pb::CalibrateResponse, Status> {
    let _guard = svc.lifecycle.admit()?;
    let start = first_start(&mut inbound).await?;
    event.patient_id = start.patient_id.clone();
    let patient = PatientId::parse(&start.patient_id)
        .map_err(|m| ServiceError::invalid("start.patient_id", m))?;
    access.record_patient(patient.as_str());
    let options = calibration_options(&start)?;
    let npose_s = (start.method == pb::CalibrationMethod::Walking as i32)
        .then(|| npose_seconds(start.npose_seconds))
        .transpose()
        .map_err(ServiceError::from_calibration)?;
    let window = read_window(svc, inbound, WindowClock::new(npose_s)).await?;
    let options = window
        .clock
        .options(options)
        .map_err(ServiceError::from_calibration)?;
    let mut calibration =
        Calibration::compute(&window.frames, &options).map_err(ServiceError::from_calibration)?;
    if let Some(first) = &window.first_rejection {
        calibration.warnings.push(format!(
            "{} frames were rejected and left out (first: {first})",
            window.rejected
        ));
    }
    let stored = access
        .store
        .insert_calibration(
            patient.as_str(),
            calibration,
            options.stillness_limit_deg,
            window.rejected,
            Some(&*event),
        )
        .await
        .map_err(ServiceError::from)?;
    event.calibration_id = stored.calibration_id.clone();
    tracing::Span::current().record("calibration_id", stored.calibration_id.as_str());
    info!(
        version = stored.version,
        frames = window.frames.len(),
        rejected = window.rejected,
        "calibration stored"
    );
    Ok(pb::CalibrateResponse {
        calibration: Some(convert::calibration(&stored)),
    })
}

/// The frames of a calibration window as the stream sent them.
struct Window {
    /// The accepted frames.
    frames: Vec<SensorFrame>,
    /// Their time stamps' account: the N-pose, the movement, the rate.
    clock: WindowClock,
    rejected: u64,
    first_rejection: Option<String>,
}

/// Reads the stream to its half-close, through the frame rules, within
/// the limits of a calibration.
async fn read_window(
    svc: &Context,
    mut inbound: Streaming<pb::CalibrateRequest>,
    clock: WindowClock,
) -> Result<Window, Status> {
    let mut gate = FrameGate::default();
    let mut w = Window {
        frames: Vec::new(),
        clock,
        rejected: 0,
        first_rejection: None,
    };
    let mut batches = Batches::new(svc.config.max_batch_frames);
    let stopped = svc.lifecycle.stopped();
    tokio::pin!(stopped);
    loop {
        let msg = tokio::select! {
            biased;
            _ = &mut stopped => return Err(ServiceError::shutting_down(SHUTDOWN_MESSAGE).into()),
            m = inbound.message() => m?,
        };
        let Some(msg) = msg else { return Ok(w) };
        let batch = batches.next(msg)?;
        if w.frames.len() + batch.frames.len() > svc.config.max_calibration_frames {
            return Err(ServiceError::too_many_frames(format!(
                "more than {} frames in one calibration: send only the still window",
                svc.config.max_calibration_frames
            ))
            .into());
        }
        for f in &batch.frames {
            match gate.admit(&RawFrame::from(f)) {
                Admission::Accept(frame) => {
                    w.clock.accept(f.timestamp_us);
                    w.frames.push(frame)
                }
                Admission::Duplicate => {}
                Admission::Reject(reason) => {
                    w.rejected += 1;
                    w.first_rejection
                        .get_or_insert(format!("seq {}: {reason}", f.seq));
                }
            }
        }
    }
}

/// The options a `CalibrationStart` asks for; unset fields take defaults.
fn calibration_options(start: &pb::CalibrationStart) -> Result<CalibrationOptions, ServiceError> {
    let method = convert::calibration_method(start.method).map_err(|v| {
        ServiceError::invalid("start.method", format!("unknown calibration method {v}"))
    })?;
    let leg_headings = convert::leg_headings(start.leg_headings).map_err(|v| {
        ServiceError::invalid("start.leg_headings", format!("unknown leg headings {v}"))
    })?;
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
        Some(p) => convert::reference_pose(p)
            .map_err(|e| ServiceError::invalid(format!("start.{}", e.field), e.message))?,
        None => Default::default(),
    };
    Ok(CalibrationOptions {
        method,
        pelvis_forward_axis,
        stillness_limit_deg,
        reference_pose,
        npose_frames: 0,
        fallback_to_static: start.fallback_to_static,
        leg_headings,
        rate_hz: CalibrationOptions::default().rate_hz,
    })
}
