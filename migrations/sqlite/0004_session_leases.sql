-- A session being streamed is held by one server under a lease: its owner
-- renews it while the stream lives; once it has expired the session counts
-- as interrupted and any server may resume it.
ALTER TABLE sessions ADD COLUMN owner_id TEXT NOT NULL DEFAULT '';
ALTER TABLE sessions ADD COLUMN lease_expires_us INTEGER NOT NULL DEFAULT 0;
CREATE INDEX sessions_by_owner ON sessions (owner_id, status);
