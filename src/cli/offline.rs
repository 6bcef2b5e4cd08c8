//! `angles`, `simulate`, `validate`: the tools that need no server.

use crate::formats::{self, angles_csv, recording_csv};
use crate::kinematics::metrics::rmse;
use crate::kinematics::stats::AngleStats;
use crate::kinematics::{AngleKind, Calibration, CalibrationOptions, ForwardAxis, Joint, SEGMENTS};
use crate::pipeline::{Window, solve_recording};
use crate::sim::goniometer::{self, GoniometerOptions, SEED_TABLE_1, STEPS_DEG};
use crate::sim::{Motion, SimOptions, simulate as run_simulation};
use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use std::fmt::Write as _;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Calibration settings shared by every command that calibrates.
#[derive(Debug, Args)]
pub struct CalibrationArgs {
    /// Calibrate on the first S seconds of the recording (the still N-pose).
    #[arg(long, value_name = "S", default_value_t = 2.0, conflicts_with_all = ["npose_from", "npose_to"])]
    pub npose_seconds: f64,
    /// Start of the still window, seconds of recording time (with --npose-to).
    #[arg(long, value_name = "T0", requires = "npose_to")]
    pub npose_from: Option<f64>,
    /// End of the still window (exclusive).
    #[arg(long, value_name = "T1", requires = "npose_from")]
    pub npose_to: Option<f64>,
    /// The pelvis sensor's axis that points forward: `+z`, `-x`, … or `x,y,z`.
    #[arg(
        long,
        value_name = "AXIS",
        default_value = "+z",
        allow_hyphen_values = true
    )]
    pub pelvis_forward_axis: ForwardAxis,
    /// The largest angle a sensor may move during calibration, degrees.
    #[arg(long, value_name = "DEG", default_value_t = CalibrationOptions::DEFAULT_STILLNESS_LIMIT_DEG)]
    pub stillness_limit_deg: f64,
}

impl CalibrationArgs {
    pub fn window(&self) -> Result<Window> {
        match (self.npose_from, self.npose_to) {
            (Some(a), Some(b)) if b > a => Ok(Window::Between(a, b)),
            (Some(a), Some(b)) => bail!("--npose-to ({b}) must be after --npose-from ({a})"),
            _ if self.npose_seconds > 0.0 => Ok(Window::FirstSeconds(self.npose_seconds)),
            _ => bail!(
                "--npose-seconds must be positive, got {}",
                self.npose_seconds
            ),
        }
    }

    pub fn options(&self) -> CalibrationOptions {
        CalibrationOptions {
            pelvis_forward_axis: self.pelvis_forward_axis,
            stillness_limit_deg: self.stillness_limit_deg,
            ..CalibrationOptions::default()
        }
    }
}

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
    let window = args.calibration.window()?;
    let analysis = crate::pipeline::analyze_recording(&rec, window, &args.calibration.options())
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

/// Writes a file through a buffered writer, naming it in any error.
pub fn write_file(
    path: &Path,
    f: impl FnOnce(&mut BufWriter<File>) -> std::io::Result<()>,
) -> Result<()> {
    let file = File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut w = BufWriter::new(file);
    f(&mut w)
        .and_then(|_| w.flush())
        .with_context(|| format!("writing {}", path.display()))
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
        "  {:<12} {:>12} {:>8}",
        "sensor", "stillness°", "samples"
    );
    for seg in SEGMENTS {
        let q = cal.quality[seg.index()];
        let _ = writeln!(
            s,
            "  {:<12} {:>12.3} {:>8}",
            seg.name(),
            q.stillness_deg,
            q.samples
        );
    }
    for w in &cal.warnings {
        let _ = writeln!(s, "  warning: {w}");
    }
    s
}

/// Per-angle min / max / range of motion.
pub fn range_table(series: &angles_csv::AngleSeries) -> String {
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

#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// gait, sit-to-stand or step-up.
    #[arg(long, default_value = "gait")]
    pub motion: Motion,
    /// Total length, seconds (the N-pose included).
    #[arg(long, default_value_t = 12.0)]
    pub duration: f64,
    /// Sample rate, Hz.
    #[arg(long, default_value_t = 60.0)]
    pub rate: f64,
    /// The still N-pose at the start, seconds.
    #[arg(long, default_value_t = 2.0)]
    pub npose_seconds: f64,
    /// Mount the sensors level and lateral instead of at random rotations.
    #[arg(long)]
    pub aligned_mounts: bool,
    /// Orientation noise per sensor: standard deviation per axis, degrees.
    #[arg(long, default_value_t = 0.0)]
    pub noise_deg: f64,
    /// Heading error of the pelvis sensor's forward axis, degrees.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub forward_axis_error_deg: f64,
    /// The subject's heading at the start, degrees.
    #[arg(long, default_value_t = 30.0, allow_hyphen_values = true)]
    pub heading_deg: f64,
    /// Turn rate after the N-pose, degrees per second.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub turn_deg_per_s: f64,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The recording to write.
    #[arg(short, long)]
    pub output: PathBuf,
    /// The ground-truth angles to write.
    #[arg(long)]
    pub truth: PathBuf,
}

