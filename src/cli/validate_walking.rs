//! `gaitq validate walking`: the static N-pose method and the walking
//! calibration side by side on the scenarios of a crooked pelvis sensor
//! and misleading magnetometers, against the simulator's truth.

use anyhow::Result;
use clap::Args;
use gaitq::analysis::{Window, solve_recording, walking_window};
use gaitq::kinematics::{CalibrationOptions, LegHeadings};
use gaitq::model::AngleSeries;
use gaitq::sim::{Motion, SimOptions, simulate};
use std::fmt::Write as _;

#[derive(Debug, Args)]
pub struct WalkingArgs {
    /// Noise per sensor: the RMS angle of each sample's error rotation, degrees.
    #[arg(long, default_value_t = 1.0)]
    pub noise_deg: f64,
    /// Random seeds per scenario (mounts, noise, heading errors).
    #[arg(long, default_value_t = 5)]
    pub seeds: u64,
    /// Instead of the scenarios: the sweep across noise levels (0.5–3° RMS,
    /// and 0.05° steps from 0.5 to 2°) and ankle motions, against the
    /// bound an angle's noise sets, the ankles' rows apart.
    #[arg(long)]
    pub sweep: bool,
}

const NPOSE_S: f64 = 2.0;
const WALK_S: f64 = 20.0;

/// One row of the table: a name, the recordings that make it, and how the
/// walking calibration ties the legs' headings to the pelvis sensor's.
struct Scenario {
    name: &'static str,
    cases: Vec<SimOptions>,
    headings: LegHeadings,
}

fn scenarios(noise_rms_deg: f64, seeds: u64) -> Vec<Scenario> {
    let base = SimOptions {
        noise_rms_deg,
        npose_s: NPOSE_S,
        ..SimOptions::default()
    };
    let short = |lopsided: bool| -> Vec<SimOptions> {
        let mut v = Vec::new();
        for motion in [Motion::Gait, Motion::SitToStand] {
            for error in [20.0, 45.0, 90.0, 180.0] {
                for seed in 1..=seeds {
                    v.push(SimOptions {
                        motion,
                        duration_s: NPOSE_S + WALK_S,
                        forward_axis_error_deg: error,
                        lopsided,
                        seed,
                        ..base.clone()
                    });
                }
            }
        }
        v
    };
    let long = |opt: SimOptions| -> Vec<SimOptions> {
        (1..=seeds)
            .map(|seed| SimOptions {
                duration_s: 600.0,
                turn_round_every_s: 60.0,
                seed,
                ..opt.clone()
            })
            .collect()
    };
    // Every sensor 10° off, as in a field that misleads them all.
    let disturbed = SimOptions {
        mag_offset_deg: 10.0,
        mag_offset_fixed: true,
        mag_drift_deg_per_min: 0.5,
        ..base.clone()
    };
    let measured = SimOptions {
        measured_hip_adduction: true,
        ..disturbed.clone()
    };
    let six_d = SimOptions {
        mag_offset_deg: 180.0,
        mag_drift_deg_per_min: 0.5,
        ..base.clone()
    };
    let crooked = SimOptions {
        forward_axis_error_deg: 20.0,
        lopsided: true,
        ..disturbed.clone()
    };
    vec![
        Scenario {
            headings: LegHeadings::Auto,
            name: "pelvis axis 20–180° off, gait and sit-to-stand",
            cases: short(false),
        },
        Scenario {
            headings: LegHeadings::Auto,
            name: "the same, lopsided",
            cases: short(true),
        },
        Scenario {
            headings: LegHeadings::Auto,
            name: "drift ±0.5°/min per sensor, 10 min with turns",
            cases: long(SimOptions {
                mag_drift_deg_per_min: 0.5,
                ..base.clone()
            }),
        },
        Scenario {
            headings: LegHeadings::Auto,
            name: "offsets ±10° each + drift ±0.5°/min, 10 min with turns",
            cases: long(disturbed.clone()),
        },
        Scenario {
            headings: LegHeadings::Trusted,
            name: "the same, --leg-headings trusted",
            cases: long(disturbed.clone()),
        },
        Scenario {
            headings: LegHeadings::Auto,
            name: "the same + pelvis axis 20° off + lopsided",
            cases: long(crooked.clone()),
        },
        Scenario {
            headings: LegHeadings::Trusted,
            name: "the same, --leg-headings trusted",
            cases: long(crooked),
        },
        Scenario {
            headings: LegHeadings::Auto,
            name: "6-D fusion: offsets ±180°, drift ±0.5°/min, 10 min",
            cases: long(six_d.clone()),
        },
        Scenario {
            headings: LegHeadings::Trusted,
            name: "the same, --leg-headings trusted",
            cases: long(six_d),
        },
        Scenario {
            headings: LegHeadings::Auto,
            name: "offsets ±10° each + drift, hip adduction as in measured gait",
            cases: long(measured.clone()),
        },
        Scenario {
            headings: LegHeadings::Trusted,
            name: "the same, --leg-headings trusted",
            cases: long(measured),
        },
        Scenario {
            headings: LegHeadings::Auto,
            name: "6-D fusion, hip adduction as in measured gait",
            cases: long(SimOptions {
                mag_offset_deg: 180.0,
                mag_drift_deg_per_min: 0.5,
                measured_hip_adduction: true,
                ..base.clone()
            }),
        },
        Scenario {
            headings: LegHeadings::Auto,
            name: "a 20° heading step of one sensor at 5 min",
            cases: long(SimOptions {
                mag_step: Some((20.0, 300.0)),
                ..base.clone()
            }),
        },
        Scenario {
            headings: LegHeadings::Auto,
            name: "60 s standing still at 4 min (drift, lopsided)",
            cases: long(SimOptions {
                stand_still: Some((240.0, 60.0)),
                mag_drift_deg_per_min: 0.5,
                lopsided: true,
                ..base.clone()
            }),
        },
        Scenario {
            headings: LegHeadings::Auto,
            name: "no disturbance",
            cases: (1..=seeds)
                .flat_map(|seed| {
                    [Motion::Gait, Motion::SitToStand].map(|motion| SimOptions {
                        motion,
                        duration_s: NPOSE_S + WALK_S,
                        seed,
                        ..base.clone()
                    })
                })
                .collect(),
        },
    ]
}

