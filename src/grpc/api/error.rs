//! The error contract of both sides: every status a gaitq server sends
//! carries a `google.rpc.ErrorInfo` of domain [`ERROR_DOMAIN`] whose
//! `reason` is one of [`Reason`]. Clients branch on the reason
//! ([`Reason::of`]), never on the text.

use tonic::Status;
use tonic_types::StatusExt;

/// The `ErrorInfo.domain` of every gaitq error.
pub const ERROR_DOMAIN: &str = "gaitq.v1";

/// Machine-readable causes, sent as `ErrorInfo.reason`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reason {
    /// A request field is malformed (see the `BadRequest` detail).
    InvalidField,
    /// The stream's messages are out of order: no `start` first, a second
    /// `start`, or a message that carries nothing.
    StreamProtocol,
    PatientNotFound,
    CalibrationNotFound,
    SessionNotFound,
    /// The patient has no calibration yet.
    NoCalibration,
    /// The resumed session is still open (the server may not have seen the
    /// previous stream end yet: retry shortly).
    SessionStillOpen,
    /// The resumed session has completed: it cannot take more frames.
    SessionCompleted,
    /// The calibration window does not allow a calibration (a sensor moved,
    /// a sensor missing, a vertical forward axis).
    CalibrationRefused,
    /// A batch or a calibration holds more frames than allowed.
    TooManyFrames,
    /// The server is shutting down: retry on another instance or later.
    ShuttingDown,
    /// The database failed for a reason that will not pass by itself (a
    /// bug, corrupt data); the server log has the details.
    StorageFailure,
    /// The database is unreachable, busy, read-only or full for now:
    /// retry later (the `RetryInfo` says when).
    StorageUnavailable,
    /// The call carries no valid identity; says why (`TOKEN_EXPIRED`, …).
    Unauthenticated(Refusal),
    /// The caller lacks the scope the call needs.
    MissingScope,
    /// The call's audit row could not be written, so it was not answered.
    AuditUnavailable,
    /// A `seq` beyond the session's frames (`WatchSession.from_seq`).
    SeqOutOfRange,
    /// A watcher whose stream did not drain for 10 s was ended.
    WatcherTooSlow,
    /// The session streams on another server that this one cannot reach
    /// now: retry (the `RetryInfo` says when).
    OwnerUnreachable,
    /// The patient id was erased (or is being erased): it is not registered
    /// again.
    PatientErased,
    /// Retention let the session's stored frames go; its summary stays.
    FramesExpired,
}

impl Reason {
    /// Every reason but the authentication refusals, which are
    /// [`Refusal::ALL`].
    const PLAIN: [Reason; 20] = [
        Reason::InvalidField,
        Reason::StreamProtocol,
        Reason::PatientNotFound,
        Reason::CalibrationNotFound,
        Reason::SessionNotFound,
        Reason::NoCalibration,
        Reason::SessionStillOpen,
        Reason::SessionCompleted,
        Reason::CalibrationRefused,
        Reason::TooManyFrames,
        Reason::ShuttingDown,
        Reason::StorageFailure,
        Reason::StorageUnavailable,
        Reason::MissingScope,
        Reason::AuditUnavailable,
        Reason::SeqOutOfRange,
        Reason::WatcherTooSlow,
        Reason::OwnerUnreachable,
        Reason::PatientErased,
        Reason::FramesExpired,
    ];

    /// The reason a status from a gaitq server carries; `None` for a
    /// status without one (from a proxy, say) or a reason this build does
    /// not know.
    pub fn of(status: &Status) -> Option<Reason> {
        let info = status
            .get_details_error_info()
            .filter(|i| i.domain == ERROR_DOMAIN)?;
        Reason::parse(&info.reason)
    }

    /// The reason spelled `s` on the wire.
    pub fn parse(s: &str) -> Option<Reason> {
        Reason::PLAIN
            .into_iter()
            .chain(Refusal::ALL.into_iter().map(Reason::Unauthenticated))
            .find(|r| r.as_str() == s)
    }

