//! `replay` (the reference gateway), `demo`, and reports of stored sessions.

use super::offline::CalibrationArgs;
use crate::client::{ReplayOptions, fetch_session, replay as run_replay};
use crate::formats;
use crate::grpc::pb;
use anyhow::{Context, Result, bail};
use clap::Args;
use std::io::{IsTerminal, Write};
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The server, e.g. http://127.0.0.1:50051.
    #[arg(long, default_value = "http://127.0.0.1:50051")]
    pub server: String,
    /// The patient's pseudonymous id.
    #[arg(long)]
    pub patient: String,
    /// The recording: gaitq CSV, .sto, .mvnx or an Xsens MT Manager folder.
    pub file: PathBuf,
    /// Frames per message.
    #[arg(long, default_value_t = 50)]
    pub batch: usize,
    /// Send at the recording's own rate (default: as fast as possible).
    #[arg(long)]
    pub realtime: bool,
    /// Use the patient's stored calibration instead of calibrating first.
    #[arg(long)]
    pub use_stored_calibration: bool,
    /// A label for the session.
    #[arg(long, default_value = "replay")]
    pub label: String,
    /// Reconnect attempts after transient failures.
    #[arg(long, default_value_t = 8)]
    pub max_retries: u32,
    #[command(flatten)]
    pub calibration: CalibrationArgs,
}

fn print_summary(s: &pb::SessionSummary) {
    let status = pb::SessionStatus::try_from(s.status)
        .map_or("?".to_owned(), |x| x.as_str_name().to_owned());
    println!(
        "session {} ({status}) for patient {}, calibration {}",
        s.session_id, s.patient_id, s.calibration_id
    );
    println!(
        "  frames accepted {}, rejected {}, duplicate {}; {:.2} s",
        s.frames_accepted, s.frames_rejected, s.frames_duplicate, s.duration_s
    );
    println!(
        "  {:<30} {:>8} {:>8} {:>8} {:>8}",
        "angle (degrees)", "min", "max", "mean", "ROM"
    );
    for a in &s.angles {
        println!(
            "  {:<30} {:>8.2} {:>8.2} {:>8.2} {:>8.2}",
            a.angle, a.min, a.max, a.mean, a.range_of_motion
        );
    }
}

/// A progress bar on a terminal, a line now and then otherwise.
fn progress_printer(total: usize) -> impl FnMut(u64) + Send {
    let tty = std::io::stderr().is_terminal();
    let mut last = std::time::Instant::now();
    move |done| {
        let finished = done as usize >= total;
        if !finished && last.elapsed().as_millis() < if tty { 100 } else { 2000 } {
            return;
        }
        last = std::time::Instant::now();
        let pct = 100.0 * done as f64 / total.max(1) as f64;
        let bar: String = (0..30)
            .map(|i| if (i as f64) < pct * 0.3 { '#' } else { '.' })
            .collect();
        let mut e = std::io::stderr();
        if tty {
            let _ = write!(e, "\r[{bar}] {pct:5.1} % {done}/{total} frames");
            if finished {
                let _ = writeln!(e);
            }
        } else {
            let _ = writeln!(e, "[{bar}] {pct:5.1} % {done}/{total} frames");
        }
    }
}

pub fn replay(a: ReplayArgs) -> Result<()> {
    super::server::init_logging(super::server::LogFormat::Text);
    let (rec, report) = formats::import(&a.file)?;
    eprintln!("{}: {}", a.file.display(), report.notes.join("; "));
    if rec.is_empty() {
        bail!("{}: no frames", a.file.display());
    }
    let window = a.calibration.window()?.frames(&rec);
    let opt = ReplayOptions {
        server: a.server.clone(),
        patient_id: a.patient.clone(),
        label: a.label.clone(),
        batch: a.batch.max(1),
        speed: if a.realtime { 1.0 } else { 0.0 },
        calibration_frames: (!a.use_stored_calibration).then_some(window),
        pelvis_forward_axis: a.calibration.pelvis_forward_axis.to_string(),
        max_retries: a.max_retries,
    };
    let total = rec.len();
    let outcome =
        super::server::runtime()?.block_on(run_replay(&opt, &rec, progress_printer(total)))?;
    if let Some(c) = &outcome.calibration {
        eprintln!(
            "calibration {} version {} (heading {:.1}°)",
            c.calibration_id, c.version, c.heading_deg
        );
        for w in &c.warnings {
            eprintln!("  warning: {w}");
        }
    }
    if outcome.reconnects > 0 {
        eprintln!("reconnected {} time(s)", outcome.reconnects);
    }
    print_summary(
        outcome
            .summary
            .as_ref()
            .expect("a finished replay has a summary"),
    );
    Ok(())
}

/// A report of a stored session: its stored frames, and its gait events
/// from the server's summary.
pub fn session_report(server: &str, session: &str, generated_at: String) -> Result<String> {
    super::server::runtime()?.block_on(session_report_async(
        server,
        session,
        generated_at,
        Vec::new(),
    ))
}

