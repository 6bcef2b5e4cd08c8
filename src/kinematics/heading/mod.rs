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

mod finder;
mod model;

pub use model::{HeadingModel, HeadingSettings, HeadingState, JointHeading, Undetermined};

use super::Quat;
use super::angles::SensorFrame;
use super::joint_offset::OffsetStats;
pub use super::rotation::wrap_pi;
use super::rotation::{Axis, elementary};
use super::skeleton::Joint;
use super::turn_rate::{Probes, TIME_SLACK_S};
use finder::Finder;
use nalgebra::Vector3;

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
    /// Found in an earlier stream of a resumed session: the anchor is
    /// taken from this stream's first seconds.
    anchor_pending: bool,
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
    /// `q_SB` per segment: the calibration's, with the foot of an ankle
    /// found while streaming turned to its offset ([`Self::take_mounts`]).
    mounts: [Quat; 7],
    /// Each segment's orientation in G at the N-pose (`B0 ⊗ P`).
    npose_frames: [Quat; 7],
    remounted: bool,
    /// An offset the calibration lacked was found.
    refined: bool,
    /// Segment Z in sensor coordinates, per segment.
    z: [Vector3<f64>; 7],
    /// Per joint: the search for an undetermined ankle's offset.
    finders: [Option<Box<Finder>>; 6],
    tracks: [Track; 6],
    probes: Probes,
    correction: [Quat; 7],
    last_t: Option<f64>,
    next_update: f64,
    /// When the joints were last reported, and their states then.
    reported: Option<(f64, [HeadingState; 6], [u32; 6])>,
}

impl HeadingTracker {
    /// A tracker for a calibration's `q_SB`, its segments' orientations at
    /// the N-pose (`B0 ⊗ P`, for an ankle found while streaming) and its
    /// heading model.
    pub fn new(
        sensor_to_segment: &[Quat; 7],
        npose_frames: &[Quat; 7],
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
            if model.undetermined[j.index()].is_some() {
                t.out.state = HeadingState::Undetermined;
            }
        }
        HeadingTracker {
            settings,
            model,
            mounts: *sensor_to_segment,
            npose_frames: *npose_frames,
            remounted: false,
            refined: false,
            finders: model
                .undetermined
                .map(|u| u.and_then(|u| u.priors).map(|p| Box::new(Finder::new(p)))),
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
            // An ankle an earlier stream found: at its offset then, with
            // the anchor from this stream's first seconds.
            if self.model.undetermined[j.index()].is_some()
                && was.state != HeadingState::Undetermined
            {
                self.found(j, was.offset_deg.to_radians(), None);
            }
        }
        self
    }

    /// The new `q_SB` of every segment once an ankle's offset is found
    /// while streaming (its foot's frame turns with it), once.
    pub fn take_mounts(&mut self) -> Option<[Quat; 7]> {
        std::mem::take(&mut self.remounted).then_some(self.mounts)
    }

    /// Segment `ci`'s `q_SB` once its sensor's heading turns by `change`:
    /// its frame at the N-pose, set with the old heading, turns with it
    /// (`q_SB ⊗ B⁻¹ q_z(−change) B`, `B` the segment at the N-pose).
    fn turned_mount(&self, ci: usize, change: f64) -> Quat {
        let b = self.npose_frames[ci];
        self.mounts[ci] * (b.inverse() * elementary(Axis::Z, -change) * b)
    }

    /// The heading model and `q_SB` as this stream has refined them, once
    /// it has found an offset the calibration lacked; `None` before.
    pub fn refined(&self) -> Option<(HeadingModel, [Quat; 7])> {
        self.refined.then_some((self.model, self.mounts))
    }

    /// Joint `j`'s offset is `delta` (radians) from now on: its child
    /// sensor's heading turns to it, and its segment frame, set at the
    /// N-pose with the provisional heading, with it (`q_SB ⊗ B⁻¹ q_z(−Δ) B`,
    /// `B` the segment at the N-pose). The anchor is the mean constraint
    /// with the new axes over `movement`, the sums that found it; without
    /// them, it is taken from the next seconds.
    fn found(&mut self, j: Joint, delta: f64, movement: Option<&OffsetStats>) {
        let (pi, ci) = (j.parent().index(), j.child().index());
        let change = wrap_pi(delta - self.model.calibrated_rad(j));
        self.model.sensor_heading_rad[ci] += change;
        self.mounts[ci] = self.turned_mount(ci, change);
        self.z[ci] = self.mounts[ci] * Vector3::z();
        let anchor = movement.map(|m| m.constraint_mean(&self.z[pi], &self.z[ci]));
        self.remounted = true;
        self.refined = true;
        self.model.undetermined[j.index()] = None;
        self.finders[j.index()] = None;
        let track = &mut self.tracks[j.index()];
        track.disagree_s = 0.0;
        track.out.offset_deg = wrap_pi(delta).to_degrees();
        match anchor {
            Some((s, c)) => {
                self.model.anchor[j.index()] = (s, c);
                track.long = Sums { s, c };
                track.short = track.long;
                track.w2 = s * s + c * c;
                track.anchor_pending = false;
            }
            None => {
                track.long = Sums::default();
                track.short = Sums::default();
                track.w2 = 0.0;
                track.seen_s = 0.0;
                track.anchor_pending = true;
            }
        }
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
            if let Some(f) = &mut self.finders[j.index()] {
                f.add(&qp, &qc, dt);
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
        for j in Joint::ALL {
            let found = self.finders[j.index()].as_mut().and_then(|f| f.try_find());
            if let Some((offset, stats)) = found {
                self.found(j, offset.delta, Some(&stats));
            }
        }
        let mut heading = self.model.sensor_heading_rad;
        for j in Joint::ALL {
            let moving = self.probes.moving(j, st.still_deg_per_s);
            let undetermined = self.model.undetermined[j.index()].is_some();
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
            if track.anchor_pending && track.seen_s >= st.short_s {
                self.model.anchor[j.index()] = (track.long.s, track.long.c);
                track.anchor_pending = false;
            }
            let cal = self.model.calibrated_rad(j);
            let delta = if track.anchor_pending {
                cal
            } else {
                wrap_pi(track.long.angle() - self.model.anchor_rad(j)) + cal
            };
            heading[ci] = heading[pi] + delta;
            track.out.offset_deg = wrap_pi(delta).to_degrees();
            track.out.rating = if undetermined { 0.0 } else { rating };
            track.out.state = if undetermined {
                HeadingState::Undetermined
            } else if !moving || rating < st.rating_min {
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
