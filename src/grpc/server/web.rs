//! grpc-web for browsers: the CORS answer of the allowed origins.

/// The CORS layer of grpc-web calls.
pub struct GrpcWeb {
    pub cors: tower_http::cors::CorsLayer,
}

/// grpc-web for `origins` (`*`: any); `None` without any.
pub fn config_web(origins: &Option<Vec<String>>) -> Option<GrpcWeb> {
    use tower_http::cors::{AllowOrigin, CorsLayer};
    let origins = origins.as_ref()?;
    let allow = if origins.iter().any(|o| o == "*") {
        AllowOrigin::any()
    } else {
        AllowOrigin::list(origins.iter().filter_map(|o| o.parse().ok()))
    };
    let header = |h: &'static str| http::HeaderName::from_static(h);
    let cors = CorsLayer::new()
        .allow_origin(allow)
        .allow_methods([http::Method::POST, http::Method::OPTIONS])
        .allow_headers([
            header("content-type"),
            header("x-grpc-web"),
            header("x-user-agent"),
            header("grpc-timeout"),
            header("authorization"),
        ])
        .expose_headers([
            header("grpc-status"),
            header("grpc-message"),
            header("grpc-status-details-bin"),
        ])
        .max_age(std::time::Duration::from_secs(600));
    Some(GrpcWeb { cors })
}
