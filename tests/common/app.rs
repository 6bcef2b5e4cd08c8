//! `spawn_app`: the real server on port 0 with a fresh, migrated database
//! (in-memory SQLite, or a new PostgreSQL database when
//! GAITQ_TEST_DATABASE_URL is set), and a typed client.

use gaitq::grpc::pb::gait_service_client::GaitServiceClient;
use gaitq::grpc::server::{self, ServeError, ServerConfig};
use gaitq::storage::{DatabaseUrl, Store};
use std::io::Write;
use std::sync::Once;
use tokio::sync::oneshot;
use tokio::task::JoinHandle;
use tonic::transport::Channel;

pub use gaitq::storage::Backend;

pub struct TestApp {
    pub addr: std::net::SocketAddr,
    pub client: GaitServiceClient<Channel>,
    pub channel: Channel,
    pub store: Store,
    shutdown: Option<oneshot::Sender<()>>,
    server: Option<JoinHandle<Result<(), ServeError>>>,
    postgres: Option<(String, String)>,
}

pub const PG_ENV: &str = "GAITQ_TEST_DATABASE_URL";

pub fn say_skipped() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // Straight to stderr, past the test harness's capture.
        let _ = writeln!(
            std::io::stderr(),
            "note: PostgreSQL suite skipped: set {PG_ENV} (for example postgres://root@127.0.0.1:5432/test) to run it"
        );
    });
}

/// A new, empty PostgreSQL database next to the one the URL names.
pub async fn fresh_postgres(base: &str) -> (String, String) {
    sqlx::any::install_default_drivers();
    let name = format!("gaitq_t_{}", uuid::Uuid::new_v4().simple());
    let admin = sqlx::AnyPool::connect(base)
        .await
        .expect("connect to the test PostgreSQL");
    sqlx::query(sqlx::AssertSqlSafe(format!("CREATE DATABASE {name}")))
        .execute(&admin)
        .await
        .expect("create test database");
    admin.close().await;
    let cut = base.rfind('/').expect("URL with a database name");
    (format!("{}/{name}", &base[..cut]), name)
}

pub async fn spawn_app(backend: Backend) -> Option<TestApp> {
    spawn_app_with(backend, ServerConfig::default()).await
}

/// A fresh database's URL: `sqlite` for SQLite, a new PostgreSQL
/// database (with the base URL and its name, to drop it) when the
/// PostgreSQL suite is on; `None` (said on stderr) when it is off.
pub async fn fresh_database(
    backend: Backend,
    sqlite: &str,
) -> Option<(String, Option<(String, String)>)> {
    match backend {
        Backend::Sqlite => Some((sqlite.to_owned(), None)),
        Backend::Postgres => match std::env::var(PG_ENV) {
            Ok(base) if !base.is_empty() => {
                let (url, name) = fresh_postgres(&base).await;
                Some((url, Some((base, name))))
            }
            _ => {
                say_skipped();
                None
            }
        },
    }
}

pub async fn spawn_app_with(backend: Backend, config: ServerConfig) -> Option<TestApp> {
    let (url, postgres) = fresh_database(backend, "sqlite::memory:").await?;
    Some(spawn_app_at(url, postgres, config).await)
}

/// The server on a database of the test's choosing (`postgres`: the base
/// URL and the database's name, to drop it at the end).
pub async fn spawn_app_at(
    url: String,
    postgres: Option<(String, String)>,
    config: ServerConfig,
) -> TestApp {
    let store = Store::connect(&DatabaseUrl::new(url))
        .await
        .expect("connect");
    store.migrate().await.expect("migrate");
    spawn_app_on(store, postgres, config).await
}

/// The server on a store of the test's making (a lease owner of its own,
/// say), migrated.
pub async fn spawn_app_on(
    store: Store,
    postgres: Option<(String, String)>,
    config: ServerConfig,
) -> TestApp {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let (tx, rx) = oneshot::channel::<()>();
    let server = tokio::spawn(server::serve(listener, store.clone(), config, async move {
        let _ = rx.await;
    }));
    // Lazily: a TLS server refuses this plaintext channel, and tests of it
    // make their own.
    let channel = Channel::from_shared(format!("http://{addr}"))
        .unwrap()
        .connect_lazy();
    TestApp {
        addr,
        client: GaitServiceClient::new(channel.clone()),
        channel,
        store,
        shutdown: Some(tx),
        server: Some(server),
        postgres,
    }
}

