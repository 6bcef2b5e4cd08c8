//! The gRPC layer: the only code that knows the protobuf types and tonic.
//!
//! Three rooms: [`api`] is what both sides share (the codec, the
//! hand-written stream messages, the conversions between wire and domain,
//! the error reasons); [`server`] runs the service; [`client`] calls it
//! (the gateway, the reads, the load generator). The server and the
//! client never import each other.

pub mod pb {
    #![allow(clippy::all)]
    tonic::include_proto!("gaitq.v1");

    /// The encoded descriptors, for server reflection.
    pub const FILE_DESCRIPTOR_SET: &[u8] = tonic::include_file_descriptor_set!("gaitq_descriptor");
}

pub mod api;
pub mod client;
pub mod server;
