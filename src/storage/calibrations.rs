//! Calibrations: immutable, versioned per patient.

use super::audit::{self, AuditEvent};
use super::records::CalibrationBody;
use super::{Cursor, Result, StorageError, Store, StoredCalibration, is_conflict};
use crate::sys::clock::now_us;
use sqlx::Row;
use sqlx::any::AnyRow;

/// `SELECT` of every calibration column, then the rest of the query (the
/// SQL stays a literal, as sqlx asks).
macro_rules! select_calibrations {
    ($($rest:expr),+) => {
        concat!(
            "SELECT calibration_id, patient_id, version, created_at_us, body FROM calibrations ",
            $($rest),+
        )
    };
}

impl Store {
    /// Stores a new calibration as the patient's next version, registering
    /// the patient if needed, in one transaction with its audit row (which
    /// gets the calibration's id).
    #[tracing::instrument(skip_all)]
    pub async fn insert_calibration(
        &self,
        patient_id: &str,
        calibration: crate::kinematics::Calibration,
        stillness_limit_deg: f64,
        frames_rejected: u64,
        audit: Option<&AuditEvent>,
    ) -> Result<StoredCalibration> {
        let mut stored = StoredCalibration {
            calibration_id: uuid::Uuid::new_v4().to_string(),
            patient_id: patient_id.to_owned(),
            version: 0,
            created_at_us: now_us(),
            stillness_limit_deg,
            frames_rejected,
            calibration,
        };
        let body =
            serde_json::to_string(&CalibrationBody::new(&stored)).expect("plain data serializes");
        // Two calibrations of one patient at once may pick the same version;
        // the unique key refuses the second, which then tries again.
        let mut attempt = 0;
        loop {
            attempt += 1;
            let mut tx = self.pool.begin().await?;
            sqlx::query(
                "INSERT INTO patients (tenant_id, patient_id, created_at_us) VALUES ($1, $2, $3) \
                 ON CONFLICT (tenant_id, patient_id) DO NOTHING",
            )
            .bind(&self.tenant)
            .bind(patient_id)
            .bind(stored.created_at_us)
            .execute(&mut *tx)
            .await?;
            super::erasure::refuse_erased(&mut tx, &self.tenant, patient_id).await?;
            let inserted = sqlx::query(
                "INSERT INTO calibrations (tenant_id, calibration_id, patient_id, version, created_at_us, method, body) \
                 SELECT $1, $2, $3, COALESCE(MAX(version), 0) + 1, $4, $5, $6 FROM calibrations \
                 WHERE tenant_id = $1 AND patient_id = $3 RETURNING version",
            )
            .bind(&self.tenant)
            .bind(&stored.calibration_id)
            .bind(patient_id)
            .bind(stored.created_at_us)
            .bind(stored.calibration.method.name())
            .bind(&body)
            .fetch_one(&mut *tx)
            .await;
            match inserted {
                Ok(row) => {
                    stored.version = row.try_get(0)?;
                    if let Some(e) = audit {
                        let e = AuditEvent {
                            calibration_id: stored.calibration_id.clone(),
                            ..e.clone()
                        };
                        audit::insert(&mut tx, &e).await?;
                    }
                    tx.commit().await?;
                    return Ok(stored);
                }
                Err(e) if attempt < 5 && is_conflict(&e) => {
                    tx.rollback().await?;
                    continue;
                }
                Err(e) => return Err(e.into()),
            }
        }
    }

    pub async fn get_calibration(&self, calibration_id: &str) -> Result<Option<StoredCalibration>> {
        let row = sqlx::query(select_calibrations!(
            "WHERE tenant_id = $1 AND calibration_id = $2",
            kept!("calibrations")
        ))
        .bind(&self.tenant)
        .bind(calibration_id)
        .fetch_optional(&self.pool)
        .await?;
        row.map(|r| calibration_from_row(&r)).transpose()
    }

    pub async fn latest_calibration(&self, patient_id: &str) -> Result<Option<StoredCalibration>> {
        Ok(self
            .list_calibrations(patient_id, 1, None)
            .await?
            .into_iter()
            .next())
    }

    /// Newest first, `limit` at most, after `cursor`.
    pub async fn list_calibrations(
        &self,
        patient_id: &str,
        limit: i64,
        cursor: Option<&Cursor>,
    ) -> Result<Vec<StoredCalibration>> {
        let before = match cursor {
            Some(Cursor::Version(v)) => *v,
            _ => i64::MAX,
        };
        let rows = sqlx::query(select_calibrations!(
            "WHERE tenant_id = $1 AND patient_id = $2 AND version < $3",
            kept!("calibrations"),
            " ORDER BY version DESC LIMIT $4"
        ))
        .bind(&self.tenant)
        .bind(patient_id)
        .bind(before)
        .bind(limit)
        .fetch_all(&self.pool)
        .await?;
        rows.iter().map(calibration_from_row).collect()
    }
}

fn calibration_from_row(r: &AnyRow) -> Result<StoredCalibration> {
    let calibration_id: String = r.try_get(0)?;
    let body: String = r.try_get(4)?;
    let corrupt = |reason: String| StorageError::Corrupt {
        what: "calibration",
        id: calibration_id.clone(),
        reason,
    };
    let body: CalibrationBody = serde_json::from_str(&body).map_err(|e| corrupt(e.to_string()))?;
    let (calibration, stillness_limit_deg, frames_rejected) =
        body.into_domain().map_err(corrupt)?;
    Ok(StoredCalibration {
        calibration_id: calibration_id.clone(),
        patient_id: r.try_get(1)?,
        version: r.try_get(2)?,
        created_at_us: r.try_get(3)?,
        stillness_limit_deg,
        frames_rejected,
        calibration,
    })
}
