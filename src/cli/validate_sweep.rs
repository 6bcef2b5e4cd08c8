//! `gaitq validate walking --sweep`: the walking calibration across noise
//! levels and ankle motions, against the bound an angle's noise sets
//! (`floor = noise_RMS × √(2/3)`, the noise of two sensors in one of three
//! angles, plus 0.5°), with the ankles' rows apart from the hips' and
//! knees', so that a cliff in noise or a kind of ankle motion shows.

use anyhow::Result;
use gaitq::analysis::{solve_recording, walking_window};
use gaitq::kinematics::heading::HeadingState;
use gaitq::kinematics::metrics::rmse;
use gaitq::kinematics::{AngleKind, CalibrationOptions, Joint, JointKind};
use gaitq::model::AngleSeries;
use gaitq::sim::{AnkleVariant, SimOptions, simulate};
use std::fmt::Write as _;

const NPOSE_S: f64 = 2.0;
const WALK_S: f64 = 20.0;

/// The worst RMSE of one recording over the hips' and knees' angles, and
/// over the ankles'; whether a calibration left an ankle undetermined,
/// and whether one still was at the end.
struct Case {
    legs: f64,
    ankles: f64,
    undetermined: bool,
    unfound: bool,
}

/// Every angle's RMSE against the truth.
pub(super) fn angle_rmses(
    truth: &AngleSeries,
    got: &AngleSeries,
) -> Result<Vec<(Joint, AngleKind, f64)>> {
    let mut out = Vec::new();
    for j in Joint::ALL {
        for k in AngleKind::ALL {
            let pick = |s: &AngleSeries| -> Vec<f64> {
                s.frames
                    .iter()
                    .map(|f| f.get(j).map_or(f64::NAN, |a| a[k.index()]))
                    .collect()
            };
            out.push((j, k, rmse(&pick(truth), &pick(got))?));
        }
    }
    Ok(out)
}

fn run(opt: &SimOptions) -> Result<Case> {
    let sim = simulate(opt);
    let (window, options) = walking_window(
        &sim.recording,
        NPOSE_S,
        WALK_S,
        &CalibrationOptions::default(),
    );
    let (cal, got) = solve_recording(&sim.recording, window, &options)?;
    let ankles = [Joint::ALL[4], Joint::ALL[5]];
    let undetermined = cal.walking.as_ref().is_some_and(|w| {
        ankles
            .iter()
            .any(|a| w.heading.undetermined[a.index()].is_some())
    });
    // The tracker's last word on each ankle, from a second solve of the
    // same frames (solve_recording keeps its solver to itself).
    let mut solver = gaitq::kinematics::StreamSolver::new(&cal);
    for (t, f) in sim.recording.times.iter().zip(&sim.recording.frames) {
        solver.corrected(*t, f);
    }
    let unfound = solver.heading().is_some_and(|h| {
        ankles
            .iter()
            .any(|a| h[a.index()].state == HeadingState::Undetermined)
    });
    let (mut legs, mut ank) = (0f64, 0f64);
    for (j, _, r) in angle_rmses(&sim.truth, &got)? {
        if j.kind == JointKind::Ankle {
            ank = ank.max(r);
        } else {
            legs = legs.max(r);
        }
    }
    Ok(Case {
        legs,
        ankles: ank,
        undetermined,
        unfound,
    })
}

/// The worst over several recordings, and how many calibrations left an
/// ankle undetermined (and how many streams never found it).
#[derive(Default)]
struct Worst {
    legs: f64,
    ankles: f64,
    undetermined: usize,
    unfound: usize,
}

impl Worst {
    fn add(&mut self, c: &Case) {
        self.legs = self.legs.max(c.legs);
        self.ankles = self.ankles.max(c.ankles);
        self.undetermined += usize::from(c.undetermined);
        self.unfound += usize::from(c.unfound);
    }

    fn worst(&self) -> f64 {
        self.legs.max(self.ankles)
    }
}

fn bound(noise_rms_deg: f64) -> f64 {
    noise_rms_deg * (2.0f64 / 3.0).sqrt() + 0.5
}

/// The three disturbances of the sweep: 6-D fusion (offsets anywhere),
/// magnetometers misled by up to ±10° each (drawn), and by exactly ±10°.
fn disturbances() -> [(&'static str, SimOptions); 3] {
    let drift = SimOptions {
        mag_drift_deg_per_min: 0.5,
        ..SimOptions::default()
    };
    [
        (
            "6-D: offsets in ±180°",
            SimOptions {
                mag_offset_deg: 180.0,
                ..drift.clone()
            },
        ),
        (
            "offsets drawn in ±10°",
            SimOptions {
                mag_offset_deg: 10.0,
                ..drift.clone()
            },
        ),
        (
            "offsets of ±10° (fixed)",
            SimOptions {
                mag_offset_deg: 10.0,
                mag_offset_fixed: true,
                ..drift
            },
        ),
    ]
}

fn long(opt: &SimOptions, duration_s: f64, noise_rms_deg: f64, seed: u64) -> SimOptions {
    SimOptions {
        duration_s,
        turn_round_every_s: 60.0,
        noise_rms_deg,
        seed,
        ..opt.clone()
    }
}

fn mark(ok: bool) -> &'static str {
    if ok { "ok" } else { "OVER" }
}

