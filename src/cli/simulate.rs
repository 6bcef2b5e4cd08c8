//! `gaitq simulate`: a synthetic recording and its ground-truth angles.

use super::args::write_file;
use anyhow::{Result, bail};
use clap::Args;
use gaitq::formats::{angles_csv, recording_csv};
use gaitq::sim::{Motion, SimOptions, simulate as run_simulation};
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// gait, sit-to-stand, step-up, knee-rom (seated knee flexion and
    /// extension) or hip-rom (standing hip flexion), the last two one leg
    /// at a time.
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
    /// Orientation noise per sensor: the RMS angle of each sample's error
    /// rotation, degrees (per axis: this / √3).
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
    /// Turn round (180° in 2 s) every this many seconds after the N-pose; 0: never.
    #[arg(long, default_value_t = 0.0)]
    pub turn_round_every: f64,
    /// One-sided, non-zero-mean secondary motions on the right leg (8° hip
    /// rotation, 3° knee adduction, −5° knee rotation, 15 % more knee flexion, 6° toe-out).
    #[arg(long)]
    pub lopsided: bool,
    /// Gait's hip adduction peaking in loading response and its abduction in initial swing,
    /// as in measured gait, where adduction partly follows flexion (otherwise a quarter
    /// stride behind flexion).
    #[arg(long)]
    pub measured_hip_adduction: bool,
    /// knee-rom and hip-rom: the mean peak flexion, degrees.
    #[arg(long, default_value_t = 105.0)]
    pub rom_peak_deg: f64,
    /// knee-rom and hip-rom: the mean lag of extension after a peak, degrees.
    #[arg(long, default_value_t = 5.0)]
    pub rom_lag_deg: f64,
    /// knee-rom and hip-rom: each repetition's peak is drawn from the mean ±this, its lag
    /// from ±a quarter of this, degrees.
    #[arg(long, default_value_t = 8.0)]
    pub rom_spread_deg: f64,
    /// Gait's ankle curves scaled: dorsiflexion, inversion, internal rotation.
    #[arg(long, value_parser = three, default_value = "1,1,1")]
    pub ankle_scale: [f64; 3],
    /// Gait's ankle curves shifted later in the stride, fractions of it:
    /// dorsiflexion, inversion, internal rotation.
    #[arg(long, value_parser = three, default_value = "0,0,0", allow_hyphen_values = true)]
    pub ankle_shift: [f64; 3],
    /// Each sensor's heading offset, drawn from ±this many degrees (180: any heading, as
    /// with 6-D fusion).
    #[arg(long, default_value_t = 0.0)]
    pub mag_offset_deg: f64,
    /// Every sensor's heading offset exactly ±--mag-offset-deg, only its sign drawn.
    #[arg(long, requires = "mag_offset_deg")]
    pub mag_offset_fixed: bool,
    /// Each sensor's heading drift, drawn from ±this, degrees per minute.
    #[arg(long, default_value_t = 0.0)]
    pub mag_drift_deg_per_min: f64,
    /// A sudden heading step of the right shank's sensor: DEG,AT_S (degrees, at seconds).
    #[arg(long, value_name = "DEG,AT_S", value_parser = parse_pair, allow_hyphen_values = true)]
    pub mag_step_deg: Option<(f64, f64)>,
    /// Stand still (the N-pose) from AT_S for LEN_S seconds: AT_S,LEN_S.
    #[arg(long, value_name = "AT_S,LEN_S", value_parser = parse_pair)]
    pub stand_still: Option<(f64, f64)>,
    /// The random number generator's seed (not the paper).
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
    if !((0.0..=180.0).contains(&a.mag_offset_deg) && a.mag_drift_deg_per_min >= 0.0) {
        bail!("--mag-offset-deg must be within 0..=180 and --mag-drift-deg-per-min not negative");
    }
    if a.turn_round_every != 0.0 && a.turn_round_every < 4.0 {
        bail!("--turn-round-every must be 0 (never) or at least 4 seconds");
    }
    let sim = run_simulation(&SimOptions {
        motion: a.motion,
        duration_s: a.duration,
        rate_hz: a.rate,
        npose_s: a.npose_seconds,
        random_mounts: !a.aligned_mounts,
        noise_rms_deg: a.noise_deg,
        forward_axis_error_deg: a.forward_axis_error_deg,
        heading_deg: a.heading_deg,
        turn_deg_per_s: a.turn_deg_per_s,
        turn_round_every_s: a.turn_round_every,
        lopsided: a.lopsided,
        measured_hip_adduction: a.measured_hip_adduction,
        ankle: gaitq::sim::AnkleVariant {
            scale: a.ankle_scale,
            shift: a.ankle_shift,
        },
        rom: gaitq::sim::RomDraw {
            peak_deg: a.rom_peak_deg,
            lag_deg: a.rom_lag_deg,
            spread_deg: a.rom_spread_deg,
            seed: a.seed,
        },
        mag_offset_deg: a.mag_offset_deg,
        mag_offset_fixed: a.mag_offset_fixed,
        mag_drift_deg_per_min: a.mag_drift_deg_per_min,
        mag_step: a.mag_step_deg,
        stand_still: a.stand_still,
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

/// Two numbers, `A,B` (a step's degrees and time; a pause's start and length).
fn parse_pair(s: &str) -> Result<(f64, f64), String> {
    let bad = || format!("`{s}` is not two numbers A,B (for example 20,300)");
    let (deg, at) = s.split_once(',').ok_or_else(bad)?;
    let deg: f64 = deg.trim().parse().map_err(|_| bad())?;
    let at: f64 = at.trim().parse().map_err(|_| bad())?;
    if !(deg.is_finite() && at.is_finite() && at >= 0.0) {
        // The second number is a time or a length: never negative.
        return Err(bad());
    }
    Ok((deg, at))
}

/// Three comma-separated numbers.
fn three(s: &str) -> Result<[f64; 3], String> {
    let parts: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| format!("`{s}`: {e}"))?;
    match parts[..] {
        [a, b, c] if parts.iter().all(|x| x.is_finite()) => Ok([a, b, c]),
        _ => Err(format!("`{s}`: give three numbers, as in 1,1,1")),
    }
}
