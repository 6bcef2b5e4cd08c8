//! The audit log: one row per call on patient data, append-only (the
//! migrations' triggers refuse UPDATE and DELETE). Writes are audited in
//! the data's own transaction (see the `audit` arguments of the other
//! files); everything else through [`Store::append_audit`].

use super::{Result, StorageError, Store};
use crate::model::ActorKind;
use sqlx::Row;
use sqlx::any::AnyRow;

/// What a call did, as FHIR AuditEvent.action has it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Action {
    Create,
    Read,
    Update,
    Execute,
    Delete,
}

impl Action {
    pub const fn as_str(self) -> &'static str {
        match self {
            Action::Create => "create",
            Action::Read => "read",
            Action::Update => "update",
            Action::Execute => "execute",
            Action::Delete => "delete",
        }
    }

    fn parse(s: &str) -> Option<Action> {
        [
            Action::Create,
            Action::Read,
            Action::Update,
            Action::Execute,
            Action::Delete,
        ]
        .into_iter()
        .find(|a| a.as_str() == s)
    }
}

/// One audited call.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct AuditEvent {
    /// The caller's clinic; empty when the caller was not authenticated.
    pub tenant_id: String,
    pub event_id: String,
    pub recorded_at_us: i64,
    pub actor_kind: ActorKind,
    /// The token's `sub` or the certificate's SPIFFE id.
    pub actor_id: String,
    pub client_addr: String,
    pub rpc: String,
    pub action: Action,
    pub patient_id: String,
    pub session_id: String,
    pub calibration_id: String,
    /// The gRPC status code of the call (0 = OK).
    pub outcome: i32,
    /// Why the call was refused, or a stream's counts when it closed.
    pub reason: String,
}

/// Which events to list.
#[derive(Clone, Debug, Default)]
pub struct AuditFilter {
    /// Only this patient's (empty: all).
    pub patient_id: String,
    /// Recorded at or after (µs since the epoch).
    pub since_us: Option<i64>,
    /// Recorded before.
    pub until_us: Option<i64>,
}

/// Where a page of audit events starts: after this (time, id), newest first.
pub type AuditCursor = (i64, String);

const COLUMNS: &str = "tenant_id, event_id, recorded_at_us, actor_kind, actor_id, client_addr, rpc, \
     action, patient_id, session_id, calibration_id, outcome, reason";

/// Inserts `e` on `conn` (a transaction's, or the pool's).
pub(super) async fn insert(conn: &mut sqlx::AnyConnection, e: &AuditEvent) -> Result<()> {
    sqlx::query(sqlx::AssertSqlSafe(format!(
        "INSERT INTO audit_events ({COLUMNS}) VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13)"
    )))
    .bind(&e.tenant_id)
    .bind(&e.event_id)
    .bind(e.recorded_at_us)
    .bind(e.actor_kind.as_str())
    .bind(&e.actor_id)
    .bind(&e.client_addr)
    .bind(&e.rpc)
    .bind(e.action.as_str())
    .bind(&e.patient_id)
    .bind(&e.session_id)
    .bind(&e.calibration_id)
    .bind(i64::from(e.outcome))
    .bind(&e.reason)
    .execute(conn)
    .await?;
    Ok(())
}

impl Store {
    /// Appends one event on its own.
    pub async fn append_audit(&self, e: &AuditEvent) -> Result<()> {
        let mut conn = self.pool.acquire().await?;
        insert(&mut conn, e).await
    }

    /// This tenant's events, newest first, `limit` at most, after `cursor`.
    pub async fn list_audit(
        &self,
        filter: &AuditFilter,
        limit: i64,
        cursor: Option<&AuditCursor>,
    ) -> Result<Vec<AuditEvent>> {
        let (t, id) = cursor
            .cloned()
            .unwrap_or((i64::MAX, "\u{10FFFF}".to_owned()));
        let rows = sqlx::query(sqlx::AssertSqlSafe(format!(
            "SELECT {COLUMNS} FROM audit_events WHERE tenant_id = $1 \
             AND ($2 = '' OR patient_id = $2) AND recorded_at_us >= $3 AND recorded_at_us < $4 \
             AND (recorded_at_us < $5 OR (recorded_at_us = $5 AND event_id < $6)) \
             ORDER BY recorded_at_us DESC, event_id DESC LIMIT $7"
        )))
        .bind(&self.tenant)
        .bind(&filter.patient_id)
        .bind(filter.since_us.unwrap_or(i64::MIN))
        .bind(filter.until_us.unwrap_or(i64::MAX))
        .bind(t)
        .bind(id)
        .bind(limit)
        .fetch_all(&self.pool)
        .await?;
        rows.iter().map(audit_from_row).collect()
    }
}

fn audit_from_row(r: &AnyRow) -> Result<AuditEvent> {
    let action: String = r.try_get(7)?;
    let event_id: String = r.try_get(1)?;
    let actor_kind: String = r.try_get(3)?;
    Ok(AuditEvent {
        tenant_id: r.try_get(0)?,
        recorded_at_us: r.try_get(2)?,
        actor_kind: ActorKind::parse(&actor_kind).ok_or_else(|| StorageError::Corrupt {
            what: "audit event",
            id: event_id.clone(),
            reason: format!("unknown actor kind `{actor_kind}`"),
        })?,
        actor_id: r.try_get(4)?,
        client_addr: r.try_get(5)?,
        rpc: r.try_get(6)?,
        action: Action::parse(&action).ok_or_else(|| StorageError::Corrupt {
            what: "audit event",
            id: event_id.clone(),
            reason: format!("unknown action `{action}`"),
        })?,
        patient_id: r.try_get(8)?,
        session_id: r.try_get(9)?,
        calibration_id: r.try_get(10)?,
        outcome: r.try_get::<i64, _>(11)? as i32,
        reason: r.try_get(12)?,
        event_id,
    })
}
