//! `gaitq report`: the HTML report of a recording, an angles file or a
//! stored session.

use super::args::{CalibrationArgs, ClientArgs};
use anyhow::{Context, Result, bail};
use clap::Args;
use gaitq::formats;
use gaitq::report::Report;
use std::path::{Path, PathBuf};

#[derive(Debug, Args)]
pub struct ReportArgs {
    /// A recording (any import format) or an angles CSV.
    pub input: Option<PathBuf>,
    /// Where to write the HTML page.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Report on a stored session of this server instead (with --session).
    #[arg(long, requires = "session")]
    pub server: Option<String>,
    /// The stored session's id.
    #[arg(long, requires = "server")]
    pub session: Option<String>,
    #[command(flatten)]
    pub calibration: CalibrationArgs,
    #[command(flatten)]
    pub client: ClientArgs,
}

/// True if the file is an angles CSV rather than a recording.
fn is_angles_csv(path: &Path) -> bool {
    use std::io::BufRead;
    std::fs::File::open(path)
        .ok()
        .and_then(|f| std::io::BufReader::new(f).lines().next()?.ok())
        .is_some_and(|h| h.contains("left_hip_flexion"))
}

pub fn report(a: ReportArgs) -> Result<()> {
    let generated_at = gaitq::sys::clock::rfc3339(gaitq::sys::clock::now_us());
    let html =
        match (&a.input, &a.server, &a.session) {
            (Some(input), None, None) if !input.is_dir() && is_angles_csv(input) => {
                let angles = formats::read_angles(input)?;
                let repetitions = gaitq::kinematics::gait::repetitions(&angles.frames);
                Report {
                    title: "gaitq report".into(),
                    source: input.display().to_string(),
                    generated_at,
                    angles: Some(&angles),
                    summary_rows: Vec::new(),
                    calibration: None,
                    gait: None,
                    repetitions,
                    notes: vec![
                    "angles file: gait cycles need the orientations (give the recording instead)"
                        .into(),
                ],
                }
                .render()
            }
            (Some(input), None, None) => {
                let (rec, import) = formats::import(input)?;
                let (window, options) = a.calibration.resolve(&rec)?;
                let analysis = gaitq::analysis::analyze_recording(&rec, window, &options)
                    .with_context(|| format!("calibrating {}", input.display()))?;
                render_analysis(
                    &analysis,
                    input.display().to_string(),
                    import.notes,
                    generated_at,
                )
            }
            (None, Some(server), Some(session)) => {
                let stored = gaitq::sys::runtime()?.block_on(
                    gaitq::grpc::client::stored_session(server, &a.client.credentials()?, session),
                )?;
                stored.render(generated_at, Vec::new())
            }
            _ => bail!("give either INPUT or --server URL --session ID"),
        };
    std::fs::write(&a.output, html).with_context(|| format!("writing {}", a.output.display()))?;
    eprintln!("wrote {}", a.output.display());
    Ok(())
}

fn render_analysis(
    analysis: &gaitq::analysis::Analysis,
    source: String,
    notes: Vec<String>,
    generated_at: String,
) -> String {
    Report {
        title: "gaitq report".into(),
        source,
        generated_at,
        angles: Some(&analysis.angles),
        summary_rows: Vec::new(),
        calibration: Some((&analysis.calibration).into()),
        gait: analysis.gait.as_ref(),
        repetitions: analysis.repetitions,
        notes,
    }
    .render()
}
