//! A walking calibration's window, whoever reads its frames (a gRPC
//! stream, a file): the N-pose by the frames' time stamps, at most
//! [`MAX_MOVEMENT_S`] of movement after it, and the rate from the time
//! stamps, which the movement's stillness test needs.

use super::{CalibrationError, CalibrationOptions};

/// The most movement a walking calibration takes, seconds.
pub const MAX_MOVEMENT_S: f64 = 60.0;
/// The N-pose of a walking calibration when none is asked for, seconds.
pub const DEFAULT_NPOSE_S: f64 = 2.0;
/// The longest N-pose, seconds.
pub const MAX_NPOSE_S: f64 = 30.0;

/// The N-pose a walking calibration asks for: 0 takes
/// [`DEFAULT_NPOSE_S`].
pub fn npose_seconds(requested: f64) -> Result<f64, CalibrationError> {
    match requested {
        0.0 => Ok(DEFAULT_NPOSE_S),
        x if x.is_finite() && x > 0.0 && x <= MAX_NPOSE_S => Ok(x),
        x => Err(CalibrationError::InvalidOption {
            field: "npose_seconds",
            reason: format!("must be more than 0 and at most {MAX_NPOSE_S} seconds, got {x}"),
        }),
    }
}

/// A calibration window's clock: fed each accepted frame's time stamp in
/// order, it counts the N-pose's frames and measures the window.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct WindowClock {
    /// The N-pose's length, µs; `None` for the N-pose method, whose every
    /// frame is still.
    npose_us: Option<i64>,
    first_us: Option<i64>,
    frames: usize,
    npose_frames: usize,
    /// The last frame's time after the first's, µs.
    last_us: i64,
}

impl WindowClock {
    /// A clock for an N-pose of `npose_s` seconds (walking) or none.
    pub fn new(npose_s: Option<f64>) -> WindowClock {
        WindowClock {
            npose_us: npose_s.map(|s| (s * 1e6) as i64),
            ..WindowClock::default()
        }
    }

    /// One accepted frame.
    pub fn accept(&mut self, timestamp_us: i64) {
        let t0 = *self.first_us.get_or_insert(timestamp_us);
        if self.npose_us.is_some_and(|n| timestamp_us - t0 < n) {
            self.npose_frames += 1;
        }
        self.last_us = self.last_us.max(timestamp_us - t0);
        self.frames += 1;
    }

    /// The frames' rate from their time stamps; `None` for fewer than two
    /// frames or no time between them.
    pub fn rate_hz(&self) -> Option<f64> {
        (self.last_us > 0 && self.frames > 1)
            .then(|| (self.frames - 1) as f64 * 1e6 / self.last_us as f64)
    }

    /// `options` for this window: its N-pose's frames and its rate, once
    /// the movement after the N-pose is within [`MAX_MOVEMENT_S`].
    pub fn options(
        &self,
        options: CalibrationOptions,
    ) -> Result<CalibrationOptions, CalibrationError> {
        if let Some(npose_us) = self.npose_us {
            let seconds = (self.last_us - npose_us) as f64 / 1e6;
            if seconds > MAX_MOVEMENT_S {
                return Err(CalibrationError::TooMuchMovement { seconds });
            }
        }
        Ok(CalibrationOptions {
            npose_frames: self.npose_frames,
            rate_hz: self.rate_hz().unwrap_or(options.rate_hz),
            ..options
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_clock_counts_the_npose_by_time_and_caps_the_movement() {
        // 100 Hz: 2 s of N-pose, then 10 s of movement.
        let mut clock = WindowClock::new(Some(2.0));
        for i in 0..1200 {
            clock.accept(5_000_000 + i * 10_000);
        }
        let o = clock.options(CalibrationOptions::default()).unwrap();
        assert_eq!(o.npose_frames, 200);
        assert!((o.rate_hz - 100.0).abs() < 1e-9, "{}", o.rate_hz);
        let mut long = WindowClock::new(Some(2.0));
        for i in 0..=6_300 {
            long.accept(i * 10_000);
        }
        assert!(matches!(
            long.options(CalibrationOptions::default()),
            Err(CalibrationError::TooMuchMovement { seconds }) if (seconds - 61.0).abs() < 1e-9
        ));
        // The N-pose method: every frame is still, any length.
        let mut still = WindowClock::new(None);
        for i in 0..10_000 {
            still.accept(i * 10_000);
        }
        assert_eq!(
            still
                .options(CalibrationOptions::default())
                .unwrap()
                .npose_frames,
            0
        );
    }

    #[test]
    fn the_npose_length_is_checked() {
        assert_eq!(npose_seconds(0.0).unwrap(), DEFAULT_NPOSE_S);
        assert_eq!(npose_seconds(3.5).unwrap(), 3.5);
        for bad in [-1.0, 30.5, f64::NAN, f64::INFINITY] {
            assert!(npose_seconds(bad).is_err(), "{bad}");
        }
    }
}
