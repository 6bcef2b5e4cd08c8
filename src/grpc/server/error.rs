//! The service's errors and their one mapping to gRPC status codes.
//!
//! Every status carries a `google.rpc.ErrorInfo` (domain `gaitq.v1`) whose
//! `reason` is one of [`Reason`] and whose metadata `field` names the
//! request field at fault, if one is; an `INVALID_ARGUMENT` also carries a
//! `google.rpc.BadRequest` field violation, and an `UNAVAILABLE` a
//! `google.rpc.RetryInfo`. Clients branch on the reason, never on the text.

use super::auth::{Refusal, Scope};
use crate::grpc::api::{ERROR_DOMAIN, Reason};
use crate::kinematics::CalibrationError;
use crate::live::open::OpenError;
use crate::storage::StorageError;
use std::time::Duration;
use tonic::{Code, Status};
use tonic_types::{ErrorDetails, StatusExt};

/// How long a client should wait before retrying a retryable error.
const RETRY_AFTER: Duration = Duration::from_secs(1);

#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    /// A client error: `code` with `reason`, and the field at fault (empty
    /// when no single field is).
    #[error("{field}: {message}")]
    Refused {
        code: Code,
        reason: Reason,
        field: String,
        message: String,
        /// When a retry may succeed (sent as `RetryInfo`).
        retry_after: Option<Duration>,
    },
    #[error("{message}")]
    Unavailable { reason: Reason, message: String },
    #[error("the call carries no valid credentials ({})", .0.as_str())]
    Unauthenticated(Refusal),
    #[error("the caller lacks the scope {}", .0.as_str())]
    PermissionDenied(Scope),
    #[error(transparent)]
    Storage(#[from] StorageError),
}

impl ServiceError {
    fn refused(
        code: Code,
        reason: Reason,
        field: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        ServiceError::Refused {
            code,
            reason,
            field: field.into(),
            message: message.into(),
            retry_after: None,
        }
    }

    /// A malformed field.
    pub fn invalid(field: impl Into<String>, message: impl Into<String>) -> Self {
        Self::refused(Code::InvalidArgument, Reason::InvalidField, field, message)
    }

    /// Messages of a stream out of order.
    pub fn protocol(field: impl Into<String>, message: impl Into<String>) -> Self {
        Self::refused(
            Code::InvalidArgument,
            Reason::StreamProtocol,
            field,
            message,
        )
    }

    pub fn not_found(reason: Reason, field: impl Into<String>, message: impl Into<String>) -> Self {
        Self::refused(Code::NotFound, reason, field, message)
    }

    pub fn precondition(
        reason: Reason,
        field: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        Self::refused(Code::FailedPrecondition, reason, field, message)
    }

    pub fn too_many_frames(message: impl Into<String>) -> Self {
        Self::refused(
            Code::ResourceExhausted,
            Reason::TooManyFrames,
            "frames",
            message,
        )
    }

    /// An unknown session, or another clinic's: one answer for both, byte
    /// for byte, whichever call asks.
    pub fn session_not_found() -> Self {
        Self::not_found(Reason::SessionNotFound, "session_id", "no such session")
    }

    /// A seq beyond the session's frames.
    pub fn out_of_range(field: impl Into<String>, message: impl Into<String>) -> Self {
        Self::refused(Code::OutOfRange, Reason::SeqOutOfRange, field, message)
    }

    /// The session's stored frames were let go by retention.
    pub fn frames_expired(session_id: &str) -> Self {
        Self::precondition(
            Reason::FramesExpired,
            "session_id",
            format!(
                "session `{session_id}`'s frames were deleted by the retention policy; its summary is kept"
            ),
        )
    }

    /// A watcher whose stream stopped draining.
    pub fn watcher_too_slow(message: impl Into<String>) -> Self {
        Self::refused(Code::ResourceExhausted, Reason::WatcherTooSlow, "", message)
    }

    /// The session's server cannot be reached from here now.
    pub fn owner_unreachable(message: impl Into<String>) -> Self {
        ServiceError::Unavailable {
            reason: Reason::OwnerUnreachable,
            message: message.into(),
        }
    }

    pub fn shutting_down(message: impl Into<String>) -> Self {
        ServiceError::Unavailable {
            reason: Reason::ShuttingDown,
            message: message.into(),
        }
    }

    pub fn audit_unavailable() -> Self {
        ServiceError::Unavailable {
            reason: Reason::AuditUnavailable,
            message: "the audit log cannot be written; retry later".into(),
        }
    }

    /// An error of opening a session; its fields are prefixed (`start.`
    /// in a stream).
    pub fn from_open(e: OpenError, prefix: &str) -> Self {
        let field = |f: &str| format!("{prefix}{f}");
        let message = e.to_string();
        // The message without its leading "field: ".
        let text = message
            .split_once(": ")
            .map_or(message.as_str(), |(_, m)| m)
            .to_owned();
        match e {
            OpenError::Invalid { field: f, message } => Self::invalid(field(f), message),
            OpenError::UnknownPatient(_) => {
                Self::not_found(Reason::PatientNotFound, field("patient_id"), text)
            }
            OpenError::UnknownCalibration { .. } => {
                Self::not_found(Reason::CalibrationNotFound, field("calibration_id"), text)
            }
            OpenError::NoCalibration(_) => {
                Self::precondition(Reason::NoCalibration, field("calibration_id"), text)
            }
            OpenError::UnknownSession { .. } => {
                Self::not_found(Reason::SessionNotFound, field("resume_session_id"), text)
            }
            OpenError::CalibrationMismatch { .. } => Self::invalid(field("calibration_id"), text),
            OpenError::NotResumable { status, .. } => Self::precondition(
                match status {
                    crate::session::SessionStatus::Completed => Reason::SessionCompleted,
                    _ => Reason::SessionStillOpen,
                },
                field("resume_session_id"),
                text,
            ),
            OpenError::Held { .. } => {
                Self::precondition(Reason::SessionStillOpen, field("resume_session_id"), text)
            }
            OpenError::FramesExpired { .. } => {
                Self::precondition(Reason::FramesExpired, field("resume_session_id"), text)
            }
            OpenError::Storage(e) => ServiceError::Storage(e),
        }
    }

