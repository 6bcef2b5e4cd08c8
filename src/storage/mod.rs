//! Persistence: patients, immutable versioned calibrations, sessions.
//!
//! One code path for SQLite and PostgreSQL through sqlx's `Any` driver
//! (`$N` placeholders work in both), with the migrations of
//! `migrations/sqlite` or `migrations/postgres`. Every row is keyed by a
//! tenant (clinic) first; a `Store` works inside one tenant.

mod checkpoints;
mod frames;
mod records;

pub use checkpoints::{CheckpointResult, CheckpointWriter, PendingCheckpoint};
pub use frames::{FRAME_BYTES, StoredFrame};

pub use records::{SessionRecord, SessionStatus, StoredCalibration};

use crate::clock::now_us;
use records::{CalibrationBody, SessionBody};
use sqlx::any::{AnyPoolOptions, AnyRow};
use sqlx::{AnyPool, Row};
use std::fmt;
use std::time::Duration;

/// Tenant used until multi-tenant authentication exists.
pub const DEFAULT_TENANT: &str = "default";

#[derive(Debug, thiserror::Error)]
pub enum StorageError {
    #[error("database error: {0}")]
    Database(#[from] sqlx::Error),
    #[error("migration failed: {0}")]
    Migrate(#[from] sqlx::migrate::MigrateError),
    #[error("unsupported database URL `{0}`: use sqlite://PATH, sqlite::memory: or postgres://…")]
    UnsupportedUrl(String),
    #[error("stored {what} {id} cannot be read: {reason}")]
    Corrupt {
        what: &'static str,
        id: String,
        reason: String,
    },
    #[error("{what} was not saved: {reason}")]
    NotSaved { what: String, reason: String },
}

/// `SELECT` of every calibration column, then the rest of the query (the
/// SQL stays a literal, as sqlx asks).
macro_rules! select_calibrations {
    ($rest:literal) => {
        concat!(
            "SELECT calibration_id, patient_id, version, created_at_us, body FROM calibrations ",
            $rest
        )
    };
}

macro_rules! select_sessions {
    ($rest:literal) => {
        concat!(
            "SELECT session_id, patient_id, calibration_id, label, status, started_at_us, ended_at_us, \
             frames_accepted, frames_rejected, frames_duplicate, state FROM sessions ",
            $rest
        )
    };
}

type Result<T, E = StorageError> = std::result::Result<T, E>;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Backend {
    Sqlite,
    Postgres,
}

/// A database URL; its password never prints.
#[derive(Clone, PartialEq, Eq)]
pub struct DatabaseUrl(String);

impl DatabaseUrl {
    pub fn new(url: impl Into<String>) -> DatabaseUrl {
        DatabaseUrl(url.into())
    }

    pub fn expose(&self) -> &str {
        &self.0
    }

    pub fn backend(&self) -> Option<Backend> {
        if self.0.starts_with("sqlite:") {
            Some(Backend::Sqlite)
        } else if self.0.starts_with("postgres://") || self.0.starts_with("postgresql://") {
            Some(Backend::Postgres)
        } else {
            None
        }
    }
}

impl fmt::Display for DatabaseUrl {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // scheme://user:password@host → scheme://user:***@host
        match (self.0.find("://"), self.0.rfind('@')) {
            (Some(s), Some(at)) if at > s => {
                let userinfo = &self.0[s + 3..at];
                match userinfo.find(':') {
                    Some(c) => write!(
                        f,
                        "{}{}:***{}",
                        &self.0[..s + 3],
                        &userinfo[..c],
                        &self.0[at..]
                    ),
                    None => f.write_str(&self.0),
                }
            }
            _ => f.write_str(&self.0),
        }
    }
}

impl fmt::Debug for DatabaseUrl {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "DatabaseUrl({self})")
    }
}

impl std::str::FromStr for DatabaseUrl {
    type Err = StorageError;
    fn from_str(s: &str) -> Result<Self> {
        let url = DatabaseUrl::new(s);
        url.backend()
            .ok_or_else(|| StorageError::UnsupportedUrl(url.to_string()))?;
        Ok(url)
    }
}

/// A page position: everything strictly after it (in list order).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Cursor {
    Version(i64),
    Started(i64, String),
}

#[derive(Clone, Debug)]
pub struct Store {
    pool: AnyPool,
    backend: Backend,
    tenant: String,
}

