//! A watcher's frame rate: which frames of a stream it is sent.

/// At most one frame per `1/rate` of frame time: frame time is cut into
/// slots of that length from the first frame on, and a frame is kept when
/// it falls in a later slot than the last kept one. The slots start half a
/// frame interval (the first two frames' distance) before the frames, so
/// that none falls on a slot's edge when the stream's rate is a multiple
/// of `rate`: a rate equal to the stream's keeps every frame, half of it
/// every other one, even with time stamps that jitter by up to half a
/// frame interval.
#[derive(Clone, Copy, Debug)]
pub struct Decimator {
    period_us: f64,
    origin: Option<i64>,
    /// Half a frame interval, in slots (at most half a slot).
    offset: Option<f64>,
    last_slot: i64,
}

impl Decimator {
    pub fn new(rate_hz: u32) -> Decimator {
        Decimator {
            period_us: 1e6 / f64::from(rate_hz.max(1)),
            origin: None,
            offset: None,
            last_slot: 0,
        }
    }

    pub fn keep(&mut self, timestamp_us: i64) -> bool {
        let Some(origin) = self.origin else {
            self.origin = Some(timestamp_us);
            return true;
        };
        let since = (timestamp_us - origin) as f64 / self.period_us;
        if since <= 0.0 {
            return false;
        }
        let offset = *self.offset.get_or_insert((since / 2.0).min(0.5));
        let slot = (since + offset).floor() as i64;
        if slot <= self.last_slot {
            return false;
        }
        self.last_slot = slot;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn kept(rate: u32, stamps: impl Iterator<Item = i64>) -> Vec<i64> {
        let mut d = Decimator::new(rate);
        stamps.filter(|&t| d.keep(t)).collect()
    }

    #[test]
    fn a_rate_equal_to_the_streams_keeps_every_frame() {
        // 60 Hz rounded to whole microseconds, and with ±3 ms of jitter.
        let exact: Vec<i64> = (0..600)
            .map(|k| (k as f64 * 1e6 / 60.0).round() as i64)
            .collect();
        assert_eq!(kept(60, exact.iter().copied()).len(), 600);
        let jitter: Vec<i64> = exact
            .iter()
            .enumerate()
            .map(|(k, t)| t + [0, 3000, -3000, 1500][k % 4])
            .collect();
        assert_eq!(kept(60, jitter.iter().copied()).len(), 600);
        // 100 Hz at 100 Hz: all of them.
        assert_eq!(kept(100, (0..1000).map(|k| k * 10_000)).len(), 1000);
    }

    #[test]
    fn a_lower_rate_keeps_one_frame_a_period() {
        let at_60 = |n: usize| (0..n).map(|k| (k as f64 * 1e6 / 60.0).round() as i64);
        // 60 Hz at 30, 15 and 20 Hz: every 2nd, 4th and 3rd frame exactly.
        for (rate, step) in [(30, 2), (15, 4), (20, 3)] {
            let k = kept(rate, at_60(600));
            assert_eq!(k.len(), 600 / step, "{rate} Hz");
            let gaps: Vec<i64> = k.windows(2).map(|w| w[1] - w[0]).collect();
            let frames = |g: i64| (g as f64 * 60.0 / 1e6).round() as usize;
            assert!(gaps.iter().all(|&g| frames(g) == step), "{rate} Hz");
        }
        // 60 Hz at 25 Hz: 250 in 10 s, never two within one 40 ms slot.
        let k = kept(25, at_60(600));
        assert_eq!(k.len(), 250);
        assert!(k.windows(2).all(|w| w[1] - w[0] >= 33_333));
        // 100 Hz at 1 Hz: one a second.
        assert_eq!(kept(1, (0..1000).map(|k| k * 10_000)).len(), 10);
        // A frame whose time goes back is not kept.
        assert_eq!(
            kept(100, [0, 10_000, 5_000, 20_000].into_iter()),
            [0, 10_000, 20_000]
        );
    }
}
