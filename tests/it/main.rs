//! gaitq's integration tests: one binary, one module per area.

mod cli;
mod invariance;
mod support;