    /// A calibration that could not be computed from its window.
    pub fn from_calibration(e: CalibrationError) -> Self {
        let message = e.to_string();
        match e {
            CalibrationError::EmptyWindow => {
                Self::invalid("frames", "no usable frames: send the still N-pose window")
            }
            CalibrationError::NoSamples { segment }
            | CalibrationError::SensorMoved { segment, .. } => Self::precondition(
                Reason::CalibrationRefused,
                format!("frames.{segment}"),
                message,
            ),
            CalibrationError::NotEnoughMovement { .. } => {
                Self::precondition(Reason::CalibrationRefused, "frames", message)
            }
            CalibrationError::ForwardAxisVertical { .. } => Self::precondition(
                Reason::CalibrationRefused,
                "start.pelvis_forward_axis",
                message,
            ),
            CalibrationError::TooMuchMovement { .. } => Self::invalid("frames", message),
            CalibrationError::InvalidOption { field, reason } => {
                Self::invalid(format!("start.{field}"), reason)
            }
        }
    }
}

impl From<ServiceError> for Status {
    fn from(e: ServiceError) -> Status {
        match e {
            ServiceError::Refused {
                code,
                reason,
                field,
                message,
                retry_after,
            } => {
                let text = if field.is_empty() {
                    message.clone()
                } else {
                    format!("{field}: {message}")
                };
                let mut details = info(reason, &field);
                if code == Code::InvalidArgument && !field.is_empty() {
                    details.add_bad_request_violation(field, message);
                }
                if retry_after.is_some() {
                    details.set_retry_info(retry_after);
                }
                Status::with_error_details(code, text, details)
            }
            ServiceError::Unavailable { reason, message } => {
                let mut details = info(reason, "");
                details.set_retry_info(Some(RETRY_AFTER));
                Status::with_error_details(Code::Unavailable, message, details)
            }
            ServiceError::Unauthenticated(r) => Status::with_error_details(
                Code::Unauthenticated,
                ServiceError::Unauthenticated(r).to_string(),
                info(Reason::Unauthenticated(r), ""),
            ),
            ServiceError::PermissionDenied(scope) => Status::with_error_details(
                Code::PermissionDenied,
                ServiceError::PermissionDenied(scope).to_string(),
                info(Reason::MissingScope, ""),
            ),
            ServiceError::Storage(inner @ StorageError::PatientErased { .. }) => {
                Status::with_error_details(
                    Code::AlreadyExists,
                    inner.to_string(),
                    info(Reason::PatientErased, "patient_id"),
                )
            }
            ServiceError::Storage(inner) => {
                // The cause chain goes to the log, not to the client.
                tracing::error!(error = %inner, source = ?std::error::Error::source(&inner), retryable = inner.is_retryable(), "storage failure");
                if inner.is_retryable() {
                    let mut details = info(Reason::StorageUnavailable, "");
                    details.set_retry_info(Some(RETRY_AFTER));
                    Status::with_error_details(
                        Code::Unavailable,
                        "the database is unavailable; retry later",
                        details,
                    )
                } else {
                    Status::with_error_details(
                        Code::Internal,
                        "internal storage error; the server log has the details",
                        info(Reason::StorageFailure, ""),
                    )
                }
            }
        }
    }
}

/// The `ErrorInfo`: the reason, and the field at fault (if one is) as
/// metadata `field`.
fn info(reason: Reason, field: &str) -> ErrorDetails {
    let mut metadata = std::collections::HashMap::new();
    if !field.is_empty() {
        metadata.insert("field".to_owned(), field.to_owned());
    }
    ErrorDetails::with_error_info(reason.as_str(), ERROR_DOMAIN, metadata)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_field_error_names_its_field_and_reason() {
        let s: Status = ServiceError::invalid("start.label", "too long").into();
        assert_eq!(s.code(), Code::InvalidArgument);
        assert_eq!(s.message(), "start.label: too long");
        assert_eq!(Reason::of(&s), Some(Reason::InvalidField));
        let v = s.get_details_bad_request().unwrap().field_violations;
        assert_eq!(v.len(), 1);
        assert_eq!(v[0].field, "start.label");
        assert_eq!(v[0].description, "too long");
    }

    #[test]
    fn unavailable_carries_a_retry_hint() {
        let s: Status = ServiceError::shutting_down("bye").into();
        assert_eq!(s.code(), Code::Unavailable);
        assert_eq!(Reason::of(&s), Some(Reason::ShuttingDown));
        assert_eq!(
            s.get_details_retry_info().unwrap().retry_delay,
            Some(RETRY_AFTER)
        );
    }

    #[test]
    fn resuming_an_open_session_is_a_retryable_reason() {
        let e = OpenError::NotResumable {
            session_id: "s1".into(),
            status: crate::session::SessionStatus::Open,
        };
        let s: Status = ServiceError::from_open(e, "start.").into();
        assert_eq!(s.code(), Code::FailedPrecondition);
        assert_eq!(Reason::of(&s), Some(Reason::SessionStillOpen));
        assert_eq!(
            s.message(),
            "start.resume_session_id: session `s1` is open; only an interrupted session can be resumed"
        );
    }
}
