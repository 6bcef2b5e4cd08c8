//! The server's metrics, in Prometheus text: one registry per server
//! instance (no global state, so servers in one process keep their own
//! counts). Labels are bounded: methods, codes, results, operations and
//! reasons; never a patient or session id.

use prometheus_client::encoding::EncodeLabelSet;
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::{Histogram, exponential_buckets};
use prometheus_client::registry::Registry;

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct MethodCode {
    pub method: &'static str,
    pub code: &'static str,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct Method {
    pub method: &'static str,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct Outcome {
    pub result: &'static str,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct Operation {
    pub op: &'static str,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct RefusalReason {
    pub reason: &'static str,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct Build {
    version: &'static str,
}

/// Every metric of a server.
#[derive(Debug)]
pub struct Metrics {
    registry: Registry,
    /// RPCs handled, by method and status code.
    pub handled: Family<MethodCode, Counter>,
    /// How long unary RPCs take, by method.
    pub handling_seconds: Family<Method, Histogram>,
    pub open_streams: Gauge,
    /// Frames of joint-angle streams by what became of them.
    pub frames_accepted: Counter,
    pub frames_rejected: Counter,
    pub frames_duplicate: Counter,
    /// How long the server takes to answer one frame batch.
    pub angle_batch_seconds: Histogram,
    /// How long a checkpoint round's transaction takes.
    pub checkpoint_round_seconds: Histogram,
    /// Checkpoints per round.
    pub checkpoint_round_size: Histogram,
    /// Per answered batch: frames answered but not yet durable.
    pub durable_lag_frames: Histogram,
    /// Storage failures, by operation.
    pub storage_errors: Family<Operation, Counter>,
    /// Calls refused before they got in, by reason.
    pub auth_refusals: Family<RefusalReason, Counter>,
    /// `WatchSession` calls streaming now.
    pub watchers_open: Gauge,
    /// Frames sent to watchers, and frames they skipped by falling behind.
    pub watch_frames_sent: Counter,
    pub watch_frames_skipped: Counter,
    /// Watchers ended because their stream did not drain.
    pub watchers_too_slow: Counter,
    /// Frames in watchers' queues, made and not yet taken by the
    /// transport: bounded per watcher, however slow it reads.
    pub watch_queued_frames: Gauge,
    /// Watches of sessions on other servers relayed here (one per session).
    pub relays_open: Gauge,
    /// Retention: sessions whose frames this server let go, and the frames
    /// it deleted.
    pub retention_sessions_expired: Counter,
    pub retention_frames_deleted: Counter,
    /// Erasures that this server finished, and the frames they deleted.
    pub patients_erased: Counter,
    pub erasure_frames_deleted: Counter,
}

impl Default for Metrics {
    fn default() -> Self {
        Metrics::new()
    }
}

