//! The load generator's engine: N concurrent sessions, each its own patient
//! (calibrated first), send simulated gait at R Hz in messages of B frames
//! (R = 0: as fast as the server takes them) for a fixed time from when
//! its session is open, or a frame count, then half-close. Latency is from sending a message to receiving
//! its angle batch. Bounded in time and count; the caller checks the
//! address is loopback.

use super::{BearerToken, Credentials, GaitClient, bearer, endpoint, requests};
use crate::grpc::api::{CONNECTION_WINDOW_BYTES, STREAM_WINDOW_BYTES};
use crate::grpc::pb::{
    self, gait_service_client::GaitServiceClient, joint_angles_response::Msg as Out,
};
use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};
use tokio_stream::StreamExt;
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

/// One answered message: when it was sent (ms from the start) and how
/// long its answer took (µs).
#[derive(Clone, Copy, Debug)]
pub struct Sample {
    pub sent_ms: u32,
    pub latency_us: u32,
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
}

#[derive(Default)]
struct Totals {
    opens: Mutex<Vec<u32>>,
    /// Every answered message, added by each stream when it ends.
    samples: Mutex<Vec<Sample>>,
    durable_lag: Mutex<Vec<u32>>,
    frames: AtomicU64,
    errors: AtomicU64,
    rejected: AtomicU64,
    last_batch_us: AtomicU64,
    summary_wait_us: AtomicU64,
}

/// Connected, with every stream's patient calibrated: ready to run.
pub struct Prepared {
    plan: LoadPlan,
    channels: Vec<Channel>,
    token: BearerToken,
    motion: Arc<Vec<pb::ImuFrame>>,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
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
        }
    }
}

/// One stream's plan and where it reports.
struct OneStream {
    client: GaitClient,
    patient: String,
    motion: Arc<Vec<pb::ImuFrame>>,
    rate: f64,
    batch: usize,
    max_frames: u64,
    started: Instant,
    /// How long each stream sends, from when its session is open.
    duration: Duration,
    totals: Arc<Totals>,
    phase: Duration,
}

/// The state of one stream's requests.
struct Sender {
    start: Option<pb::JointAnglesRequest>,
    /// Resolves when the server has opened the session, with the moment
    /// the stream stops sending.
    opened: Option<tokio::sync::oneshot::Receiver<Instant>>,
    /// Slept once before the first batch, to spread the streams' ticks.
    phase: Option<Duration>,
    period: Option<Duration>,
    ticker: Option<tokio::time::Interval>,
    seq: u64,
    batch: usize,
    max_frames: u64,
    deadline: Instant,
    motion: Arc<Vec<pb::ImuFrame>>,
    /// When each message went out, oldest first.
    sent: Arc<Mutex<VecDeque<Instant>>>,
}

impl Sender {
    /// The next request, made when the transport asks for it (no task or
    /// channel in between), so a message's send time is when it goes to
    /// the connection; `None` half-closes.
    async fn next(mut self) -> Option<(pb::JointAnglesRequest, Sender)> {
        if let Some(start) = self.start.take() {
            return Some((start, self));
        }
        // Frames follow once the session is open (or never, if it fails).
        if let Some(on_open) = self.opened.take() {
            match on_open.await {
                Ok(deadline) => self.deadline = deadline,
                Err(_) => return None,
            }
        }
        if let Some(phase) = self.phase.take() {
            tokio::time::sleep(phase).await;
            self.ticker = self.period.map(|p| {
                let mut i = tokio::time::interval(p);
                i.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Burst);
                i
            });
        }
        // Past the deadline or the frame limit the stream ends: a half-close.
        if Instant::now() >= self.deadline || (self.max_frames != 0 && self.seq >= self.max_frames)
        {
            return None;
        }
        if let Some(t) = self.ticker.as_mut() {
            t.tick().await;
        }
        let n = if self.max_frames == 0 {
            self.batch
        } else {
            self.batch.min((self.max_frames - self.seq) as usize)
        };
        let frames: Vec<pb::ImuFrame> = (0..n)
            .map(|k| {
                let q = self.seq + k as u64;
                let mut f = self.motion[(q as usize) % self.motion.len()];
                f.seq = q + 1;
                f.timestamp_us = (q as i64) * 16_667;
                f
            })
            .collect();
        self.seq += n as u64;
        lock(&self.sent).push_back(Instant::now());
        Some((requests::session_frames(frames), self))
    }
}

