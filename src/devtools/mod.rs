//! Tools for developers and tests, not for the service: throwaway
//! certificates and tokens (`gaitq dev-credentials`, the security tests).

pub mod credentials;
