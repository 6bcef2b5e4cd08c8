//! What the service needs from the operating system: the clock, the async
//! runtime and thread priorities.

pub mod clock;
pub mod metrics;
pub mod priority;
mod runtime;

pub use runtime::runtime;
