//! Erasing a patient.

use super::{Credentials, ReplayError, connect};
use crate::grpc::pb;

/// What an erasure deleted.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ErasedCounts {
    pub calibrations: u64,
    pub sessions: u64,
    pub frames: u64,
}

/// Erases `patient_id` (scope `gaitq.patients.erase`).
pub async fn erase_patient(
    server: &str,
    credentials: &Credentials,
    patient_id: &str,
) -> Result<ErasedCounts, ReplayError> {
    let mut client = connect(server, credentials).await?;
    let r = client
        .erase_patient(pb::ErasePatientRequest {
            patient_id: patient_id.to_owned(),
        })
        .await?
        .into_inner();
    Ok(ErasedCounts {
        calibrations: r.calibrations,
        sessions: r.sessions,
        frames: r.frames,
    })
}
