//! Where the servers are: each one's advertised address and heartbeat, and
//! which server holds a live session (its lease's owner). Read by a server
//! that relays a watch of a session streaming elsewhere.

use super::{Result, Store};
use crate::sys::clock::now_us;
use sqlx::Row;

impl Store {
    /// This server (the lease's owner) is at `address` now.
    pub async fn heartbeat(&self, address: &str) -> Result<()> {
        sqlx::query(
            "INSERT INTO servers (server_id, address, heartbeat_us) VALUES ($1, $2, $3) \
             ON CONFLICT (server_id) DO UPDATE SET address = $2, heartbeat_us = $3",
        )
        .bind(self.owner())
        .bind(address)
        .bind(now_us())
        .execute(&self.pool)
        .await?;
        Ok(())
    }

    /// A server's advertised address and last heartbeat (µs since the
    /// epoch).
    pub async fn server_address(&self, server_id: &str) -> Result<Option<(String, i64)>> {
        let row = sqlx::query("SELECT address, heartbeat_us FROM servers WHERE server_id = $1")
            .bind(server_id)
            .fetch_optional(&self.pool)
            .await?;
        row.map(|r| Ok((r.try_get(0)?, r.try_get(1)?))).transpose()
    }

    /// The server streaming session `session_id` now: the owner of an open
    /// session whose lease has not expired.
    pub async fn session_owner(&self, session_id: &str) -> Result<Option<String>> {
        let row = sqlx::query(
            "SELECT owner_id FROM sessions WHERE tenant_id = $1 AND session_id = $2 \
             AND status = 'open' AND lease_expires_us >= $3",
        )
        .bind(&self.tenant)
        .bind(session_id)
        .bind(now_us())
        .fetch_optional(&self.pool)
        .await?;
        row.map(|r| r.try_get(0)).transpose().map_err(Into::into)
    }

    /// This server's id (the leases' owner).
    pub fn server_id(&self) -> &str {
        self.owner()
    }
}
