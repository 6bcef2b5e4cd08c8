//! Sessions: status, counts and the JSON body that lets them resume.

use super::audit::{self, AuditEvent};
use super::records::SessionBody;
use super::{Cursor, FRAME_BYTES, Result, StorageError, Store, StoredFrame};
use crate::session::{SessionRecord, SessionStatus};
use sqlx::Row;
use sqlx::any::AnyRow;

macro_rules! select_sessions {
    ($rest:literal) => {
        concat!(
            "SELECT session_id, patient_id, calibration_id, label, status, started_at_us, ended_at_us, \
             frames_accepted, frames_rejected, frames_duplicate, state FROM sessions ",
            $rest
        )
    };
}

impl Store {
    /// Creates a session row (status open), with its audit row in the same
    /// transaction.
    #[tracing::instrument(skip_all, fields(session_id = %s.session_id))]
    pub async fn create_session(
        &self,
        s: &SessionRecord,
        audit: Option<&AuditEvent>,
    ) -> Result<()> {
        let mut tx = self.pool.begin().await?;
        sqlx::query(
            "INSERT INTO sessions (tenant_id, session_id, patient_id, calibration_id, label, status, \
             started_at_us, ended_at_us, frames_accepted, frames_rejected, frames_duplicate, state) \
             VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12)",
        )
        .bind(&self.tenant)
        .bind(&s.session_id)
        .bind(&s.patient_id)
        .bind(&s.calibration_id)
        .bind(&s.label)
        .bind(s.status.as_str())
        .bind(s.started_at_us)
        .bind(s.ended_at_us)
        .bind(s.state.accepted as i64)
        .bind(s.state.rejected as i64)
        .bind(s.state.duplicate as i64)
        .bind(state_json(&s.state))
        .execute(&mut *tx)
        .await?;
        if let Some(e) = audit {
            audit::insert(&mut tx, e).await?;
        }
        tx.commit().await?;
        Ok(())
    }

    /// Saves a session's status, counts and statistics.
    pub async fn save_session(&self, s: &SessionRecord) -> Result<()> {
        self.save_session_with_frames(s, &[], None).await
    }

    /// Saves a session together with newly accepted frames, and an audit
    /// row, in one transaction: the counts never run ahead of the stored
    /// frames.
    #[tracing::instrument(skip_all, fields(session_id = %s.session_id, status = s.status.as_str(), frames = frames.len()))]
    pub async fn save_session_with_frames(
        &self,
        s: &SessionRecord,
        frames: &[StoredFrame],
        audit: Option<&AuditEvent>,
    ) -> Result<()> {
        self.save_sessions(&[(&self.tenant, s, frames)], audit)
            .await
    }

    /// Saves several sessions, each of its tenant and with its newly
    /// accepted frames, in one transaction: all of them or none.
    pub async fn save_sessions_with_frames(
        &self,
        sessions: &[(&str, &SessionRecord, &[StoredFrame])],
    ) -> Result<()> {
        self.save_sessions(sessions, None).await
    }

    async fn save_sessions(
        &self,
        sessions: &[(&str, &SessionRecord, &[StoredFrame])],
        audit: Option<&AuditEvent>,
    ) -> Result<()> {
        let mut tx = self.pool.begin().await?;
        let mut data = Vec::new();
        for (tenant, s, frames) in sessions {
            if let Some(first) = frames.first() {
                data.clear();
                data.reserve(frames.len() * FRAME_BYTES);
                for f in *frames {
                    f.encode(&mut data);
                }
                sqlx::query(
                    "INSERT INTO session_frames (tenant_id, session_id, first_seq, frame_count, data) VALUES ($1, $2, $3, $4, $5)",
                )
                .bind(*tenant)
                .bind(&s.session_id)
                .bind(first.seq as i64)
                .bind(frames.len() as i64)
                .bind(data.as_slice())
                .execute(&mut *tx)
                .await?;
            }
            sqlx::query(
                "UPDATE sessions SET status = $3, ended_at_us = $4, frames_accepted = $5, \
                 frames_rejected = $6, frames_duplicate = $7, state = $8 \
                 WHERE tenant_id = $1 AND session_id = $2",
            )
            .bind(*tenant)
            .bind(&s.session_id)
            .bind(s.status.as_str())
            .bind(s.ended_at_us)
            .bind(s.state.accepted as i64)
            .bind(s.state.rejected as i64)
            .bind(s.state.duplicate as i64)
            .bind(state_json(&s.state))
            .execute(&mut *tx)
            .await?;
        }
        if let Some(e) = audit {
            audit::insert(&mut tx, e).await?;
        }
        tx.commit().await?;
        Ok(())
    }

