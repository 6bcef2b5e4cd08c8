//! The load generator's engine: N concurrent sessions, each its own patient
//! (calibrated first), send simulated gait at R Hz in messages of B frames
//! (R = 0: as fast as the server takes them) for a fixed time from when
//! its session is open, or a frame count, then half-close. Latency is from sending a message to receiving
//! its angle batch. Bounded in time and count; the caller checks the
//! address is loopback.

mod stream;

pub use stream::Sample;

use super::{BearerToken, Credentials, bearer, endpoint, requests};
use crate::grpc::api::{CONNECTION_WINDOW_BYTES, STREAM_WINDOW_BYTES};
use crate::grpc::pb::{self, gait_service_client::GaitServiceClient};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};
use stream::{OneStream, Totals, lock};
use tonic::transport::Channel;

/// What to send.
#[derive(Clone, Debug)]
pub struct LoadPlan {
    pub server: String,
    pub streams: usize,
    /// Frames per second per stream; 0 floods.
    pub rate: f64,
    /// Frames per message.
    pub batch: usize,
    pub duration: Duration,
    /// Stop each stream after this many frames (0: only the duration).
    pub max_frames: u64,
    /// HTTP/2 connections to spread the streams over (0: one per 100 streams).
    pub connections: usize,
    pub patient_prefix: String,
    pub credentials: Credentials,
    /// Calibrate by walking (so that every stream corrects headings).
    pub walking: bool,
    /// Watchers of each stream's session (`WatchSession` on the same
    /// connection), from when it is open.
    pub watchers_per_stream: usize,
    /// Their `max_rate_hz` (`None`: the server's default).
    pub watch_rate_hz: Option<u32>,
}

