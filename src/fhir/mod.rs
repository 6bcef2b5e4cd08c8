//! A session's results as a FHIR R4 (4.0.1) Bundle, for a clinic's health
//! record: one Observation per figure and side, a Device for the IMU set
//! (and one per sensor), a Provenance. Pure: the caller reads the session,
//! the code map and the clock; this builds the Bundle.
//!
//! Idempotent in a FHIR server: every resource has an identifier in
//! gaitq's system (`<session>/<figure>/<side>`, …), its `fullUrl` is the
//! version-5 UUID of that identifier, and a transaction creates each one
//! only if none has it (`ifNoneExist`), so posting a Bundle twice creates
//! nothing twice. The patient is a logical reference by identifier, never
//! a Patient resource.

mod builder;
mod codes;
mod curves;
mod datatypes;
mod figures;
pub mod resources;

pub use builder::bundle;
pub use codes::{CodeMap, LOINC};
pub use curves::BUDGET_BYTES;
pub use figures::{Absent, Category, Figure, Results, Unit, Value, figures, undetermined};

use crate::model::AngleSeries;
use uuid::Uuid;

/// gaitq's identifier system for what it exports.
pub const IDENTIFIER_SYSTEM: &str = "urn:gaitq:resource";

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BundleKind {
    /// To POST into a FHIR server: conditional creates.
    Transaction,
    /// A file: the same resources, no requests.
    Collection,
}

impl BundleKind {
    pub const fn name(self) -> &'static str {
        match self {
            BundleKind::Transaction => "transaction",
            BundleKind::Collection => "collection",
        }
    }
}

/// Who and what the session was, besides its results.
#[derive(Clone, Copy, Debug)]
pub struct Session<'a> {
    /// The clinic.
    pub tenant: &'a str,
    pub session_id: &'a str,
    pub patient_id: &'a str,
    /// Completed (`final`) or interrupted (`preliminary`).
    pub completed: bool,
    /// First and last frame, µs since the epoch, when known.
    pub period_us: Option<(i64, i64)>,
    /// `None` for a calibration computed offline from the recording.
    pub calibration_id: Option<&'a str>,
    pub calibration_method: &'a str,
}

/// How to write the Bundle.
#[derive(Clone, Copy, Debug)]
pub struct Options<'a> {
    pub kind: BundleKind,
    pub codes: &'a CodeMap,
    /// The patient identifier's system; `{tenant}` is the clinic.
    pub patient_system: &'a str,
    /// With the angle curves (`valueSampledData`) of these frames.
    pub curves: Option<&'a AngleSeries>,
    /// Now, µs since the epoch: the Bundle's timestamp and `issued`.
    pub now_us: i64,
}

/// The default patient identifier system, per clinic.
pub const DEFAULT_PATIENT_SYSTEM: &str = "urn:gaitq:{tenant}:patient";

/// How a server exports: its codes, and the patient identifier system.
#[derive(Clone, Debug)]
pub struct ExportConfig {
    pub codes: std::sync::Arc<CodeMap>,
    /// `{tenant}` is the clinic.
    pub patient_system: String,
}

impl Default for ExportConfig {
    fn default() -> Self {
        ExportConfig {
            codes: std::sync::Arc::new(CodeMap::default()),
            patient_system: DEFAULT_PATIENT_SYSTEM.into(),
        }
    }
}

/// The version-5 UUID of an identifier in gaitq's system.
pub fn uuid_of(value: &str) -> Uuid {
    let namespace = Uuid::new_v5(&Uuid::NAMESPACE_URL, IDENTIFIER_SYSTEM.as_bytes());
    Uuid::new_v5(&namespace, value.as_bytes())
}

/// An error: a figure the code map has no entry for (a clinic's file
/// cannot remove entries, so only a gaitq bug reaches it).
#[derive(Debug, thiserror::Error)]
#[error("the FHIR code map has no entry for figure {0:?}")]
pub struct MissingCode(pub String);
