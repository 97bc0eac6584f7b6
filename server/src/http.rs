//! A small HTTP/1 endpoint beside the relay (the admin endpoint, a demo's page), built not to
//! let a bad client disturb anything else: few connections at once, one request each, small
//! heads, and time limits on every one. Whoever can reach its address can reach it.

use bytes::Bytes;
use http_body_util::Full;
use hyper::body::Incoming;
use hyper::server::conn::http1;
use hyper::service::service_fn;
use hyper::{Request, Response};
use hyper_util::rt::{TokioIo, TokioTimer};
use std::convert::Infallible;
use std::sync::Arc;
use std::time::Duration;
use tokio::net::TcpListener;
use tokio::sync::Semaphore;
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;
use tracing::{debug, warn};

/// The most connections served at once; more are closed as they arrive.
pub const MAX_CONNECTIONS: usize = 16;

/// The most a request's head may take, in bytes (hyper's least is 8 KiB).
pub const MAX_HEAD: usize = 16 << 10;

/// How long a client has to send a request's head.
pub const HEAD_TIMEOUT: Duration = Duration::from_secs(5);

/// How long one connection may last, however it is used (one request: no keep-alive, so a
/// client cannot hold a place by asking again and again).
pub const CONNECTION_TIMEOUT: Duration = Duration::from_secs(10);

/// Serves `answer` on `listener` until `shutdown`, each connection a task of `tracker`
/// (shutdown waits for none of them). `what` names the endpoint in the log.
pub async fn serve(
    what: &'static str,
    listener: std::net::TcpListener,
    shutdown: CancellationToken,
    tracker: TaskTracker,
    answer: impl Fn(&Request<Incoming>) -> Response<Full<Bytes>> + Send + Sync + 'static,
) {
    let listener = match listener
        .set_nonblocking(true)
        .and_then(|()| TcpListener::from_std(listener))
    {
        Ok(listener) => listener,
        Err(e) => {
            warn!(cause = %e, "the {what} cannot serve");
            return;
        }
    };
    tracing::info!(addr = ?listener.local_addr(), "{what} serving");
    let answer = Arc::new(answer);
    let permits = Arc::new(Semaphore::new(MAX_CONNECTIONS));
    loop {
        let stream = tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok((stream, _)) => stream,
                Err(e) => {
                    debug!(cause = %e, "{what}: accept failed");
                    tokio::time::sleep(Duration::from_millis(100)).await;
                    continue;
                }
            },
            _ = shutdown.cancelled() => return,
        };
        let Ok(permit) = permits.clone().try_acquire_owned() else {
            continue;
        };
        let answering = answer.clone();
        let service = service_fn(move |request| {
            let response = answering(&request);
            async move { Ok::<_, Infallible>(response) }
        });
        let mut http = http1::Builder::new();
        http.timer(TokioTimer::new())
            .header_read_timeout(HEAD_TIMEOUT)
            .keep_alive(false)
            .max_buf_size(MAX_HEAD);
        let connection = http.serve_connection(TokioIo::new(stream), service);
        let shutdown = shutdown.clone();
        tracker.spawn(async move {
            let _permit = permit;
            tokio::select! {
                _ = tokio::time::timeout(CONNECTION_TIMEOUT, connection) => {}
                _ = shutdown.cancelled() => {}
            }
        });
    }
}
