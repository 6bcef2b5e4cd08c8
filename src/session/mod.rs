//! A joint-angle session: the rules its frames follow (`rules`), what is
//! kept of it (`record`), how it opens or resumes (`open`), and its life
//! while it streams: ingest, checkpoints, the final save (`live`). No
//! protobuf here: the gRPC layer converts at its edge.

mod lease;
mod live;
pub mod open;
mod record;
mod rules;

pub use live::{Ingested, Limits, Live, Sessions};
pub use record::{SessionRecord, SessionStatus};
pub use rules::{Admission, FrameGate, FrameOutcome, RawFrame, SeqSet, SessionState};
