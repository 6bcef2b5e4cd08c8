-- A session's accepted frames in chunks (see src/storage/frames.rs).
CREATE TABLE session_frames (
    tenant_id   TEXT    NOT NULL,
    session_id  TEXT    NOT NULL,
    first_seq   INTEGER NOT NULL,
    frame_count INTEGER NOT NULL,
    data        BLOB    NOT NULL,
    PRIMARY KEY (tenant_id, session_id, first_seq),
    FOREIGN KEY (tenant_id, session_id) REFERENCES sessions (tenant_id, session_id)
);
