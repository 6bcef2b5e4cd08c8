//! The data the library passes around: recordings, angle series, what an
//! import found, patient ids and who called. Pure data, no I/O: the
//! formats read and write it, the simulator and the analysis make and use
//! it, the storage and the service pass it on.

use crate::kinematics::{AngleKind, FrameAngles, Joint, SensorFrame};

/// A patient's id: `[A-Za-z0-9._:-]{1,128}`, an opaque pseudonym the
/// platform gives, never a name. Checked once, where a request comes in.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct PatientId(String);

impl PatientId {
    /// The id `s`, or why it is not one.
    pub fn parse(s: &str) -> Result<PatientId, String> {
        if s.is_empty() {
            return Err("is required".into());
        }
        let ok = s.len() <= 128
            && s.bytes()
                .all(|b| b.is_ascii_alphanumeric() || b"._:-".contains(&b));
        if ok {
            Ok(PatientId(s.to_owned()))
        } else {
            Err("must be 1 to 128 characters of A-Z a-z 0-9 . _ : - (an opaque pseudonymous id, never a name)".into())
        }
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl std::fmt::Display for PatientId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// How a caller proved who it is, as the audit log records it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ActorKind {
    Token,
    Certificate,
    /// A server without authentication (loopback only): everyone is the
    /// default tenant's.
    Anonymous,
    /// Another gaitq server relaying a watch for a caller it authorized
    /// (the actor id names both).
    Server,
    /// Not authenticated (a refused call).
    None,
}

impl ActorKind {
    pub const ALL: [ActorKind; 5] = [
        ActorKind::Token,
        ActorKind::Certificate,
        ActorKind::Anonymous,
        ActorKind::Server,
        ActorKind::None,
    ];

    pub const fn as_str(self) -> &'static str {
        match self {
            ActorKind::Token => "token",
            ActorKind::Certificate => "certificate",
            ActorKind::Anonymous => "anonymous",
            ActorKind::Server => "server",
            ActorKind::None => "none",
        }
    }

    /// The kind spelled `s`.
    pub fn parse(s: &str) -> Option<ActorKind> {
        ActorKind::ALL.into_iter().find(|k| k.as_str() == s)
    }
}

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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn patient_ids_are_opaque_tokens() {
        assert_eq!(
            PatientId::parse("p-0042.a:b_c").unwrap().as_str(),
            "p-0042.a:b_c"
        );
        assert_eq!(PatientId::parse("").unwrap_err(), "is required");
        assert!(PatientId::parse("Jane Doe").is_err());
        assert!(PatientId::parse(&"x".repeat(129)).is_err());
        assert!(PatientId::parse(&"x".repeat(128)).is_ok());
    }

    #[test]
    fn actor_kinds_read_back_from_their_names() {
        for k in ActorKind::ALL {
            assert_eq!(ActorKind::parse(k.as_str()), Some(k));
        }
        assert_eq!(ActorKind::parse("robot"), None);
    }
}
