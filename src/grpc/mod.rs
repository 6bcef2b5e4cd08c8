//! The gRPC layer: the only code that knows the protobuf types and tonic.
//!
//! Server side: `server` assembles the service with health, reflection and
//! the shutdown sequence (`lifecycle`); `service` is the table of RPCs, each
//! handled in its family's file (`calibrate`, `align`, `joint_angles`,
//! `queries`) after `inbound` has read the stream's protocol; `convert`
//! turns wire messages into domain values and back, and `error` maps every
//! error to a status with a machine-readable reason. Client side: `client`
//! (the gateway and the read calls), `load` (the load generator) and
//! `requests` (the wire requests both build).

pub mod pb {
    #![allow(clippy::all)]
    tonic::include_proto!("gaitq.v1");

    /// The encoded descriptors, for server reflection.
    pub const FILE_DESCRIPTOR_SET: &[u8] = tonic::include_file_descriptor_set!("gaitq_descriptor");
}

mod align;
pub mod auth;
mod calibrate;
mod calibration_wire;
pub mod client;
pub mod codec;
mod context;
mod convert;
mod dispatch;
mod error;
mod inbound;
mod joint_angles;
mod lifecycle;
pub mod load;
mod queries;
pub mod requests;
mod server;
mod service;
mod telemetry;
mod wire;

pub use context::{LogKey, ServerConfig, TlsConfig};
pub use error::{ERROR_DOMAIN, Reason, ServiceError, reason_of};
pub use server::{Listeners, ServeError, install_crypto_provider, serve, serve_with};

/// The largest message either side decodes (a long stored session's
/// angles, a calibration window).
pub const MAX_MESSAGE_BYTES: usize = 64 * 1024 * 1024;

/// HTTP/2 flow-control windows of the server and the load generator:
/// larger than the defaults, so many small messages sharing a connection
/// need fewer WINDOW_UPDATE frames.
pub const CONNECTION_WINDOW_BYTES: u32 = 8 * 1024 * 1024;
pub const STREAM_WINDOW_BYTES: u32 = 1024 * 1024;