impl Store {
    /// Connects (creating a SQLite file if needed). Does not migrate.
    #[tracing::instrument(skip_all, fields(database = %url))]
    pub async fn connect(url: &DatabaseUrl) -> Result<Store> {
        sqlx::any::install_default_drivers();
        let backend = url
            .backend()
            .ok_or_else(|| StorageError::UnsupportedUrl(url.to_string()))?;
        let raw = url.expose();
        let pool = match backend {
            Backend::Sqlite if raw.contains(":memory:") || raw.contains("mode=memory") => {
                // One connection that never expires: the database lives in it.
                AnyPoolOptions::new()
                    .min_connections(1)
                    .max_connections(1)
                    .idle_timeout(None)
                    .max_lifetime(None)
                    .after_connect(|conn, _| Box::pin(async move { sqlite_pragmas(conn).await }))
                    .connect(raw)
                    .await?
            }
            Backend::Sqlite => {
                let url = if raw.contains("mode=") {
                    raw.to_owned()
                } else if raw.contains('?') {
                    format!("{raw}&mode=rwc")
                } else {
                    format!("{raw}?mode=rwc")
                };
                AnyPoolOptions::new()
                    .max_connections(4)
                    .after_connect(|conn, _| {
                        Box::pin(async move {
                            sqlx::query("PRAGMA journal_mode = WAL")
                                .execute(&mut *conn)
                                .await?;
                            sqlx::query("PRAGMA synchronous = NORMAL")
                                .execute(&mut *conn)
                                .await?;
                            sqlite_pragmas(conn).await
                        })
                    })
                    .connect(&url)
                    .await?
            }
            Backend::Postgres => {
                AnyPoolOptions::new()
                    .max_connections(8)
                    .acquire_timeout(Duration::from_secs(10))
                    .connect(raw)
                    .await?
            }
        };
        Ok(Store {
            pool,
            backend,
            tenant: DEFAULT_TENANT.to_owned(),
        })
    }

    /// The same database, seen as another tenant.
    pub fn for_tenant(&self, tenant: impl Into<String>) -> Store {
        Store {
            tenant: tenant.into(),
            ..self.clone()
        }
    }

    pub fn backend(&self) -> Backend {
        self.backend
    }

    pub async fn migrate(&self) -> Result<()> {
        match self.backend {
            Backend::Sqlite => {
                sqlx::migrate!("./migrations/sqlite")
                    .run(&self.pool)
                    .await?
            }
            Backend::Postgres => {
                sqlx::migrate!("./migrations/postgres")
                    .run(&self.pool)
                    .await?
            }
        }
        Ok(())
    }

    pub async fn close(&self) {
        self.pool.close().await;
    }

    /// Registers a patient (idempotent); returns its creation time.
    #[tracing::instrument(skip(self))]
    pub async fn register_patient(&self, patient_id: &str) -> Result<i64> {
        sqlx::query(
            "INSERT INTO patients (tenant_id, patient_id, created_at_us) VALUES ($1, $2, $3) \
             ON CONFLICT (tenant_id, patient_id) DO NOTHING",
        )
        .bind(&self.tenant)
        .bind(patient_id)
        .bind(now_us())
        .execute(&self.pool)
        .await?;
        let row = sqlx::query(
            "SELECT created_at_us FROM patients WHERE tenant_id = $1 AND patient_id = $2",
        )
        .bind(&self.tenant)
        .bind(patient_id)
        .fetch_one(&self.pool)
        .await?;
        Ok(row.try_get(0)?)
    }

    pub async fn patient_exists(&self, patient_id: &str) -> Result<bool> {
        let row =
            sqlx::query("SELECT COUNT(*) FROM patients WHERE tenant_id = $1 AND patient_id = $2")
                .bind(&self.tenant)
                .bind(patient_id)
                .fetch_one(&self.pool)
                .await?;
        Ok(row.try_get::<i64, _>(0)? > 0)
    }