    /// Reopens an interrupted session for a resuming stream, with its audit
    /// row in the same transaction; `false` (and nothing written) if it is
    /// not, or no longer, interrupted.
    pub async fn reopen_session(
        &self,
        session_id: &str,
        audit: Option<&AuditEvent>,
    ) -> Result<bool> {
        let mut tx = self.pool.begin().await?;
        let done = sqlx::query(
            "UPDATE sessions SET status = 'open', ended_at_us = NULL \
             WHERE tenant_id = $1 AND session_id = $2 AND status = 'interrupted'",
        )
        .bind(&self.tenant)
        .bind(session_id)
        .execute(&mut *tx)
        .await?;
        if done.rows_affected() != 1 {
            return Ok(false);
        }
        if let Some(e) = audit {
            audit::insert(&mut tx, e).await?;
        }
        tx.commit().await?;
        Ok(true)
    }

    pub async fn get_session(&self, session_id: &str) -> Result<Option<SessionRecord>> {
        let row = sqlx::query(select_sessions!("WHERE tenant_id = $1 AND session_id = $2"))
            .bind(&self.tenant)
            .bind(session_id)
            .fetch_optional(&self.pool)
            .await?;
        row.map(|r| session_from_row(&r)).transpose()
    }

    /// Newest first, `limit` at most, after `cursor`.
    pub async fn list_sessions(
        &self,
        patient_id: &str,
        limit: i64,
        cursor: Option<&Cursor>,
    ) -> Result<Vec<SessionRecord>> {
        let (t, id) = match cursor {
            Some(Cursor::Started(t, id)) => (*t, id.clone()),
            _ => (i64::MAX, String::new()),
        };
        let rows = sqlx::query(select_sessions!(
            "WHERE tenant_id = $1 AND patient_id = $2 \
             AND (started_at_us < $3 OR (started_at_us = $3 AND session_id < $4)) \
             ORDER BY started_at_us DESC, session_id DESC LIMIT $5"
        ))
        .bind(&self.tenant)
        .bind(patient_id)
        .bind(t)
        .bind(if cursor.is_some() {
            id
        } else {
            "\u{10FFFF}".to_owned()
        })
        .bind(limit)
        .fetch_all(&self.pool)
        .await?;
        rows.iter().map(session_from_row).collect()
    }
}

fn state_json(s: &crate::session::SessionState) -> String {
    serde_json::to_string(&SessionBody::new(s)).expect("plain data serializes")
}

fn session_from_row(r: &AnyRow) -> Result<SessionRecord> {
    let session_id: String = r.try_get(0)?;
    let corrupt = |reason: String| StorageError::Corrupt {
        what: "session",
        id: session_id.clone(),
        reason,
    };
    let status: String = r.try_get(4)?;
    let status = SessionStatus::parse(&status)
        .ok_or_else(|| corrupt(format!("unknown status `{status}`")))?;
    let count = |i: usize| -> Result<u64> { Ok(r.try_get::<i64, _>(i)?.max(0) as u64) };
    let body: String = r.try_get(10)?;
    let body: SessionBody = serde_json::from_str(&body).map_err(|e| corrupt(e.to_string()))?;
    let state = body
        .into_state(count(7)?, count(8)?, count(9)?)
        .map_err(corrupt)?;
    Ok(SessionRecord {
        session_id: session_id.clone(),
        patient_id: r.try_get(1)?,
        calibration_id: r.try_get(2)?,
        label: r.try_get(3)?,
        status,
        started_at_us: r.try_get(5)?,
        ended_at_us: r.try_get(6)?,
        state,
    })
}
