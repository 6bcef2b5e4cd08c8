//! The per-frame solve (7 orientations in, 18 angles out) and a
//! 1-million-frame batch. `cargo bench --bench kinematics`.

use divan::{Bencher, black_box, counter::ItemsCount};
use gaitq::analysis::Window;
use gaitq::kinematics::{Calibration, CalibrationOptions, FrameAngles, SensorFrame, Solver};
use gaitq::sim::{SimOptions, simulate};

fn main() {
    divan::main();
}

fn setup(frames: usize) -> (Solver, Vec<SensorFrame>) {
    let sim = simulate(&SimOptions {
        duration_s: 12.0,
        noise_rms_deg: 0.5 * 3f64.sqrt(),
        turn_deg_per_s: 20.0,
        ..SimOptions::default()
    });
    let rec = sim.recording;
    let cal = Calibration::compute(
        &rec.frames[Window::FirstSeconds(2.0).frames(&rec)],
        &CalibrationOptions::default(),
    )
    .unwrap();
    let frames = rec.frames.iter().copied().cycle().take(frames).collect();
    (Solver::new(&cal), frames)
}

#[divan::bench]
fn per_frame(bencher: Bencher) {
    let (solver, frames) = setup(720);
    let mut i = 0;
    bencher.counter(ItemsCount::new(1usize)).bench_local(|| {
        i = (i + 1) % frames.len();
        solver.joint_angles(black_box(&frames[i]))
    });
}

#[divan::bench(sample_count = 10, sample_size = 1)]
fn batch_1m(bencher: Bencher) {
    const N: usize = 1_000_000;
    let (solver, frames) = setup(N);
    let mut out: Vec<FrameAngles> = Vec::with_capacity(N);
    bencher.counter(ItemsCount::new(N)).bench_local(|| {
        out.clear();
        solver.joint_angles_batch(black_box(&frames), &mut out);
        black_box(out.len())
    });
}

/// A walking calibration's stream: heading correction, then the solve, one
/// frame at a time at 60 Hz frame times (the per-frame cost of tracking is
/// this minus `per_frame`).
#[divan::bench]
fn per_frame_with_heading_correction(bencher: Bencher) {
    let sim = simulate(&SimOptions {
        duration_s: 60.0,
        noise_rms_deg: 0.5 * 3f64.sqrt(),
        mag_drift_deg_per_min: 0.5,
        ..SimOptions::default()
    });
    let rec = sim.recording;
    let (window, options) =
        gaitq::analysis::walking_window(&rec, 2.0, 20.0, &CalibrationOptions::default());
    let cal = Calibration::compute(&rec.frames[window.frames(&rec)], &options).unwrap();
    let mut solver = gaitq::kinematics::StreamSolver::new(&cal);
    let mut i = 0usize;
    bencher.counter(ItemsCount::new(1usize)).bench_local(|| {
        i += 1;
        let k = i % rec.len();
        // Time runs on past the recording, as a stream's would.
        solver.solve(i as f64 / 60.0, black_box(&rec.frames[k])).1
    });
}
