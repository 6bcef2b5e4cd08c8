-- Where each server is: a watcher on one server relays the watch of a
-- session that streams on another (its lease names it) from the address
-- that server advertises here, refreshed while it runs.
CREATE TABLE servers (
    server_id TEXT PRIMARY KEY,
    address TEXT NOT NULL,
    heartbeat_us BIGINT NOT NULL
);