impl TestApp {
    /// The URL of a PostgreSQL test database (`None` on SQLite in memory).
    pub fn postgres_url(&self) -> Option<String> {
        let (base, name) = self.postgres.as_ref()?;
        let cut = base.rfind('/')?;
        Some(format!("{}/{name}", &base[..cut]))
    }

    /// Sends the shutdown signal and waits for the server to stop.
    pub async fn shut_down(&mut self) {
        if let Some(tx) = self.shutdown.take() {
            let _ = tx.send(());
        }
        if let Some(h) = self.server.take() {
            h.await.expect("server task").expect("server result");
        }
    }

    /// The shutdown trigger, for tests that signal without waiting.
    pub fn shutdown_handle(&mut self) -> Option<oneshot::Sender<()>> {
        self.shutdown.take()
    }

    /// Stops the server and drops a PostgreSQL test database.
    pub async fn finish(mut self) {
        self.shut_down().await;
        self.store.close().await;
        if let Some((base, name)) = self.postgres.take() {
            drop_database(&base, &name).await;
        }
    }
}

/// A test that fails before `finish` still drops its PostgreSQL database
/// (on a thread of its own: this may run while the test's runtime unwinds).
impl Drop for TestApp {
    fn drop(&mut self) {
        if let Some((base, name)) = self.postgres.take() {
            let _ = std::thread::spawn(move || {
                tokio::runtime::Builder::new_current_thread()
                    .enable_all()
                    .build()
                    .map(|rt| rt.block_on(drop_database(&base, &name)))
            })
            .join();
        }
    }
}

pub async fn drop_database(base: &str, name: &str) {
    let Ok(admin) = sqlx::AnyPool::connect(base).await else {
        return;
    };
    let _ = sqlx::query(sqlx::AssertSqlSafe(format!(
        "DROP DATABASE IF EXISTS {name} WITH (FORCE)"
    )))
    .execute(&admin)
    .await;
    admin.close().await;
}

/// What the health service says of `service` ("" for the whole server).
pub async fn health_of(
    channel: &Channel,
    service: &str,
) -> tonic_health::pb::health_check_response::ServingStatus {
    tonic_health::pb::health_client::HealthClient::new(channel.clone())
        .check(tonic_health::pb::HealthCheckRequest {
            service: service.into(),
        })
        .await
        .unwrap()
        .into_inner()
        .status()
}

/// Runs an async test body on both backends.
#[macro_export]
macro_rules! both_backends {
    ($($name:ident),* $(,)?) => {
        $(
            mod $name {
                #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
                async fn sqlite() {
                    super::$name($crate::app::Backend::Sqlite).await
                }
                #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
                async fn postgres() {
                    super::$name($crate::app::Backend::Postgres).await
                }
            }
        )*
    };
}

/// Waits (bounded) until `f` holds; for state that another task writes.
pub async fn eventually<F, Fut>(what: &str, mut f: F)
where
    F: FnMut() -> Fut,
    Fut: std::future::Future<Output = bool>,
{
    for _ in 0..200 {
        if f().await {
            return;
        }
        tokio::time::sleep(std::time::Duration::from_millis(25)).await;
    }
    panic!("timed out waiting for {what}");
}

/// Waits (bounded) until session `id` is saved as interrupted.
pub async fn until_interrupted(store: &Store, id: &str) {
    eventually("the session to be saved as interrupted", || async {
        store.get_session(id).await.unwrap().unwrap().status
            == gaitq::session::SessionStatus::Interrupted
    })
    .await;
}

/// Session `session_id` as stored holds seqs 1..=total, each exactly once.
pub async fn assert_every_frame_once(store: &Store, session_id: &str, total: u64, what: &str) {
    let seqs: Vec<u64> = store
        .load_frames(session_id)
        .await
        .unwrap()
        .iter()
        .map(|f| f.seq)
        .collect();
    assert_eq!(
        seqs,
        (1..=total).collect::<Vec<_>>(),
        "{what}: every frame exactly once"
    );
}