/// The ankle motions the sweep varies: amplitudes and phases of each of
/// the three angles, and hips as in measured gait.
fn ankle_motions() -> Vec<(&'static str, SimOptions)> {
    let with = |scale: [f64; 3], shift: [f64; 3]| SimOptions {
        ankle: AnkleVariant { scale, shift },
        ..SimOptions::default()
    };
    vec![
        ("plain", SimOptions::default()),
        ("dorsiflexion × 0.5", with([0.5, 1.0, 1.0], [0.0; 3])),
        ("dorsiflexion × 2", with([2.0, 1.0, 1.0], [0.0; 3])),
        ("inversion × 0", with([1.0, 0.0, 1.0], [0.0; 3])),
        ("inversion × 2.5", with([1.0, 2.5, 1.0], [0.0; 3])),
        ("rotation × 0", with([1.0, 1.0, 0.0], [0.0; 3])),
        ("rotation × 2.5", with([1.0, 1.0, 2.5], [0.0; 3])),
        (
            "inversion and rotation a quarter stride later",
            with([1.0; 3], [0.0, 0.25, 0.25]),
        ),
        (
            "dorsiflexion half a stride later",
            with([1.0; 3], [0.5, 0.0, 0.0]),
        ),
        (
            "hip adduction as in measured gait",
            SimOptions {
                measured_hip_adduction: true,
                ..SimOptions::default()
            },
        ),
    ]
}

/// The sweep's three tables.
pub fn sweep(seeds: u64) -> Result<()> {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "walking calibration (AUTO) across noise, worst RMSE (degrees) per angle over seeds 1–{seeds}: hips and knees, ankles; bound = noise × √(2/3) + 0.5°; 10 min of gait with turns, drift ±0.5°/min; 'undetermined': calibrations that left an ankle so (and streams that never found it)"
    );
    let _ = writeln!(
        s,
        "  {:<26} {:>6} {:>7} {:>12} {:>8} {:>6} {:>14}",
        "disturbance", "noise", "bound", "hips, knees", "ankles", "", "undetermined"
    );
    for (name, opt) in disturbances() {
        for level in [0.5, 1.0, 1.5, 2.0, 2.5, 3.0] {
            let mut w = Worst::default();
            for seed in 1..=seeds {
                w.add(&run(&long(&opt, 600.0, level, seed))?);
            }
            let b = bound(level);
            let _ = writeln!(
                s,
                "  {name:<26} {level:>6.2} {b:>7.2} {:>12.2} {:>8.2} {:>6} {:>9} ({})",
                w.legs,
                w.ankles,
                mark(w.worst() <= b),
                w.undetermined,
                w.unfound
            );
        }
    }
    let _ = writeln!(
        s,
        "\n6-D in steps of 0.05° RMS, seeds 1 and 2, 2 min of gait: worst RMSE, and the step from the level before"
    );
    let _ = writeln!(
        s,
        "  {:>6} {:>7} {:>12} {:>8} {:>7} {:>6}",
        "noise", "bound", "hips, knees", "ankles", "step", ""
    );
    let (_, six_d) = &disturbances()[0];
    let mut last: Option<f64> = None;
    let mut largest_step: f64 = 0.0;
    for i in 0..=30 {
        let level = 0.5 + 0.05 * i as f64;
        let mut w = Worst::default();
        for seed in 1..=2 {
            w.add(&run(&long(six_d, 120.0, level, seed))?);
        }
        let step = last.map_or(0.0, |l| (w.worst() - l).abs());
        largest_step = largest_step.max(step);
        last = Some(w.worst());
        let _ = writeln!(
            s,
            "  {level:>6.2} {:>7.2} {:>12.2} {:>8.2} {step:>7.2} {:>6}",
            bound(level),
            w.legs,
            w.ankles,
            mark(w.worst() <= bound(level) && step <= 0.5)
        );
    }
    let _ = writeln!(s, "  largest step {largest_step:.2}° (at most 0.5°)");
    let _ = writeln!(
        s,
        "\nankle motions, 6-D, seeds 1–3, 2 min of gait: worst RMSE at 1° and 2° RMS noise (bounds {:.2}, {:.2})",
        bound(1.0),
        bound(2.0)
    );
    let _ = writeln!(
        s,
        "  'undetermined' as above; an ankle undetermined at calibration and never found is flagged so (rating 0), not reported as good: its RMSE is the provisional offset's"
    );
    let _ = writeln!(
        s,
        "  {:<48} {:>12} {:>8} {:>7} {:>12} {:>8} {:>7} {:>8}",
        "ankle motion", "1°: legs", "ankles", "undet.", "2°: legs", "ankles", "undet.", ""
    );
    for (name, motion) in ankle_motions() {
        let six_d = SimOptions {
            mag_offset_deg: 180.0,
            mag_drift_deg_per_min: 0.5,
            ..motion
        };
        let mut row = Vec::new();
        let (mut ok, mut flagged) = (true, true);
        for level in [1.0, 2.0] {
            let mut w = Worst::default();
            for seed in 1..=3 {
                w.add(&run(&long(&six_d, 120.0, level, seed))?);
            }
            ok &= w.worst() <= bound(level);
            flagged &= w.legs <= bound(level) && (w.ankles <= bound(level) || w.unfound == 3);
            row.push(w);
        }
        let verdict = match (ok, flagged) {
            (true, _) => "ok",
            (false, true) => "flagged",
            (false, false) => "OVER",
        };
        let _ = writeln!(
            s,
            "  {name:<48} {:>12.2} {:>8.2} {:>7} {:>12.2} {:>8.2} {:>7} {verdict:>8}",
            row[0].legs, row[0].ankles, row[0].unfound, row[1].legs, row[1].ankles, row[1].unfound,
        );
    }
    print!("{s}");
    Ok(())
}
