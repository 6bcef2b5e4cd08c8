-- The audit log: who did what to which patient's data, and how it ended.
-- Append-only: an UPDATE or a DELETE fails (the triggers below).
CREATE TABLE audit_events (
    tenant_id      TEXT    NOT NULL, -- '' when the caller was not authenticated
    event_id       TEXT    NOT NULL,
    recorded_at_us INTEGER NOT NULL,
    actor_kind     TEXT    NOT NULL, -- token, certificate, anonymous, none
    actor_id       TEXT    NOT NULL, -- the token's sub or the certificate's SPIFFE id
    client_addr    TEXT    NOT NULL,
    rpc            TEXT    NOT NULL,
    action         TEXT    NOT NULL CHECK (action IN ('create', 'read', 'update', 'execute')),
    patient_id     TEXT    NOT NULL,
    session_id     TEXT    NOT NULL,
    calibration_id TEXT    NOT NULL,
    outcome        INTEGER NOT NULL, -- the gRPC status code, 0 = OK
    reason         TEXT    NOT NULL, -- why it was refused, or counts on a stream's close
    PRIMARY KEY (tenant_id, event_id)
);

CREATE INDEX audit_events_by_patient ON audit_events (tenant_id, patient_id, recorded_at_us);
CREATE INDEX audit_events_by_time ON audit_events (tenant_id, recorded_at_us, event_id);

CREATE TRIGGER audit_events_no_update BEFORE UPDATE ON audit_events
BEGIN
    SELECT RAISE(ABORT, 'audit_events is append-only');
END;

CREATE TRIGGER audit_events_no_delete BEFORE DELETE ON audit_events
BEGIN
    SELECT RAISE(ABORT, 'audit_events is append-only');
END;
