//! What gaitq's two integration-test binaries (`tests/it`, `tests/outage`)
//! share, written once: the server on port 0 with a fresh database
//! ([`app`]), a cuttable TCP proxy ([`proxy`]), the wire side of a test
//! ([`wire`]) and the offline side ([`offline`]).

pub mod app;
pub mod offline;
pub mod proxy;
pub mod wire;
