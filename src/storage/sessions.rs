//! Sessions: status, counts and the JSON body that lets them resume.

use super::audit::{self, AuditEvent};
use super::session_body::SessionBody;
use super::{Cursor, FRAME_BYTES, Result, StorageError, Store, StoredFrame};
use crate::session::{SessionRecord, SessionStatus};
use crate::sys::clock::now_us;
use sqlx::Row;
use sqlx::any::AnyRow;

macro_rules! select_sessions {
    ($($rest:expr),+) => {
        concat!("SELECT ", session_columns!(""), " FROM sessions ", $($rest),+)
    };
}

impl Store {
    /// Creates a session row (status open), with its audit row in the same
    /// transaction; `false` (nothing written) when its patient is being
    /// erased. The insert holds a share of the patient's row (on SQLite,
    /// the database's write lock), so an erasure's first step either
    /// sees this session or is seen by it.
    #[tracing::instrument(skip_all, fields(session_id = %s.session_id))]
    pub async fn create_session(
        &self,
        s: &SessionRecord,
        audit: Option<&AuditEvent>,
    ) -> Result<bool> {
        let mut tx = self.pool.begin().await?;
        let lock = match self.backend {
            super::Backend::Postgres => " FOR SHARE",
            super::Backend::Sqlite => "",
        };
        let created = sqlx::query(sqlx::AssertSqlSafe(format!(
            "INSERT INTO sessions (tenant_id, session_id, patient_id, calibration_id, label, status, \
             started_at_us, ended_at_us, frames_accepted, frames_rejected, frames_duplicate, state, \
             owner_id, lease_expires_us) \
             SELECT $1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, $14 \
             WHERE EXISTS (SELECT 1 FROM patients WHERE tenant_id = $1 AND patient_id = $3 \
             AND erasing_since_us IS NULL{lock})"
        )))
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
        .bind(self.owner())
        .bind(now_us() + self.lease_us())
        .execute(&mut *tx)
        .await?;
        if created.rows_affected() == 0 {
            tx.rollback().await?;
            return Ok(false);
        }
        if let Some(e) = audit {
            audit::insert(&mut tx, e).await?;
        }
        tx.commit().await?;
        Ok(true)
    }

    /// Saves an ended session's state (its gait figures, computed after
    /// its final save), if it is still the end that this server saved:
    /// `false` when the session was resumed in between (the resumed
    /// stream owns it now, and computes the figures at its own end).
    pub async fn save_ended_state(&self, s: &SessionRecord) -> Result<bool> {
        let updated = sqlx::query(
            "UPDATE sessions SET state = $3 WHERE tenant_id = $1 AND session_id = $2 \
             AND owner_id = $4 AND status = $5 AND ended_at_us = $6",
        )
        .bind(&self.tenant)
        .bind(&s.session_id)
        .bind(state_json(&s.state))
        .bind(self.owner())
        .bind(s.status.as_str())
        .bind(s.ended_at_us)
        .execute(&self.pool)
        .await?;
        Ok(updated.rows_affected() == 1)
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
        let held = self
            .save_sessions(&[(&self.tenant, s, frames)], audit)
            .await?;
        if held == [true] {
            Ok(())
        } else {
            Err(StorageError::LeaseLost {
                session_id: s.session_id.clone(),
            })
        }
    }

    /// Saves several sessions, each of its tenant and with its newly
    /// accepted frames, in one transaction: all of them or none. A session
    /// that this server no longer holds (another one took it over after its
    /// lease expired) is left as it is: its entry in the answer is `false`.
    pub async fn save_sessions_with_frames(
        &self,
        sessions: &[(&str, &SessionRecord, &[StoredFrame])],
    ) -> Result<Vec<bool>> {
        self.save_sessions(sessions, None).await
    }

    async fn save_sessions(
        &self,
        sessions: &[(&str, &SessionRecord, &[StoredFrame])],
        audit: Option<&AuditEvent>,
    ) -> Result<Vec<bool>> {
        let mut tx = self.pool.begin().await?;
        let mut data = Vec::new();
        let mut held = Vec::with_capacity(sessions.len());
        let lease_until = now_us() + self.lease_us();
        for (tenant, s, frames) in sessions {
            // The counts first, and only if this server holds the session;
            // an open session's lease is renewed, an ended one's dropped
            // (its owner stays, to save its gait figures after it).
            let open = s.status == SessionStatus::Open;
            let updated = sqlx::query(
                "UPDATE sessions SET status = $3, ended_at_us = $4, frames_accepted = $5, \
                 frames_rejected = $6, frames_duplicate = $7, state = $8, \
                 owner_id = $10, lease_expires_us = $11 \
                 WHERE tenant_id = $1 AND session_id = $2 AND owner_id = $9",
            )
            .bind(*tenant)
            .bind(&s.session_id)
            .bind(s.status.as_str())
            .bind(s.ended_at_us)
            .bind(s.state.accepted as i64)
            .bind(s.state.rejected as i64)
            .bind(s.state.duplicate as i64)
            .bind(state_json(&s.state))
            .bind(self.owner())
            .bind(self.owner())
            .bind(if open { lease_until } else { 0 })
            .execute(&mut *tx)
            .await?;
            held.push(updated.rows_affected() == 1);
            if updated.rows_affected() != 1 {
                continue;
            }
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
        }
        if let Some(e) = audit
            && held.iter().all(|h| *h)
        {
            audit::insert(&mut tx, e).await?;
        }
        tx.commit().await?;
        Ok(held)
    }

