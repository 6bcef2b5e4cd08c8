//! An ending session's gait figures (or repetitions), from its stored
//! frames.

use crate::kinematics::FrameAngles;
use crate::kinematics::gait::{Exercise, ExerciseFigures};
use crate::session::SessionRecord;
use crate::storage::{Store, StoredFrame};
use tokio::sync::Semaphore;
use tracing::{Span, warn};

/// The gait figures cover at most the last this many frames of a session
/// (an hour at 100 Hz), which bounds the memory and time they take.
const MAX_ANALYSIS_FRAMES: usize = 360_000;

/// An ending session's figures from its stored frames: CPU over the whole
/// session, off the async threads, and a few sessions at a time (`turns`;
/// each may hold an hour of frames while it is analysed, and a thousand
/// ending at once must not). `None` when its frames cannot be read.
pub(super) async fn of_stored(
    turns: &Semaphore,
    store: &Store,
    record: &SessionRecord,
    span: &Span,
) -> Option<ExerciseFigures> {
    let _turn = turns.acquire().await;
    match store
        .load_frames_tail(&record.session_id, MAX_ANALYSIS_FRAMES)
        .await
    {
        Ok(mut frames) => {
            let excess = frames.len().saturating_sub(MAX_ANALYSIS_FRAMES);
            frames.drain(..excess);
            let exercise = record.state.exercise;
            tokio::task::spawn_blocking(move || session_figures(exercise, &frames))
                .await
                .unwrap_or(None)
        }
        Err(e) => {
            warn!(parent: span, error = %e, "stored frames unreadable; the summary has no gait figures");
            None
        }
    }
}

/// The session's figures for its exercise, from its frames; `None` when
/// their time stamps do not increase (they cannot give durations).
fn session_figures(exercise: Option<Exercise>, frames: &[StoredFrame]) -> Option<ExerciseFigures> {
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
