//! `gaitq load`: a bounded load generator for a running server (loopback).
//!
//! N concurrent sessions, each its own patient (calibrated first), send
//! simulated gait at R Hz in messages of B frames (R = 0: as fast as the
//! server takes them) for a fixed time or frame count, then half-close.
//! Latency is from sending a message to receiving its angle batch.

use crate::grpc::pb::{
    self, gait_service_client::GaitServiceClient, joint_angles_response::Msg as Out,
};
use crate::sim::{SimOptions, simulate};
use anyhow::{Context, Result, bail};
use clap::Args;
use std::collections::VecDeque;
use std::sync::Arc;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};
use tokio_stream::StreamExt;
use tonic::transport::Channel;

#[derive(Debug, Args)]
pub struct LoadArgs {
    /// The server (loopback only).
    #[arg(long, default_value = "http://127.0.0.1:50051")]
    pub server: String,
    /// Concurrent sessions.
    #[arg(long, default_value_t = 1)]
    pub streams: usize,
    /// Frames per second per stream; 0 floods (as fast as the server takes them).
    #[arg(long, default_value_t = 60.0)]
    pub rate: f64,
    /// Frames per message.
    #[arg(long, default_value_t = 1)]
    pub batch: usize,
    /// How long to send, seconds (at most 600).
    #[arg(long, default_value_t = 10.0)]
    pub duration: f64,
    /// Stop each stream after this many frames (0: no limit but the duration).
    #[arg(long, default_value_t = 0)]
    pub max_frames: u64,
    /// HTTP/2 connections to spread the streams over (0: one per 100 streams).
    #[arg(long, default_value_t = 0)]
    pub connections: usize,
    /// The server's process id, to report its CPU time and peak memory.
    #[arg(long)]
    pub server_pid: Option<u32>,
    /// Patient id prefix.
    #[arg(long, default_value = "load")]
    pub patient_prefix: String,
    /// Also write the latency second by second (by send time) to this CSV:
    /// `second,messages,p50_ms,p99_ms,max_ms`.
    #[arg(long)]
    pub timeline: Option<std::path::PathBuf>,
}

/// One answered message: when it was sent (ms from the start) and how
/// long its answer took (µs).
#[derive(Clone, Copy)]
struct Sample {
    sent_ms: u32,
    latency_us: u32,
}

#[derive(Default)]
struct Totals {
    /// How long each session took to open (µs): from the call to the
    /// server's response headers, which it sends once the session exists.
    opens: Mutex<Vec<u32>>,
    /// Every answered message, added by each stream when it ends.
    samples: Mutex<Vec<Sample>>,
    frames: AtomicU64,
    errors: AtomicU64,
    rejected: AtomicU64,
    /// Microseconds from the start to the last angle batch of any stream.
    last_batch_us: AtomicU64,
    /// The longest wait from a stream's last angle batch to its summary, µs.
    summary_wait_us: AtomicU64,
}

