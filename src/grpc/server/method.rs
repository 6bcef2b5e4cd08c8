//! [`Rpc`]: the one place each RPC's name is written.

/// Every RPC of `GaitService`, named once: for spans, metrics, the audit
/// log and messages.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Rpc {
    Calibrate,
    AlignStream,
    ComputeJointAngles,
    RegisterPatient,
    ListPatients,
    ErasePatient,
    GetCalibration,
    ListCalibrations,
    GetSession,
    GetSessionAngles,
    WatchSession,
    ListSessions,
    GetPatientProgress,
    ExportSessionFhir,
    ListAuditEvents,
}

impl Rpc {
    /// The method's name as the proto spells it.
    pub const fn as_str(self) -> &'static str {
        match self {
            Rpc::Calibrate => "Calibrate",
            Rpc::AlignStream => "AlignStream",
            Rpc::ComputeJointAngles => "ComputeJointAngles",
            Rpc::RegisterPatient => "RegisterPatient",
            Rpc::ListPatients => "ListPatients",
            Rpc::ErasePatient => "ErasePatient",
            Rpc::GetCalibration => "GetCalibration",
            Rpc::ListCalibrations => "ListCalibrations",
            Rpc::GetSession => "GetSession",
            Rpc::GetSessionAngles => "GetSessionAngles",
            Rpc::WatchSession => "WatchSession",
            Rpc::ListSessions => "ListSessions",
            Rpc::GetPatientProgress => "GetPatientProgress",
            Rpc::ExportSessionFhir => "ExportSessionFhir",
            Rpc::ListAuditEvents => "ListAuditEvents",
        }
    }

    /// Whether it answers once (its time is measured), not as a stream.
    pub const fn is_unary(self) -> bool {
        !matches!(
            self,
            Rpc::Calibrate | Rpc::AlignStream | Rpc::ComputeJointAngles | Rpc::WatchSession
        )
    }
}

impl std::fmt::Display for Rpc {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grpc::pb;
    use prost::Message;

    /// Every name is a method of the service, as the descriptor set says.
    #[test]
    fn every_rpc_is_named_as_the_proto_names_it() {
        let fds =
            prost_types::FileDescriptorSet::decode(pb::FILE_DESCRIPTOR_SET).expect("descriptors");
        let methods: Vec<String> = fds
            .file
            .iter()
            .flat_map(|f| &f.service)
            .filter(|s| s.name() == "GaitService")
            .flat_map(|s| s.method.iter().map(|m| m.name().to_owned()))
            .collect();
        let ours = [
            Rpc::Calibrate,
            Rpc::AlignStream,
            Rpc::ComputeJointAngles,
            Rpc::RegisterPatient,
            Rpc::ListPatients,
            Rpc::ErasePatient,
            Rpc::GetCalibration,
            Rpc::ListCalibrations,
            Rpc::GetSession,
            Rpc::GetSessionAngles,
            Rpc::WatchSession,
            Rpc::ListSessions,
            Rpc::GetPatientProgress,
            Rpc::ExportSessionFhir,
            Rpc::ListAuditEvents,
        ];
        assert_eq!(methods.len(), ours.len(), "{methods:?}");
        for rpc in ours {
            assert!(methods.iter().any(|m| m == rpc.as_str()), "{rpc}");
        }
    }
}
