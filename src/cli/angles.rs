//! `gaitq angles`: calibrate a recording and write every frame's angles.

use super::args::{CalibrationArgs, write_file};
use anyhow::{Context, Result, bail};
use clap::Args;
use gaitq::formats::{self, angles_csv};
use gaitq::kinematics::stats::AngleStats;
use gaitq::kinematics::{AngleKind, Calibration, Joint, SEGMENTS};
use gaitq::model::AngleSeries;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct AnglesArgs {
    /// The recording: gaitq CSV, an OpenSim .sto, an Xsens .mvnx, or a folder
    /// of Xsens MT Manager exports with its mapping.
    pub input: PathBuf,
    /// Where to write the angles: CSV, or an OpenSim motion file if it ends in `.mot`.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Also write the summary (angle figures, gait or repetitions, calibration) as JSON.
    #[arg(long, value_name = "PATH")]
    pub summary_json: Option<PathBuf>,
    #[command(flatten)]
    pub calibration: CalibrationArgs,
}

pub fn angles(args: AnglesArgs) -> Result<()> {
    let (rec, report) = formats::import(&args.input)?;
    eprintln!("{}: {}", args.input.display(), report.format);
    for note in &report.notes {
        eprintln!("  {note}");
    }
    if rec.is_empty() {
        bail!("{}: the recording holds no frames", args.input.display());
    }
    let (window, options) = args.calibration.resolve(&rec)?;
    let analysis = gaitq::analysis::analyze_recording(&rec, window, &options)
        .with_context(|| format!("calibrating {}", args.input.display()))?;
    let (cal, series) = (&analysis.calibration, &analysis.angles);
    let is_mot = args
        .output
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("mot"));
    if is_mot {
        let name = args
            .input
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("gaitq");
        write_file(&args.output, |w| formats::mot::write(w, series, name))?;
    } else {
        write_file(&args.output, |w| angles_csv::write(w, series))?;
    }
    if let Some(path) = &args.summary_json {
        let json = formats::summary_json::summary(&analysis, &args.input.display().to_string());
        write_file(path, |w| {
            serde_json::to_writer_pretty(&mut *w, &json).map_err(std::io::Error::other)?;
            writeln!(w)
        })?;
    }
    let range = window.frames(&rec);
    eprint!(
        "{}",
        calibration_report(cal, rec.times[range.start], rec.times[range.end - 1])
    );
    eprint!("{}", range_table(series));
    eprintln!("wrote {} frames to {}", series.len(), args.output.display());
    Ok(())
}

/// The calibration's quality, as a clinician reads it.
pub fn calibration_report(cal: &Calibration, t0: f64, t1: f64) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "calibration: {} on {} frames ({t0:.3}–{t1:.3} s), heading {:.1}°, pelvis forward axis {}",
        cal.method.name(),
        cal.window_frames,
        cal.heading_rad.to_degrees(),
        cal.pelvis_forward_axis
    );
    let _ = writeln!(
        s,
        "  {:<12} {:>10} {:>8} {:>8}",
        "sensor", "movement°", "jitter°", "samples"
    );
    for seg in SEGMENTS {
        let q = cal.quality[seg.index()];
        let _ = writeln!(
            s,
            "  {:<12} {:>10.3} {:>8.3} {:>8}",
            seg.name(),
            q.stillness_deg,
            q.jitter_deg,
            q.samples
        );
    }
    for line in cal.walking.iter().flat_map(|w| w.lines()) {
        let _ = writeln!(s, "  {line}");
    }
    for w in &cal.warnings {
        let _ = writeln!(s, "  warning: {w}");
    }
    s
}

/// Per-angle min / max / range of motion.
pub fn range_table(series: &AngleSeries) -> String {
    let mut stats = AngleStats::default();
    for f in &series.frames {
        stats.push(f);
    }
    let mut s = String::new();
    let _ = writeln!(
        s,
        "  {:<30} {:>9} {:>9} {:>9}",
        "angle (degrees)", "min", "max", "range"
    );
    for j in Joint::ALL {
        for a in AngleKind::ALL {
            let name = j.angle_column(a);
            match stats.get(j.index(), a.index()) {
                Some(x) => {
                    let _ = writeln!(
                        s,
                        "  {name:<30} {:>9.2} {:>9.2} {:>9.2}",
                        x.min,
                        x.max,
                        x.range()
                    );
                }
                None => {
                    let _ = writeln!(s, "  {name:<30} {:>9} {:>9} {:>9}", "-", "-", "-");
                }
            }
        }
    }
    s
}
