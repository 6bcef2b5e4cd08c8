//! What the storage layer keeps, and the calibration's JSON body. The JSON is the
//! storage layer's own format; the domain types carry no serde derives.

use crate::kinematics::calibration::{ReferencePose, SensorQuality};
use crate::kinematics::heading::{HeadingModel, Undetermined};
use crate::kinematics::joint_offset::OffsetPriors;
use crate::kinematics::{
    Calibration, CalibrationMethod, ForwardAxis, KneeFit, Quat, SEGMENTS, Side, WalkingFit,
};
use nalgebra::{Quaternion, Vector3};
use serde::{Deserialize, Serialize};

/// A calibration as stored: immutable, versioned per patient.
#[derive(Clone, Debug, PartialEq)]
pub struct StoredCalibration {
    pub calibration_id: String,
    pub patient_id: String,
    pub version: i64,
    pub created_at_us: i64,
    pub stillness_limit_deg: f64,
    /// Frames of the calibration stream that were rejected.
    pub frames_rejected: u64,
    pub calibration: Calibration,
}

#[derive(Serialize, Deserialize)]
pub(super) struct CalibrationBody {
    method: String,
    pelvis_forward_axis: [f64; 3],
    reference_pose: [[f64; 3]; 6],
    heading_rad: f64,
    /// q_SB per segment, (w, x, y, z).
    q_sb: [[f64; 4]; 7],
    stillness_deg: [f64; 7],
    #[serde(default)]
    jitter_deg: [f64; 7],
    samples: [usize; 7],
    window_frames: usize,
    warnings: Vec<String>,
    stillness_limit_deg: f64,
    frames_rejected: u64,
    #[serde(default)]
    walking: Option<WalkingBody>,
}

#[derive(Serialize, Deserialize)]
struct WalkingBody {
    /// Left, right: hinge fit, excitation, cycles, heading agreement, used.
    knees: [(f64, f64, usize, f64, bool); 2],
    npose_frames: usize,
    movement_frames: usize,
    declared_axis_error_deg: Option<f64>,
    /// Absent in calibrations stored before it was recorded: read as
    /// trusted, the default then.
    #[serde(default)]
    legs_linked: bool,
    /// Absent in calibrations stored before it was recorded: read from
    /// their warnings.
    #[serde(default)]
    sensors_disagree: Option<bool>,
    sensor_heading_rad: [f64; 7],
    /// Per joint: the mean (w sin d, w cos d) of the calibration's movement.
    anchor: [(f64, f64); 6],
    /// Per joint: absent (before it was recorded) or null where the
    /// movement determined its heading offset.
    #[serde(default)]
    undetermined: Vec<Option<UndeterminedBody>>,
}

/// A joint the calibration left undetermined; for an ankle, its sensors'
/// up directions at the N-pose and noise variances (rad² per axis).
#[derive(Serialize, Deserialize)]
struct UndeterminedBody {
    priors: Option<([[f64; 3]; 2], [f64; 2])>,
}

impl WalkingBody {
    fn new(w: &WalkingFit) -> WalkingBody {
        WalkingBody {
            knees: w.knees.map(|k| {
                (
                    k.hinge_fit,
                    k.excitation,
                    k.cycles,
                    k.heading_agreement_deg,
                    k.used,
                )
            }),
            npose_frames: w.npose_frames,
            movement_frames: w.movement_frames,
            declared_axis_error_deg: w.declared_axis_error_deg,
            legs_linked: w.legs_linked,
            sensors_disagree: Some(w.sensors_disagree),
            sensor_heading_rad: w.heading.sensor_heading_rad,
            anchor: w.heading.anchor,
            undetermined: w
                .heading
                .undetermined
                .iter()
                .map(|u| {
                    u.map(|u| UndeterminedBody {
                        priors: u
                            .priors
                            .map(|p| (p.npose_up.map(|v| [v.x, v.y, v.z]), p.noise)),
                    })
                })
                .collect(),
        }
    }

    /// `warnings`: the calibration's, for a body stored before
    /// `sensors_disagree` was.
    fn into_domain(self, warnings: &[String]) -> WalkingFit {
        let [l, r] = self.knees;
        let knee = |side, (hinge_fit, excitation, cycles, heading_agreement_deg, used)| KneeFit {
            side,
            hinge_fit,
            excitation,
            cycles,
            heading_agreement_deg,
            used,
        };
        WalkingFit {
            knees: [knee(Side::Left, l), knee(Side::Right, r)],
            npose_frames: self.npose_frames,
            movement_frames: self.movement_frames,
            declared_axis_error_deg: self.declared_axis_error_deg,
            legs_linked: self.legs_linked,
            sensors_disagree: self.sensors_disagree.unwrap_or_else(|| {
                warnings
                    .iter()
                    .any(|w| w.contains("sensors' headings disagree"))
            }),
            heading: HeadingModel {
                sensor_heading_rad: self.sensor_heading_rad,
                anchor: self.anchor,
                undetermined: std::array::from_fn(|i| {
                    let u = self.undetermined.get(i)?.as_ref()?;
                    Some(Undetermined {
                        priors: u.priors.map(|(up, noise)| OffsetPriors {
                            npose_up: up.map(Vector3::from),
                            noise,
                        }),
                    })
                }),
            },
        }
    }
}

impl CalibrationBody {
    pub(super) fn new(c: &StoredCalibration) -> CalibrationBody {
        let cal = &c.calibration;
        let v = cal.pelvis_forward_axis.vector();
        CalibrationBody {
            method: cal.method.name().to_owned(),
            pelvis_forward_axis: [v.x, v.y, v.z],
            reference_pose: cal.reference_pose.joints,
            heading_rad: cal.heading_rad,
            q_sb: cal.sensor_to_segment.map(|q| [q.w, q.i, q.j, q.k]),
            stillness_deg: cal.quality.map(|q| q.stillness_deg),
            jitter_deg: cal.quality.map(|q| q.jitter_deg),
            samples: cal.quality.map(|q| q.samples),
            window_frames: cal.window_frames,
            warnings: cal.warnings.clone(),
            stillness_limit_deg: c.stillness_limit_deg,
            frames_rejected: c.frames_rejected,
            walking: cal.walking.as_ref().map(WalkingBody::new),
        }
    }

    /// Back to the domain: `(calibration, stillness limit, frames rejected)`.
    pub(super) fn into_domain(self) -> Result<(Calibration, f64, u64), String> {
        let method = CalibrationMethod::parse(&self.method)
            .ok_or_else(|| format!("unknown calibration method `{}`", self.method))?;
        let axis = ForwardAxis::from_vector(Vector3::from(self.pelvis_forward_axis))
            .ok_or("the pelvis forward axis is degenerate")?;
        let q_sb = self
            .q_sb
            .map(|[w, x, y, z]| Quat::new_normalize(Quaternion::new(w, x, y, z)));
        let quality = SEGMENTS.map(|s| SensorQuality {
            stillness_deg: self.stillness_deg[s.index()],
            jitter_deg: self.jitter_deg[s.index()],
            samples: self.samples[s.index()],
        });
        Ok((
            Calibration {
                method,
                pelvis_forward_axis: axis,
                reference_pose: ReferencePose {
                    joints: self.reference_pose,
                },
                heading_rad: self.heading_rad,
                sensor_to_segment: q_sb,
                quality,
                window_frames: self.window_frames,
                walking: self.walking.map(|w| w.into_domain(&self.warnings)),
                warnings: self.warnings,
            },
            self.stillness_limit_deg,
            self.frames_rejected,
        ))
    }
}
