-- Erasure: a patient being erased is marked first (every read of it is then
-- NOT_FOUND), its rows deleted after; the audit log keeps its rows and an
-- erasure row with the new action 'delete'.
ALTER TABLE patients ADD COLUMN erasing_since_us INTEGER;

-- SQLite cannot alter a CHECK: the audit table is rebuilt around its
-- append-only triggers (dropping a table drops its triggers first, so none
-- fires; they are created again on the new table).
CREATE TABLE audit_events_new (
    tenant_id      TEXT    NOT NULL, -- '' when the caller was not authenticated
    event_id       TEXT    NOT NULL,
    recorded_at_us INTEGER NOT NULL,
    actor_kind     TEXT    NOT NULL, -- token, certificate, anonymous, none
    actor_id       TEXT    NOT NULL, -- the token's sub or the certificate's SPIFFE id
    client_addr    TEXT    NOT NULL,
    rpc            TEXT    NOT NULL,
    action         TEXT    NOT NULL CHECK (action IN ('create', 'read', 'update', 'execute', 'delete')),
    patient_id     TEXT    NOT NULL,
    session_id     TEXT    NOT NULL,
    calibration_id TEXT    NOT NULL,
    outcome        INTEGER NOT NULL, -- the gRPC status code, 0 = OK
    reason         TEXT    NOT NULL, -- why it was refused, or counts on a stream's close
    PRIMARY KEY (tenant_id, event_id)
);
INSERT INTO audit_events_new SELECT tenant_id, event_id, recorded_at_us, actor_kind, actor_id,
    client_addr, rpc, action, patient_id, session_id, calibration_id, outcome, reason
    FROM audit_events;
DROP TABLE audit_events;
ALTER TABLE audit_events_new RENAME TO audit_events;

CREATE INDEX audit_events_by_patient ON audit_events (tenant_id, patient_id, recorded_at_us);
CREATE INDEX audit_events_by_time ON audit_events (tenant_id, recorded_at_us, event_id);
CREATE INDEX audit_events_erasures ON audit_events (tenant_id, patient_id) WHERE action = 'delete';

CREATE TRIGGER audit_events_no_update BEFORE UPDATE ON audit_events
BEGIN
    SELECT RAISE(ABORT, 'audit_events is append-only');
END;

CREATE TRIGGER audit_events_no_delete BEFORE DELETE ON audit_events
BEGIN
    SELECT RAISE(ABORT, 'audit_events is append-only');
END;

-- Retention: when a session's stored frames were let go (its summary stays).
ALTER TABLE sessions ADD COLUMN frames_expired_at_us INTEGER;

-- Background jobs that one server at a time runs (retention), under a lease.
CREATE TABLE jobs (
    name TEXT PRIMARY KEY,
    owner_id TEXT NOT NULL,
    lease_expires_us INTEGER NOT NULL
);
