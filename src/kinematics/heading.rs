//! Heading correction while streaming: each joint's relative heading (the
//! heading offset between its two sensors' global frames) tracked from
//! the orientations alone, after Laidig, Schauer and Seel (ICORR 2017) and
//! qmt's `headingCorrection` with the 1-D constraint, in closed form.
//!
//! For a joint whose flexion axis is segment Z in both segments, the two
//! Z axes coincide in one global frame. With `a_p = R_p z_p`,
//! `a_c = R_c z_c` in each sensor's own global frame, the heading
//! difference `d = az(a_p) − az(a_c)`, weighted by `w = |a_p,xy|·|a_c,xy|`
//! (0 when an axis is vertical), estimates the offset:
//! `δ̂ = atan2(Σ w sin d, Σ w cos d)`, here with exponential forgetting and
//! no trigonometry per frame (`w sin d` and `w cos d` are a cross and a
//! dot product of the horizontal parts).
//!
//! - **Drift-only anchoring.** The estimate is biased by the joint's mean
//!   rotation about the vertical; the calibration's movement gives that
//!   bias, so each joint applies `δ(t) = δ̂(t) − δ̂(calibration) + δ_cal`.
//! - **Chain.** `C_pelvis = 0`, `C_child = C_parent + δ`, and every sensor
//!   reads `q_z(C) ⊗ q_GS`.
//! - **States.** Startup until a long window of this stream is seen;
//!   frozen (no update) while either segment is still or the axes are
//!   near vertical; a short window that disagrees with the long one for a
//!   while (a magnet near a sensor) re-anchors the long one.
//!
//! A few numbers per joint and no allocation per frame.

use super::Quat;
use super::angles::SensorFrame;
use super::rotation::{Axis, elementary};
use super::skeleton::Joint;
use super::turn_rate::{Probes, TIME_SLACK_S};
use nalgebra::Vector3;
use std::f64::consts::{PI, TAU};

/// The tracker's settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HeadingSettings {
    /// The long window's time constant, seconds.
    pub long_s: f64,
    /// The short window's, seconds (for steps).
    pub short_s: f64,
    /// Short and long disagreeing by more than this (degrees) ...
    pub step_deg: f64,
    /// ... for this long (seconds) is a step: re-anchor.
    pub step_hold_s: f64,
    /// A segment turning slower than this (degrees per second) is still.
    pub still_deg_per_s: f64,
    /// Below this rating (RMS of `w`) the joint's axes are not observable.
    pub rating_min: f64,
    /// How often the corrections are recomputed, seconds.
    pub update_s: f64,
}

impl Default for HeadingSettings {
    fn default() -> Self {
        HeadingSettings {
            long_s: 10.0,
            short_s: 1.5,
            step_deg: 5.0,
            step_hold_s: 4.0,
            still_deg_per_s: 20.0,
            rating_min: 0.4,
            update_s: 0.1,
        }
    }
}

/// What a walking calibration hands the tracker.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HeadingModel {
    /// `C` per sensor at calibration, radians ([`SEGMENTS`] order).
    pub sensor_heading_rad: [f64; 7],
    /// Per joint ([`Joint::ALL`] order): the mean `(w sin d, w cos d)` over
    /// the calibration's movement.
    pub anchor: [(f64, f64); 6],
}

impl HeadingModel {
    /// The anchors' angles, radians.
    pub fn anchor_rad(&self, joint: Joint) -> f64 {
        let (s, c) = self.anchor[joint.index()];
        s.atan2(c)
    }

    /// The joint's heading offset at calibration: its child sensor's
    /// heading minus its parent's, radians.
    fn calibrated_rad(&self, joint: Joint) -> f64 {
        self.sensor_heading_rad[joint.child().index()]
            - self.sensor_heading_rad[joint.parent().index()]
    }
}

/// A joint's tracking state.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum HeadingState {
    /// Less than a long window of this stream seen.
    #[default]
    Startup,
    Tracking,
    /// Not updating: a segment is still, or the axes are near vertical.
    Frozen,
}

impl HeadingState {
    /// The state [`HeadingState::name`] spells `name`.
    pub fn parse(name: &str) -> Option<HeadingState> {
        [
            HeadingState::Startup,
            HeadingState::Tracking,
            HeadingState::Frozen,
        ]
        .into_iter()
        .find(|s| s.name() == name)
    }

    pub const fn name(self) -> &'static str {
        match self {
            HeadingState::Startup => "startup",
            HeadingState::Tracking => "tracking",
            HeadingState::Frozen => "frozen",
        }
    }
}

