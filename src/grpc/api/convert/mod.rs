//! Wire messages to domain values and back, in the direction the server
//! needs them (a gateway's frames in; angles, summaries, calibrations and
//! audit rows out), and each enum's one mapping. The client's own
//! decoders, into its views, are in `client/decode.rs`.

mod audit;
mod calibration;
mod enums;
mod frames;
mod progress;
mod session;

pub use audit::audit_event;
pub use calibration::{calibration, reference_pose};
pub use enums::{calibration_method, exercise, heading_state, leg_headings, session_status};
pub use frames::{
    aligned_frame, angle_frame, joint_angles, quaternion, stored_angle_frame, stored_from_wire,
    wire_angles,
};
pub use progress::{adherence_period, figure_trend, progress_row};
pub use session::{RelayedUpdate, joint_headings, relayed_update, session_summary, watch_update};

/// A wire value the domain refuses: the field at fault (relative to the
/// message converted) and why.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Invalid {
    pub field: String,
    pub message: String,
}
