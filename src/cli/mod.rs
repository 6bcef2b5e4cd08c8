//! The command line: one file per command, `args` for the argument groups
//! they share. Each command is a thin shell over the library; errors go to
//! stderr with exit code 1.

mod angles;
mod args;
mod audit;
mod compare;
mod config;
mod demo;
mod dev_credentials;
mod export;
mod health;
mod json_log;
mod load;
mod patient;
mod progress;
mod replay;
mod report;
mod serve;
mod serve_args;
mod simulate;
mod validate;
mod validate_sweep;
mod validate_walking;
mod watch;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Debug, Parser)]
#[command(
    name = "gaitq",
    version,
    about = "IMU-to-body alignment and ISB joint angles from seven IMUs"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Calibrate a recording on its still window and write every frame's angles.
    Angles(angles::AnglesArgs),
    /// Write a synthetic seven-IMU recording and its ground-truth angles.
    Simulate(simulate::SimulateArgs),
    /// RMSE, bias and CMC per angle between two angle files (resampled to a common time base).
    Compare(compare::CompareArgs),
    /// An HTML report with plots of a recording, an angles file or a stored session.
    Report(report::ReportArgs),
    /// Stream a recording to a server as an edge gateway would (reconnects and resumes).
    Replay(replay::ReplayArgs),
    /// One command for a newcomer: a server in-process, the real Xsens trial through gRPC, a report.
    Demo(demo::DemoArgs),
    /// Run the gRPC service (migrates the database first).
    Serve(Box<serve::ServeArgs>),
    /// Run the database migrations and exit.
    Migrate(args::DatabaseArgs),
    /// Load-test a running server over loopback (bounded in time and count).
    Load(load::LoadArgs),
    /// Reproduce the seed's validation in simulation.
    #[command(subcommand)]
    Validate(validate::ValidateCommand),
    /// Read the audit log.
    #[command(subcommand)]
    Audit(audit::AuditCommand),
    /// Write a throwaway CA, certificates, a JWKS and tokens for trying a secured server.
    DevCredentials(dev_credentials::DevCredentialsArgs),
    /// Follow a session live: each joint's angles, counts, heading states (until it ends).
    Watch(watch::WatchArgs),
    /// A patient's sessions over weeks: figures, trends per week, adherence per 30 days.
    Progress(progress::ProgressArgs),
    /// Export a session: a FHIR R4 Bundle for a health record, served or offline.
    #[command(subcommand)]
    Export(export::ExportCommand),
    /// Manage a patient: erase it (GDPR Art. 17).
    #[command(subcommand)]
    Patient(patient::PatientCommand),
    /// Ask a server's health service whether it serves (exit 0 only if it does).
    Health(health::HealthArgs),
}

/// Parses the arguments and runs the command.
pub fn main() -> ExitCode {
    let args: Vec<std::ffi::OsString> = std::env::args_os().collect();
    let cli = match config::config_path(&args) {
        None => Cli::parse(),
        Some(path) => {
            use clap::{CommandFactory, FromArgMatches};
            let parsed = config::with_file_defaults(Cli::command(), &path)
                .and_then(|cmd| Ok(Cli::from_arg_matches(&cmd.get_matches_from(&args))?));
            match parsed {
                Ok(cli) => cli,
                Err(e) => {
                    eprintln!("gaitq: error: {e:#}");
                    return ExitCode::FAILURE;
                }
            }
        }
    };
    let result = match cli.command {
        Command::Angles(args) => angles::angles(args),
        Command::Simulate(args) => simulate::simulate(args),
        Command::Validate(cmd) => validate::validate(cmd),
        Command::Compare(args) => compare::compare(args),
        Command::Report(args) => report::report(args),
        Command::Replay(args) => replay::replay(args),
        Command::Demo(args) => demo::demo(args),
        Command::Serve(args) => serve::serve(*args),
        Command::Migrate(args) => serve::migrate(args),
        Command::Load(args) => load::load(args),
        Command::Audit(cmd) => audit::audit(cmd),
        Command::DevCredentials(args) => dev_credentials::dev_credentials(args),
        Command::Health(args) => health::health(args),
        Command::Export(cmd) => export::export(cmd),
        Command::Patient(cmd) => patient::patient(cmd),
        Command::Watch(args) => watch::watch(args),
        Command::Progress(args) => progress::progress(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("gaitq: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
