//! Persistence: patients, immutable versioned calibrations, sessions.
//!
//! One code path for SQLite and PostgreSQL through sqlx's `Any` driver
//! (`$N` placeholders work in both), with the migrations of
//! `migrations/sqlite` or `migrations/postgres`. Every row is keyed by a
//! tenant (clinic) first; a `Store` works inside one tenant.

/// A condition on a row of `$t` (a table or alias with `tenant_id` and
/// `patient_id`): its patient is not being erased. Every read of patient
/// data has it, so an erasure's first step makes the patient NOT_FOUND.
macro_rules! kept {
    ($t:literal) => {
        concat!(
            " AND NOT EXISTS (SELECT 1 FROM patients erasing WHERE erasing.tenant_id = ",
            $t,
            ".tenant_id AND erasing.patient_id = ",
            $t,
            ".patient_id AND erasing.erasing_since_us IS NOT NULL)"
        )
    };
}

/// The session columns in `sessions::session_from_row`'s order, each
/// after `$p` (a table alias and its dot, or nothing): the one list every
/// query of sessions reads.
macro_rules! session_columns {
    ($p:literal) => {
        concat!(
            $p,
            "session_id, ",
            $p,
            "patient_id, ",
            $p,
            "calibration_id, ",
            $p,
            "label, ",
            $p,
            "status, ",
            $p,
            "started_at_us, ",
            $p,
            "ended_at_us, ",
            $p,
            "frames_accepted, ",
            $p,
            "frames_rejected, ",
            $p,
            "frames_duplicate, ",
            $p,
            "state, ",
            $p,
            "lease_expires_us, ",
            $p,
            "frames_expired_at_us"
        )
    };
}

pub mod audit;
mod calibrations;
mod checkpoints;
mod erasure;
mod frames;
mod migrations;
mod patients;
mod progress;
mod records;
mod retention;
mod servers;
mod session_body;
mod sessions;
mod url;

pub use audit::{Action, AuditEvent, AuditFilter};
pub use checkpoints::{CheckpointResult, CheckpointWriter, PendingCheckpoint};
pub use erasure::{Erased, Marked};
pub use frames::{FRAME_BYTES, StoredFrame};
pub use progress::CalibrationQuality;
pub use records::StoredCalibration;
pub use retention::Expired;
pub use url::{Backend, DatabaseUrl};

use sqlx::AnyPool;
use sqlx::any::AnyPoolOptions;
use std::time::Duration;

/// The tenant of a server without authentication.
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
    NotSaved {
        what: String,
        reason: String,
        /// Whether the cause may pass (see [`StorageError::is_retryable`]).
        retryable: bool,
    },
    #[error("session {session_id} is held by another server now")]
    LeaseLost { session_id: String },
    #[error("patient_id: `{patient_id}` {}: an erased id is not registered again", match erased_at_us {
        Some(t) => format!("was erased at {}", crate::sys::clock::rfc3339(*t)),
        None => "is being erased".to_owned(),
    })]
    PatientErased {
        patient_id: String,
        erased_at_us: Option<i64>,
    },
}

impl StorageError {
    /// Whether the failure may pass by itself, so that the same call may
    /// succeed later: the database unreachable or restarting, a pool
    /// timeout, a serialization conflict or deadlock, a busy, read-only,
    /// full or unopenable SQLite file. Anything else is a bug or corrupt
    /// data.
    pub fn is_retryable(&self) -> bool {
        match self {
            StorageError::Database(e) => retryable(e),
            StorageError::Migrate(sqlx::migrate::MigrateError::Execute(e)) => retryable(e),
            StorageError::NotSaved { retryable, .. } => *retryable,
            _ => false,
        }
    }
}

