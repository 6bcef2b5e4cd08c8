//! `gaitq load`: a bounded load generator for a running server (loopback
//! only), and its report: throughput, latency, session opens and, given
//! the server's pid, its CPU time and peak memory.

use anyhow::{Context, Result, bail};
use clap::Args;
use gaitq::grpc::client::load::{LoadPlan, LoadResult, Sample, prepare};
use std::time::{Duration, Instant};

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
    /// Calibrate every patient by walking (N-pose and 20 s of gait), so that
    /// every stream also corrects headings.
    #[arg(long)]
    pub walking: bool,
    /// Watchers of each stream's session (WatchSession on the same connection), from when it opens.
    #[arg(long, default_value_t = 0)]
    pub watchers_per_stream: usize,
    /// The watchers' max_rate_hz (default: the server's, 30).
    #[arg(long, value_name = "HZ")]
    pub watch_rate_hz: Option<u32>,
    /// Also write the latency second by second (by send time) to this CSV:
    /// `second,messages,p50_ms,p99_ms,max_ms`.
    #[arg(long)]
    pub timeline: Option<std::path::PathBuf>,
    #[command(flatten)]
    pub client: super::args::ClientArgs,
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

pub fn load(args: LoadArgs) -> Result<()> {
    let host = args
        .server
        .strip_prefix("http://")
        .or_else(|| args.server.strip_prefix("https://"))
        .unwrap_or("");
    if !(host.starts_with("127.") || host.starts_with("localhost") || host.starts_with("[::1]")) {
        bail!(
            "--server must be a loopback address (http://127.0.0.1:PORT or https://localhost:PORT): the load generator does not leave this machine"
        );
    }
    if !(args.duration > 0.0 && args.duration <= 600.0) {
        bail!("--duration must be in (0, 600] seconds");
    }
    if args.streams == 0 || args.batch == 0 || args.rate < 0.0 {
        bail!("--streams and --batch must be positive, --rate not negative");
    }
    super::serve::init_logging(super::serve::LogFormat::Text);
    gaitq::sys::runtime()
        .context("starting the async runtime")?
        .block_on(run(args))
}

async fn run(args: LoadArgs) -> Result<()> {
    let plan = LoadPlan {
        server: args.server.clone(),
        streams: args.streams,
        rate: args.rate,
        batch: args.batch,
        duration: Duration::from_secs_f64(args.duration),
        max_frames: args.max_frames,
        connections: args.connections,
        patient_prefix: args.patient_prefix.clone(),
        credentials: args.client.credentials()?,
        walking: args.walking,
        watchers_per_stream: args.watchers_per_stream,
        watch_rate_hz: args.watch_rate_hz,
    };
    let t = Instant::now();
    let prepared = prepare(plan)
        .await
        .with_context(|| format!("preparing the load on {}", args.server))?;
    eprintln!(
        "calibrated {} patients in {:.2} s",
        args.streams,
        t.elapsed().as_secs_f64()
    );
    let usage_before = args.server_pid.and_then(process_usage);
    let client_before = process_usage(std::process::id());
    let result = prepared.run().await;
    let usage_after = args.server_pid.and_then(process_usage);
    let client_cpu = process_usage(std::process::id())
        .zip(client_before)
        .map(|(after, before)| after.0 - before.0);
    if let Some(path) = &args.timeline {
        std::fs::write(path, timeline_csv(&result.samples))
            .with_context(|| format!("writing {}", path.display()))?;
    }
    print_result(&args, &result, usage_before.zip(usage_after), client_cpu);
    if result.errors > 0 {
        bail!("{} stream errors", result.errors);
    }
    if result.watch.errors > 0 {
        bail!(
            "{} watchers did not end with the summary",
            result.watch.errors
        );
    }
    Ok(())
}

fn print_result(
    args: &LoadArgs,
    r: &LoadResult,
    usage: Option<((f64, u64), (f64, u64))>,
    client_cpu: Option<f64>,
) {
    let mut lat: Vec<u32> = r.samples.iter().map(|s| s.latency_us).collect();
    lat.sort_unstable();
    let pct = |p: f64| percentile_ms(&lat, p);
    let elapsed = r.elapsed_s;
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
        r.connections
    );
    println!("  frames answered      {}", r.frames);
    println!(
        "  throughput           {:.0} frames/s while streaming ({:.2} s to the last angle batch); {:.0} frames/s over the whole run",
        r.frames as f64 / r.streaming_s.max(1e-9),
        r.streaming_s,
        r.frames as f64 / elapsed
    );
    println!(
        "  summary              at most {:.3} s after a stream's last angle batch (saving, gait figures)",
        r.summary_wait_s
    );
    println!(
        "  latency (ms)         p50 {:.3}   p99 {:.3}   p99.9 {:.3}   max {:.3}   ({} messages)",
        pct(0.50),
        pct(0.99),
        pct(0.999),
        pct(1.0),
        lat.len()
    );
    let mut lag = r.durable_lag_frames.clone();
    lag.sort_unstable();
    let lag_at = |p: f64| percentile(&lag, p);
    let ms = |frames: f64| {
        if args.rate > 0.0 {
            format!(" ({:.0} ms)", frames * 1000.0 / args.rate)
        } else {
            String::new()
        }
    };
    println!(
        "  durable lag (frames) p50 {:.0}{}   p99 {:.0}{}   max {:.0}{}   (answered minus durable_seq, per batch)",
        lag_at(0.50),
        ms(lag_at(0.50)),
        lag_at(0.99),
        ms(lag_at(0.99)),
        lag_at(1.0),
        ms(lag_at(1.0))
    );
    let mut opens = r.opens_us.clone();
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
        r.errors, r.rejected
    );
    if r.watch.watchers > 0 {
        let mut w = r.watch.latency_us.clone();
        w.sort_unstable();
        println!(
            "  watchers             {}: {} frames, {} skipped, {} ended without the summary",
            r.watch.watchers, r.watch.frames, r.watch.skipped, r.watch.errors
        );
        println!(
            "  watch latency (ms)   p50 {:.3}   p99 {:.3}   max {:.3}   (gateway's answer to the watcher's update, {} updates)",
            percentile_ms(&w, 0.50),
            percentile_ms(&w, 0.99),
            percentile_ms(&w, 1.0),
            w.len()
        );
    }
    match usage {
        Some(((c0, _), (c1, hwm))) => println!(
            "  server               CPU {:.2} s over {:.1} s ({:.0} % of one core), peak RSS {:.1} MiB",
            c1 - c0,
            elapsed,
            100.0 * (c1 - c0) / elapsed,
            hwm as f64 / 1024.0
        ),
        None => println!("  server               (pass --server-pid to report its CPU and memory)"),
    }
    // A client near a full core of its own delays its reading of the
    // answers, and that delay is in the latency above.
    if let Some(c) = client_cpu {
        println!(
            "  client               CPU {c:.2} s over {elapsed:.1} s ({:.0} % of one core)",
            100.0 * c / elapsed
        );
    }
}

/// The `p` quantile (nearest rank) of sorted microseconds, in ms.
fn percentile_ms(sorted_us: &[u32], p: f64) -> f64 {
    percentile(sorted_us, p) / 1000.0
}

/// The `p` quantile (nearest rank) of sorted values; NaN for none.
fn percentile(sorted: &[u32], p: f64) -> f64 {
    match sorted.len() {
        0 => f64::NAN,
        n => f64::from(sorted[((p * n as f64).ceil() as usize).clamp(1, n) - 1]),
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
