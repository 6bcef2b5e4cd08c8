//! What the heading tracker is given and what it reports: its settings,
//! a walking calibration's heading model, and each joint's state.

use crate::kinematics::joint_offset::OffsetPriors;
use crate::kinematics::rotation::wrap_pi;
use crate::kinematics::skeleton::Joint;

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
    /// Per joint: whether the calibration's movement left its heading
    /// offset undetermined, and for an ankle what the stream needs to
    /// find it ([`OffsetStats::gravity`]; a knee's needs walking, which a
    /// new calibration gives).
    pub undetermined: [Option<Undetermined>; 6],
}

/// A joint whose heading offset the calibration did not determine.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Undetermined {
    /// For an ankle: its sensors' up directions at the N-pose and their
    /// noise, with which the stream finds it from gravity-only axes.
    pub priors: Option<OffsetPriors>,
}

impl HeadingModel {
    /// The anchors' angles, radians.
    pub fn anchor_rad(&self, joint: Joint) -> f64 {
        let (s, c) = self.anchor[joint.index()];
        s.atan2(c)
    }

    /// Every joint as the calibration left it: [`HeadingState::Startup`]
    /// with the rating of its movement (RMS of `w`), or
    /// [`HeadingState::Undetermined`] with rating 0.
    pub fn at_calibration(&self) -> [JointHeading; 6] {
        Joint::ALL.map(|j| {
            let (s, c) = self.anchor[j.index()];
            let undetermined = self.undetermined[j.index()].is_some();
            JointHeading {
                state: if undetermined {
                    HeadingState::Undetermined
                } else {
                    HeadingState::Startup
                },
                rating: if undetermined { 0.0 } else { s.hypot(c) },
                offset_deg: wrap_pi(self.calibrated_rad(j)).to_degrees(),
                reanchors: 0,
            }
        })
    }

    /// The joint's heading offset at calibration: its child sensor's
    /// heading minus its parent's, radians.
    pub(super) fn calibrated_rad(&self, joint: Joint) -> f64 {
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
    /// The joint's heading offset is not known: the calibration's movement
    /// did not show it and the stream has not yet (its rating is 0).
    Undetermined,
}

impl HeadingState {
    /// The state [`HeadingState::name`] spells `name`.
    pub fn parse(name: &str) -> Option<HeadingState> {
        [
            HeadingState::Startup,
            HeadingState::Tracking,
            HeadingState::Frozen,
            HeadingState::Undetermined,
        ]
        .into_iter()
        .find(|s| s.name() == name)
    }

    pub const fn name(self) -> &'static str {
        match self {
            HeadingState::Startup => "startup",
            HeadingState::Tracking => "tracking",
            HeadingState::Frozen => "frozen",
            HeadingState::Undetermined => "undetermined",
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