pub fn simulate(a: SimulateArgs) -> Result<()> {
    if !(a.duration > 0.0 && a.rate > 0.0 && a.npose_seconds >= 0.0 && a.noise_deg >= 0.0) {
        bail!(
            "--duration and --rate must be positive, --npose-seconds and --noise-deg not negative"
        );
    }
    let sim = run_simulation(&SimOptions {
        motion: a.motion,
        duration_s: a.duration,
        rate_hz: a.rate,
        npose_s: a.npose_seconds,
        random_mounts: !a.aligned_mounts,
        noise_deg: a.noise_deg,
        forward_axis_error_deg: a.forward_axis_error_deg,
        heading_deg: a.heading_deg,
        turn_deg_per_s: a.turn_deg_per_s,
        seed: a.seed,
    });
    write_file(&a.output, |w| recording_csv::write(w, &sim.recording))?;
    write_file(&a.truth, |w| angles_csv::write(w, &sim.truth))?;
    eprintln!(
        "wrote {} frames of {} to {} and the truth to {}",
        sim.recording.len(),
        a.motion,
        a.output.display(),
        a.truth.display()
    );
    Ok(())
}

#[derive(Debug, Subcommand)]
pub enum ValidateCommand {
    /// The seed's §4.1 goniometer chain: manual alignment against the method.
    Goniometer(GoniometerArgs),
    /// RMSE of every angle on simulated gait and sit-to-stand.
    Synthetic(SyntheticArgs),
}

#[derive(Debug, Args)]
pub struct GoniometerArgs {
    /// Orientation noise per sensor: standard deviation per axis, degrees.
    #[arg(long, default_value_t = 0.5)]
    pub noise_deg: f64,
    /// Manual placement error: standard deviation per axis, degrees.
    #[arg(long, default_value_t = 2.0)]
    pub placement_error_deg: f64,
    /// Independent repetitions, each with new placements and mounts.
    #[arg(long, default_value_t = 10)]
    pub trials: usize,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

#[derive(Debug, Args)]
pub struct SyntheticArgs {
    /// Orientation noise per sensor: standard deviation per axis, degrees.
    #[arg(long, default_value_t = 0.5)]
    pub noise_deg: f64,
    /// Heading error of the pelvis sensor's forward axis, degrees.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub forward_axis_error_deg: f64,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

pub fn validate(cmd: ValidateCommand) -> Result<()> {
    match cmd {
        ValidateCommand::Goniometer(a) => {
            let opt = GoniometerOptions {
                noise_deg: a.noise_deg,
                placement_error_deg: a.placement_error_deg,
                trials: a.trials,
                seed: a.seed,
                ..GoniometerOptions::default()
            };
            let r = goniometer::run(&opt)?;
            print!("{}", goniometer_table(&opt, &r));
            Ok(())
        }
        ValidateCommand::Synthetic(a) => {
            print!("{}", synthetic_table(&a)?);
            Ok(())
        }
    }
}

fn goniometer_table(opt: &GoniometerOptions, r: &goniometer::GoniometerResult) -> String {
    let mut s = String::new();
    let steps: Vec<String> = STEPS_DEG.iter().map(|d| format!("{d}")).collect();
    let _ = writeln!(s, "Goniometer chain (seed §4.1), simulated");
    let _ = writeln!(
        s,
        "  G1 and G2 each set to {{{}}}°: {} settings, {} s each at {} Hz, {} trials, {} scored frames per angle",
        steps.join(", "),
        STEPS_DEG.len() * STEPS_DEG.len(),
        opt.hold_s,
        opt.rate_hz,
        opt.trials,
        r.frames
    );
    let _ = writeln!(
        s,
        "  noise model: each sensor's orientation times a random rotation with {}° standard deviation per axis, independent per frame",
        opt.noise_deg
    );
    let _ = writeln!(
        s,
        "  manual alignment: sensor axes taken as link axes; placement off by {}° standard deviation per axis",
        opt.placement_error_deg
    );
    let _ = writeln!(
        s,
        "  method: sensors mounted at uniformly random rotations, N-pose calibration on {} s at 0°/0°",
        opt.calibration_s
    );
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "  RMSE (degrees)        manual G1  manual G2  method G1  method G2"
    );
    let t = SEED_TABLE_1;
    let _ = writeln!(
        s,
        "  seed, Table 1         {:>9.2}  {:>9.2}  {:>9.2}  {:>9.2}",
        t[0], t[1], t[2], t[3]
    );
    let _ = writeln!(
        s,
        "  this run              {:>9.2}  {:>9.2}  {:>9.2}  {:>9.2}",
        r.manual[0], r.manual[1], r.method[0], r.method[1]
    );
    s
}

fn synthetic_table(a: &SyntheticArgs) -> Result<String> {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "RMSE (degrees) against the simulator's truth: random mounts, {}° noise per axis, pelvis forward-axis error {}°, seed {}",
        a.noise_deg, a.forward_axis_error_deg, a.seed
    );
    let motions = [Motion::Gait, Motion::SitToStand, Motion::StepUp];
    let _ = write!(s, "  {:<30}", "angle");
    for m in motions {
        let _ = write!(s, " {:>13}", m.name());
    }
    let _ = writeln!(s);
    let mut columns = Vec::new();
    for m in motions {
        let sim = run_simulation(&SimOptions {
            motion: m,
            duration_s: 22.0,
            noise_deg: a.noise_deg,
            forward_axis_error_deg: a.forward_axis_error_deg,
            turn_deg_per_s: 15.0,
            heading_deg: 170.0,
            seed: a.seed,
            ..SimOptions::default()
        });
        let (_, got) = solve_recording(
            &sim.recording,
            Window::FirstSeconds(2.0),
            &CalibrationOptions::default(),
        )?;
        let mut col = Vec::new();
        for j in Joint::ALL {
            for k in AngleKind::ALL {
                let pick = |series: &angles_csv::AngleSeries| -> Vec<f64> {
                    series
                        .frames
                        .iter()
                        .map(|f| f.get(j).expect("all sensors present")[k.index()])
                        .collect()
                };
                col.push(rmse(&pick(&sim.truth), &pick(&got))?);
            }
        }
        columns.push(col);
    }
    for j in Joint::ALL {
        for k in AngleKind::ALL {
            let _ = write!(s, "  {:<30}", j.angle_column(k));
            for col in &columns {
                let _ = write!(s, " {:>13.3}", col[3 * j.index() + k.index()]);
            }
            let _ = writeln!(s);
        }
    }
    Ok(s)
}

