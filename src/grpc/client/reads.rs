//! The read calls: a stored session's summary, frames and calibration, and
//! all three together for its report.

use super::decode;
use super::{
    CalibrationInfo, Credentials, ReplayError, SessionInfo, WatchEvent, connect, status_name,
};
use crate::grpc::pb;
use crate::model::AngleSeries;
use crate::report::CalibrationView;
use crate::report::session::StoredSession;
use tokio_stream::StreamExt;

/// The stored summary of a session.
pub async fn fetch_session(
    server: &str,
    credentials: &Credentials,
    session_id: &str,
) -> Result<SessionInfo, ReplayError> {
    let mut client = connect(server, credentials).await?;
    let s = client
        .get_session(pb::GetSessionRequest {
            session_id: session_id.to_owned(),
        })
        .await?
        .into_inner();
    Ok(decode::session_info(&s))
}

/// Every stored angle frame of a session, as an angle series.
pub async fn fetch_session_angles(
    server: &str,
    credentials: &Credentials,
    session_id: &str,
) -> Result<AngleSeries, ReplayError> {
    let mut client = connect(server, credentials).await?;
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
    Ok(decode::angle_series(&frames))
}

/// A session's frames as they stream (see `WatchSession`): updates, then
/// its summary. `None` for `max_rate_hz` asks for the server's default
/// (30 Hz), for `from_seq` for a live session's last 2 s.
pub async fn watch_session(
    server: &str,
    credentials: &Credentials,
    session_id: &str,
    max_rate_hz: Option<u32>,
    from_seq: Option<u64>,
) -> Result<impl tokio_stream::Stream<Item = Result<WatchEvent, ReplayError>>, ReplayError> {
    let mut client = connect(server, credentials).await?;
    let stream = client
        .watch_session(pb::WatchSessionRequest {
            session_id: session_id.to_owned(),
            max_rate_hz,
            from_seq,
        })
        .await?
        .into_inner();
    Ok(stream.filter_map(|m| match m {
        Ok(m) => decode::watch_event(m).map(Ok),
        Err(s) => Some(Err(ReplayError::from(s))),
    }))
}

/// A stored calibration.
pub async fn fetch_calibration(
    server: &str,
    credentials: &Credentials,
    calibration_id: &str,
) -> Result<CalibrationInfo, ReplayError> {
    let mut client = connect(server, credentials).await?;
    let c = client
        .get_calibration(pb::GetCalibrationRequest {
            calibration_id: calibration_id.to_owned(),
        })
        .await?
        .into_inner();
    Ok(decode::calibration_info(&c))
}

/// A stored session with everything its report shows: the summary, the
/// stored frames and the calibration, fetched from `server`.
pub async fn stored_session(
    server: &str,
    credentials: &Credentials,
    session_id: &str,
) -> Result<StoredSession, ReplayError> {
    let s = fetch_session(server, credentials, session_id).await?;
    let angles = fetch_session_angles(server, credentials, session_id).await?;
    let cal = fetch_calibration(server, credentials, &s.calibration_id).await?;
    let calibration = CalibrationView {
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
        fit: cal.fit,
        warnings: cal.warnings,
    };
    Ok(StoredSession {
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

/// What a server's grpc.health.v1 says of `service` ("" for the whole
/// server): `SERVING`, `NOT_SERVING`, …
pub async fn health(server: &str, service: &str) -> Result<String, ReplayError> {
    let endpoint = super::endpoint(server, &Credentials::default())?
        .timeout(std::time::Duration::from_secs(2));
    let channel = super::open_channel(server, endpoint).await?;
    let status = tonic_health::pb::health_client::HealthClient::new(channel)
        .check(tonic_health::pb::HealthCheckRequest {
            service: service.to_owned(),
        })
        .await?
        .into_inner()
        .status();
    Ok(status.as_str_name().to_owned())
}

/// An ended session as a FHIR R4 Bundle: its JSON.
pub async fn export_fhir(
    server: &str,
    credentials: &Credentials,
    session_id: &str,
    kind: crate::fhir::BundleKind,
    curves: bool,
) -> Result<Vec<u8>, ReplayError> {
    let mut client = connect(server, credentials).await?;
    let bundle_type = match kind {
        crate::fhir::BundleKind::Transaction => pb::FhirBundleType::Transaction,
        crate::fhir::BundleKind::Collection => pb::FhirBundleType::Collection,
    };
    let b = client
        .export_session_fhir(pb::ExportSessionFhirRequest {
            session_id: session_id.to_owned(),
            bundle_type: bundle_type as i32,
            curves,
        })
        .await?
        .into_inner();
    Ok(b.json)
}
