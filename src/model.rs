//! The data the library passes around: recordings, angle series and what an
//! import found. Pure data, no I/O: the formats read and write it, the
//! simulator and the analysis make and use it.

use crate::kinematics::{AngleKind, FrameAngles, Joint, SensorFrame};

/// A recording: one time stamp (seconds) and one sensor frame per sample.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Recording {
    pub times: Vec<f64>,
    pub frames: Vec<SensorFrame>,
}

impl Recording {
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// The indices of the frames with `from ≤ t < to`.
    pub fn window(&self, from: f64, to: f64) -> std::ops::Range<usize> {
        let start = self.times.partition_point(|&t| t < from);
        let end = self.times.partition_point(|&t| t < to);
        start..end.max(start)
    }

    /// The sample rate estimated from the median time step, in Hz.
    pub fn rate_hz(&self) -> Option<f64> {
        let mut steps: Vec<f64> = self.times.windows(2).map(|w| w[1] - w[0]).collect();
        if steps.is_empty() {
            return None;
        }
        steps.sort_by(f64::total_cmp);
        let median = steps[steps.len() / 2];
        (median > 0.0).then(|| 1.0 / median)
    }
}

/// Angles over time.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct AngleSeries {
    pub times: Vec<f64>,
    pub frames: Vec<FrameAngles>,
}

impl AngleSeries {
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// One angle's values over time (`None` where the joint was absent).
    pub fn column(&self, joint: Joint, angle: AngleKind) -> Vec<Option<f64>> {
        self.frames
            .iter()
            .map(|f| f.get(joint).map(|a| a[angle.index()]))
            .collect()
    }
}

/// What an import found and what it had to leave out.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ImportReport {
    pub format: &'static str,
    pub rate_hz: Option<f64>,
    pub notes: Vec<String>,
}
