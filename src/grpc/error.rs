//! The service's errors and their one mapping to gRPC status codes.

use crate::storage::StorageError;
use tonic::{Code, Status};

#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    #[error("{field}: {message}")]
    InvalidArgument { field: String, message: String },
    #[error("{field}: {message}")]
    NotFound { field: String, message: String },
    #[error("{field}: {message}")]
    FailedPrecondition { field: String, message: String },
    #[error("{field}: {message}")]
    ResourceExhausted { field: String, message: String },
    #[error("{0}")]
    Unavailable(String),
    #[error(transparent)]
    Storage(#[from] StorageError),
}

impl ServiceError {
    pub fn invalid(field: impl Into<String>, message: impl Into<String>) -> Self {
        ServiceError::InvalidArgument {
            field: field.into(),
            message: message.into(),
        }
    }

    pub fn not_found(field: impl Into<String>, message: impl Into<String>) -> Self {
        ServiceError::NotFound {
            field: field.into(),
            message: message.into(),
        }
    }

    pub fn precondition(field: impl Into<String>, message: impl Into<String>) -> Self {
        ServiceError::FailedPrecondition {
            field: field.into(),
            message: message.into(),
        }
    }
}

impl From<ServiceError> for Status {
    fn from(e: ServiceError) -> Status {
        let code = match &e {
            ServiceError::InvalidArgument { .. } => Code::InvalidArgument,
            ServiceError::NotFound { .. } => Code::NotFound,
            ServiceError::FailedPrecondition { .. } => Code::FailedPrecondition,
            ServiceError::ResourceExhausted { .. } => Code::ResourceExhausted,
            ServiceError::Unavailable(_) => Code::Unavailable,
            ServiceError::Storage(inner) => {
                // The cause chain goes to the log, not to the client.
                tracing::error!(error = %inner, source = ?std::error::Error::source(inner), "storage failure");
                return Status::internal("internal storage error; the server log has the details");
            }
        };
        Status::new(code, e.to_string())
    }
}
