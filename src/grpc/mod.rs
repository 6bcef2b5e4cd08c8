//! The gRPC layer: the only code that knows the protobuf types. It turns
//! wire messages into domain values (`convert`), runs the stream rules
//! (`service`), maps every error to a status in one place (`error`), and
//! assembles the server with health, reflection and graceful shutdown
//! (`server`).

pub mod pb {
    #![allow(clippy::all)]
    tonic::include_proto!("gaitq.v1");

    /// The encoded descriptors, for server reflection.
    pub const FILE_DESCRIPTOR_SET: &[u8] = tonic::include_file_descriptor_set!("gaitq_descriptor");
}

pub mod codec;
pub(crate) mod convert;
mod error;
mod server;
mod service;
mod session_stream;

pub use error::ServiceError;
pub use server::{ServeError, ServerConfig, serve};
