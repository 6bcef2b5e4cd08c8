//! A SQLite file whose disk fills up, or that is made read-only, under a
//! live stream: the stream goes on answering, writes get UNAVAILABLE with
//! STORAGE_UNAVAILABLE, and once the disk is writable again the session
//! completes with every frame stored exactly once, without a restart.
//! The disk is a small ext4 image, loop-mounted; where that cannot be set
//! up (no root, no loop device) the tests say so and pass.

use common::app::{TestApp, assert_every_frame_once, spawn_app_at};
use common::wire::gateway;
use gaitq::grpc::api::Reason;
use gaitq::grpc::client::{ReplayOptions, ReplayOutcome, replay};
use gaitq::grpc::pb;
use gaitq::grpc::server::ServerConfig;
use gaitq::session::SessionStatus;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::time::Duration;

/// A small ext4 file system, loop-mounted in a temporary directory, and
/// unmounted (with its loop device freed) when dropped.
struct SmallDisk {
    dir: PathBuf,
    mount: PathBuf,
}

impl SmallDisk {
    fn new(megabytes: u64) -> Result<SmallDisk, String> {
        let dir =
            std::env::temp_dir().join(format!("gaitq-disk-{}", uuid::Uuid::new_v4().simple()));
        let image = dir.join("disk.img");
        let mount = dir.join("mnt");
        std::fs::create_dir_all(&mount).map_err(|e| e.to_string())?;
        let disk = SmallDisk { dir, mount };
        std::fs::File::create(&image)
            .and_then(|f| f.set_len(megabytes << 20))
            .map_err(|e| e.to_string())?;
        run("mkfs.ext4", &["-q", "-m", "0", path(&image)])?;
        run("mount", &["-o", "loop", path(&image), path(&disk.mount)])?;
        Ok(disk)
    }

    fn file(&self, name: &str) -> PathBuf {
        self.mount.join(name)
    }

