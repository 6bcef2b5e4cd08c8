//! gaitq: IMU-to-body alignment and ISB hip, knee and ankle angles from seven
//! IMUs, after Narváez, Árbito and Proaño (see `docs/CONVENTIONS.md`).
//!
//! Layout:
//! - [`kinematics`]: the pure math core (no I/O, no async).
//! - [`formats`]: recording and angle files in and out.
//! - [`sim`]: synthetic recordings with known angles, and the goniometer experiment.
pub mod cli;
pub mod client;
pub mod clock;
pub mod formats;
pub mod grpc;
pub mod kinematics;
pub mod pipeline;
pub mod priority;
pub mod report;
pub mod session;
pub mod sim;
pub mod storage;