/// A joint's heading correction now.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct JointHeading {
    pub state: HeadingState,
    /// RMS of the observability weight `w` over the long window, 0..1.
    pub rating: f64,
    /// The child sensor's heading relative to the parent's, degrees.
    pub offset_deg: f64,
    /// Steps detected and re-anchored so far.
    pub reanchors: u32,
}

#[derive(Clone, Copy, Debug, Default)]
struct Sums {
    s: f64,
    c: f64,
}

impl Sums {
    fn blend(&mut self, s: f64, c: f64, a: f64) {
        self.s += (s - self.s) * a;
        self.c += (c - self.c) * a;
    }

    fn angle(&self) -> f64 {
        self.s.atan2(self.c)
    }
}

#[derive(Clone, Copy, Debug, Default)]
struct Track {
    long: Sums,
    short: Sums,
    /// EMA of `w²` (long window).
    w2: f64,
    seen_s: f64,
    disagree_s: f64,
    out: JointHeading,
}

/// `(w sin d, w cos d)` of one joint in one frame: the cross and dot
/// products of the horizontal parts of the two segments' Z axes.
#[inline]
pub(crate) fn constraint(qp: &Quat, zp: &Vector3<f64>, qc: &Quat, zc: &Vector3<f64>) -> (f64, f64) {
    let (p, c) = (qp * zp, qc * zc);
    (p.y * c.x - p.x * c.y, p.x * c.x + p.y * c.y)
}

/// The anchors of a calibration's movement (frames at `rate_hz`): per
/// joint, the mean `(w sin d, w cos d)` over the frames where both of its
/// segments move, as the tracker will see them; `None` for a joint that
/// never moved.
pub fn anchors(
    movement: &[SensorFrame],
    rate_hz: f64,
    sensor_to_segment: &[Quat; 7],
    settings: &HeadingSettings,
) -> [Option<(f64, f64)>; 6] {
    let z = sensor_to_segment.map(|q| q * Vector3::z());
    let mut probes = Probes::default();
    let mut sums = [(0.0, 0.0, 0usize); 6];
    for (i, f) in movement.iter().enumerate() {
        probes.observe(i as f64 / rate_hz, f);
        for j in Joint::ALL {
            let (pi, ci) = (j.parent().index(), j.child().index());
            if let (Some(qp), Some(qc)) = (f.orientations[pi], f.orientations[ci])
                && probes.moving(j, settings.still_deg_per_s)
            {
                let (s, c) = constraint(&qp, &z[pi], &qc, &z[ci]);
                let e = &mut sums[j.index()];
                e.0 += s;
                e.1 += c;
                e.2 += 1;
            }
        }
    }
    sums.map(|(s, c, n)| (n > 0).then(|| (s / n as f64, c / n as f64)))
}

/// Per-stream heading correction (see the module docs).
#[derive(Clone, Debug)]
pub struct HeadingTracker {
    settings: HeadingSettings,
    model: HeadingModel,
    /// Segment Z in sensor coordinates, per segment.
    z: [Vector3<f64>; 7],
    tracks: [Track; 6],
    probes: Probes,
    correction: [Quat; 7],
    last_t: Option<f64>,
    next_update: f64,
    /// When the joints were last reported, and their states then.
    reported: Option<(f64, [HeadingState; 6], [u32; 6])>,
}

impl HeadingTracker {
    /// A tracker for a calibration's `q_SB` and heading model.
    pub fn new(
        sensor_to_segment: &[Quat; 7],
        model: HeadingModel,
        settings: HeadingSettings,
    ) -> HeadingTracker {
        let mut tracks = [Track::default(); 6];
        for j in Joint::ALL {
            let (s, c) = model.anchor[j.index()];
            let t = &mut tracks[j.index()];
            t.long = Sums { s, c };
            t.short = Sums { s, c };
            t.w2 = s * s + c * c;
            t.out.offset_deg = (model.sensor_heading_rad[j.child().index()]
                - model.sensor_heading_rad[j.parent().index()])
            .to_degrees();
        }
        HeadingTracker {
            settings,
            model,
            z: sensor_to_segment.map(|q| q * Vector3::z()),
            tracks,
            probes: Probes::default(),
            correction: model.sensor_heading_rad.map(|c| elementary(Axis::Z, c)),
            last_t: None,
            next_update: f64::NEG_INFINITY,
            reported: None,
        }
    }

