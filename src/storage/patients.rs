//! Patients: opaque pseudonymous ids, registered once per tenant.

use super::audit::{self, AuditEvent};
use super::{Result, Store};
use crate::sys::clock::now_us;
use sqlx::Row;

impl Store {
    /// Registers a patient (idempotent), with its audit row in the same
    /// transaction; returns its creation time.
    #[tracing::instrument(skip_all)]
    pub async fn register_patient(
        &self,
        patient_id: &str,
        audit: Option<&AuditEvent>,
    ) -> Result<i64> {
        let mut tx = self.pool.begin().await?;
        sqlx::query(
            "INSERT INTO patients (tenant_id, patient_id, created_at_us) VALUES ($1, $2, $3) \
             ON CONFLICT (tenant_id, patient_id) DO NOTHING",
        )
        .bind(&self.tenant)
        .bind(patient_id)
        .bind(now_us())
        .execute(&mut *tx)
        .await?;
        super::erasure::refuse_erased(&mut tx, &self.tenant, patient_id).await?;
        let row = sqlx::query(
            "SELECT created_at_us FROM patients WHERE tenant_id = $1 AND patient_id = $2",
        )
        .bind(&self.tenant)
        .bind(patient_id)
        .fetch_one(&mut *tx)
        .await?;
        if let Some(e) = audit {
            audit::insert(&mut tx, e).await?;
        }
        tx.commit().await?;
        Ok(row.try_get(0)?)
    }

    /// The tenant's patients after `after` in id order, `limit` at most,
    /// with their creation times; a patient being erased is left out.
    pub async fn list_patients(&self, after: &str, limit: i64) -> Result<Vec<(String, i64)>> {
        let rows = sqlx::query(
            "SELECT patient_id, created_at_us FROM patients WHERE tenant_id = $1 \
             AND patient_id > $2 AND erasing_since_us IS NULL ORDER BY patient_id LIMIT $3",
        )
        .bind(&self.tenant)
        .bind(after)
        .bind(limit)
        .fetch_all(&self.pool)
        .await?;
        rows.iter()
            .map(|r| Ok((r.try_get(0)?, r.try_get(1)?)))
            .collect()
    }

    pub async fn patient_exists(&self, patient_id: &str) -> Result<bool> {
        let row = sqlx::query(
            "SELECT COUNT(*) FROM patients WHERE tenant_id = $1 AND patient_id = $2 \
                 AND erasing_since_us IS NULL",
        )
        .bind(&self.tenant)
        .bind(patient_id)
        .fetch_one(&self.pool)
        .await?;
        Ok(row.try_get::<i64, _>(0)? > 0)
    }
}
