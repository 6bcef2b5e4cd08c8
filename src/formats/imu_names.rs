//! The names other tools give the seven segments' sensors.

use crate::kinematics::Segment;

/// OpenSense / OpenSim IMU names (`pelvis_imu`, `femur_r_imu`, …); `None`
/// for sensors gaitq does not use (`torso_imu`, …).
pub fn opensense_segment(name: &str) -> Option<Segment> {
    let base = name.strip_suffix("_imu").unwrap_or(name);
    Some(match base {
        "pelvis" => Segment::Pelvis,
        "femur_l" => Segment::LeftThigh,
        "femur_r" => Segment::RightThigh,
        "tibia_l" => Segment::LeftShank,
        "tibia_r" => Segment::RightShank,
        "calcn_l" => Segment::LeftFoot,
        "calcn_r" => Segment::RightFoot,
        _ => return None,
    })
}

pub fn opensense_name(segment: Segment) -> &'static str {
    match segment {
        Segment::Pelvis => "pelvis_imu",
        Segment::LeftThigh => "femur_l_imu",
        Segment::RightThigh => "femur_r_imu",
        Segment::LeftShank => "tibia_l_imu",
        Segment::RightShank => "tibia_r_imu",
        Segment::LeftFoot => "calcn_l_imu",
        Segment::RightFoot => "calcn_r_imu",
    }
}

/// Xsens MVN segment labels (`Pelvis`, `RightUpperLeg`, …).
pub fn mvn_segment(label: &str) -> Option<Segment> {
    Some(match label {
        "Pelvis" => Segment::Pelvis,
        "LeftUpperLeg" => Segment::LeftThigh,
        "RightUpperLeg" => Segment::RightThigh,
        "LeftLowerLeg" => Segment::LeftShank,
        "RightLowerLeg" => Segment::RightShank,
        "LeftFoot" => Segment::LeftFoot,
        "RightFoot" => Segment::RightFoot,
        _ => return None,
    })
}

pub fn mvn_label(segment: Segment) -> &'static str {
    match segment {
        Segment::Pelvis => "Pelvis",
        Segment::LeftThigh => "LeftUpperLeg",
        Segment::RightThigh => "RightUpperLeg",
        Segment::LeftShank => "LeftLowerLeg",
        Segment::RightShank => "RightLowerLeg",
        Segment::LeftFoot => "LeftFoot",
        Segment::RightFoot => "RightFoot",
    }
}

/// A segment from any of the names above or gaitq's own (`left_thigh`).
pub fn any_segment(name: &str) -> Option<Segment> {
    opensense_segment(name)
        .or_else(|| mvn_segment(name))
        .or_else(|| name.parse().ok())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::SEGMENTS;

    #[test]
    fn names_round_trip() {
        for s in SEGMENTS {
            assert_eq!(opensense_segment(opensense_name(s)), Some(s));
            assert_eq!(mvn_segment(mvn_label(s)), Some(s));
            assert_eq!(any_segment(s.name()), Some(s));
        }
        assert_eq!(opensense_segment("torso_imu"), None);
    }
}
