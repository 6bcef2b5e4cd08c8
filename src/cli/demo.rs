//! `gaitq demo`: a server in-process on a temporary SQLite file, the real
//! Xsens trial replayed through gRPC, its summary and a report.

use super::args::ClientArgs;
use super::replay::{print_summary, progress_bar};
use anyhow::{Context, Result};
use clap::Args;
use gaitq::formats;
use gaitq::grpc::client::{ReplayOptions, replay as run_replay, stored_session};
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct DemoArgs {
    /// The Xsens trial to replay (default: the one in the repository's test data).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Where to write the report.
    #[arg(short, long, default_value = "gaitq-demo-report.html")]
    pub output: PathBuf,
    /// Replay to this running server (with --ca, --token, …) instead of one in-process.
    #[arg(long)]
    pub server: Option<String>,
    #[command(flatten)]
    pub client: ClientArgs,
}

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
    let url = gaitq::storage::DatabaseUrl::new(format!("sqlite://{}", db.display()));
    let runtime = gaitq::sys::runtime().context("starting the async runtime")?;
    let credentials = a.client.credentials()?;
    let (summary, html) = runtime.block_on(async {
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let (server_url, local) = match &a.server {
            Some(url) => {
                println!("server {url}");
                (url.clone(), None)
            }
            None => {
                let store = super::serve::open_store(&url).await?;
                let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
                let addr = listener.local_addr()?;
                let server = tokio::spawn(gaitq::grpc::server::serve(
                    listener,
                    store.clone(),
                    gaitq::grpc::server::ServerConfig::default(),
                    async {
                        let _ = stopped.await;
                    },
                ));
                println!("server on {addr}, database {}", db.display());
                (format!("http://{addr}"), Some((server, store)))
            }
        };
        let window = gaitq::analysis::Window::FirstSeconds(1.0).frames(&rec);
        let opt = ReplayOptions {
            server: server_url,
            credentials: credentials.clone(),
            patient_id: "demo-patient-001".into(),
            label: "MTw walking trial".into(),
            batch: 100,
            speed: 0.0,
            calibration_frames: Some(window),
            calibration: Default::default(),
            max_retries: 3,
            exercise: None,
        };
        let outcome = run_replay(&opt, &rec, progress_bar(rec.len())).await?;
        let summary = outcome
            .summary
            .clone()
            .context("the server ended the session without a summary")?;
        print_summary(&summary);
        // The report comes back through gRPC too: the stored frames and the
        // server's gait events.
        let mut notes = import.notes.clone();
        if let Some(c) = &outcome.calibration {
            let still: Vec<String> = c
                .sensors
                .iter()
                .map(|(segment, stillness, _)| format!("{segment} {stillness:.2}°"))
                .collect();
            notes.push(format!(
                "calibration {} (version {}, heading {:.1}°, on the first second); stillness: {}",
                c.calibration_id,
                c.version,
                c.heading_deg,
                still.join(", ")
            ));
        }
        let html = stored_session(&opt.server, &credentials, &summary.session_id)
            .await?
            .render(
                gaitq::sys::clock::rfc3339(gaitq::sys::clock::now_us()),
                notes,
            );
        let _ = stop.send(());
        if let Some((server, store)) = local {
            server.await??;
            store.close().await;
        }
        anyhow::Ok((summary, html))
    })?;
    std::fs::write(&a.output, html).with_context(|| format!("writing {}", a.output.display()))?;
    if let Some(g) = &summary.gait {
        let [l, r] = &g.sides;
        let stance = |f: Option<f64>| f.map_or("-".to_owned(), |f| format!("{:.0} %", 100.0 * f));
        println!(
            "gait: cadence {:.1} steps/min, strides left {} right {}, stance {} / {}",
            g.cadence_steps_per_min,
            l.strides,
            r.strides,
            stance(l.stance_fraction),
            stance(r.stance_fraction)
        );
    }
    println!("wrote {}", a.output.display());
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(())
}