    pub const fn as_str(self) -> &'static str {
        match self {
            Reason::InvalidField => "INVALID_FIELD",
            Reason::StreamProtocol => "STREAM_PROTOCOL",
            Reason::PatientNotFound => "PATIENT_NOT_FOUND",
            Reason::CalibrationNotFound => "CALIBRATION_NOT_FOUND",
            Reason::SessionNotFound => "SESSION_NOT_FOUND",
            Reason::NoCalibration => "NO_CALIBRATION",
            Reason::SessionStillOpen => "SESSION_STILL_OPEN",
            Reason::SessionCompleted => "SESSION_COMPLETED",
            Reason::CalibrationRefused => "CALIBRATION_REFUSED",
            Reason::TooManyFrames => "TOO_MANY_FRAMES",
            Reason::ShuttingDown => "SHUTTING_DOWN",
            Reason::StorageFailure => "STORAGE_FAILURE",
            Reason::StorageUnavailable => "STORAGE_UNAVAILABLE",
            Reason::Unauthenticated(r) => r.as_str(),
            Reason::MissingScope => "MISSING_SCOPE",
            Reason::AuditUnavailable => "AUDIT_UNAVAILABLE",
            Reason::SeqOutOfRange => "SEQ_OUT_OF_RANGE",
            Reason::WatcherTooSlow => "WATCHER_TOO_SLOW",
            Reason::OwnerUnreachable => "OWNER_UNREACHABLE",
            Reason::PatientErased => "PATIENT_ERASED",
            Reason::FramesExpired => "FRAMES_EXPIRED",
        }
    }
}

/// Why a caller was not authenticated: the machine-readable reasons.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Refusal {
    /// No token and no client certificate.
    NoCredentials,
    /// Not a JWT, or a JWT without the claims gaitq needs.
    MalformedToken,
    Expired,
    WrongIssuer,
    WrongAudience,
    BadSignature,
    /// `alg` is neither ES256 nor RS256 (`none` and HS* included).
    RefusedAlgorithm,
    /// No key of the JWKS matches the token's `kid` and `alg`.
    UnknownKey,
    /// A client certificate without a gaitq SPIFFE id.
    BadCertificate,
    /// A token and a certificate of two different clinics.
    ClinicMismatch,
}

impl Refusal {
    pub const ALL: [Refusal; 10] = [
        Refusal::NoCredentials,
        Refusal::MalformedToken,
        Refusal::Expired,
        Refusal::WrongIssuer,
        Refusal::WrongAudience,
        Refusal::BadSignature,
        Refusal::RefusedAlgorithm,
        Refusal::UnknownKey,
        Refusal::BadCertificate,
        Refusal::ClinicMismatch,
    ];

    pub const fn as_str(self) -> &'static str {
        match self {
            Refusal::NoCredentials => "NO_CREDENTIALS",
            Refusal::MalformedToken => "MALFORMED_TOKEN",
            Refusal::Expired => "TOKEN_EXPIRED",
            Refusal::WrongIssuer => "WRONG_ISSUER",
            Refusal::WrongAudience => "WRONG_AUDIENCE",
            Refusal::BadSignature => "BAD_SIGNATURE",
            Refusal::RefusedAlgorithm => "REFUSED_ALGORITHM",
            Refusal::UnknownKey => "UNKNOWN_KEY",
            Refusal::BadCertificate => "BAD_CERTIFICATE",
            Refusal::ClinicMismatch => "CLINIC_MISMATCH",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_reason_reads_back_from_its_name() {
        let all: Vec<Reason> = Reason::PLAIN
            .into_iter()
            .chain(Refusal::ALL.into_iter().map(Reason::Unauthenticated))
            .collect();
        let names: std::collections::HashSet<&str> = all.iter().map(|r| r.as_str()).collect();
        assert_eq!(names.len(), all.len(), "two reasons share a name");
        for r in all {
            assert_eq!(Reason::parse(r.as_str()), Some(r));
        }
        assert_eq!(Reason::parse("NO_SUCH_REASON"), None);
    }
}
