//! Alignment and joint angles, frame by frame (seed §3.2, eqs. 11–14).
//!
//! - Segment orientation: `q_GB,n(t) = q_GS,n(t) ⊗ q_SB,n` (eq. 13).
//! - In the calibration's level frame L (Z up, X = the subject's forward
//!   direction at calibration): `q_LB = q_z(−ψ0) ⊗ q_GB`.
//! - Joint rotation: `Θ = q_GB,parent* ⊗ q_GB,child` (eq. 14, with the
//!   conjugate the printed equation omits), factored as
//!   `q_z(α) ⊗ q_x(β) ⊗ q_y(γ)` (the seed's a1b3c2 in ISB axes).
//! - Clinical angles: `(±α, s·β, s·γ)` in degrees, `s = +1` right and `−1`
//!   left, `−α` for the knee (see [`clinical_signs`](super::angles::clinical_signs)).
//!
//! The solver allocates nothing per frame.

use super::angles::{FrameAngles, SensorFrame, clinical_angles};
use super::calibration::body_frame;
use super::heading::{HeadingSettings, HeadingTracker, JointHeading};
use super::rotation::{Axis, elementary};
use super::skeleton::{Joint, SEGMENTS};
use super::{Calibration, Quat};

/// A calibration prepared for per-frame use.
#[derive(Clone, Debug)]
pub struct Solver {
    sensor_to_segment: [Quat; 7],
    global_to_level: Quat,
}

impl Solver {
    pub fn new(calibration: &Calibration) -> Solver {
        Solver {
            sensor_to_segment: calibration.sensor_to_segment,
            global_to_level: elementary(Axis::Z, -calibration.heading_rad),
        }
    }

    /// Every segment's `q_SB` from now on (an ankle's foot turned to the
    /// offset its stream found, [`HeadingTracker::take_mounts`]).
    fn set_mounts(&mut self, mounts: [Quat; 7]) {
        self.sensor_to_segment = mounts;
    }

    /// `q_SB` of one segment.
    pub fn sensor_to_segment(&self, s: super::Segment) -> Quat {
        self.sensor_to_segment[s.index()]
    }

    /// `q_GB` of every segment whose sensor is present.
    #[inline]
    pub fn segment_orientations(&self, frame: &SensorFrame) -> [Option<Quat>; 7] {
        SEGMENTS
            .map(|s| frame.orientations[s.index()].map(|q| q * self.sensor_to_segment[s.index()]))
    }

    /// `q_LB`: segment orientations in the calibration's level frame.
    pub fn level_orientations(&self, frame: &SensorFrame) -> [Option<Quat>; 7] {
        self.segment_orientations(frame)
            .map(|q| q.map(|q| self.global_to_level * q))
    }

    /// The 18 clinical angles of one frame.
    ///
    /// ```
    /// use gaitq::kinematics::*;
    /// use gaitq::kinematics::rotation::elementary;
    /// // A subject facing +X in the N-pose, every sensor mounted as its segment
    /// // (q_GS = B0) except the pelvis, whose +z must point forward.
    /// let b0 = calibration::body_frame(0.0);
    /// let pelvis = b0 * elementary(Axis::Y, std::f64::consts::FRAC_PI_2);
    /// let mut frame = SensorFrame { orientations: [Some(b0); 7] };
    /// frame.orientations[Segment::Pelvis.index()] = Some(pelvis);
    /// let cal = Calibration::compute(&[frame], &CalibrationOptions::default()).unwrap();
    /// let solver = Solver::new(&cal);
    /// // Bend the right knee 30°: the shank turns −30° about the thigh's Z.
    /// let mut moved = frame;
    /// let shank = b0 * elementary(Axis::Z, (-30f64).to_radians());
    /// moved.orientations[Segment::RightShank.index()] = Some(shank);
    /// moved.orientations[Segment::RightFoot.index()] = Some(shank);
    /// let angles = solver.joint_angles(&moved);
    /// let knee = angles.get(Joint::new(Side::Right, JointKind::Knee)).unwrap();
    /// assert!((knee[0] - 30.0).abs() < 1e-9 && knee[1].abs() < 1e-9);
    /// let ankle = angles.get(Joint::new(Side::Right, JointKind::Ankle)).unwrap();
    /// assert!(ankle.iter().all(|a| a.abs() < 1e-9));
    /// ```
    #[inline]
    pub fn joint_angles(&self, frame: &SensorFrame) -> FrameAngles {
        self.angles_of_segments(&self.segment_orientations(frame))
    }

