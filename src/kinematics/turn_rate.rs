//! Every sensor's turn rate, from its orientation a quarter second ago:
//! what tells the heading tracker ([`super::heading`]) that a segment
//! moves enough to learn from.

use super::Quat;
use super::angles::SensorFrame;
use super::skeleton::Joint;

/// A sensor's turn rate is measured over this long, seconds.
const PROBE_S: f64 = 0.25;
/// Time stamps rounded to microseconds (as on the wire) must take the same
/// decisions as exact ones: intervals this much short still count.
pub(crate) const TIME_SLACK_S: f64 = 1e-3;

/// A sensor's recent orientation, for its turn rate.
#[derive(Clone, Copy, Debug)]
struct Probe {
    q: Quat,
    t: f64,
    rate: f64,
}

/// Every sensor's turn rate, from its orientation a quarter second ago.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Probes([Option<Probe>; 7]);

impl Probes {
    pub(crate) fn observe(&mut self, t: f64, frame: &SensorFrame) {
        for (p, q) in self.0.iter_mut().zip(&frame.orientations) {
            let Some(q) = *q else { continue };
            match p {
                Some(p) if t - p.t >= PROBE_S - TIME_SLACK_S || t < p.t => {
                    p.rate = if t > p.t {
                        q.angle_to(&p.q).to_degrees() / (t - p.t)
                    } else {
                        0.0
                    };
                    p.q = q;
                    p.t = t;
                }
                Some(_) => {}
                None => *p = Some(Probe { q, t, rate: 0.0 }),
            }
        }
    }

    /// Whether both segments of `joint` turn faster than `limit` °/s.
    pub(crate) fn moving(&self, joint: Joint, limit: f64) -> bool {
        [joint.parent(), joint.child()]
            .iter()
            .all(|s| self.0[s.index()].is_some_and(|p| p.rate >= limit))
    }
}