    /// Renews the leases of these sessions (of any tenant) where this
    /// server holds them open; how many.
    pub async fn renew_leases(&self, session_ids: &[String]) -> Result<u64> {
        let until = now_us() + self.lease_us();
        let mut renewed = 0;
        for ids in session_ids.chunks(200) {
            let marks: Vec<String> = (0..ids.len()).map(|i| format!("${}", i + 3)).collect();
            let sql = format!(
                "UPDATE sessions SET lease_expires_us = $1 WHERE owner_id = $2 AND status = 'open' \
                 AND session_id IN ({})",
                marks.join(", ")
            );
            let mut q = sqlx::query(sqlx::AssertSqlSafe(sql))
                .bind(until)
                .bind(self.owner());
            for id in ids {
                q = q.bind(id);
            }
            renewed += q.execute(&self.pool).await?.rows_affected();
        }
        Ok(renewed)
    }

    /// Marks every session this server held open as interrupted (of all
    /// tenants): at start, after a crash, they are resumable at once.
    pub async fn interrupt_owned(&self) -> Result<u64> {
        if self.owner().is_empty() {
            return Ok(0);
        }
        let done = sqlx::query(
            "UPDATE sessions SET status = 'interrupted', ended_at_us = $1, owner_id = '', \
             lease_expires_us = 0 WHERE owner_id = $2 AND status = 'open'",
        )
        .bind(now_us())
        .bind(self.owner())
        .execute(&self.pool)
        .await?;
        Ok(done.rows_affected())
    }

    /// Reopens an interrupted session (or an open one whose lease has
    /// expired) for a resuming stream, under this server's lease, with its
    /// audit row in the same transaction; `false` (and nothing written) if
    /// it is not, or no longer, resumable.
    pub async fn reopen_session(
        &self,
        session_id: &str,
        audit: Option<&AuditEvent>,
    ) -> Result<bool> {
        let mut tx = self.pool.begin().await?;
        let now = now_us();
        let done = sqlx::query(
            "UPDATE sessions SET status = 'open', ended_at_us = NULL, owner_id = $3, \
             lease_expires_us = $4 WHERE tenant_id = $1 AND session_id = $2 \
             AND (status = 'interrupted' OR (status = 'open' AND lease_expires_us < $5)) \
             AND frames_expired_at_us IS NULL",
        )
        .bind(&self.tenant)
        .bind(session_id)
        .bind(self.owner())
        .bind(now + self.lease_us())
        .bind(now)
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
        let row = sqlx::query(select_sessions!(
            "WHERE tenant_id = $1 AND session_id = $2",
            kept!("sessions")
        ))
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
             AND (started_at_us < $3 OR (started_at_us = $3 AND session_id < $4))",
            kept!("sessions"),
            " ORDER BY started_at_us DESC, session_id DESC LIMIT $5"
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

pub(super) fn session_from_row(r: &AnyRow) -> Result<SessionRecord> {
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
    let lease_expires_us: i64 = r.try_get(11)?;
    // An open session whose server stopped renewing its lease is
    // interrupted: it ended when its lease did.
    let expired = status == SessionStatus::Open && lease_expires_us < now_us();
    let ended_at_us: Option<i64> = r.try_get(6)?;
    Ok(SessionRecord {
        session_id: session_id.clone(),
        patient_id: r.try_get(1)?,
        calibration_id: r.try_get(2)?,
        label: r.try_get(3)?,
        status: if expired {
            SessionStatus::Interrupted
        } else {
            status
        },
        started_at_us: r.try_get(5)?,
        ended_at_us: if expired {
            Some(lease_expires_us)
        } else {
            ended_at_us
        },
        lease_expires_us: if status == SessionStatus::Open && !expired {
            lease_expires_us
        } else {
            0
        },
        frames_expired_at_us: r.try_get(12)?,
        state,
    })
}
