//! What the server and the client share: the codec and the hand-written
//! stream messages (`wire`), the conversions between wire and domain types
//! (`convert`), and the error contract (`error`: the reasons a status
//! carries). **Invariant:** nothing here names the server or the client.

pub mod codec;
pub mod convert;
pub mod error;
mod wire;

pub use error::{ERROR_DOMAIN, Reason, Refusal};

/// The largest message either side decodes (a long stored session's
/// angles, a calibration window).
pub const MAX_MESSAGE_BYTES: usize = 64 * 1024 * 1024;

/// HTTP/2 flow-control windows of the server and the load generator:
/// larger than the defaults, so many small messages sharing a connection
/// need fewer WINDOW_UPDATE frames.
pub const CONNECTION_WINDOW_BYTES: u32 = 8 * 1024 * 1024;
pub const STREAM_WINDOW_BYTES: u32 = 1024 * 1024;

/// Installs ring as the process's rustls crypto provider (the only one
/// in the build); later calls do nothing.
pub fn install_crypto_provider() {
    #[allow(deprecated)] // the new default adds post-quantum key exchange, not in ring
    let provider = rustls::crypto::ring::default_provider();
    let _ = provider.install_default();
}
