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
        noise_deg: 0.5,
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
