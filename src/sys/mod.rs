//! What the service needs from the operating system and the machine: the
//! clock, the async runtime, thread priorities, cache prefetching and the
//! metrics registry.

pub mod clock;
pub mod metrics;
pub mod prefetch;
pub mod priority;
mod runtime;

pub use runtime::runtime;