    /// A tracker that goes on from `joints`, the states a stream of the
    /// same calibration last reported (a resumed session): each joint's
    /// long and short windows start at its offset then, with the
    /// calibration's weight, and a joint that was tracking tracks on
    /// without a new startup.
    pub fn resume(mut self, joints: &[JointHeading; 6]) -> HeadingTracker {
        for j in Joint::ALL {
            let was = joints[j.index()];
            let cal = self.model.calibrated_rad(j);
            let angle = self.model.anchor_rad(j) + was.offset_deg.to_radians() - cal;
            let track = &mut self.tracks[j.index()];
            let weight = track.long.s.hypot(track.long.c);
            track.long = Sums {
                s: weight * angle.sin(),
                c: weight * angle.cos(),
            };
            track.short = track.long;
            track.out = was;
            if was.state == HeadingState::Tracking {
                track.seen_s = self.settings.long_s;
            }
        }
        self
    }

    /// Every joint's state, in [`Joint::ALL`] order.
    pub fn joints(&self) -> [JointHeading; 6] {
        self.tracks.map(|t| t.out)
    }

    /// Every joint's state when it is news: the first time, when a state
    /// or a re-anchor count changed, and otherwise once a second (of frame
    /// time).
    pub fn report(&mut self) -> Option<[JointHeading; 6]> {
        let t = self.last_t?;
        let joints = self.joints();
        let states = joints.map(|j| j.state);
        let anchors = joints.map(|j| j.reanchors);
        let due = match self.reported {
            None => true,
            Some((at, s, a)) => s != states || a != anchors || t - at >= 1.0 || t < at,
        };
        due.then(|| {
            self.reported = Some((t, states, anchors));
            joints
        })
    }

    /// The frame at time `t` (seconds) with every sensor's heading
    /// corrected; the tracker learns from it first.
    pub fn correct(&mut self, t: f64, frame: &SensorFrame) -> SensorFrame {
        self.observe(t, frame);
        let mut out = *frame;
        for (q, c) in out.orientations.iter_mut().zip(&self.correction) {
            if let Some(q) = q {
                *q = c * *q;
            }
        }
        out
    }

    fn observe(&mut self, t: f64, frame: &SensorFrame) {
        let dt = match self.last_t {
            Some(last) => (t - last).clamp(0.0, 1.0),
            None => 0.0,
        };
        self.last_t = Some(t);
        let st = self.settings;
        self.probes.observe(t, frame);
        let (a_long, a_short) = ((dt / st.long_s).min(1.0), (dt / st.short_s).min(1.0));
        for j in Joint::ALL {
            let (pi, ci) = (j.parent().index(), j.child().index());
            let (Some(qp), Some(qc)) = (frame.orientations[pi], frame.orientations[ci]) else {
                continue;
            };
            let track = &mut self.tracks[j.index()];
            if dt == 0.0 || !self.probes.moving(j, st.still_deg_per_s) {
                continue;
            }
            let (ws, wc) = constraint(&qp, &self.z[pi], &qc, &self.z[ci]);
            track.long.blend(ws, wc, a_long);
            track.short.blend(ws, wc, a_short);
            track.w2 += (ws * ws + wc * wc - track.w2) * a_long;
            track.seen_s += dt;
        }
        if t < self.next_update - TIME_SLACK_S {
            return;
        }
        self.next_update = t + st.update_s;
        let mut heading = self.model.sensor_heading_rad;
        for j in Joint::ALL {
            let moving = self.probes.moving(j, st.still_deg_per_s);
            let track = &mut self.tracks[j.index()];
            let (pi, ci) = (j.parent().index(), j.child().index());
            let rating = track.w2.sqrt();
            let gap = wrap_pi(track.short.angle() - track.long.angle());
            if moving && gap.abs() > st.step_deg.to_radians() {
                track.disagree_s += st.update_s;
                if track.disagree_s >= st.step_hold_s {
                    track.long = track.short;
                    track.disagree_s = 0.0;
                    track.out.reanchors += 1;
                }
            } else {
                track.disagree_s = 0.0;
            }
            let cal = self.model.calibrated_rad(j);
            let delta = wrap_pi(track.long.angle() - self.model.anchor_rad(j)) + cal;
            heading[ci] = heading[pi] + delta;
            track.out.offset_deg = wrap_pi(delta).to_degrees();
            track.out.rating = rating;
            track.out.state = if !moving || rating < st.rating_min {
                HeadingState::Frozen
            } else if track.seen_s < st.long_s {
                HeadingState::Startup
            } else {
                HeadingState::Tracking
            };
        }
        self.correction = heading.map(|c| elementary(Axis::Z, c));
    }
}

/// An angle in (−π, π].
pub fn wrap_pi(a: f64) -> f64 {
    let w = (a + PI).rem_euclid(TAU) - PI;
    if w == -PI { PI } else { w }
}