#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    #[error("connecting to {server}: {source}")]
    Connect {
        server: String,
        #[source]
        source: tonic::transport::Error,
    },
    #[error("calibrating a load patient: {0}")]
    Calibrate(#[from] tonic::Status),
    #[error("a calibration task failed: {0}")]
    Task(#[from] tokio::task::JoinError),
}

/// What a run measured.
#[derive(Debug, Default)]
pub struct LoadResult {
    pub connections: usize,
    /// Seconds from the first stream's start to the last one's end.
    pub elapsed_s: f64,
    /// Seconds from the start to the last angle batch of any stream.
    pub streaming_s: f64,
    /// The longest wait from a stream's last angle batch to its summary.
    pub summary_wait_s: f64,
    pub frames: u64,
    pub rejected: u64,
    /// Streams that did not end with a summary.
    pub errors: u64,
    /// Every answered message.
    pub samples: Vec<Sample>,
    /// How long each session took to open (µs): from the call to the
    /// server's response headers, which it sends once the session exists.
    pub opens_us: Vec<u32>,
    /// Per answered batch: how many frames the answer ran ahead of the
    /// server's durable watermark (its last frame's seq minus durable_seq).
    pub durable_lag_frames: Vec<u32>,
    /// What the watchers got.
    pub watch: WatchTotals,
}

/// What the watchers of a run got.
#[derive(Debug, Default)]
pub struct WatchTotals {
    pub watchers: u64,
    pub frames: u64,
    /// Frames they were told they skipped.
    pub skipped: u64,
    /// Watchers that did not end with the summary.
    pub errors: u64,
    /// Per update with frames: from the gateway's answer holding its last
    /// frame to the watcher's receiving it (µs; 0 when the watcher was
    /// first).
    pub latency_us: Vec<u32>,
}

/// Connected, with every stream's patient calibrated: ready to run.
pub struct Prepared {
    plan: LoadPlan,
    channels: Vec<Channel>,
    token: BearerToken,
    motion: Arc<Vec<pb::ImuFrame>>,
}

/// Connects and calibrates every stream's patient (not measured).
pub async fn prepare(plan: LoadPlan) -> Result<Prepared, LoadError> {
    let connections = match plan.connections {
        0 => plan.streams.div_ceil(100),
        n => n,
    };
    let mut channels = Vec::new();
    for _ in 0..connections {
        let connect_error = |source| LoadError::Connect {
            server: plan.server.clone(),
            source,
        };
        let ch = endpoint(&plan.server, &plan.credentials)
            .map_err(|e| tonic::Status::invalid_argument(e.to_string()))?
            .initial_connection_window_size(CONNECTION_WINDOW_BYTES)
            .initial_stream_window_size(STREAM_WINDOW_BYTES)
            .connect()
            .await
            .map_err(connect_error)?;
        channels.push(ch);
    }
    let (npose, motion) = load_frames(plan.walking);
    let npose = Arc::new(npose);
    let token =
        bearer(&plan.credentials).map_err(|e| tonic::Status::invalid_argument(e.to_string()))?;
    let method = requests::CalibrationRequest {
        method: if plan.walking {
            crate::kinematics::CalibrationMethod::Walking
        } else {
            crate::kinematics::CalibrationMethod::NPose
        },
        ..Default::default()
    };
    let mut cals = tokio::task::JoinSet::new();
    for i in 0..plan.streams {
        let mut client =
            GaitServiceClient::with_interceptor(channels[i % connections].clone(), token.clone());
        let start =
            requests::calibration_start_for(&format!("{}-{i}", plan.patient_prefix), &method);
        let npose = npose.clone();
        cals.spawn(async move {
            let reqs = requests::calibrate_requests(start, &npose, 500);
            client.calibrate(tokio_stream::iter(reqs)).await.map(|_| ())
        });
    }
    while let Some(r) = cals.join_next().await {
        r??;
    }
    Ok(Prepared {
        plan,
        channels,
        token,
        motion: Arc::new(motion),
    })
}

impl Prepared {
    /// Streams as planned and returns what was measured.
    pub async fn run(self) -> LoadResult {
        let plan = &self.plan;
        let totals = Arc::new(Totals::default());
        let started = Instant::now();
        let duration = plan.duration;
        let mut tasks = tokio::task::JoinSet::new();
        for i in 0..plan.streams {
            let stream = OneStream {
                client: GaitServiceClient::with_interceptor(
                    self.channels[i % self.channels.len()].clone(),
                    self.token.clone(),
                ),
                patient: format!("{}-{i}", plan.patient_prefix),
                motion: self.motion.clone(),
                rate: plan.rate,
                batch: plan.batch,
                max_frames: plan.max_frames,
                watchers: plan.watchers_per_stream,
                watch_rate_hz: plan.watch_rate_hz,
                started,
                duration,
                totals: totals.clone(),
                // Spread the streams' phases over one send period.
                phase: Duration::from_secs_f64(if plan.rate > 0.0 {
                    (i as f64 / plan.streams as f64) * plan.batch as f64 / plan.rate
                } else {
                    0.0
                }),
            };
            tasks.spawn(stream.run());
        }
        while let Some(r) = tasks.join_next().await {
            if let Err(e) = r {
                tracing::error!(error = %e, "stream task failed");
                totals.errors.fetch_add(1, Ordering::Relaxed);
            }
        }
        LoadResult {
            connections: self.channels.len(),
            elapsed_s: started.elapsed().as_secs_f64(),
            streaming_s: totals.last_batch_us.load(Ordering::Relaxed) as f64 / 1e6,
            summary_wait_s: totals.summary_wait_us.load(Ordering::Relaxed) as f64 / 1e6,
            frames: totals.frames.load(Ordering::Relaxed),
            rejected: totals.rejected.load(Ordering::Relaxed),
            errors: totals.errors.load(Ordering::Relaxed),
            samples: std::mem::take(&mut *lock(&totals.samples)),
            opens_us: std::mem::take(&mut *lock(&totals.opens)),
            durable_lag_frames: std::mem::take(&mut *lock(&totals.durable_lag)),
            watch: WatchTotals {
                watchers: totals.watchers.load(Ordering::Relaxed),
                frames: totals.watch_frames.load(Ordering::Relaxed),
                skipped: totals.watch_skipped.load(Ordering::Relaxed),
                errors: totals.watch_errors.load(Ordering::Relaxed),
                latency_us: std::mem::take(&mut *lock(&totals.watch_latency)),
            },
        }
    }
}

/// The simulated gait every load stream sends: the calibration's frames (the
/// 2-s N-pose, and for walking 20 s of gait after it), and the motion
/// after the N-pose.
fn load_frames(walking: bool) -> (Vec<pb::ImuFrame>, Vec<pb::ImuFrame>) {
    let sim = crate::sim::simulate(&crate::sim::SimOptions {
        duration_s: if walking { 32.0 } else { 12.0 },
        noise_rms_deg: 0.5 * 3f64.sqrt(),
        turn_deg_per_s: 10.0,
        ..Default::default()
    });
    let frames = requests::recording_frames(&sim.recording, 0..sim.recording.len());
    let calibration = frames[..if walking { 22 * 60 } else { 120 }].to_vec();
    (calibration, frames[120..].to_vec())
}
