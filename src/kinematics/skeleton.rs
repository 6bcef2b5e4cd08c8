//! The lower-body model: seven segments, six joints, their sides and the
//! names of the clinical angles.

use std::fmt;
use std::str::FromStr;

/// Left or right. `sign()` is the `s` of `docs/METHOD.md`: +1 right, −1 left, so
/// that both sides read the same sign for the same motion.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Side {
    Left,
    Right,
}

impl Side {
    pub const fn sign(self) -> f64 {
        match self {
            Side::Left => -1.0,
            Side::Right => 1.0,
        }
    }

    pub const fn name(self) -> &'static str {
        match self {
            Side::Left => "left",
            Side::Right => "right",
        }
    }

    pub const fn mirrored(self) -> Side {
        match self {
            Side::Left => Side::Right,
            Side::Right => Side::Left,
        }
    }
}

/// A body segment carrying one IMU. The discriminant is the segment's index
/// in every per-segment array of the crate (and the column order of the
/// recording format).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Segment {
    Pelvis = 0,
    LeftThigh = 1,
    RightThigh = 2,
    LeftShank = 3,
    RightShank = 4,
    LeftFoot = 5,
    RightFoot = 6,
}

/// The seven segments in index order.
pub const SEGMENTS: [Segment; 7] = [
    Segment::Pelvis,
    Segment::LeftThigh,
    Segment::RightThigh,
    Segment::LeftShank,
    Segment::RightShank,
    Segment::LeftFoot,
    Segment::RightFoot,
];

impl Segment {
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The snake-case name used in files, on the wire and in messages.
    pub const fn name(self) -> &'static str {
        match self {
            Segment::Pelvis => "pelvis",
            Segment::LeftThigh => "left_thigh",
            Segment::RightThigh => "right_thigh",
            Segment::LeftShank => "left_shank",
            Segment::RightShank => "right_shank",
            Segment::LeftFoot => "left_foot",
            Segment::RightFoot => "right_foot",
        }
    }

    /// The side of a leg segment; `None` for the pelvis.
    pub const fn side(self) -> Option<Side> {
        match self {
            Segment::Pelvis => None,
            Segment::LeftThigh | Segment::LeftShank | Segment::LeftFoot => Some(Side::Left),
            _ => Some(Side::Right),
        }
    }

    /// The same segment on the other leg (the pelvis is its own mirror).
    pub const fn mirrored(self) -> Segment {
        match self {
            Segment::Pelvis => Segment::Pelvis,
            Segment::LeftThigh => Segment::RightThigh,
            Segment::RightThigh => Segment::LeftThigh,
            Segment::LeftShank => Segment::RightShank,
            Segment::RightShank => Segment::LeftShank,
            Segment::LeftFoot => Segment::RightFoot,
            Segment::RightFoot => Segment::LeftFoot,
        }
    }
}

impl fmt::Display for Segment {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Segment {
    type Err = UnknownName;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        SEGMENTS
            .into_iter()
            .find(|seg| seg.name() == s)
            .ok_or_else(|| UnknownName(s.to_owned()))
    }
}

/// A name that is not one of the model's.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown name `{0}`")]
pub struct UnknownName(pub String);

/// Hip, knee or ankle.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum JointKind {
    Hip,
    Knee,
    Ankle,
}

impl JointKind {
    pub const fn name(self) -> &'static str {
        match self {
            JointKind::Hip => "hip",
            JointKind::Knee => "knee",
            JointKind::Ankle => "ankle",
        }
    }

    /// The clinical names of the three angles, in the order of the a1b3c2
    /// (Z, X′, Y″) factorization.
    pub const fn angle_names(self) -> [&'static str; 3] {
        match self {
            JointKind::Hip | JointKind::Knee => ["flexion", "adduction", "internal_rotation"],
            JointKind::Ankle => ["dorsiflexion", "inversion", "internal_rotation"],
        }
    }

    /// The sign that turns the first factor angle `α` (about the proximal Z)
    /// into the clinical angle: knee flexion moves the foot backwards, so it
    /// is `−α`; hip flexion and ankle dorsiflexion are `+α`.
    pub const fn flexion_sign(self) -> f64 {
        match self {
            JointKind::Knee => -1.0,
            JointKind::Hip | JointKind::Ankle => 1.0,
        }
    }
}

/// One of the three angles of a joint.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum AngleKind {
    /// Flexion (hip, knee) or dorsiflexion (ankle): about the proximal Z.
    Flexion = 0,
    /// Adduction (hip, knee) or inversion (ankle): about the floating axis.
    Adduction = 1,
    /// Internal rotation: about the distal Y.
    InternalRotation = 2,
}

impl AngleKind {
    pub const ALL: [AngleKind; 3] = [
        AngleKind::Flexion,
        AngleKind::Adduction,
        AngleKind::InternalRotation,
    ];

