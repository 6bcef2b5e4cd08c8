//! Retention: the stored frames of sessions that ended long ago are let
//! go, a small batch per transaction; their summaries, gait figures and
//! progress stay. A server-wide policy, so across every clinic (like
//! `servers`, not confined to the store's tenant), run by one server at
//! a time under the `jobs` table's lease.

use super::frames::{CHUNKS_PER_DELETE, deleted_frames};
use super::{Backend, Result, Store};

/// What one run let go.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Expired {
    pub sessions: u64,
    pub frames: u64,
}

impl Store {
    /// Takes or renews the lease on job `name` until `until_us`; `false`
    /// while another server holds it.
    pub async fn take_job(&self, name: &str, now_us: i64, until_us: i64) -> Result<bool> {
        let done = sqlx::query(
            "INSERT INTO jobs (name, owner_id, lease_expires_us) VALUES ($1, $2, $3) \
             ON CONFLICT (name) DO UPDATE SET owner_id = $2, lease_expires_us = $3 \
             WHERE jobs.owner_id = $2 OR jobs.lease_expires_us < $4",
        )
        .bind(name)
        .bind(self.owner())
        .bind(until_us)
        .bind(now_us)
        .execute(&self.pool)
        .await?;
        Ok(done.rows_affected() == 1)
    }

    /// Lets go of job `name`'s lease, if this server holds it.
    pub async fn release_job(&self, name: &str) -> Result<()> {
        sqlx::query("UPDATE jobs SET lease_expires_us = 0 WHERE name = $1 AND owner_id = $2")
            .bind(name)
            .bind(self.owner())
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    /// Marks every session that ended before `cutoff_us` (or an open one
    /// that started before it and whose server died: its lease, which
    /// runs on the system's clock, has run out) and still has its
    /// frames as expired (from then on its frames are not served, nor is
    /// it resumed), so that the batches below may delete them; how many.
    pub async fn expire_sessions(&self, cutoff_us: i64, now_us: i64) -> Result<u64> {
        let done = sqlx::query(
            "UPDATE sessions SET frames_expired_at_us = $2 WHERE frames_expired_at_us IS NULL \
             AND ((status <> 'open' AND ended_at_us < $1) \
             OR (status = 'open' AND started_at_us < $1 AND lease_expires_us < $3))",
        )
        .bind(cutoff_us)
        .bind(now_us)
        .bind(crate::sys::clock::now_us())
        .execute(&self.pool)
        .await?;
        Ok(done.rows_affected())
    }

    /// Deletes up to a batch of expired sessions' frames; how many frames
    /// (0: none left).
    pub async fn delete_expired_frames(&self) -> Result<u64> {
        let rows = sqlx::query(
            "DELETE FROM session_frames WHERE (tenant_id, session_id, first_seq) IN ( \
             SELECT f.tenant_id, f.session_id, f.first_seq FROM session_frames f \
             JOIN sessions s ON s.tenant_id = f.tenant_id AND s.session_id = f.session_id \
             WHERE s.frames_expired_at_us IS NOT NULL LIMIT $1) RETURNING frame_count",
        )
        .bind(CHUNKS_PER_DELETE)
        .fetch_all(&self.pool)
        .await?;
        deleted_frames(&rows)
    }

    /// SQLite: gives the pages that deletions freed back to the file
    /// system (a database gaitq created has `auto_vacuum = INCREMENTAL`;
    /// an older one keeps them for reuse until a `VACUUM`). PostgreSQL's
    /// autovacuum does this by itself.
    pub async fn give_back_space(&self) -> Result<()> {
        if self.backend == Backend::Sqlite {
            sqlx::query("PRAGMA incremental_vacuum")
                .execute(&self.pool)
                .await?;
        }
        Ok(())
    }
}
