//! The handlers, one file per family of RPCs.

pub(super) mod align;
pub(super) mod calibrate;
pub(super) mod export;
pub(super) mod joint_angles;
pub(super) mod patients;
pub(super) mod progress;
pub(super) mod queries;
pub(super) mod watch;
