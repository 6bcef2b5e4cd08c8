//! Each enum's one mapping between the wire and the domain. A wire value
//! the domain has no name for (an `UNSPECIFIED`, or a number this build
//! does not know) is `Err` with the number, except where the proto gives
//! its meaning (`CALIBRATION_METHOD_UNSPECIFIED` is the N-pose method).

use crate::grpc::pb;
use crate::kinematics::gait::Exercise;
use crate::kinematics::heading::HeadingState;
use crate::kinematics::{CalibrationMethod, LegHeadings};
use crate::session::SessionStatus;

impl From<CalibrationMethod> for pb::CalibrationMethod {
    fn from(m: CalibrationMethod) -> Self {
        match m {
            CalibrationMethod::NPose => pb::CalibrationMethod::NPose,
            CalibrationMethod::Walking => pb::CalibrationMethod::Walking,
        }
    }
}

/// The calibration method of a wire value; unset is the N-pose method.
pub fn calibration_method(v: i32) -> Result<CalibrationMethod, i32> {
    match pb::CalibrationMethod::try_from(v) {
        Ok(pb::CalibrationMethod::Unspecified | pb::CalibrationMethod::NPose) => {
            Ok(CalibrationMethod::NPose)
        }
        Ok(pb::CalibrationMethod::Walking) => Ok(CalibrationMethod::Walking),
        Err(_) => Err(v),
    }
}

impl From<LegHeadings> for pb::LegHeadings {
    fn from(l: LegHeadings) -> Self {
        match l {
            LegHeadings::Auto => pb::LegHeadings::Auto,
            LegHeadings::Independent => pb::LegHeadings::Independent,
            LegHeadings::Trusted => pb::LegHeadings::Trusted,
        }
    }
}

/// The leg headings of a wire value (0 is `AUTO`).
pub fn leg_headings(v: i32) -> Result<LegHeadings, i32> {
    match pb::LegHeadings::try_from(v) {
        Ok(pb::LegHeadings::Auto) => Ok(LegHeadings::Auto),
        Ok(pb::LegHeadings::Independent) => Ok(LegHeadings::Independent),
        Ok(pb::LegHeadings::Trusted) => Ok(LegHeadings::Trusted),
        Err(_) => Err(v),
    }
}

impl From<SessionStatus> for pb::SessionStatus {
    fn from(s: SessionStatus) -> Self {
        match s {
            SessionStatus::Open => pb::SessionStatus::Open,
            SessionStatus::Completed => pb::SessionStatus::Completed,
            SessionStatus::Interrupted => pb::SessionStatus::Interrupted,
        }
    }
}

impl From<Exercise> for pb::Exercise {
    fn from(e: Exercise) -> Self {
        match e {
            Exercise::Gait => pb::Exercise::Gait,
            Exercise::SitToStand => pb::Exercise::SitToStand,
            Exercise::StepUp => pb::Exercise::StepUp,
            Exercise::KneeFlexionRom => pb::Exercise::KneeFlexionRom,
            Exercise::HipFlexionRom => pb::Exercise::HipFlexionRom,
        }
    }
}

/// The exercise of a wire value: `None` for unspecified, `Err` for one
/// this server does not know.
pub fn exercise(v: i32) -> Result<Option<Exercise>, i32> {
    Ok(Some(match pb::Exercise::try_from(v) {
        Ok(pb::Exercise::Unspecified) => return Ok(None),
        Ok(pb::Exercise::Gait) => Exercise::Gait,
        Ok(pb::Exercise::SitToStand) => Exercise::SitToStand,
        Ok(pb::Exercise::StepUp) => Exercise::StepUp,
        Ok(pb::Exercise::KneeFlexionRom) => Exercise::KneeFlexionRom,
        Ok(pb::Exercise::HipFlexionRom) => Exercise::HipFlexionRom,
        Err(_) => return Err(v),
    }))
}

/// The session status of a wire value.
pub fn session_status(v: i32) -> Result<SessionStatus, i32> {
    match pb::SessionStatus::try_from(v) {
        Ok(pb::SessionStatus::Open) => Ok(SessionStatus::Open),
        Ok(pb::SessionStatus::Completed) => Ok(SessionStatus::Completed),
        Ok(pb::SessionStatus::Interrupted) => Ok(SessionStatus::Interrupted),
        Ok(pb::SessionStatus::Unspecified) | Err(_) => Err(v),
    }
}

impl From<HeadingState> for pb::HeadingState {
    fn from(h: HeadingState) -> Self {
        match h {
            HeadingState::Startup => pb::HeadingState::Startup,
            HeadingState::Tracking => pb::HeadingState::Tracking,
            HeadingState::Frozen => pb::HeadingState::Frozen,
            HeadingState::Undetermined => pb::HeadingState::Undetermined,
        }
    }
}

/// The heading state of a wire value (a relayed watch's).
pub fn heading_state(v: i32) -> Result<HeadingState, i32> {
    match pb::HeadingState::try_from(v) {
        Ok(pb::HeadingState::Startup) => Ok(HeadingState::Startup),
        Ok(pb::HeadingState::Tracking) => Ok(HeadingState::Tracking),
        Ok(pb::HeadingState::Frozen) => Ok(HeadingState::Frozen),
        Ok(pb::HeadingState::Undetermined) => Ok(HeadingState::Undetermined),
        Ok(pb::HeadingState::Unspecified) | Err(_) => Err(v),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_domain_value_comes_back_from_the_wire() {
        for m in [CalibrationMethod::NPose, CalibrationMethod::Walking] {
            assert_eq!(
                calibration_method(pb::CalibrationMethod::from(m) as i32),
                Ok(m)
            );
        }
        for l in [
            LegHeadings::Auto,
            LegHeadings::Independent,
            LegHeadings::Trusted,
        ] {
            assert_eq!(leg_headings(pb::LegHeadings::from(l) as i32), Ok(l));
        }
        for s in [
            SessionStatus::Open,
            SessionStatus::Completed,
            SessionStatus::Interrupted,
        ] {
            assert_eq!(session_status(pb::SessionStatus::from(s) as i32), Ok(s));
        }
    }

    #[test]
    fn unknown_wire_values_are_errors_not_defaults() {
        assert_eq!(calibration_method(0), Ok(CalibrationMethod::NPose));
        assert_eq!(calibration_method(9), Err(9));
        assert_eq!(leg_headings(7), Err(7));
        assert_eq!(session_status(0), Err(0));
        assert_eq!(session_status(42), Err(42));
    }
}
