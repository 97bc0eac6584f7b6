//! The admin HTTP endpoint, for the host's monitoring and orchestrator: `/metrics` (the
//! [`crate::Stats`] in the OpenMetrics text format), `/healthz` (the process serves) and
//! `/readyz` (it takes new matches: not while draining).
//!
//! It is reachable by whoever can reach its address, so it is served under [`crate::http`]'s
//! limits. Bind it to a private address: 16 hostile clients can still keep others out of it
//! (never out of the relay).

use crate::registry::Registry;
use bytes::Bytes;
use http_body_util::Full;
use hyper::body::Incoming;
use hyper::header::CONTENT_TYPE;
use hyper::{Method, Request, Response, StatusCode};
use std::sync::Arc;

/// Serves the endpoint on `listener` until the server shuts down.
pub(crate) async fn serve(listener: std::net::TcpListener, registry: Arc<Registry>) {
    let (shutdown, tracker) = (registry.shutdown.clone(), registry.tracker.clone());
    let answer = move |request: &Request<Incoming>| answer(request, &registry);
    crate::http::serve("admin endpoint", listener, shutdown, tracker, answer).await;
}

/// The response to one request.
fn answer(request: &Request<Incoming>, registry: &Registry) -> Response<Full<Bytes>> {
    if request.method() != Method::GET && request.method() != Method::HEAD {
        return text(StatusCode::METHOD_NOT_ALLOWED, "only GET\n");
    }
    match request.uri().path() {
        "/metrics" => {
            let mut response = Response::new(Full::new(Bytes::from(registry.stats.encode())));
            let kind = "application/openmetrics-text; version=1.0.0; charset=utf-8";
            response
                .headers_mut()
                .insert(CONTENT_TYPE, hyper::header::HeaderValue::from_static(kind));
            response
        }
        "/healthz" => text(StatusCode::OK, "ok\n"),
        "/readyz" if registry.draining() => text(StatusCode::SERVICE_UNAVAILABLE, "draining\n"),
        "/readyz" => text(StatusCode::OK, "ready\n"),
        _ => text(
            StatusCode::NOT_FOUND,
            "not found: /metrics, /healthz, /readyz\n",
        ),
    }
}

fn text(status: StatusCode, body: &'static str) -> Response<Full<Bytes>> {
    let mut response = Response::new(Full::new(Bytes::from_static(body.as_bytes())));
    *response.status_mut() = status;
    response
}
