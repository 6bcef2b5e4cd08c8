//! `gaitq audit export`: a clinic's audit log as JSON lines, read straight
//! from the database (for the clinic's records, or a SIEM).

use super::args::DatabaseArgs;
use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use gaitq::storage::AuditFilter;
use gaitq::sys::clock::{parse_rfc3339, rfc3339};
use std::io::Write;

#[derive(Debug, Subcommand)]
pub enum AuditCommand {
    /// Every audit event of a clinic, oldest first, one JSON object a line.
    Export(ExportArgs),
}

#[derive(Debug, Args)]
pub struct ExportArgs {
    #[command(flatten)]
    pub database: DatabaseArgs,
    /// The clinic.
    #[arg(long)]
    pub tenant: String,
    /// Only events at or after this RFC 3339 time.
    #[arg(long)]
    pub since: Option<String>,
}

pub fn audit(cmd: AuditCommand) -> Result<()> {
    let AuditCommand::Export(a) = cmd;
    let since_us = match &a.since {
        Some(s) => Some(
            parse_rfc3339(s).with_context(|| format!("--since `{s}` is not an RFC 3339 time"))?,
        ),
        None => None,
    };
    if a.tenant.is_empty() {
        bail!("--tenant must name a clinic");
    }
    gaitq::sys::runtime()?.block_on(async {
        let store = super::serve::open_store(&a.database.database)
            .await?
            .for_tenant(a.tenant.as_str());
        let filter = AuditFilter {
            since_us,
            ..AuditFilter::default()
        };
        // Newest first from the store, a page at a time; written oldest first.
        let mut all = Vec::new();
        let mut cursor = None;
        loop {
            let page = store.list_audit(&filter, 1000, cursor.as_ref()).await?;
            let Some(last) = page.last() else { break };
            cursor = Some((last.recorded_at_us, last.event_id.clone()));
            all.extend(page);
        }
        store.close().await;
        let mut out = std::io::BufWriter::new(std::io::stdout().lock());
        for e in all.iter().rev() {
            let line = serde_json::json!({
                "event_id": e.event_id, "recorded_at": rfc3339(e.recorded_at_us), "tenant": e.tenant_id,
                "actor_kind": e.actor_kind.as_str(), "actor_id": e.actor_id, "client_addr": e.client_addr,
                "rpc": e.rpc, "action": e.action.as_str(), "patient_id": e.patient_id,
                "session_id": e.session_id, "calibration_id": e.calibration_id,
                "outcome": e.outcome, "reason": e.reason,
            });
            writeln!(out, "{line}")?;
        }
        out.flush()?;
        anyhow::Ok(())
    })
}