/// The worst RMSE over the 18 angles.
fn worst_rmse(truth: &AngleSeries, got: &AngleSeries) -> Result<f64> {
    Ok(super::validate_sweep::angle_rmses(truth, got)?
        .into_iter()
        .map(|(_, _, r)| r)
        .fold(0.0, f64::max))
}

pub fn walking(a: &WalkingArgs) -> Result<()> {
    if a.sweep {
        return super::validate_sweep::sweep(a.seeds);
    }
    let mut s = String::new();
    let _ = writeln!(
        s,
        "worst RMSE over the 18 angles (degrees) against the simulator's truth: 60 Hz, random mounts, {}° RMS noise per sensor (the RMS angle of each sample's error rotation), {} seeds; walking calibration on {NPOSE_S} s N-pose + {WALK_S} s movement",
        a.noise_deg, a.seeds
    );
    let _ = writeln!(
        s,
        "  {:<84} {:>7} {:>14} {:>14} {:>7} {:>7}",
        "scenario", "cases", "static", "walking", "warned", "linked"
    );
    let options = CalibrationOptions::default();
    for sc in scenarios(a.noise_deg, a.seeds) {
        let (mut fixed, mut walked) = ((f64::INFINITY, 0f64), (f64::INFINITY, 0f64));
        // The cases whose calibration warns that a joint's sensors disagree
        // (the legs' headings trusted), and those that linked the legs
        // through the hips.
        let (mut warned, mut linked) = (0, 0);
        for opt in &sc.cases {
            let sim = simulate(opt);
            let (_, f) = solve_recording(&sim.recording, Window::FirstSeconds(NPOSE_S), &options)?;
            let (window, mut walking) = walking_window(&sim.recording, NPOSE_S, WALK_S, &options);
            walking.leg_headings = sc.headings;
            let (cal, w) = solve_recording(&sim.recording, window, &walking)?;
            warned += usize::from(cal.warns_sensors_disagree());
            linked += usize::from(cal.walking.as_ref().is_some_and(|w| w.legs_linked));
            let (f, w) = (worst_rmse(&sim.truth, &f)?, worst_rmse(&sim.truth, &w)?);
            fixed = (fixed.0.min(f), fixed.1.max(f));
            walked = (walked.0.min(w), walked.1.max(w));
        }
        let range = |(lo, hi): (f64, f64)| format!("{lo:.2}–{hi:.2}");
        let _ = writeln!(
            s,
            "  {:<84} {:>7} {:>14} {:>14} {:>7} {:>7}",
            sc.name,
            sc.cases.len(),
            range(fixed),
            range(walked),
            warned,
            linked
        );
    }
    print!("{s}");
    Ok(())
}