    /// The angles and the segment orientations `q_GB` they came from.
    #[inline]
    pub fn solve(&self, frame: &SensorFrame) -> ([Option<Quat>; 7], FrameAngles) {
        let segments = self.segment_orientations(frame);
        (segments, self.angles_of_segments(&segments))
    }

    #[inline]
    fn angles_of_segments(&self, segments: &[Option<Quat>; 7]) -> FrameAngles {
        let mut out = FrameAngles::default();
        for joint in Joint::ALL {
            let parent = segments[joint.parent().index()];
            let child = segments[joint.child().index()];
            if let (Some(p), Some(c)) = (parent, child) {
                out.joints[joint.index()] = Some(clinical_angles(joint, &(p.conjugate() * c)));
            }
        }
        out
    }

    /// Appends the angles of every frame to `out` (reusing its capacity);
    /// without heading correction (see [`StreamSolver`] for that).
    pub fn joint_angles_batch(&self, frames: &[SensorFrame], out: &mut Vec<FrameAngles>) {
        out.reserve(frames.len());
        out.extend(frames.iter().map(|f| self.joint_angles(f)));
    }
}

/// A stream's solver: the calibration's [`Solver`] and, for a walking
/// calibration, the stream's [`HeadingTracker`] in front of it. Offline
/// and live sessions both solve through it, frame by frame in time order.
#[derive(Clone, Debug)]
pub struct StreamSolver {
    solver: Solver,
    heading: Option<HeadingTracker>,
}

impl StreamSolver {
    pub fn new(calibration: &Calibration) -> StreamSolver {
        StreamSolver {
            solver: Solver::new(calibration),
            heading: calibration.walking.as_ref().map(|w| {
                let b0 = body_frame(calibration.heading_rad);
                let pose = calibration.reference_pose.segment_offsets();
                HeadingTracker::new(
                    &calibration.sensor_to_segment,
                    &pose.map(|p| b0 * p),
                    w.heading,
                    HeadingSettings::default(),
                )
            }),
        }
    }

    /// The solver of a resumed stream: heading correction goes on from the
    /// joints' last saved states (see [`HeadingTracker::resume`]).
    pub fn resumed(calibration: &Calibration, joints: Option<&[JointHeading; 6]>) -> StreamSolver {
        let mut solver = StreamSolver::new(calibration);
        if let Some(joints) = joints {
            solver.heading = solver.heading.map(|h| h.resume(joints));
        }
        solver
    }

    pub fn solver(&self) -> &Solver {
        &self.solver
    }

    /// The frame at `t` seconds, heading-corrected when tracked.
    #[inline]
    pub fn corrected(&mut self, t: f64, frame: &SensorFrame) -> SensorFrame {
        match &mut self.heading {
            Some(h) => {
                let corrected = h.correct(t, frame);
                if let Some(mounts) = h.take_mounts() {
                    self.solver.set_mounts(mounts);
                }
                corrected
            }
            None => *frame,
        }
    }

    /// The angles of the frame at `t` seconds and the segment orientations
    /// `q_GB` they came from.
    #[inline]
    pub fn solve(&mut self, t: f64, frame: &SensorFrame) -> ([Option<Quat>; 7], FrameAngles) {
        match &mut self.heading {
            Some(h) => {
                let corrected = h.correct(t, frame);
                if let Some(mounts) = h.take_mounts() {
                    self.solver.set_mounts(mounts);
                }
                self.solver.solve(&corrected)
            }
            // No copy of the frame on the N-pose path.
            None => self.solver.solve(frame),
        }
    }

    /// `calibration` as this stream has refined it, once it has found a
    /// heading offset the calibration left undetermined (an ankle's): its
    /// sensor headings, anchors and `q_SB` with the offset; `None` before.
    /// Offline, a second pass with it solves the frames before the find.
    pub fn refined_calibration(&self, calibration: &Calibration) -> Option<Calibration> {
        let (model, mounts) = self.heading.as_ref()?.refined()?;
        let mut refined = calibration.clone();
        refined.sensor_to_segment = mounts;
        refined.walking.as_mut()?.heading = model;
        Some(refined)
    }

    /// Every joint's heading correction now; `None` when not tracked.
    pub fn heading(&self) -> Option<[JointHeading; 6]> {
        self.heading.as_ref().map(HeadingTracker::joints)
    }

    /// The joints' heading corrections when they are news (see
    /// [`HeadingTracker::report`]).
    pub fn heading_report(&mut self) -> Option<[JointHeading; 6]> {
        self.heading.as_mut()?.report()
    }
}