    /// Stores a new calibration as the patient's next version, registering
    /// the patient if needed, in one transaction.
    #[tracing::instrument(skip(self, calibration))]
    pub async fn insert_calibration(
        &self,
        patient_id: &str,
        calibration: crate::kinematics::Calibration,
        stillness_limit_deg: f64,
        frames_rejected: u64,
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
            "WHERE tenant_id = $1 AND calibration_id = $2"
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
            "WHERE tenant_id = $1 AND patient_id = $2 AND version < $3 ORDER BY version DESC LIMIT $4"
        ))
        .bind(&self.tenant)
        .bind(patient_id)
        .bind(before)
        .bind(limit)
        .fetch_all(&self.pool)
        .await?;
        rows.iter().map(calibration_from_row).collect()
    }

    /// Creates a session row (status open).
    #[tracing::instrument(skip(self, s), fields(session_id = %s.session_id, patient_id = %s.patient_id))]
    pub async fn create_session(&self, s: &SessionRecord) -> Result<()> {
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
        .execute(&self.pool)
        .await?;
        Ok(())
    }

    /// Saves a session's status, counts and statistics.
    pub async fn save_session(&self, s: &SessionRecord) -> Result<()> {
        self.save_session_with_frames(s, &[]).await
    }

    /// Saves a session together with newly accepted frames, in one
    /// transaction: the counts never run ahead of the stored frames.
    #[tracing::instrument(skip(self, s, frames), fields(session_id = %s.session_id, status = s.status.as_str(), frames = frames.len()))]
    pub async fn save_session_with_frames(
        &self,
        s: &SessionRecord,
        frames: &[StoredFrame],
    ) -> Result<()> {
        self.save_sessions_with_frames(&[(s, frames)]).await
    }

    /// Saves several sessions, each with its newly accepted frames, in one
    /// transaction: all of them or none.
    pub async fn save_sessions_with_frames(
        &self,
        sessions: &[(&SessionRecord, &[StoredFrame])],
    ) -> Result<()> {
        let mut tx = self.pool.begin().await?;
        let mut data = Vec::new();
        for (s, frames) in sessions {
            if let Some(first) = frames.first() {
                data.clear();
                data.reserve(frames.len() * FRAME_BYTES);
                for f in *frames {
                    f.encode(&mut data);
                }
                sqlx::query(
                    "INSERT INTO session_frames (tenant_id, session_id, first_seq, frame_count, data) VALUES ($1, $2, $3, $4, $5)",
                )
                .bind(&self.tenant)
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
            .bind(&self.tenant)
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
        tx.commit().await?;
        Ok(())
    }

    /// Every stored frame of a session, in `seq` order.
    pub async fn load_frames(&self, session_id: &str) -> Result<Vec<StoredFrame>> {
        self.load_frames_tail(session_id, usize::MAX).await
    }

    /// The last whole chunks of a session holding at least `at_least`
    /// frames (all of them if fewer), in `seq` order.
    pub async fn load_frames_tail(
        &self,
        session_id: &str,
        at_least: usize,
    ) -> Result<Vec<StoredFrame>> {
        let counts = sqlx::query(
            "SELECT first_seq, frame_count FROM session_frames WHERE tenant_id = $1 AND session_id = $2 ORDER BY first_seq DESC",
        )
        .bind(&self.tenant)
        .bind(session_id)
        .fetch_all(&self.pool)
        .await?;
        let (mut from, mut total) = (i64::MIN, 0usize);
        for r in &counts {
            if total >= at_least {
                break;
            }
            from = r.try_get(0)?;
            total += r.try_get::<i64, _>(1)?.max(0) as usize;
        }
        let rows = sqlx::query(
            "SELECT data FROM session_frames WHERE tenant_id = $1 AND session_id = $2 AND first_seq >= $3 ORDER BY first_seq",
        )
        .bind(&self.tenant)
        .bind(session_id)
        .bind(from)
        .fetch_all(&self.pool)
        .await?;
        let mut out = Vec::with_capacity(total);
        for r in rows {
            let data: Vec<u8> = r.try_get(0)?;
            out.extend(
                StoredFrame::decode_all(&data).ok_or_else(|| StorageError::Corrupt {
                    what: "session frames",
                    id: session_id.to_owned(),
                    reason: format!("{} bytes is not a whole number of frames", data.len()),
                })?,
            );
        }
        Ok(out)
    }

    /// Reopens an interrupted session for a resuming stream; `false` if it
    /// is not (or no longer) interrupted.
    pub async fn reopen_session(&self, session_id: &str) -> Result<bool> {
        let done = sqlx::query(
            "UPDATE sessions SET status = 'open', ended_at_us = NULL \
             WHERE tenant_id = $1 AND session_id = $2 AND status = 'interrupted'",
        )
        .bind(&self.tenant)
        .bind(session_id)
        .execute(&self.pool)
        .await?;
        Ok(done.rows_affected() == 1)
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

/// How sqlx names the thread each SQLite connection runs on ("sqlx-sqlite-worker-N",
/// truncated by Linux to 15 bytes).
pub const SQLITE_WORKER_THREAD: &str = "sqlx-sqlite-wor";

/// Set up each new SQLite connection: foreign keys on, and its worker
/// thread (with any other) at background priority, so that writes never
/// hold up the thread that answers streams (see [`crate::priority`]).
async fn sqlite_pragmas(conn: &mut sqlx::AnyConnection) -> Result<(), sqlx::Error> {
    sqlx::query("PRAGMA foreign_keys = ON")
        .execute(&mut *conn)
        .await?;
    crate::priority::lower_threads_named(SQLITE_WORKER_THREAD);
    Ok(())
}

fn is_conflict(e: &sqlx::Error) -> bool {
    match e {
        sqlx::Error::Database(d) => {
            d.is_unique_violation()
                || d.message().contains("database is locked")
                || d.code().as_deref() == Some("40001")
        }
        _ => false,
    }
}

fn state_json(s: &crate::session::SessionState) -> String {
    serde_json::to_string(&SessionBody::new(s)).expect("plain data serializes")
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
