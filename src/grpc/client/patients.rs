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

/// Every patient of the caller's clinic, in id order: `(id, created at)`.
pub async fn list_patients(
    server: &str,
    credentials: &Credentials,
) -> Result<Vec<(String, String)>, ReplayError> {
    let mut client = connect(server, credentials).await?;
    let (mut out, mut page_token) = (Vec::new(), String::new());
    loop {
        let r = client
            .list_patients(pb::ListPatientsRequest {
                page_size: 100,
                page_token,
            })
            .await?
            .into_inner();
        out.extend(r.patients.into_iter().map(|p| (p.patient_id, p.created_at)));
        if r.next_page_token.is_empty() {
            return Ok(out);
        }
        page_token = r.next_page_token;
    }
}