impl OneStream {
    async fn run(mut self) {
        let sent: Arc<Mutex<VecDeque<Instant>>> = Arc::default();
        let (opened, on_open) = tokio::sync::oneshot::channel::<Instant>();
        let sender = Sender {
            start: Some(requests::session_start(&self.patient, "load", None)),
            opened: Some(on_open),
            phase: Some(self.phase),
            period: (self.rate > 0.0)
                .then(|| Duration::from_secs_f64(self.batch as f64 / self.rate)),
            ticker: None,
            seq: 0,
            batch: self.batch,
            max_frames: self.max_frames,
            // Set when the session is open.
            deadline: Instant::now(),
            motion: self.motion.clone(),
            sent: sent.clone(),
        };
        let requests = futures_util::stream::unfold(sender, Sender::next);
        let totals = &self.totals;
        let t_open = Instant::now();
        let mut responses = match self.client.compute_joint_angles(requests).await {
            Ok(r) => {
                lock(&totals.opens).push(saturating_u32(t_open.elapsed(), 1_000));
                let _ = opened.send(Instant::now() + self.duration);
                r.into_inner()
            }
            Err(e) => {
                tracing::error!(error = %e, "opening a load session");
                totals.errors.fetch_add(1, Ordering::Relaxed);
                return;
            }
        };
        let mut mine = Vec::new();
        let mut lags = Vec::new();
        let mut ok = false;
        let mut last_batch: Option<Instant> = None;
        while let Some(msg) = responses.next().await {
            match msg {
                Ok(pb::JointAnglesResponse {
                    msg: Some(Out::Angles(b)),
                }) => {
                    let t0 = lock(&sent).pop_front();
                    if let Some(t0) = t0 {
                        mine.push(Sample {
                            sent_ms: saturating_u32(
                                t0.saturating_duration_since(self.started),
                                1_000_000,
                            ),
                            latency_us: saturating_u32(t0.elapsed(), 1_000),
                        });
                    }
                    if let Some(last) = b.frames.last() {
                        lags.push(
                            last.seq
                                .saturating_sub(b.durable_seq)
                                .min(u64::from(u32::MAX)) as u32,
                        );
                    }
                    totals
                        .frames
                        .fetch_add(b.frames.len() as u64, Ordering::Relaxed);
                    totals
                        .rejected
                        .fetch_add(b.rejected.len() as u64, Ordering::Relaxed);
                    last_batch = Some(Instant::now());
                }
                Ok(pb::JointAnglesResponse {
                    msg: Some(Out::Summary(_)),
                }) => {
                    ok = true;
                    if let Some(t) = last_batch {
                        let wait = t.elapsed().as_micros() as u64;
                        totals.summary_wait_us.fetch_max(wait, Ordering::Relaxed);
                        let at = t.duration_since(self.started).as_micros() as u64;
                        totals.last_batch_us.fetch_max(at, Ordering::Relaxed);
                    }
                }
                Ok(_) => {}
                Err(e) => {
                    tracing::error!(error = %e, "load stream");
                    break;
                }
            }
        }
        if !ok {
            totals.errors.fetch_add(1, Ordering::Relaxed);
        }
        lock(&totals.samples).extend(mine);
        lock(&totals.durable_lag).extend(lags);
    }
}

/// `d` in units of `unit_ns` nanoseconds, saturating at `u32::MAX`.
fn saturating_u32(d: Duration, unit_ns: u128) -> u32 {
    (d.as_nanos() / unit_ns).min(u128::from(u32::MAX)) as u32
}

/// The simulated gait every load stream sends: the calibration's frames (the
/// 2-s N-pose, and for walking 20 s of gait after it), and the motion
/// after the N-pose.
fn load_frames(walking: bool) -> (Vec<pb::ImuFrame>, Vec<pb::ImuFrame>) {
    let sim = crate::sim::simulate(&crate::sim::SimOptions {
        duration_s: if walking { 32.0 } else { 12.0 },
        noise_deg: 0.5,
        turn_deg_per_s: 10.0,
        ..Default::default()
    });
    let frames = requests::recording_frames(&sim.recording, 0..sim.recording.len());
    let calibration = frames[..if walking { 22 * 60 } else { 120 }].to_vec();
    (calibration, frames[120..].to_vec())
}
