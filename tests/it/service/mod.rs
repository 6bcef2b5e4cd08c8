//! The gRPC service end to end: the real server on port 0, the generated
//! client, SQLite in memory (and PostgreSQL when configured).

mod calibration;
mod sessions;
mod streams;

use common::app::*;
use common::both_backends;
use common::proxy::Proxy;
use common::wire::*;
use gaitq::analysis::{Window, solve_recording};
use gaitq::grpc::pb::{self, joint_angles_response::Msg as Out};
use gaitq::grpc::server::ServerConfig;
use gaitq::kinematics::{CalibrationOptions, Joint};
use gaitq::session::SessionStatus;
use std::time::Duration;
use tokio::sync::mpsc;
use tokio_stream::StreamExt;
use tonic::Code;
use tonic_health::pb::health_check_response::ServingStatus;

const FIXTURE: &str = "synthetic/gait_noisefree.csv";

fn quat(w: f32, x: f32, y: f32, z: f32) -> Option<pb::Quaternion> {
    Some(pb::Quaternion { w, x, y, z })
}

/// Opens a session through a channel the test controls.
async fn open_stream(
    app: &TestApp,
    start: pb::JointAnglesRequest,
) -> (
    mpsc::Sender<pb::JointAnglesRequest>,
    tonic::Streaming<pb::JointAnglesResponse>,
) {
    open_stream_on(app.client.clone(), start).await
}