#[derive(Debug, Args)]
pub struct CompareArgs {
    /// The reference angles (an optical system's, say), gaitq's angles CSV format.
    pub reference: PathBuf,
    /// The angles to compare with it.
    pub other: PathBuf,
    /// Cut the common time span into this many cycles for the CMC.
    #[arg(long, default_value_t = 1)]
    pub cycles: usize,
}

pub fn compare(a: CompareArgs) -> Result<()> {
    let (x, y) = (
        formats::read_angles(&a.reference)?,
        formats::read_angles(&a.other)?,
    );
    let rows = crate::pipeline::compare(&x, &y, a.cycles);
    if rows.is_empty() {
        bail!(
            "{} and {} share no time span or no angle",
            a.reference.display(),
            a.other.display()
        );
    }
    println!(
        "{} (reference) vs {}, {} cycle(s) for the CMC",
        a.reference.display(),
        a.other.display(),
        a.cycles.max(1)
    );
    println!(
        "  {:<30} {:>7} {:>9} {:>9} {:>7}",
        "angle", "frames", "RMSE°", "bias°", "CMC"
    );
    for r in rows {
        let cmc = r.cmc.map_or("-".to_owned(), |c| format!("{c:.3}"));
        println!(
            "  {:<30} {:>7} {:>9.3} {:>9.3} {:>7}",
            r.column, r.frames, r.rmse, r.bias, cmc
        );
    }
    Ok(())
}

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
    use crate::report::Report;
    let generated_at = crate::clock::rfc3339(crate::clock::now_us());
    let html = match (&a.input, &a.server, &a.session) {
        (Some(input), None, None) if !input.is_dir() && is_angles_csv(input) => {
            let angles = formats::read_angles(input)?;
            let repetitions = crate::kinematics::gait::repetitions(&angles.frames);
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
            let analysis = crate::pipeline::analyze_recording(
                &rec,
                a.calibration.window()?,
                &a.calibration.options(),
            )
            .with_context(|| format!("calibrating {}", input.display()))?;
            render_analysis(
                &analysis,
                input.display().to_string(),
                import.notes,
                generated_at,
            )
        }
        (None, Some(server), Some(session)) => {
            super::replay::session_report(server, session, generated_at)?
        }
        _ => bail!("give either INPUT or --server URL --session ID"),
    };
    std::fs::write(&a.output, html).with_context(|| format!("writing {}", a.output.display()))?;
    eprintln!("wrote {}", a.output.display());
    Ok(())
}

pub fn render_analysis(
    analysis: &crate::pipeline::Analysis,
    source: String,
    notes: Vec<String>,
    generated_at: String,
) -> String {
    crate::report::Report {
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
