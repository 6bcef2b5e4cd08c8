-- Erasure: a patient being erased is marked first (every read of it is then
-- NOT_FOUND), its rows deleted after; the audit log keeps its rows and an
-- erasure row with the new action 'delete'.
ALTER TABLE patients ADD COLUMN erasing_since_us BIGINT;
ALTER TABLE audit_events DROP CONSTRAINT audit_events_action_check;
ALTER TABLE audit_events ADD CONSTRAINT audit_events_action_check
    CHECK (action IN ('create', 'read', 'update', 'execute', 'delete'));
CREATE INDEX audit_events_erasures ON audit_events (tenant_id, patient_id) WHERE action = 'delete';

-- Retention: when a session's stored frames were let go (its summary stays).
ALTER TABLE sessions ADD COLUMN frames_expired_at_us BIGINT;

-- Background jobs that one server at a time runs (retention), under a lease.
CREATE TABLE jobs (
    name TEXT PRIMARY KEY,
    owner_id TEXT NOT NULL,
    lease_expires_us BIGINT NOT NULL
);
