//! `gaitq validate`: the seed's validation, reproduced in simulation.

use anyhow::Result;
use clap::{Args, Subcommand};
use gaitq::analysis::{Window, solve_recording};
use gaitq::kinematics::metrics::rmse;
use gaitq::kinematics::{AngleKind, CalibrationOptions, Joint};
use gaitq::model::AngleSeries;
use gaitq::sim::goniometer::{self, GoniometerOptions, SEED_TABLE_1, STEPS_DEG};
use gaitq::sim::{Motion, SimOptions, simulate as run_simulation};
use std::fmt::Write as _;

#[derive(Debug, Subcommand)]
pub enum ValidateCommand {
    /// The seed's §4.1 goniometer chain: manual alignment against the method.
    Goniometer(GoniometerArgs),
    /// RMSE of every angle on simulated gait and sit-to-stand.
    Synthetic(SyntheticArgs),
    /// The static and the walking calibration side by side, on a crooked
    /// pelvis sensor and misleading magnetometers.
    Walking(super::validate_walking::WalkingArgs),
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
    /// The random number generator's seed (not the paper).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

#[derive(Debug, Args)]
pub struct SyntheticArgs {
    /// Orientation noise per sensor: the RMS angle of each sample's error
    /// rotation, degrees (per axis: this / √3).
    #[arg(long, default_value_t = 1.0)]
    pub noise_deg: f64,
    /// Heading error of the pelvis sensor's forward axis, degrees.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub forward_axis_error_deg: f64,
    /// The random number generator's seed (not the paper).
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
        ValidateCommand::Walking(a) => super::validate_walking::walking(&a),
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
        "RMSE (degrees) against the simulator's truth: random mounts, {}° RMS noise per sensor, pelvis forward-axis error {}°, random seed {}",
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
            noise_rms_deg: a.noise_deg,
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
                let pick = |series: &AngleSeries| -> Vec<f64> {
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
