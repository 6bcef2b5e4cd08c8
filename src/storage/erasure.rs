//! Erasing a patient: marked first, in one transaction that also checks
//! that none of its sessions is live (every read of the patient is
//! NOT_FOUND from then on, and no session can start for it), then its
//! frames deleted in small batches behind the mark, then its rows, with
//! the erasure's audit row. The audit log keeps every row: an erased id
//! stays recorded there, and cannot be registered again.

use super::audit::{self, AuditEvent};
use super::frames::{CHUNKS_PER_DELETE, deleted_frames};
use super::{Result, StorageError, Store};
use crate::sys::clock::now_us;
use sqlx::Row;

/// What the erasure's first step found.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Marked {
    /// Marked now, or found marked by an erasure that did not finish
    /// (which this one finishes).
    Erasing,
    /// No such patient, or one erased before.
    NotFound,
    /// This session of the patient is live: nothing was done.
    Live(String),
}

/// What an erasure deleted.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Erased {
    pub calibrations: u64,
    pub sessions: u64,
    pub frames: u64,
}

impl Store {
    /// The erasure's first step: marks the patient, unless one of its
    /// sessions is live (open, under a lease that has not run out).
    pub async fn mark_erasing(&self, patient_id: &str) -> Result<Marked> {
        let mut tx = self.pool.begin().await?;
        let now = now_us();
        // The UPDATE first: it takes the row's write lock (on SQLite the
        // database's), which a session's start holds a share of while it
        // inserts, so the check below sees every session that started.
        let marked = sqlx::query(
            "UPDATE patients SET erasing_since_us = COALESCE(erasing_since_us, $3) \
             WHERE tenant_id = $1 AND patient_id = $2",
        )
        .bind(&self.tenant)
        .bind(patient_id)
        .bind(now)
        .execute(&mut *tx)
        .await?;
        if marked.rows_affected() == 0 {
            return Ok(Marked::NotFound);
        }
        let live = sqlx::query(
            "SELECT session_id FROM sessions WHERE tenant_id = $1 AND patient_id = $2 \
             AND status = 'open' AND lease_expires_us >= $3 ORDER BY session_id LIMIT 1",
        )
        .bind(&self.tenant)
        .bind(patient_id)
        .bind(now)
        .fetch_optional(&mut *tx)
        .await?;
        if let Some(row) = live {
            tx.rollback().await?;
            return Ok(Marked::Live(row.try_get(0)?));
        }
        tx.commit().await?;
        Ok(Marked::Erasing)
    }

    /// Deletes up to a batch of a marked patient's stored frames; how many
    /// frames (0: none left).
    pub async fn erase_frames_batch(&self, patient_id: &str) -> Result<u64> {
        let rows = sqlx::query(
            "DELETE FROM session_frames WHERE (tenant_id, session_id, first_seq) IN ( \
             SELECT f.tenant_id, f.session_id, f.first_seq FROM session_frames f \
             JOIN sessions s ON s.tenant_id = f.tenant_id AND s.session_id = f.session_id \
             JOIN patients p ON p.tenant_id = s.tenant_id AND p.patient_id = s.patient_id \
             WHERE s.tenant_id = $1 AND s.patient_id = $2 AND p.erasing_since_us IS NOT NULL \
             LIMIT $3) RETURNING frame_count",
        )
        .bind(&self.tenant)
        .bind(patient_id)
        .bind(CHUNKS_PER_DELETE)
        .fetch_all(&self.pool)
        .await?;
        deleted_frames(&rows)
    }

    /// The erasure's last step, once no frame is left: the sessions, the
    /// calibrations and the patient, with the erasure's audit row (its
    /// reason the counts), in one transaction. `frames` is what the
    /// batches deleted.
    pub async fn finish_erasure(
        &self,
        patient_id: &str,
        frames: u64,
        audit: Option<&AuditEvent>,
    ) -> Result<Erased> {
        let mut tx = self.pool.begin().await?;
        let mut erased = Erased {
            frames,
            ..Erased::default()
        };
        for (table, count) in [
            ("sessions", &mut erased.sessions),
            ("calibrations", &mut erased.calibrations),
            ("patients", &mut 0),
        ] {
            let done = sqlx::query(sqlx::AssertSqlSafe(format!(
                "DELETE FROM {table} WHERE tenant_id = $1 AND patient_id = $2 \
                 AND EXISTS (SELECT 1 FROM patients p WHERE p.tenant_id = $1 \
                 AND p.patient_id = $2 AND p.erasing_since_us IS NOT NULL)"
            )))
            .bind(&self.tenant)
            .bind(patient_id)
            .execute(&mut *tx)
            .await?;
            *count = done.rows_affected();
        }
        if let Some(e) = audit {
            let e = AuditEvent {
                reason: erased.reason(),
                ..e.clone()
            };
            audit::insert(&mut tx, &e).await?;
        }
        tx.commit().await?;
        Ok(erased)
    }

    /// When this clinic erased the patient, if it did (from the audit
    /// log, which keeps it).
    pub async fn erased_at(&self, patient_id: &str) -> Result<Option<i64>> {
        let row = sqlx::query(
            "SELECT MIN(recorded_at_us) FROM audit_events WHERE tenant_id = $1 \
             AND patient_id = $2 AND action = 'delete' AND outcome = 0",
        )
        .bind(&self.tenant)
        .bind(patient_id)
        .fetch_one(&self.pool)
        .await?;
        Ok(row.try_get::<Option<i64>, _>(0)?)
    }
}

/// Refuses, inside a transaction that has just inserted the patient's
/// row (if it was missing), an id that is being or has been erased: it is
/// never registered again, so two people's audit trails never merge.
pub(super) async fn refuse_erased(
    conn: &mut sqlx::AnyConnection,
    tenant: &str,
    patient_id: &str,
) -> Result<()> {
    let row = sqlx::query(
        "SELECT (SELECT erasing_since_us FROM patients WHERE tenant_id = $1 AND patient_id = $2), \
         (SELECT MIN(recorded_at_us) FROM audit_events WHERE tenant_id = $1 AND patient_id = $2 \
         AND action = 'delete' AND outcome = 0)",
    )
    .bind(tenant)
    .bind(patient_id)
    .fetch_one(&mut *conn)
    .await?;
    let erasing: Option<i64> = row.try_get(0)?;
    let erased: Option<i64> = row.try_get(1)?;
    match (erased, erasing) {
        (None, None) => Ok(()),
        (erased_at_us, _) => Err(StorageError::PatientErased {
            patient_id: patient_id.to_owned(),
            erased_at_us,
        }),
    }
}

impl Erased {
    /// The audit row's reason.
    pub fn reason(&self) -> String {
        format!(
            "erased: {} calibrations, {} sessions, {} frames",
            self.calibrations, self.sessions, self.frames
        )
    }
}
