//! The server's one service: GaitService's calls go to it straight,
//! behind the authenticator, and the others (health, reflection) through
//! tonic's router.
//!
//! tonic's router is an axum `Router`, and tonic's `InterceptedService`
//! wraps the response: between them every request's and response's body
//! is boxed twice more each way. For a stream that is four heap objects
//! more to pass through per frame, cold in the cache when thousands of
//! streams take turns; GaitService's bodies skip them.

use futures_util::future::{self, Either};
use http::{Request, Response};
use std::convert::Infallible;
use std::task::{Context, Poll};
use tonic::Status;
use tonic::body::Body;
use tonic::metadata::MetadataMap;
use tonic::server::NamedService;
use tonic::service::{Interceptor, Routes};
use tower::Service;

/// Calls whose path is under `/{G::NAME}/` to `gait` once `auth` lets
/// them through, every other call to `rest`.
#[derive(Clone)]
pub struct Dispatch<G, A> {
    gait: G,
    auth: A,
    rest: Routes,
}

impl<G: NamedService, A> Dispatch<G, A> {
    pub fn new(gait: G, auth: A, rest: Routes) -> Self {
        Dispatch {
            gait,
            auth,
            rest: rest.prepare(),
        }
    }

    fn is_gait(path: &str) -> bool {
        path.strip_prefix('/')
            .and_then(|p| p.strip_prefix(G::NAME))
            .is_some_and(|p| p.starts_with('/'))
    }
}

type Answer = Result<Response<Body>, Infallible>;

impl<G, A> Service<Request<Body>> for Dispatch<G, A>
where
    G: Service<Request<Body>, Response = Response<Body>, Error = Infallible> + NamedService,
    A: Interceptor,
{
    type Response = Response<Body>;
    type Error = Infallible;
    type Future = Either<
        G::Future,
        Either<future::Ready<Answer>, <Routes as Service<Request<Body>>>::Future>,
    >;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), Infallible>> {
        // Both are always ready; a call may go to either.
        match self.gait.poll_ready(cx) {
            Poll::Ready(Ok(())) => Service::<Request<Body>>::poll_ready(&mut self.rest, cx),
            other => other,
        }
    }

    fn call(&mut self, req: Request<Body>) -> Self::Future {
        if !Self::is_gait(req.uri().path()) {
            return Either::Right(Either::Right(self.rest.call(req)));
        }
        match intercept(&mut self.auth, req) {
            Ok(req) => Either::Left(self.gait.call(req)),
            Err(status) => Either::Right(Either::Left(future::ready(Ok(status.into_http())))),
        }
    }
}

/// What tonic's `InterceptedService` does before the call: the
/// interceptor sees the request's metadata and extensions (not its
/// body) and may change them or refuse the call.
fn intercept<A: Interceptor>(auth: &mut A, req: Request<Body>) -> Result<Request<Body>, Status> {
    let (mut parts, body) = req.into_parts();
    let metadata = MetadataMap::from_headers(std::mem::take(&mut parts.headers));
    let extensions = std::mem::take(&mut parts.extensions);
    let seen = auth.call(tonic::Request::from_parts(metadata, extensions, ()))?;
    let (metadata, extensions, ()) = seen.into_parts();
    parts.headers = metadata.into_headers();
    parts.extensions = extensions;
    Ok(Request::from_parts(parts, body))
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Named;
    impl NamedService for Named {
        const NAME: &'static str = "gaitq.v1.GaitService";
    }

    #[test]
    fn only_the_gait_services_paths_go_to_it() {
        let is = Dispatch::<Named, ()>::is_gait;
        assert!(is("/gaitq.v1.GaitService/ComputeJointAngles"));
        assert!(is("/gaitq.v1.GaitService/"));
        assert!(!is("/gaitq.v1.GaitServiceX/ComputeJointAngles"));
        assert!(!is("/grpc.health.v1.Health/Check"));
        assert!(!is("gaitq.v1.GaitService/Calibrate"));
        assert!(!is("/gaitq.v1.GaitService"));
    }
}