/// Process CPU seconds (user + system) and peak resident memory (kB).
fn process_usage(pid: u32) -> Option<(f64, u64)> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let after = &stat[stat.rfind(')')? + 2..];
    let fields: Vec<&str> = after.split_whitespace().collect();
    // Fields 14 and 15 of stat (utime, stime) are 11 and 12 after the name.
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let hwm = status
        .lines()
        .find(|l| l.starts_with("VmHWM:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()?;
    Some((ticks / 100.0, hwm))
}

fn wire_frames() -> (Vec<pb::ImuFrame>, Vec<pb::ImuFrame>) {
    let sim = simulate(&SimOptions {
        duration_s: 12.0,
        noise_deg: 0.5,
        turn_deg_per_s: 10.0,
        ..SimOptions::default()
    });
    let rec = &sim.recording;
    let frames: Vec<pb::ImuFrame> = (0..rec.len())
        .map(|i| crate::client::wire_frame(rec, i))
        .collect();
    let npose = frames[..120].to_vec();
    (npose, frames[120..].to_vec())
}

pub fn load(args: LoadArgs) -> Result<()> {
    if !(args.server.starts_with("http://127.")
        || args.server.starts_with("http://localhost")
        || args.server.starts_with("http://[::1]"))
    {
        bail!(
            "--server must be a loopback address (http://127.0.0.1:PORT): the load generator does not leave this machine"
        );
    }
    if !(args.duration > 0.0 && args.duration <= 600.0) {
        bail!("--duration must be in (0, 600] seconds");
    }
    if args.streams == 0 || args.batch == 0 || args.rate < 0.0 {
        bail!("--streams and --batch must be positive, --rate not negative");
    }
    super::server::runtime()?.block_on(run(args))
}

async fn run(args: LoadArgs) -> Result<()> {
    let connections = if args.connections == 0 {
        args.streams.div_ceil(100)
    } else {
        args.connections
    };
    let mut channels = Vec::new();
    for _ in 0..connections {
        let ch = Channel::from_shared(args.server.clone())?
            .initial_connection_window_size(8 * 1024 * 1024)
            .initial_stream_window_size(1024 * 1024)
            .connect()
            .await
            .with_context(|| format!("connecting to {}", args.server))?;
        channels.push(ch);
    }
    let (npose, motion) = wire_frames();
    let (npose, motion) = (Arc::new(npose), Arc::new(motion));

    // Calibrate every stream's patient first (not measured).
    let t = Instant::now();
    let mut cals = tokio::task::JoinSet::new();
    for i in 0..args.streams {
        let mut client = GaitServiceClient::new(channels[i % connections].clone());
        let patient = format!("{}-{i}", args.patient_prefix);
        let npose = npose.clone();
        cals.spawn(async move {
            let mut reqs = vec![pb::CalibrateRequest {
                msg: Some(pb::calibrate_request::Msg::Start(pb::CalibrationStart {
                    patient_id: patient,
                    ..Default::default()
                })),
            }];
            reqs.push(pb::CalibrateRequest {
                msg: Some(pb::calibrate_request::Msg::Frames(pb::FrameBatch {
                    frames: npose.to_vec(),
                })),
            });
            client.calibrate(tokio_stream::iter(reqs)).await.map(|_| ())
        });
    }
    while let Some(r) = cals.join_next().await {
        r?.context("calibrating a load patient")?;
    }
    eprintln!(
        "calibrated {} patients in {:.2} s",
        args.streams,
        t.elapsed().as_secs_f64()
    );

    let totals = Arc::new(Totals::default());
    let usage_before = args.server_pid.and_then(process_usage);
    let started = Instant::now();
    let deadline = started + Duration::from_secs_f64(args.duration);
    let mut tasks = tokio::task::JoinSet::new();
    for i in 0..args.streams {
        let client = GaitServiceClient::new(channels[i % connections].clone());
        let patient = format!("{}-{i}", args.patient_prefix);
        tasks.spawn(one_stream(
            client,
            patient,
            motion.clone(),
            args.rate,
            args.batch,
            args.max_frames,
            (started, deadline),
            totals.clone(),
            // Spread the streams' phases over one send period.
            Duration::from_secs_f64(if args.rate > 0.0 {
                (i as f64 / args.streams as f64) * args.batch as f64 / args.rate
            } else {
                0.0
            }),
        ));
    }
    while let Some(r) = tasks.join_next().await {
        if let Err(e) = r {
            eprintln!("stream task failed: {e}");
            totals.errors.fetch_add(1, Ordering::Relaxed);
        }
    }
    let elapsed = started.elapsed().as_secs_f64();
    let usage_after = args.server_pid.and_then(process_usage);

    let samples = std::mem::take(&mut *totals.samples.lock().unwrap());
    if let Some(path) = &args.timeline {
        std::fs::write(path, timeline_csv(&samples))
            .with_context(|| format!("writing {}", path.display()))?;
    }
    let mut lat: Vec<u32> = samples.iter().map(|s| s.latency_us).collect();
    lat.sort_unstable();
    let pct = |p: f64| percentile_ms(&lat, p);
    let frames = totals.frames.load(Ordering::Relaxed);
    println!(
        "load: {} streams, {} Hz, {} frames/message, {:.1} s, {} connection(s)",
        args.streams,
        if args.rate > 0.0 {
            args.rate.to_string()
        } else {
            "flood".into()
        },
        args.batch,
        elapsed,
        connections
    );
    let streaming = totals.last_batch_us.load(Ordering::Relaxed) as f64 / 1e6;
    println!("  frames answered      {frames}");
    println!(
        "  throughput           {:.0} frames/s while streaming ({:.2} s to the last angle batch); {:.0} frames/s over the whole run",
        frames as f64 / streaming.max(1e-9),
        streaming,
        frames as f64 / elapsed
    );
    println!(
        "  summary              at most {:.3} s after a stream's last angle batch (saving, gait figures)",
        totals.summary_wait_us.load(Ordering::Relaxed) as f64 / 1e6
    );
    println!(
        "  latency (ms)         p50 {:.3}   p99 {:.3}   p99.9 {:.3}   max {:.3}   ({} messages)",
        pct(0.50),
        pct(0.99),
        pct(0.999),
        pct(1.0),
        lat.len()
    );
    let mut opens = std::mem::take(&mut *totals.opens.lock().unwrap());
    opens.sort_unstable();
    println!(
        "  session open (ms)    p50 {:.3}   p99 {:.3}   max {:.3}   ({} sessions; each stream's frames start once it is open)",
        percentile_ms(&opens, 0.50),
        percentile_ms(&opens, 0.99),
        percentile_ms(&opens, 1.0),
        opens.len()
    );
    println!(
        "  errors               {}   rejected frames {}",
        totals.errors.load(Ordering::Relaxed),
        totals.rejected.load(Ordering::Relaxed)
    );
    match (usage_before, usage_after) {
        (Some((c0, _)), Some((c1, hwm))) => println!(
            "  server               CPU {:.2} s over {:.1} s ({:.0} % of one core), peak RSS {:.1} MiB",
            c1 - c0,
            elapsed,
            100.0 * (c1 - c0) / elapsed,
            hwm as f64 / 1024.0
        ),
        _ => println!("  server               (pass --server-pid to report its CPU and memory)"),
    }
    if totals.errors.load(Ordering::Relaxed) > 0 {
        bail!("{} stream errors", totals.errors.load(Ordering::Relaxed));
    }
    Ok(())
}

/// The state of one stream's requests.
struct Sender {
    start: Option<pb::JointAnglesRequest>,
    /// Resolves when the server has opened the session.
    opened: Option<tokio::sync::oneshot::Receiver<()>>,
    /// Slept once before the first batch, to spread the streams' ticks.
    phase: Option<Duration>,
    period: Option<Duration>,
    ticker: Option<tokio::time::Interval>,
    seq: u64,
    motion: Arc<Vec<pb::ImuFrame>>,
    /// When each message went out, oldest first.
    sent: Arc<Mutex<VecDeque<Instant>>>,
}

#[allow(clippy::too_many_arguments)]
async fn one_stream(
    mut client: GaitServiceClient<Channel>,
    patient: String,
    motion: Arc<Vec<pb::ImuFrame>>,
    rate: f64,
    batch: usize,
    max_frames: u64,
    (started, deadline): (Instant, Instant),
    totals: Arc<Totals>,
    phase: Duration,
) {
    let start = pb::JointAnglesRequest {
        msg: Some(pb::joint_angles_request::Msg::Start(pb::SessionStart {
            patient_id: patient,
            label: "load".into(),
            ..Default::default()
        })),
    };
    // The request stream makes each message when the transport asks for the
    // next one (no task or channel in between), so a message's send time
    // is when it goes to the connection.
    let sent: Arc<Mutex<VecDeque<Instant>>> = Arc::default();
    let (opened, on_open) = tokio::sync::oneshot::channel::<()>();
    let sender = Sender {
        start: Some(start),
        opened: Some(on_open),
        phase: Some(phase),
        period: (rate > 0.0).then(|| Duration::from_secs_f64(batch as f64 / rate)),
        ticker: None,
        seq: 0,
        motion,
        sent: sent.clone(),
    };
    let requests = futures_util::stream::unfold(sender, move |mut s| async move {
        if let Some(start) = s.start.take() {
            return Some((start, s));
        }
        // Frames follow once the session is open (or never, if it fails).
        if let Some(on_open) = s.opened.take()
            && on_open.await.is_err()
        {
            return None;
        }
        if let Some(phase) = s.phase.take() {
            tokio::time::sleep(phase).await;
            s.ticker = s.period.map(|p| {
                let mut i = tokio::time::interval(p);
                i.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Burst);
                i
            });
        }
        // Past the deadline or the frame limit the stream ends: a half-close.
        if Instant::now() >= deadline || (max_frames != 0 && s.seq >= max_frames) {
            return None;
        }
        if let Some(t) = s.ticker.as_mut() {
            t.tick().await;
        }
        let n = if max_frames == 0 {
            batch
        } else {
            batch.min((max_frames - s.seq) as usize)
        };
        let frames: Vec<pb::ImuFrame> = (0..n)
            .map(|k| {
                let q = s.seq + k as u64;
                let mut f = s.motion[(q as usize) % s.motion.len()];
                f.seq = q + 1;
                f.timestamp_us = (q as i64) * 16_667;
                f
            })
            .collect();
        s.seq += n as u64;
        s.sent.lock().unwrap().push_back(Instant::now());
        let msg = pb::JointAnglesRequest {
            msg: Some(pb::joint_angles_request::Msg::Frames(pb::FrameBatch {
                frames,
            })),
        };
        Some((msg, s))
    });
    let t_open = Instant::now();
    let mut responses = match client.compute_joint_angles(requests).await {
        Ok(r) => {
            totals
                .opens
                .lock()
                .unwrap()
                .push(saturating_u32(t_open.elapsed(), 1_000));
            let _ = opened.send(());
            r.into_inner()
        }
        Err(e) => {
            eprintln!("open: {e}");
            totals.errors.fetch_add(1, Ordering::Relaxed);
            return;
        }
    };
    let mut mine = Vec::new();
    let mut ok = false;
    let mut last_batch: Option<Instant> = None;
    while let Some(msg) = responses.next().await {
        match msg {
            Ok(pb::JointAnglesResponse {
                msg: Some(Out::Angles(b)),
            }) => {
                let t0 = sent.lock().unwrap().pop_front();
                if let Some(t0) = t0 {
                    mine.push(Sample {
                        sent_ms: saturating_u32(t0.saturating_duration_since(started), 1_000_000),
                        latency_us: saturating_u32(t0.elapsed(), 1_000),
                    });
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
                    let at = t.duration_since(started).as_micros() as u64;
                    totals.last_batch_us.fetch_max(at, Ordering::Relaxed);
                }
            }
            Ok(_) => {}
            Err(e) => {
                eprintln!("stream: {e}");
                break;
            }
        }
    }
    if !ok {
        totals.errors.fetch_add(1, Ordering::Relaxed);
    }
    totals.samples.lock().unwrap().extend(mine);
}