async fn session_report_async(
    server: &str,
    session: &str,
    generated_at: String,
    mut notes: Vec<String>,
) -> Result<String> {
    use crate::kinematics::gait::{SideEvents, from_events};
    let s = fetch_session(server, session).await?;
    let frames = crate::client::fetch_session_angles(server, session).await?;
    let cal = crate::client::fetch_calibration(server, &s.calibration_id).await?;
    let calibration = crate::report::CalibrationView {
        headline: format!(
            "{} version {} · {} on {} frames · heading {:.1}° · pelvis forward axis {} · created {}",
            cal.calibration_id,
            cal.version,
            pb::CalibrationMethod::try_from(cal.method).map_or("?", |m| m.as_str_name()),
            cal.window_frames,
            cal.heading_deg,
            cal.pelvis_forward_axis,
            cal.created_at
        ),
        sensors: cal
            .quality
            .iter()
            .map(|q| (q.segment.clone(), q.stillness_deg, q.samples as usize))
            .collect(),
        warnings: cal.warnings.clone(),
    };
    let angles = crate::client::angle_series(&frames);
    let events = |g: &Option<pb::SideGait>| SideEvents {
        initial_contacts: g
            .as_ref()
            .map(|g| g.initial_contacts_s.clone())
            .unwrap_or_default(),
        toe_offs: g.as_ref().map(|g| g.toe_offs_s.clone()).unwrap_or_default(),
        mid_swings: Vec::new(),
    };
    let gait = s.gait.as_ref().and_then(|g| {
        from_events(
            &angles.times,
            &angles.frames,
            events(&g.left),
            events(&g.right),
        )
    });
    let repetitions = s.repetitions.as_ref().and_then(|r| {
        let joint: crate::kinematics::Joint = r.angle.trim_end_matches("_flexion").parse().ok()?;
        Some((joint, r.count as usize))
    });
    let status = pb::SessionStatus::try_from(s.status)
        .map_or("?".to_owned(), |x| x.as_str_name().to_owned());
    Ok(crate::report::Report {
        title: format!("gaitq session: {}", s.label),
        source: format!("session {} ({status}) on {server}", s.session_id),
        generated_at,
        angles: Some(&angles),
        summary_rows: Vec::new(),
        calibration: Some(calibration),
        gait: gait.as_ref(),
        repetitions,
        notes: {
            notes.insert(
                0,
                format!(
                    "{} frames accepted, {} rejected, {} duplicate, {:.1} s; patient {}, calibration {}",
                    s.frames_accepted, s.frames_rejected, s.frames_duplicate, s.duration_s, s.patient_id, s.calibration_id
                ),
            );
            notes
        },
    }
    .render())
}

#[derive(Debug, Args)]
pub struct DemoArgs {
    /// The Xsens trial to replay (default: the one in the repository's test data).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Where to write the report.
    #[arg(short, long, default_value = "gaitq-demo-report.html")]
    pub output: PathBuf,
}

/// Starts a server in-process on a temporary SQLite file, replays the real
/// Xsens trial through gRPC, prints the summary and writes a report.
pub fn demo(a: DemoArgs) -> Result<()> {
    let data = a.data.unwrap_or_else(|| {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/xsens-mtw-walking")
    });
    let (rec, import) =
        formats::import(&data).with_context(|| format!("the demo's trial {}", data.display()))?;
    println!(
        "gaitq demo: {} ({})",
        data.display(),
        import.notes.first().map_or("", String::as_str)
    );
    let tmp = std::env::temp_dir().join(format!("gaitq-demo-{}", std::process::id()));
    std::fs::create_dir_all(&tmp)?;
    let db = tmp.join("gaitq.db");
    let url = crate::storage::DatabaseUrl::new(format!("sqlite://{}", db.display()));
    let runtime = super::server::runtime()?;
    let outcome = runtime.block_on(async {
        let store = super::server::open_store(&url).await?;
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
        let addr = listener.local_addr()?;
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let server = tokio::spawn(crate::grpc::serve(
            listener,
            store.clone(),
            crate::grpc::ServerConfig::default(),
            async {
                let _ = stopped.await;
            },
        ));
        println!("server on {addr}, database {}", db.display());
        let window = crate::pipeline::Window::FirstSeconds(1.0).frames(&rec);
        let opt = ReplayOptions {
            server: format!("http://{addr}"),
            patient_id: "demo-patient-001".into(),
            label: "MTw walking trial".into(),
            batch: 100,
            speed: 0.0,
            calibration_frames: Some(window),
            pelvis_forward_axis: "+z".into(),
            max_retries: 3,
        };
        let outcome = run_replay(&opt, &rec, progress_printer(rec.len())).await?;
        let summary = outcome
            .summary
            .clone()
            .expect("a finished replay has a summary");
        print_summary(&summary);
        // The report comes back through gRPC too: the stored frames and the
        // server's gait events.
        let mut notes = import.notes.clone();
        if let Some(c) = &outcome.calibration {
            let still: Vec<String> = c
                .quality
                .iter()
                .map(|q| format!("{} {:.2}°", q.segment, q.stillness_deg))
                .collect();
            notes.push(format!(
                "calibration {} (version {}, heading {:.1}°, on the first second); stillness: {}",
                c.calibration_id,
                c.version,
                c.heading_deg,
                still.join(", ")
            ));
        }
        let html = session_report_async(
            &opt.server,
            &summary.session_id,
            crate::clock::rfc3339(crate::clock::now_us()),
            notes,
        )
        .await?;
        let _ = stop.send(());
        server.await??;
        store.close().await;
        anyhow::Ok((summary, html))
    })?;
    let (summary, html) = outcome;
    std::fs::write(&a.output, html).with_context(|| format!("writing {}", a.output.display()))?;
    if let Some(g) = &summary.gait {
        let (l, r) = (
            g.left.clone().unwrap_or_default(),
            g.right.clone().unwrap_or_default(),
        );
        println!(
            "gait: cadence {:.1} steps/min, strides left {} right {}, stance {:.0} % / {:.0} %",
            g.cadence_steps_per_min,
            l.strides,
            r.strides,
            100.0 * l.stance_fraction.unwrap_or(f64::NAN),
            100.0 * r.stance_fraction.unwrap_or(f64::NAN)
        );
    }
    println!("wrote {}", a.output.display());
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(())
}
