//! An ending session's gait figures (or repetitions), from its stored
//! frames.

use crate::kinematics::FrameAngles;
use crate::kinematics::gait::{Exercise, ExerciseFigures};
use crate::storage::StoredFrame;

/// The gait figures cover at most the last this many frames of a session
/// (an hour at 100 Hz), which bounds the memory and time they take.
pub(super) const MAX_ANALYSIS_FRAMES: usize = 360_000;

/// The session's figures for its exercise, from its frames; `None` when
/// their time stamps do not increase (they cannot give durations).
pub(super) fn session_figures(
    exercise: Option<Exercise>,
    frames: &[StoredFrame],
) -> Option<ExerciseFigures> {
    let times: Vec<f64> = frames.iter().map(|f| f.timestamp_us as f64 / 1e6).collect();
    if times.windows(2).any(|w| w[1] <= w[0]) {
        return None;
    }
    let angles: Vec<FrameAngles> = frames.iter().map(StoredFrame::angles).collect();
    let (left, right): (Vec<_>, Vec<_>) = frames
        .iter()
        .map(|f| {
            let [l, r] = f.shanks();
            (l, r)
        })
        .unzip();
    Some(ExerciseFigures::of(
        exercise,
        &times,
        [&left, &right],
        &angles,
    ))
}
