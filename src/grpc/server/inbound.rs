//! The protocol every client stream follows, written once: a `start`
//! message first, then frame batches, each within the batch limit, until
//! the client half-closes.

use super::error::ServiceError;
use super::method::Rpc;
use crate::grpc::pb;
use tonic::{Status, Streaming};

/// One message of a client stream, whatever the RPC.
pub enum Part<S> {
    Start(S),
    Frames(pb::FrameBatch),
    Empty,
}

/// The request message of a client stream: a `start` or a frame batch.
pub trait StreamRequest: Send + 'static {
    type Start;
    /// The RPC's name, for messages.
    const RPC: Rpc;
    fn into_part(self) -> Part<Self::Start>;
}

macro_rules! stream_request {
    ($request:ty, $start:ty, $msg:path, $rpc:expr) => {
        impl StreamRequest for $request {
            type Start = $start;
            const RPC: Rpc = $rpc;
            fn into_part(self) -> Part<$start> {
                use $msg as Msg;
                match self.msg {
                    Some(Msg::Start(s)) => Part::Start(s),
                    Some(Msg::Frames(b)) => Part::Frames(b),
                    None => Part::Empty,
                }
            }
        }
    };
}

stream_request!(
    pb::CalibrateRequest,
    pb::CalibrationStart,
    pb::calibrate_request::Msg,
    Rpc::Calibrate
);
stream_request!(
    pb::AlignRequest,
    pb::AlignStart,
    pb::align_request::Msg,
    Rpc::AlignStream
);
stream_request!(
    pb::JointAnglesRequest,
    pb::SessionStart,
    pb::joint_angles_request::Msg,
    Rpc::ComputeJointAngles
);

/// Reads the stream's first message, which must be its `start`.
pub async fn first_start<R: StreamRequest>(inbound: &mut Streaming<R>) -> Result<R::Start, Status> {
    match inbound.message().await?.map(R::into_part) {
        Some(Part::Start(s)) => Ok(s),
        Some(_) => Err(ServiceError::protocol(
            "msg",
            format!("the first message of {} must be `start`", R::RPC),
        )
        .into()),
        None => Err(ServiceError::protocol(
            "msg",
            format!("the {} stream ended before its `start` message", R::RPC),
        )
        .into()),
    }
}

/// Counts the messages of a stream after its `start` and checks each.
#[derive(Debug)]
pub struct Batches {
    max_frames: usize,
    /// The number of the last message read; the `start` is message 1.
    message_no: u64,
}

impl Batches {
    pub fn new(max_frames: usize) -> Batches {
        Batches {
            max_frames,
            message_no: 1,
        }
    }

    /// The number of the last message read; 2 for the first batch.
    pub fn message_no(&self) -> u64 {
        self.message_no
    }

    /// The next message as a frame batch: an empty message, a second
    /// `start` or a batch over the limit is an error naming the message.
    pub fn next<R: StreamRequest>(&mut self, request: R) -> Result<pb::FrameBatch, ServiceError> {
        self.message_no += 1;
        let n = self.message_no;
        match request.into_part() {
            Part::Frames(batch) if batch.frames.len() > self.max_frames => {
                Err(ServiceError::too_many_frames(format!(
                    "message {n} carries {} frames, more than the limit of {} per batch",
                    batch.frames.len(),
                    self.max_frames
                )))
            }
            Part::Frames(batch) => Ok(batch),
            Part::Start(_) => Err(ServiceError::protocol(
                "start",
                format!("message {n} is a second `start`"),
            )),
            Part::Empty => Err(ServiceError::protocol(
                "msg",
                format!("message {n} sets neither `start` nor `frames`"),
            )),
        }
    }
}