fn retryable(e: &sqlx::Error) -> bool {
    match e {
        sqlx::Error::Io(_)
        | sqlx::Error::Tls(_)
        | sqlx::Error::Protocol(_)
        | sqlx::Error::PoolTimedOut
        | sqlx::Error::PoolClosed
        | sqlx::Error::WorkerCrashed => true,
        sqlx::Error::Database(d) => match d.code().as_deref() {
            // PostgreSQL's SQLSTATE: connection exception, insufficient
            // resources, operator intervention (a shutdown), serialization
            // failure, deadlock, read-only transaction.
            Some(c) if c.len() == 5 => {
                ["08", "53", "57"].iter().any(|p| c.starts_with(p))
                    || ["40001", "40P01", "25006"].contains(&c)
            }
            // SQLite's result codes (an extended code keeps the primary
            // one in its low byte): BUSY, LOCKED, READONLY, IOERR, FULL,
            // CANTOPEN.
            Some(c) => c
                .parse::<i64>()
                .is_ok_and(|n| matches!(n & 0xff, 5 | 6 | 8 | 10 | 13 | 14)),
            None => false,
        },
        _ => false,
    }
}

type Result<T, E = StorageError> = std::result::Result<T, E>;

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
    lease: Lease,
}

/// Who holds the sessions this store opens, and for how long a lease
/// lasts unless renewed.
#[derive(Clone, Debug)]
pub struct Lease {
    /// This server's id (stable across its restarts).
    pub owner: std::sync::Arc<str>,
    pub duration: Duration,
}

impl Default for Lease {
    fn default() -> Self {
        Lease {
            owner: "".into(),
            duration: Duration::from_secs(30),
        }
    }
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
                            // First: a new file's auto_vacuum is set
                            // only before it turns to WAL.
                            sqlite_pragmas(conn).await?;
                            sqlx::query("PRAGMA journal_mode = WAL")
                                .execute(&mut *conn)
                                .await?;
                            sqlx::query("PRAGMA synchronous = NORMAL")
                                .execute(&mut *conn)
                                .await?;
                            Ok(())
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
            lease: Lease::default(),
        })
    }

    /// The same database, seen as another tenant.
    pub fn for_tenant(&self, tenant: impl Into<String>) -> Store {
        Store {
            tenant: tenant.into(),
            ..self.clone()
        }
    }

    /// The pool, for tests that reach under the store.
    #[cfg(test)]
    pub(crate) fn pool(&self) -> &AnyPool {
        &self.pool
    }

    /// The same database, its sessions held under `lease`.
    pub fn with_lease(&self, lease: Lease) -> Store {
        Store {
            lease,
            ..self.clone()
        }
    }

    pub fn lease(&self) -> &Lease {
        &self.lease
    }

    fn owner(&self) -> &str {
        &self.lease.owner
    }

    fn lease_us(&self) -> i64 {
        self.lease.duration.as_micros() as i64
    }

    /// The tenant (clinic) every query of this store is confined to.
    pub fn tenant(&self) -> &str {
        &self.tenant
    }

    pub fn backend(&self) -> Backend {
        self.backend
    }

    pub async fn migrate(&self) -> Result<()> {
        migrations::migrator(self.backend)
            .await?
            .run(&self.pool)
            .await?;
        Ok(())
    }

    pub async fn close(&self) {
        self.pool.close().await;
    }
}

/// How sqlx names the thread each SQLite connection runs on ("sqlx-sqlite-worker-N",
/// truncated by Linux to 15 bytes).
pub const SQLITE_WORKER_THREAD: &str = "sqlx-sqlite-wor";

/// Set up each new SQLite connection: foreign keys on, and its worker
/// thread (with any other) at background priority, so that writes never
/// hold up the thread that answers streams (see [`crate::sys::priority`]).
async fn sqlite_pragmas(conn: &mut sqlx::AnyConnection) -> Result<(), sqlx::Error> {
    // First, so that a connection's worker is at background priority
    // before it does any work.
    crate::sys::priority::lower_threads_named(SQLITE_WORKER_THREAD);
    // Takes effect in a new database (before its first table and its
    // switch to WAL): the pages that retention and erasure free can then
    // be given back to the file system (`PRAGMA incremental_vacuum`,
    // after each retention run).
    sqlx::query("PRAGMA auto_vacuum = INCREMENTAL")
        .execute(&mut *conn)
        .await?;
    sqlx::query("PRAGMA foreign_keys = ON")
        .execute(&mut *conn)
        .await?;
    Ok(())
}

pub(crate) fn is_conflict(e: &sqlx::Error) -> bool {
    match e {
        sqlx::Error::Database(d) => {
            d.is_unique_violation()
                || d.message().contains("database is locked")
                || d.code().as_deref() == Some("40001")
        }
        _ => false,
    }
}
