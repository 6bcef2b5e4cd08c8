//! gaitq's integration tests: one binary, one module per area.

mod app;
mod cli;
mod cluster;
mod errors;
mod faults;
mod formats;
mod gait;
mod invariance;
mod metrics;
mod phi;
mod security;
mod service;
mod storage;
mod support;
mod tools;
mod traces;
mod walking;
mod web;
