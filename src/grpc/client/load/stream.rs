//! One load stream: its requests at the plan's rate, and the answers it
//! times.

use crate::grpc::client::{GaitClient, requests};
use crate::grpc::pb::{self, joint_angles_response::Msg as Out};
use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};
use tokio_stream::StreamExt;

/// One answered message: when it was sent (ms from the start) and how
/// long its answer took (µs).
#[derive(Clone, Copy, Debug)]
pub struct Sample {
    pub sent_ms: u32,
    pub latency_us: u32,
}

#[derive(Default)]
/// What every stream of a run adds to.
pub(super) struct Totals {
    pub(super) opens: Mutex<Vec<u32>>,
    /// Every answered message, added by each stream when it ends.
    pub(super) samples: Mutex<Vec<Sample>>,
    pub(super) durable_lag: Mutex<Vec<u32>>,
    pub(super) frames: AtomicU64,
    pub(super) errors: AtomicU64,
    pub(super) rejected: AtomicU64,
    pub(super) last_batch_us: AtomicU64,
    pub(super) summary_wait_us: AtomicU64,
    pub(super) watchers: AtomicU64,
    pub(super) watch_frames: AtomicU64,
    pub(super) watch_skipped: AtomicU64,
    pub(super) watch_errors: AtomicU64,
    pub(super) watch_latency: Mutex<Vec<u32>>,
}

pub(super) fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

/// One stream's plan and where it reports.
pub(super) struct OneStream {
    pub(super) client: GaitClient,
    pub(super) patient: String,
    pub(super) motion: Arc<Vec<pb::ImuFrame>>,
    pub(super) rate: f64,
    pub(super) batch: usize,
    pub(super) max_frames: u64,
    pub(super) watchers: usize,
    pub(super) watch_rate_hz: Option<u32>,
    pub(super) started: Instant,
    /// How long each stream sends, from when its session is open.
    pub(super) duration: Duration,
    pub(super) totals: Arc<Totals>,
    pub(super) phase: Duration,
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
    pub(super) async fn run(mut self) {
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
        // When each answer came, by its last seq, for the watchers.
        let answers: Answers = Arc::default();
        let mut watchers = tokio::task::JoinSet::new();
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
                        lock(&answers).push((last.seq, Instant::now()));
                    }
                    if !b.session_id.is_empty() {
                        for _ in 0..self.watchers {
                            let w = Watch {
                                client: self.client.clone(),
                                session_id: b.session_id.clone(),
                                rate_hz: self.watch_rate_hz,
                                answers: answers.clone(),
                                totals: totals.clone(),
                            };
                            watchers.spawn(w.run());
                        }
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
        while watchers.join_next().await.is_some() {}
    }
}

/// When each answer of a stream came, by its last frame's seq, in order.
type Answers = Arc<Mutex<Vec<(u64, Instant)>>>;

/// One watcher of a load stream's session.
struct Watch {
    client: GaitClient,
    session_id: String,
    rate_hz: Option<u32>,
    answers: Answers,
    totals: Arc<Totals>,
}

impl Watch {
    async fn run(mut self) {
        let t = &self.totals;
        t.watchers.fetch_add(1, Ordering::Relaxed);
        let call = self.client.watch_session(pb::WatchSessionRequest {
            session_id: self.session_id.clone(),
            max_rate_hz: self.rate_hz,
            from_seq: None,
        });
        let mut stream = match call.await {
            Ok(r) => r.into_inner(),
            Err(e) => {
                tracing::error!(error = %e, "opening a load watcher");
                t.watch_errors.fetch_add(1, Ordering::Relaxed);
                return;
            }
        };
        let (mut latency, mut frames, mut skipped, mut ended) = (Vec::new(), 0, 0, false);
        while let Some(msg) = stream.next().await {
            use pb::watch_session_response::Msg;
            match msg.map(|m| m.msg) {
                Ok(Some(Msg::Update(u))) => {
                    let now = Instant::now();
                    frames += u.frames.len() as u64;
                    skipped = u.frames_skipped;
                    if let Some(last) = u.frames.last() {
                        let answers = lock(&self.answers);
                        let i = answers.partition_point(|(seq, _)| *seq < last.seq);
                        let us = answers.get(i).map_or(0, |(_, at)| {
                            saturating_u32(now.saturating_duration_since(*at), 1_000)
                        });
                        latency.push(us);
                    }
                }
                Ok(Some(Msg::Summary(_))) => ended = true,
                Ok(None) => {}
                Err(e) => {
                    tracing::error!(error = %e, "load watcher");
                    break;
                }
            }
        }
        if !ended {
            t.watch_errors.fetch_add(1, Ordering::Relaxed);
        }
        t.watch_frames.fetch_add(frames, Ordering::Relaxed);
        t.watch_skipped.fetch_add(skipped, Ordering::Relaxed);
        lock(&t.watch_latency).extend(latency);
    }
}

/// `d` in units of `unit_ns` nanoseconds, saturating at `u32::MAX`.
fn saturating_u32(d: Duration, unit_ns: u128) -> u32 {
    (d.as_nanos() / unit_ns).min(u128::from(u32::MAX)) as u32
}