/// `d` in units of `unit_ns` nanoseconds, saturating at `u32::MAX`.
fn saturating_u32(d: Duration, unit_ns: u128) -> u32 {
    (d.as_nanos() / unit_ns).min(u128::from(u32::MAX)) as u32
}

/// The `p` quantile (nearest rank) of sorted microseconds, in ms.
fn percentile_ms(sorted_us: &[u32], p: f64) -> f64 {
    match sorted_us.len() {
        0 => f64::NAN,
        n => f64::from(sorted_us[((p * n as f64).ceil() as usize).clamp(1, n) - 1]) / 1000.0,
    }
}

/// Latency by second of send time, as CSV.
fn timeline_csv(samples: &[Sample]) -> String {
    let seconds = samples
        .iter()
        .map(|s| s.sent_ms / 1000)
        .max()
        .map_or(0, |m| m as usize + 1);
    let mut by_second = vec![Vec::new(); seconds];
    for s in samples {
        by_second[(s.sent_ms / 1000) as usize].push(s.latency_us);
    }
    let mut out = String::from("second,messages,p50_ms,p99_ms,max_ms\n");
    for (second, mut lat) in by_second.into_iter().enumerate() {
        lat.sort_unstable();
        let at = |p: f64| percentile_ms(&lat, p);
        out += &format!(
            "{second},{},{:.3},{:.3},{:.3}\n",
            lat.len(),
            at(0.5),
            at(0.99),
            at(1.0)
        );
    }
    out
}
