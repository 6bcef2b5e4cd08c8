-- Patients, immutable versioned calibrations and sessions. Every key starts
-- with tenant_id (the clinic), so that one database can serve many.
CREATE TABLE patients (
    tenant_id     TEXT    NOT NULL,
    patient_id    TEXT    NOT NULL,
    created_at_us INTEGER NOT NULL,
    PRIMARY KEY (tenant_id, patient_id)
);

CREATE TABLE calibrations (
    tenant_id      TEXT    NOT NULL,
    calibration_id TEXT    NOT NULL,
    patient_id     TEXT    NOT NULL,
    version        INTEGER NOT NULL,
    created_at_us  INTEGER NOT NULL,
    method         TEXT    NOT NULL,
    body           TEXT    NOT NULL, -- JSON: q_SB, heading, quality, warnings, options
    PRIMARY KEY (tenant_id, calibration_id),
    UNIQUE (tenant_id, patient_id, version),
    FOREIGN KEY (tenant_id, patient_id) REFERENCES patients (tenant_id, patient_id)
);

CREATE TABLE sessions (
    tenant_id        TEXT    NOT NULL,
    session_id       TEXT    NOT NULL,
    patient_id       TEXT    NOT NULL,
    calibration_id   TEXT    NOT NULL,
    label            TEXT    NOT NULL,
    status           TEXT    NOT NULL CHECK (status IN ('open', 'completed', 'interrupted')),
    started_at_us    INTEGER NOT NULL,
    ended_at_us      INTEGER,
    frames_accepted  INTEGER NOT NULL,
    frames_rejected  INTEGER NOT NULL,
    frames_duplicate INTEGER NOT NULL,
    state            TEXT    NOT NULL, -- JSON: accepted seq ranges, angle statistics
    PRIMARY KEY (tenant_id, session_id),
    FOREIGN KEY (tenant_id, patient_id) REFERENCES patients (tenant_id, patient_id),
    FOREIGN KEY (tenant_id, calibration_id) REFERENCES calibrations (tenant_id, calibration_id)
);

CREATE INDEX sessions_by_patient ON sessions (tenant_id, patient_id, started_at_us, session_id);
