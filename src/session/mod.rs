//! A joint-angle session as an entity: the rules its frames follow
//! (`rules`), what is kept of it (`record`), and a patient's progress over
//! their sessions (`progress`). Pure: below the storage
//! that keeps it; its opening and live life are in [`crate::live`]. No
//! protobuf here: the gRPC layer converts at its edge.

mod export;
pub mod progress;
mod record;
mod rules;

pub use export::{fhir_results, fhir_session};
pub use record::{SessionRecord, SessionStatus};
pub use rules::{Admission, FrameGate, FrameOutcome, RawFrame, SeqSet, SessionState};
