//! gaitq: IMU-to-body alignment and ISB hip, knee and ankle angles from seven
//! IMUs, after Narváez, Árbito and Proaño (see `docs/CONVENTIONS.md`).
//!
//! Layout, lowest layer first (every import runs downward):
//! - [`kinematics`]: the pure math core: rotations, calibration, the per-frame solver, gait.
//! - [`model`]: recordings, angle series and import reports (pure data).
//! - [`sim`]: synthetic recordings with known angles, and the goniometer experiment.
//! - [`analysis`]: the offline path: calibrate a recording, solve every frame, compare.
//! - [`formats`]: recording and angle files in and out.
//! - [`report`]: the HTML report and its SVG charts.
//! - [`sys`]: the clock and background thread priority.
//! - [`storage`]: patients, calibrations, sessions and their frames in SQLite or PostgreSQL.
//! - [`session`]: a joint-angle session's rules, its opening and resuming, and its live life.
//! - [`grpc`]: the only code that knows protobuf: the service, the server and the gateway client.
pub mod analysis;
pub mod formats;
pub mod grpc;
pub mod kinematics;
pub mod model;
pub mod report;
pub mod session;
pub mod sim;
pub mod storage;
pub mod sys;
