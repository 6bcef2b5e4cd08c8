//! The audit log on the wire.

use crate::grpc::pb;
use crate::storage::AuditEvent;
use crate::sys::clock::rfc3339;

/// An audit row on the wire.
pub fn audit_event(e: &AuditEvent) -> pb::AuditEvent {
    pb::AuditEvent {
        event_id: e.event_id.clone(),
        recorded_at: rfc3339(e.recorded_at_us),
        actor_kind: e.actor_kind.as_str().to_owned(),
        actor_id: e.actor_id.clone(),
        client_addr: e.client_addr.clone(),
        rpc: e.rpc.clone(),
        action: e.action.as_str().to_owned(),
        patient_id: e.patient_id.clone(),
        session_id: e.session_id.clone(),
        calibration_id: e.calibration_id.clone(),
        outcome: e.outcome,
        reason: e.reason.clone(),
    }
}
