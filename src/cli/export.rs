//! `gaitq export fhir`: a session as a FHIR R4 Bundle, from a server's
//! stored session or offline from a recording, through the same mapping.

use super::args::{CalibrationArgs, ClientArgs};
use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand, ValueEnum};
use gaitq::fhir::{self, BundleKind, CodeMap};
use gaitq::kinematics::Calibration;
use gaitq::kinematics::gait::Exercise;
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

#[derive(Debug, Subcommand)]
pub enum ExportCommand {
    /// A FHIR R4 Bundle (JSON): an Observation per figure and side, the IMU set's Devices, a Provenance.
    Fhir(FhirArgs),
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum BundleArg {
    /// To POST to a FHIR server: conditional creates, so twice creates nothing twice.
    Transaction,
    /// A file: the same resources, no requests.
    Collection,
}

#[derive(Debug, Args)]
pub struct FhirArgs {
    /// A recording (any import format), exported offline: calibrated and
    /// solved as a server solves a stream.
    #[arg(conflicts_with = "server")]
    pub input: Option<PathBuf>,
    /// Where to write the Bundle.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Export a stored session of this server instead (with --session).
    #[arg(long, requires = "session")]
    pub server: Option<String>,
    /// The stored session's id; offline, the id to give the session
    /// (default: derived from the recording's bytes, so the same file
    /// exports under the same identifiers).
    #[arg(long)]
    pub session: Option<String>,
    #[arg(long, value_enum, default_value = "transaction")]
    pub bundle: BundleArg,
    /// With each joint's angle curves (valueSampledData).
    #[arg(long)]
    pub curves: bool,
    /// Offline: the patient's id (the platform's pseudonym).
    #[arg(long, conflicts_with = "server", required_unless_present = "server")]
    pub patient: Option<String>,
    /// Offline: the clinic, in the identifier systems.
    #[arg(long, conflicts_with = "server", default_value = "default")]
    pub clinic: String,
    /// Offline: when the recording started (RFC 3339); without it the
    /// Observations carry no effectivePeriod.
    #[arg(long, conflicts_with = "server")]
    pub started_at: Option<String>,
    /// Offline: what the patient did: gait, sit_to_stand, step_up,
    /// knee_flexion_rom or hip_flexion_rom (default: detected).
    #[arg(long, conflicts_with = "server")]
    pub exercise: Option<Exercise>,
    /// Offline: a JSON file of codes over the built-in ones (a server uses
    /// its own `serve --fhir-codes`).
    #[arg(long, conflicts_with = "server", value_name = "FILE")]
    pub codes: Option<PathBuf>,
    /// Offline: the patient identifier's system; {tenant} is the clinic.
    #[arg(long, conflicts_with = "server", default_value = fhir::DEFAULT_PATIENT_SYSTEM)]
    pub patient_system: String,
    #[command(flatten)]
    pub calibration: CalibrationArgs,
    #[command(flatten)]
    pub client: ClientArgs,
}

/// The built-in codes, with a clinic's file over them.
pub fn code_map(path: Option<&Path>) -> Result<CodeMap> {
    let Some(path) = path else {
        return Ok(CodeMap::default());
    };
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    CodeMap::with_overrides(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
}

pub fn export(cmd: ExportCommand) -> Result<()> {
    let ExportCommand::Fhir(a) = cmd;
    let kind = match a.bundle {
        BundleArg::Transaction => BundleKind::Transaction,
        BundleArg::Collection => BundleKind::Collection,
    };
    let json = match (&a.input, &a.server) {
        (None, Some(server)) => {
            let session = a.session.as_deref().unwrap_or_default();
            gaitq::sys::runtime()?.block_on(gaitq::grpc::client::export_fhir(
                server,
                &a.client.credentials()?,
                session,
                kind,
                a.curves,
            ))?
        }
        (Some(input), None) => offline(&a, input, kind)?,
        _ => bail!("give either RECORDING or --server URL --session ID"),
    };
    std::fs::write(&a.output, &json).with_context(|| format!("writing {}", a.output.display()))?;
    eprintln!("wrote {} ({} bytes)", a.output.display(), json.len());
    Ok(())
}

/// A session id from the recording's own samples (any import format, a
/// file or an export folder): the same recording exports under the same
/// identifiers.
fn recording_id(rec: &gaitq::model::Recording) -> String {
    let mut h = Sha256::new();
    for (t, f) in rec.times.iter().zip(&rec.frames) {
        h.update(t.to_le_bytes());
        for q in &f.orientations {
            match q {
                Some(q) => q.coords.iter().for_each(|c| h.update(c.to_le_bytes())),
                None => h.update([0xff]),
            }
        }
    }
    let hex: String = h.finalize().iter().map(|b| format!("{b:02x}")).collect();
    fhir::uuid_of(&format!("recording/{hex}")).to_string()
}

fn offline(a: &FhirArgs, input: &Path, kind: BundleKind) -> Result<Vec<u8>> {
    let (rec, _) = gaitq::formats::import(input)?;
    let (window, options) = a.calibration.resolve(&rec)?;
    let calibration = Calibration::compute(&rec.frames[window.frames(&rec)], &options)
        .with_context(|| format!("calibrating {}", input.display()))?;
    let streamed = gaitq::analysis::stream_recording(&rec, &calibration, a.exercise);
    let session_id = match &a.session {
        Some(id) => id.clone(),
        None => recording_id(&rec),
    };
    let period_us = match &a.started_at {
        Some(s) => {
            let start = gaitq::sys::clock::parse_rfc3339(s)
                .with_context(|| format!("--started-at {s:?} is not an RFC 3339 time"))?;
            let duration = rec
                .times
                .last()
                .zip(rec.times.first())
                .map_or(0.0, |(b, a)| b - a);
            Some((start, start + (duration * 1e6).round() as i64))
        }
        None => {
            eprintln!("no --started-at: the Observations carry no effectivePeriod");
            None
        }
    };
    let patient = a.patient.as_deref().unwrap_or_default();
    gaitq::model::PatientId::parse(patient).map_err(|m| anyhow::anyhow!("--patient: {m}"))?;
    let codes = code_map(a.codes.as_deref())?;
    let bundle = fhir::bundle(
        fhir::Session {
            tenant: &a.clinic,
            session_id: &session_id,
            patient_id: patient,
            completed: true,
            period_us,
            calibration_id: None,
            calibration_method: calibration.method.name(),
        },
        &fhir::Results {
            stats: &streamed.stats,
            figures: streamed.figures.figures.as_ref(),
            undetermined: fhir::undetermined(streamed.heading.as_ref()),
            exercise_mismatch: streamed.figures.mismatch.as_deref(),
        },
        fhir::Options {
            kind,
            codes: &codes,
            patient_system: &a.patient_system,
            curves: a.curves.then_some(&streamed.angles),
            now_us: gaitq::sys::clock::now_us(),
        },
    )?;
    Ok(serde_json::to_vec(&bundle)?)
}
