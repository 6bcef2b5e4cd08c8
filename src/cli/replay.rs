//! `gaitq replay`: the reference gateway, streaming a recording to a server.

use super::args::{CalibrationArgs, ClientArgs};
use anyhow::{Context, Result, bail};
use clap::Args;
use gaitq::formats;
use gaitq::grpc::client::{ReplayOptions, SessionInfo, replay as run_replay, status_name};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The server, e.g. http://127.0.0.1:50051 (https://… with --ca).
    #[arg(long, default_value = "http://127.0.0.1:50051")]
    pub server: String,
    /// The patient's pseudonymous id.
    #[arg(long)]
    pub patient: String,
    /// The recording: gaitq CSV, .sto, .mvnx or an Xsens MT Manager folder.
    pub file: PathBuf,
    /// Frames per message.
    #[arg(long, default_value_t = 50)]
    pub batch: usize,
    /// Send at the recording's own rate (default: as fast as possible).
    #[arg(long)]
    pub realtime: bool,
    /// Use the patient's stored calibration instead of calibrating first.
    #[arg(long)]
    pub use_stored_calibration: bool,
    /// A label for the session.
    #[arg(long, default_value = "replay")]
    pub label: String,
    /// Reconnect attempts after transient failures.
    #[arg(long, default_value_t = 8)]
    pub max_retries: u32,
    /// What the patient does: gait, sit_to_stand, step_up, knee_flexion_rom or
    /// hip_flexion_rom (default: the server detects the movement).
    #[arg(long)]
    pub exercise: Option<gaitq::kinematics::gait::Exercise>,
    #[command(flatten)]
    pub calibration: CalibrationArgs,
    #[command(flatten)]
    pub client: ClientArgs,
}

pub fn print_summary(s: &SessionInfo) {
    // No patient id: this output may end up in logs.
    println!(
        "session {} ({}), calibration {}",
        s.session_id,
        status_name(s.status),
        s.calibration_id
    );
    println!(
        "  frames accepted {}, rejected {}, duplicate {}; {:.2} s",
        s.frames_accepted, s.frames_rejected, s.frames_duplicate, s.duration_s
    );
    println!(
        "  {:<30} {:>8} {:>8} {:>8} {:>8}",
        "angle (degrees)", "min", "max", "mean", "ROM"
    );
    for a in &s.angles {
        println!(
            "  {:<30} {:>8.2} {:>8.2} {:>8.2} {:>8.2}",
            a.angle, a.min, a.max, a.mean, a.range_of_motion
        );
    }
}

/// A progress bar on a terminal (stderr); nothing when stderr is a file or
/// a pipe.
pub fn progress_bar(total: usize) -> impl FnMut(u64) + Send {
    let bar = ProgressBar::with_draw_target(Some(total as u64), ProgressDrawTarget::stderr());
    bar.set_style(
        ProgressStyle::with_template("[{bar:30}] {percent:>3} % {pos}/{len} frames ({eta})")
            .expect("a valid template")
            .progress_chars("#>."),
    );
    move |done| {
        bar.set_position(done);
        if done >= total as u64 {
            bar.finish();
        }
    }
}

pub fn replay(a: ReplayArgs) -> Result<()> {
    super::serve::init_logging(super::serve::LogFormat::Text);
    let (rec, report) = formats::import(&a.file)?;
    eprintln!("{}: {}", a.file.display(), report.notes.join("; "));
    if rec.is_empty() {
        bail!("{}: no frames", a.file.display());
    }
    let window = a.calibration.resolve(&rec)?.0.frames(&rec);
    let opt = ReplayOptions {
        server: a.server.clone(),
        credentials: a.client.credentials()?,
        patient_id: a.patient.clone(),
        label: a.label.clone(),
        batch: a.batch.max(1),
        speed: if a.realtime { 1.0 } else { 0.0 },
        calibration_frames: (!a.use_stored_calibration).then_some(window),
        calibration: a.calibration.request()?,
        max_retries: a.max_retries,
        exercise: a.exercise,
    };
    let outcome = gaitq::sys::runtime()
        .context("starting the async runtime")?
        .block_on(run_replay(&opt, &rec, progress_bar(rec.len())))?;
    if let Some(c) = &outcome.calibration {
        eprintln!(
            "calibration {} version {} (heading {:.1}°)",
            c.calibration_id, c.version, c.heading_deg
        );
        for w in &c.warnings {
            eprintln!("  warning: {w}");
        }
    }
    if outcome.reconnects > 0 {
        eprintln!("reconnected {} time(s)", outcome.reconnects);
    }
    let summary = outcome
        .summary
        .as_ref()
        .context("the server ended the session without a summary")?;
    print_summary(summary);
    Ok(())
}
