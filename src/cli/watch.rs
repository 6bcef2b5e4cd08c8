//! `gaitq watch`: follows a session live in the terminal: each joint's
//! current angles, the counts, the heading states and the frames skipped;
//! then the summary when the session ends.

use super::args::ClientArgs;
use anyhow::{Context, Result};
use clap::Args;
use gaitq::grpc::client::{HeadingInfo, SessionInfo, WatchEvent, WatchUpdateInfo, status_name};
use gaitq::kinematics::Joint;
use std::io::{IsTerminal, Write};
use std::time::{Duration, Instant};
use tokio_stream::StreamExt;

#[derive(Debug, Args)]
pub struct WatchArgs {
    /// The server.
    #[arg(long, default_value = "http://127.0.0.1:50051")]
    pub server: String,
    /// The session to watch.
    #[arg(long)]
    pub session: String,
    /// Frames per second of frame time to receive (1 to 1000; the server's default is 30).
    #[arg(long, value_name = "HZ")]
    pub max_rate_hz: Option<u32>,
    /// Start at this seq (stored frames first); default: the last 2 s of a live session.
    #[arg(long, value_name = "SEQ")]
    pub from_seq: Option<u64>,
    #[command(flatten)]
    pub client: ClientArgs,
}

/// How often the view is drawn at most.
const REDRAW: Duration = Duration::from_millis(250);

pub fn watch(a: WatchArgs) -> Result<()> {
    let credentials = a.client.credentials()?;
    gaitq::sys::runtime()?.block_on(async {
        let stream = gaitq::grpc::client::watch_session(
            &a.server,
            &credentials,
            &a.session,
            a.max_rate_hz,
            a.from_seq,
        )
        .await
        .with_context(|| format!("watching session {} on {}", a.session, a.server))?;
        tokio::pin!(stream);
        let terminal = std::io::stdout().is_terminal();
        let mut view = View::default();
        let mut drawn = Instant::now() - REDRAW;
        while let Some(event) = stream.next().await {
            match event.with_context(|| format!("watching session {}", a.session))? {
                WatchEvent::Update(u) => {
                    view.apply(u);
                    if drawn.elapsed() >= REDRAW {
                        drawn = Instant::now();
                        draw(&view.render(), terminal)?;
                    }
                }
                WatchEvent::Summary(s) => {
                    draw(&view.render(), terminal)?;
                    println!("{}", summary(&s));
                    return Ok(());
                }
            }
        }
        anyhow::bail!("the server ended the watch without the session's summary")
    })
}

fn draw(text: &str, terminal: bool) -> Result<()> {
    let mut out = std::io::stdout().lock();
    if terminal {
        // Home and clear, then the view.
        write!(out, "\x1b[H\x1b[2J")?;
    }
    writeln!(out, "{text}")?;
    out.flush()?;
    Ok(())
}

/// What the terminal shows: the latest of everything.
#[derive(Debug, Default)]
struct View {
    last: Option<(u64, f64, gaitq::kinematics::FrameAngles)>,
    heading: Vec<HeadingInfo>,
    counts: (u64, u64, u64),
    skipped: u64,
    status: &'static str,
}

impl View {
    fn apply(&mut self, u: WatchUpdateInfo) {
        if let (Some(seq), Some(t), Some(f)) =
            (u.seqs.last(), u.angles.times.last(), u.angles.frames.last())
        {
            self.last = Some((*seq, *t, *f));
        }
        if !u.heading.is_empty() {
            self.heading = u.heading;
        }
        self.counts = (u.frames_accepted, u.frames_rejected, u.frames_duplicate);
        self.skipped = u.frames_skipped;
        self.status = status_name(u.status);
    }

    fn render(&self) -> String {
        let mut out = format!(
            "status {} · accepted {} · rejected {} · duplicate {} · skipped by this watch {}\n",
            self.status, self.counts.0, self.counts.1, self.counts.2, self.skipped
        );
        match &self.last {
            None => out.push_str("no frame yet\n"),
            Some((seq, t, f)) => {
                out.push_str(&format!("seq {seq} · t {t:.2} s\n"));
                out.push_str(&format!(
                    "{:<12} {:>9} {:>9} {:>9}   heading\n",
                    "joint", "flex", "add", "int rot"
                ));
                for j in Joint::ALL {
                    let angles = f.joints[j.index()].map_or_else(
                        || format!("{:>9} {:>9} {:>9}", "-", "-", "-"),
                        |a| format!("{:>9.1} {:>9.1} {:>9.1}", a[0], a[1], a[2]),
                    );
                    let heading = self
                        .heading
                        .iter()
                        .find(|h| h.joint == j.name())
                        .map_or(String::new(), |h| {
                            format!("{} ({:.2}, {:+.1}°)", h.state, h.rating, h.offset_deg)
                        });
                    out.push_str(&format!("{:<12} {angles}   {heading}\n", j.name()));
                }
            }
        }
        out
    }
}

fn summary(s: &SessionInfo) -> String {
    let mut out = format!(
        "session {} {}: {} frames accepted, {} rejected, {} duplicate, {:.1} s",
        s.session_id,
        status_name(s.status),
        s.frames_accepted,
        s.frames_rejected,
        s.frames_duplicate,
        s.duration_s
    );
    if let Some(g) = &s.gait {
        out.push_str(&format!(
            "; cadence {:.1} steps/min",
            g.cadence_steps_per_min
        ));
    }
    if let Some((angle, count)) = &s.repetitions {
        out.push_str(&format!("; {count} repetitions of {angle}"));
    }
    out
}