    /// Writes a filler file until the disk has no block left.
    fn fill(&self) -> PathBuf {
        let filler = self.file("filler");
        let mut f = std::fs::File::create(&filler).expect("create the filler");
        let chunk = vec![0u8; 4096];
        loop {
            match f.write_all(&chunk).and_then(|_| f.flush()) {
                Ok(()) => {}
                Err(e) if e.raw_os_error() == Some(28) => break,
                Err(e) => panic!("filling the disk: {e}"),
            }
        }
        filler
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        // Lazily: the server's pool may still hold its files open; the
        // loop device is freed once they close.
        let _ = Command::new("umount").arg("-l").arg(&self.mount).status();
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn path(p: &Path) -> &str {
    p.to_str().expect("a UTF-8 temporary path")
}

fn run(cmd: &str, args: &[&str]) -> Result<(), String> {
    let out = Command::new(cmd)
        .args(args)
        .output()
        .map_err(|e| format!("{cmd}: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "{cmd} {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

/// The server on a SQLite file on a fresh small disk, or `None` (said on
/// stderr) where no such disk can be made here.
async fn server_on_small_disk(test: &str) -> Option<(SmallDisk, TestApp)> {
    let disk = match SmallDisk::new(16) {
        Ok(d) => d,
        Err(e) => {
            eprintln!("note: {test} skipped: cannot loop-mount a small disk here ({e})");
            return None;
        }
    };
    let url = format!("sqlite://{}", disk.file("gaitq.db").display());
    let config = ServerConfig {
        checkpoint_interval: Duration::from_millis(200),
        ..ServerConfig::default()
    };
    let app = spawn_app_at(url, None, config).await;
    Some((disk, app))
}

/// One gateway streaming twelve seconds in real time (after a two-second
/// N-pose), retrying through failures.
fn start_gateway(
    app: &TestApp,
    patient: &str,
) -> (u64, tokio::task::JoinHandle<Result<ReplayOutcome, String>>) {
    let sim = gaitq::sim::simulate(&gaitq::sim::SimOptions {
        duration_s: 12.0,
        ..Default::default()
    });
    let rec = Arc::new(sim.recording);
    let opt = ReplayOptions {
        label: "disk".into(),
        batch: 6,
        speed: 1.0,
        ..gateway(format!("http://{}", app.addr), patient, &rec)
    };
    let total = rec.len() as u64;
    let gateway =
        tokio::spawn(async move { replay(&opt, &rec, |_| {}).await.map_err(|e| e.to_string()) });
    (total, gateway)
}

/// Writes of the server fail while the fault lasts: the first
/// RegisterPatient that fails (within ten seconds) must be UNAVAILABLE
/// with STORAGE_UNAVAILABLE. A write can still succeed for a moment after
/// the fault starts (SQLite may have room left in its log).
async fn a_write_is_refused_as_unavailable(app: &TestApp) {
    let mut client = app.client.clone();
    for i in 0..200 {
        let r = client
            .register_patient(pb::RegisterPatientRequest {
                patient_id: format!("p-during-fault-{i}"),
            })
            .await;
        if let Err(e) = r {
            assert_eq!(e.code(), tonic::Code::Unavailable, "{e:?}");
            assert_eq!(
                Reason::of(&e).map(Reason::as_str),
                Some("STORAGE_UNAVAILABLE"),
                "{e:?}"
            );
            return;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    panic!("every write succeeded while the disk was unwritable");
}

/// The gateway's session completed, holding seqs 1..=total exactly once,
/// and the server writes again.
async fn everything_stored_once(
    app: &TestApp,
    total: u64,
    gateway: tokio::task::JoinHandle<Result<ReplayOutcome, String>>,
) {
    let outcome = tokio::time::timeout(Duration::from_secs(60), gateway)
        .await
        .expect("the gateway finished")
        .unwrap()
        .unwrap_or_else(|e| panic!("gateway: {e}"));
    let s = outcome.summary.expect("a summary");
    assert_eq!(s.status, Some(SessionStatus::Completed));
    assert_eq!(s.frames_accepted, total);
    assert_every_frame_once(&app.store, &s.session_id, total, "the session").await;
    app.client
        .clone()
        .register_patient(pb::RegisterPatientRequest {
            patient_id: "p-after-fault".into(),
        })
        .await
        .expect("writes work again without a restart");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_full_sqlite_disk_gives_unavailable_and_loses_nothing() {
    let Some((disk, app)) = server_on_small_disk("disk-full test").await else {
        return;
    };
    let (total, gateway) = start_gateway(&app, "p-disk-full");
    tokio::time::sleep(Duration::from_secs(4)).await;
    // Empty the write-ahead log first, so that the next commits need new
    // blocks (a log is otherwise reused in place).
    let db = sqlx::AnyPool::connect(&format!("sqlite://{}", path(&disk.file("gaitq.db"))))
        .await
        .expect("open the database beside the server");
    sqlx::query("PRAGMA wal_checkpoint(TRUNCATE)")
        .execute(&db)
        .await
        .expect("checkpoint the log");
    db.close().await;
    let filler = disk.fill();
    a_write_is_refused_as_unavailable(&app).await;
    tokio::time::sleep(Duration::from_secs(2)).await;
    std::fs::remove_file(&filler).expect("free the disk");
    everything_stored_once(&app, total, gateway).await;
    app.finish().await;
    drop(disk);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_read_only_sqlite_file_gives_unavailable_and_loses_nothing() {
    let Some((disk, app)) = server_on_small_disk("read-only test").await else {
        return;
    };
    let (total, gateway) = start_gateway(&app, "p-read-only");
    tokio::time::sleep(Duration::from_secs(4)).await;
    // The database and its log become immutable (chattr +i: not even root
    // may write them). Not the shared-memory index: SQLite maps it, and a
    // write to a mapped page of an immutable file is a SIGBUS.
    let files = [disk.file("gaitq.db"), disk.file("gaitq.db-wal")];
    for f in &files {
        if let Err(e) = run("chattr", &["+i", path(f)]) {
            eprintln!("note: read-only test skipped: {e}");
            drop(gateway);
            app.finish().await;
            return;
        }
    }
    let made_writable = writable_again_on_drop(&files);
    a_write_is_refused_as_unavailable(&app).await;
    tokio::time::sleep(Duration::from_secs(2)).await;
    drop(made_writable);
    everything_stored_once(&app, total, gateway).await;
    app.finish().await;
    drop(disk);
}

/// Makes the files writable again when dropped (a failed assertion must
/// not leave an immutable file behind).
fn writable_again_on_drop(files: &[PathBuf]) -> impl Drop + '_ {
    struct Writable<'a>(&'a [PathBuf]);
    impl Drop for Writable<'_> {
        fn drop(&mut self) {
            for f in self.0 {
                let _ = run("chattr", &["-i", path(f)]);
            }
        }
    }
    Writable(files)
}