impl Metrics {
    pub fn new() -> Metrics {
        let mut registry = Registry::with_prefix("gaitq");
        let seconds = || Histogram::new(exponential_buckets(0.0001, 2.0, 16));
        let handled = Family::<MethodCode, Counter>::default();
        let handling_seconds =
            Family::<Method, Histogram>::new_with_constructor(seconds as fn() -> Histogram);
        let open_streams = Gauge::default();
        let frames = Family::<Outcome, Counter>::default();
        let angle_batch_seconds = seconds();
        let checkpoint_round_seconds = seconds();
        let checkpoint_round_size = Histogram::new(exponential_buckets(1.0, 2.0, 10));
        let durable_lag_frames = Histogram::new(exponential_buckets(1.0, 2.0, 20));
        let storage_errors = Family::<Operation, Counter>::default();
        let auth_refusals = Family::<RefusalReason, Counter>::default();
        let watchers_open = Gauge::default();
        let watch_frames = Family::<Outcome, Counter>::default();
        let watchers_too_slow = Counter::default();
        let watch_queued_frames = Gauge::default();
        let relays_open = Gauge::default();
        let retention_sessions_expired = Counter::default();
        let retention_frames_deleted = Counter::default();
        let patients_erased = Counter::default();
        let erasure_frames_deleted = Counter::default();
        let build = Family::<Build, Gauge>::default();
        build
            .get_or_create(&Build {
                version: env!("CARGO_PKG_VERSION"),
            })
            .set(1);
        registry.register(
            "grpc_server_handled",
            "RPCs handled, by method and status code",
            handled.clone(),
        );
        registry.register(
            "grpc_server_handling_seconds",
            "How long unary RPCs take",
            handling_seconds.clone(),
        );
        registry.register("open_streams", "Streams open now", open_streams.clone());
        registry.register(
            "frames",
            "Frames of joint-angle streams by result",
            frames.clone(),
        );
        registry.register(
            "angle_batch_seconds",
            "How long the server takes to answer one frame batch",
            angle_batch_seconds.clone(),
        );
        registry.register(
            "checkpoint_round_seconds",
            "How long a checkpoint round's transaction takes",
            checkpoint_round_seconds.clone(),
        );
        registry.register(
            "checkpoint_round_size",
            "Checkpoints saved in one round",
            checkpoint_round_size.clone(),
        );
        registry.register(
            "durable_lag_frames",
            "Frames answered but not yet durable, per answered batch",
            durable_lag_frames.clone(),
        );
        registry.register(
            "storage_errors",
            "Storage failures, by operation",
            storage_errors.clone(),
        );
        registry.register(
            "auth_refusals",
            "Calls refused before they got in, by reason",
            auth_refusals.clone(),
        );
        registry.register(
            "watchers_open",
            "WatchSession calls streaming now",
            watchers_open.clone(),
        );
        registry.register(
            "watch_frames",
            "Frames of watched sessions, sent or skipped by a watcher that fell behind",
            watch_frames.clone(),
        );
        registry.register(
            "watchers_too_slow",
            "Watchers ended because their stream did not drain",
            watchers_too_slow.clone(),
        );
        registry.register(
            "watch_queued_frames",
            "Frames in watchers' queues, not yet taken by the transport",
            watch_queued_frames.clone(),
        );
        registry.register(
            "relays_open",
            "Watches of sessions on other servers relayed here, one per session",
            relays_open.clone(),
        );
        registry.register(
            "retention_sessions_expired",
            "Sessions whose stored frames the retention job let go (their summaries stay)",
            retention_sessions_expired.clone(),
        );
        registry.register(
            "retention_frames_deleted",
            "Stored frames the retention job deleted",
            retention_frames_deleted.clone(),
        );
        registry.register(
            "patients_erased",
            "Patients erased (ErasePatient)",
            patients_erased.clone(),
        );
        registry.register(
            "erasure_frames_deleted",
            "Stored frames deleted by erasures",
            erasure_frames_deleted.clone(),
        );
        registry.register("build_info", "The build", build);
        // Each guard is dropped before the next `get_or_create`.
        let result = |r: &'static str| frames.get_or_create(&Outcome { result: r }).clone();
        let watched = |r: &'static str| watch_frames.get_or_create(&Outcome { result: r }).clone();
        Metrics {
            frames_accepted: result("accepted"),
            frames_rejected: result("rejected"),
            frames_duplicate: result("duplicate"),
            watch_frames_sent: watched("sent"),
            watch_frames_skipped: watched("skipped"),
            watchers_open,
            watchers_too_slow,
            watch_queued_frames,
            relays_open,
            retention_sessions_expired,
            retention_frames_deleted,
            patients_erased,
            erasure_frames_deleted,
            registry,
            handled,
            handling_seconds,
            open_streams,
            angle_batch_seconds,
            checkpoint_round_seconds,
            checkpoint_round_size,
            durable_lag_frames,
            storage_errors,
            auth_refusals,
        }
    }

    /// The registry as OpenMetrics text.
    pub fn render(&self) -> String {
        let mut out = String::new();
        prometheus_client::encoding::text::encode(&mut out, &self.registry)
            .expect("writing to a String does not fail");
        out
    }

    pub fn storage_error(&self, op: &'static str) {
        self.storage_errors.get_or_create(&Operation { op }).inc();
    }
}
