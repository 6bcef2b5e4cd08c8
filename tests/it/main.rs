//! gaitq's integration tests: one module per area; the helpers both test
//! binaries share are the `common` crate (`tests/common/`).

mod cli;
mod cluster;
mod errors;
mod exercises;
mod faults;
mod fhir;
mod formats;
mod gait;
mod invariance;
mod metrics;
mod phi;
mod process;
mod progress;
mod retention;
mod security;
mod service;
mod storage;
mod tools;
mod traces;
mod walking;
mod watch;
mod web;
