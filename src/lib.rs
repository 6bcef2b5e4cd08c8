//! gaitq: IMU-to-body alignment and ISB hip, knee and ankle angles from seven
//! IMUs, after Narváez, Árbito and Proaño (see `docs/CONVENTIONS.md`).
//!
//! Layout, lowest layer first (every import runs downward; `ARCHITECTURE.md`):
//! - [`kinematics`]: the pure math core: rotations, calibration, the per-frame solver, gait.
//! - [`sys`]: the clock, the runtime, thread priority, cache hints and metrics.
//! - [`model`]: recordings, angle series, patient ids and import reports (pure data).
//! - [`sim`]: synthetic recordings with known angles, and the goniometer experiment.
//! - [`analysis`]: the offline path: calibrate a recording, solve every frame, compare.
//! - [`formats`]: recording and angle files in and out.
//! - [`report`]: the HTML report and its SVG charts.
//! - [`session`]: a joint-angle session's rules and record (pure, below storage).
//! - [`storage`]: patients, calibrations, sessions and their frames in SQLite or PostgreSQL.
//! - [`live`]: a session's opening or resuming, its live life and its leases.
//! - [`grpc`]: the only code that knows protobuf: `api` (shared), `server`, `client`.
//! - [`devtools`]: throwaway certificates and tokens for development and tests.
#![deny(unsafe_code)]

pub mod analysis;
pub mod devtools;
pub mod fhir;
pub mod formats;
pub mod grpc;
pub mod kinematics;
pub mod live;
pub mod model;
pub mod report;
pub mod session;
pub mod sim;
pub mod storage;
// The only unsafe code: thread priority and cache hints, each block with
// its SAFETY comment.
#[allow(unsafe_code)]
pub mod sys;
