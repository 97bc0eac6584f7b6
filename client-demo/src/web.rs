//! Serving the browser client: the page that `web/build.sh` builds into `web/pkg`, over HTTP
//! on its own thread, under the relay's small-endpoint limits ([`springlock_server::http`]).
//! The files are read once at start and served from memory, so no request names a path on
//! disk.

use bytes::Bytes;
use http_body_util::Full;
use hyper::body::Incoming;
use hyper::header::{CACHE_CONTROL, CONTENT_TYPE, HeaderValue};
use hyper::{Method, Request, Response, StatusCode};
use std::collections::BTreeMap;
use std::path::Path;
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;

/// The page's files: the page, wasm-bindgen's glue, and the module (served as
/// `application/wasm`, which the browser's streaming compile requires).
const FILES: [(&str, &str, &str); 3] = [
    ("/", "index.html", "text/html; charset=utf-8"),
    (
        "/springlock_web.js",
        "springlock_web.js",
        "text/javascript; charset=utf-8",
    ),
    (
        "/springlock_web_bg.wasm",
        "springlock_web_bg.wasm",
        "application/wasm",
    ),
];

/// The built page, read into memory.
#[derive(Clone, Debug)]
pub struct Page {
    files: BTreeMap<&'static str, (Bytes, &'static str)>,
}

impl Page {
    /// Reads the page built into `dir`; an error names what is missing and how to build it.
    pub fn load(dir: &Path) -> anyhow::Result<Self> {
        let mut files = BTreeMap::new();
        for (path, name, kind) in FILES {
            let file = dir.join(name);
            let bytes = std::fs::read(&file).map_err(|e| {
                anyhow::anyhow!(
                    "{}: {e} (build the page first: web/build.sh)",
                    file.display()
                )
            })?;
            files.insert(path, (Bytes::from(bytes), kind));
        }
        Ok(Self { files })
    }

    /// The response to one request: a file, or 404 / 405.
    pub fn answer(&self, request: &Request<Incoming>) -> Response<Full<Bytes>> {
        if request.method() != Method::GET && request.method() != Method::HEAD {
            return status(StatusCode::METHOD_NOT_ALLOWED);
        }
        let path = match request.uri().path() {
            "/index.html" => "/",
            path => path,
        };
        let Some((bytes, kind)) = self.files.get(path) else {
            return status(StatusCode::NOT_FOUND);
        };
        let mut response = Response::new(Full::new(bytes.clone()));
        let headers = response.headers_mut();
        headers.insert(CONTENT_TYPE, HeaderValue::from_static(kind));
        headers.insert(CACHE_CONTROL, HeaderValue::from_static("no-cache"));
        response
    }
}

fn status(code: StatusCode) -> Response<Full<Bytes>> {
    let mut response = Response::new(Full::new(Bytes::new()));
    *response.status_mut() = code;
    response
}

/// Serves `page` on `listener` from a thread of its own until `stop` is cancelled.
pub fn serve(
    listener: std::net::TcpListener,
    page: Page,
    stop: CancellationToken,
) -> anyhow::Result<std::thread::JoinHandle<()>> {
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    Ok(std::thread::Builder::new()
        .name("page".into())
        .spawn(move || {
            let tracker = TaskTracker::new();
            let answer = move |request: &Request<Incoming>| page.answer(request);
            runtime.block_on(springlock_server::http::serve(
                "page", listener, stop, tracker, answer,
            ));
        })?)
}