    pub const fn index(self) -> usize {
        self as usize
    }
}

/// A joint: a side and a kind, between a parent (proximal) and a child
/// (distal) segment.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Joint {
    pub side: Side,
    pub kind: JointKind,
}

impl Joint {
    /// The six joints in the crate's order (the column order of angle files):
    /// left hip, right hip, left knee, right knee, left ankle, right ankle.
    pub const ALL: [Joint; 6] = [
        Joint::new(Side::Left, JointKind::Hip),
        Joint::new(Side::Right, JointKind::Hip),
        Joint::new(Side::Left, JointKind::Knee),
        Joint::new(Side::Right, JointKind::Knee),
        Joint::new(Side::Left, JointKind::Ankle),
        Joint::new(Side::Right, JointKind::Ankle),
    ];

    pub const fn new(side: Side, kind: JointKind) -> Joint {
        Joint { side, kind }
    }

    /// Position in [`Joint::ALL`].
    pub const fn index(self) -> usize {
        let k = match self.kind {
            JointKind::Hip => 0,
            JointKind::Knee => 2,
            JointKind::Ankle => 4,
        };
        k + match self.side {
            Side::Left => 0,
            Side::Right => 1,
        }
    }

    /// The proximal segment.
    pub const fn parent(self) -> Segment {
        match (self.kind, self.side) {
            (JointKind::Hip, _) => Segment::Pelvis,
            (JointKind::Knee, Side::Left) => Segment::LeftThigh,
            (JointKind::Knee, Side::Right) => Segment::RightThigh,
            (JointKind::Ankle, Side::Left) => Segment::LeftShank,
            (JointKind::Ankle, Side::Right) => Segment::RightShank,
        }
    }

    /// The distal segment.
    pub const fn child(self) -> Segment {
        match (self.kind, self.side) {
            (JointKind::Hip, Side::Left) => Segment::LeftThigh,
            (JointKind::Hip, Side::Right) => Segment::RightThigh,
            (JointKind::Knee, Side::Left) => Segment::LeftShank,
            (JointKind::Knee, Side::Right) => Segment::RightShank,
            (JointKind::Ankle, Side::Left) => Segment::LeftFoot,
            (JointKind::Ankle, Side::Right) => Segment::RightFoot,
        }
    }

    /// `left_hip`, `right_ankle`, …
    pub fn name(self) -> String {
        format!("{}_{}", self.side.name(), self.kind.name())
    }

    /// The column name of one of its angles: `left_knee_flexion`, …
    pub fn angle_column(self, angle: AngleKind) -> String {
        format!(
            "{}_{}_{}",
            self.side.name(),
            self.kind.name(),
            self.kind.angle_names()[angle.index()]
        )
    }
}

impl fmt::Display for Joint {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}_{}", self.side.name(), self.kind.name())
    }
}

impl FromStr for Joint {
    type Err = UnknownName;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Joint::ALL
            .into_iter()
            .find(|j| j.name() == s)
            .ok_or_else(|| UnknownName(s.to_owned()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn indices_are_positions() {
        for (i, s) in SEGMENTS.iter().enumerate() {
            assert_eq!(s.index(), i);
            assert_eq!(s.name().parse::<Segment>().unwrap(), *s);
        }
        for (i, j) in Joint::ALL.iter().enumerate() {
            assert_eq!(j.index(), i);
            assert_eq!(j.name().parse::<Joint>().unwrap(), *j);
        }
        assert!("torso".parse::<Segment>().is_err());
    }

    #[test]
    fn chain_is_consistent() {
        for j in Joint::ALL {
            assert_eq!(j.child().side(), Some(j.side));
            if j.kind != JointKind::Hip {
                assert_eq!(j.parent().side(), Some(j.side));
            }
            // Each segment but the pelvis is the child of exactly one joint.
            assert_eq!(
                Joint::ALL.iter().filter(|k| k.child() == j.child()).count(),
                1
            );
        }
        assert_eq!(
            Joint::new(Side::Left, JointKind::Knee).parent(),
            Segment::LeftThigh
        );
        assert_eq!(Segment::LeftFoot.mirrored(), Segment::RightFoot);
        assert_eq!(Side::Left.sign(), -1.0);
    }

    #[test]
    fn angle_columns_match_the_truth_files() {
        let names: Vec<String> = Joint::ALL
            .iter()
            .flat_map(|j| AngleKind::ALL.map(|a| j.angle_column(a)))
            .collect();
        assert_eq!(names[0], "left_hip_flexion");
        assert_eq!(names[8], "left_knee_internal_rotation");
        assert_eq!(names[12], "left_ankle_dorsiflexion");
        assert_eq!(names[16], "right_ankle_inversion");
    }
}
