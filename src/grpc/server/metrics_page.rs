//! The metrics' page: `GET /metrics` on a listener of its own.

use std::future::Future;
use tokio::net::TcpListener;

/// The metrics' page: `GET /metrics`, OpenMetrics text.
pub async fn serve_metrics(
    listener: TcpListener,
    metrics: std::sync::Arc<crate::sys::metrics::Metrics>,
    stop: impl Future<Output = ()> + Send + 'static,
) {
    let page = axum::routing::get(move || {
        let metrics = metrics.clone();
        async move {
            (
                [(
                    http::header::CONTENT_TYPE,
                    "application/openmetrics-text; version=1.0.0; charset=utf-8",
                )],
                metrics.render(),
            )
        }
    });
    let router = axum::Router::new().route("/metrics", page);
    if let Err(e) = axum::serve(listener, router)
        .with_graceful_shutdown(stop)
        .await
    {
        tracing::error!(error = %e, "the metrics listener failed");
    }
}
