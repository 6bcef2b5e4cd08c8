//! The command line: argument parsing and the offline tools. Each command
//! is a thin shell over the library; errors go to stderr with exit code 1.

mod load;
mod offline;
mod replay;
mod server;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Debug, Parser)]
#[command(
    name = "gaitq",
    version,
    about = "IMU-to-body alignment and ISB joint angles from seven IMUs"
)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Calibrate a recording on its still window and write every frame's angles.
    Angles(offline::AnglesArgs),
    /// Write a synthetic seven-IMU recording and its ground-truth angles.
    Simulate(offline::SimulateArgs),
    /// RMSE, bias and CMC per angle between two angle files (resampled to a common time base).
    Compare(offline::CompareArgs),
    /// An HTML report with plots of a recording, an angles file or a stored session.
    Report(offline::ReportArgs),
    /// Stream a recording to a server as an edge gateway would (reconnects and resumes).
    Replay(replay::ReplayArgs),
    /// One command for a newcomer: a server in-process, the real Xsens trial through gRPC, a report.
    Demo(replay::DemoArgs),
    /// Run the gRPC service (migrates the database first).
    Serve(server::ServeArgs),
    /// Run the database migrations and exit.
    Migrate(server::DatabaseArgs),
    /// Load-test a running server over loopback (bounded in time and count).
    Load(load::LoadArgs),
    /// Reproduce the seed's validation in simulation.
    #[command(subcommand)]
    Validate(offline::ValidateCommand),
}

/// Parses the arguments and runs the command.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Angles(args) => offline::angles(args),
        Command::Simulate(args) => offline::simulate(args),
        Command::Validate(cmd) => offline::validate(cmd),
        Command::Compare(args) => offline::compare(args),
        Command::Report(args) => offline::report(args),
        Command::Replay(args) => replay::replay(args),
        Command::Demo(args) => replay::demo(args),
        Command::Serve(args) => server::serve(args),
        Command::Migrate(args) => server::migrate(args),
        Command::Load(args) => load::load(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("gaitq: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
