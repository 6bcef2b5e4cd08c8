//! `gaitq patient erase`: erases a patient on a server, once the id has
//! been typed twice.

use super::args::ClientArgs;
use anyhow::{Result, bail};
use clap::{Args, Subcommand};

#[derive(Debug, Subcommand)]
pub enum PatientCommand {
    /// Erase a patient: its calibrations, sessions, frames and summaries (the audit log keeps its rows).
    Erase(EraseArgs),
}

#[derive(Debug, Args)]
pub struct EraseArgs {
    #[arg(long)]
    pub server: String,
    #[arg(long)]
    pub patient: String,
    /// The patient id again: anything else refuses before a call is made.
    #[arg(long)]
    pub confirm: String,
    #[command(flatten)]
    pub client: ClientArgs,
}

pub fn patient(cmd: PatientCommand) -> Result<()> {
    let PatientCommand::Erase(a) = cmd;
    if a.confirm != a.patient {
        bail!(
            "--confirm {:?} is not --patient {:?}: nothing was sent",
            a.confirm,
            a.patient
        );
    }
    let counts = gaitq::sys::runtime()?.block_on(gaitq::grpc::client::erase_patient(
        &a.server,
        &a.client.credentials()?,
        &a.patient,
    ))?;
    println!(
        "erased patient {}: {} calibrations, {} sessions, {} frames",
        a.patient, counts.calibrations, counts.sessions, counts.frames
    );
    Ok(())
}
