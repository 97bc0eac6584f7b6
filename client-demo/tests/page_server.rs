//! The browser page's HTTP server: the three files from memory with their types, and nothing
//! else, whatever a client asks.

use client_demo::web::{self, Page};
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::time::Duration;

/// Serves a page of three small files from a fresh folder.
fn serve() -> (
    SocketAddr,
    tokio_util::sync::CancellationToken,
    std::thread::JoinHandle<()>,
) {
    let dir = std::env::temp_dir().join(format!("springlock-page-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (name, body) in [
        ("index.html", "<!doctype html>page"),
        ("springlock_web.js", "export default 1;"),
        ("springlock_web_bg.wasm", "\0asm"),
    ] {
        std::fs::write(dir.join(name), body).unwrap();
    }
    let page = Page::load(&dir).unwrap();
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap();
    let stop = tokio_util::sync::CancellationToken::new();
    let serving = web::serve(listener, page, stop.clone()).unwrap();
    (addr, stop, serving)
}

/// Sends `request` as is and returns the whole response.
fn ask(addr: SocketAddr, request: &[u8]) -> String {
    let mut stream = TcpStream::connect(addr).unwrap();
    stream
        .set_read_timeout(Some(Duration::from_secs(5)))
        .unwrap();
    stream.write_all(request).unwrap();
    let mut response = Vec::new();
    let _ = stream.read_to_end(&mut response);
    String::from_utf8_lossy(&response).into_owned()
}

fn get(addr: SocketAddr, path: &str) -> String {
    ask(
        addr,
        format!("GET {path} HTTP/1.1\r\nHost: x\r\n\r\n").as_bytes(),
    )
}

#[test]
fn the_page_files_are_served_with_their_types_and_nothing_else_is() {
    let (addr, stop, serving) = serve();
    let page = get(addr, "/");
    assert!(page.starts_with("HTTP/1.1 200"), "{page}");
    assert!(page.contains("content-type: text/html") && page.ends_with("page"));
    assert!(get(addr, "/index.html").ends_with("page"));
    let module = get(addr, "/springlock_web_bg.wasm");
    assert!(
        module.contains("content-type: application/wasm"),
        "{module}"
    );
    assert!(get(addr, "/springlock_web.js").contains("text/javascript"));
    for path in [
        "/../Cargo.toml",
        "/index.html/..",
        "/%2e%2e/Cargo.toml",
        "/nope",
    ] {
        let answer = get(addr, path);
        assert!(answer.starts_with("HTTP/1.1 404"), "{path}: {answer}");
    }
    let posted = ask(
        addr,
        b"POST / HTTP/1.1\r\nHost: x\r\nContent-Length: 0\r\n\r\n",
    );
    assert!(posted.starts_with("HTTP/1.1 405"), "{posted}");
    let garbage = ask(addr, b"\x16\x03\x01 not http at all\r\n\r\n");
    assert!(!garbage.contains("200 OK"), "{garbage}");
    let oversized = format!("GET / HTTP/1.1\r\nX: {}\r\n\r\n", "a".repeat(64 << 10));
    let answer = ask(addr, oversized.as_bytes());
    assert!(!answer.contains("200 OK"), "an oversized head was answered");
    // Still serving after all that.
    assert!(get(addr, "/").starts_with("HTTP/1.1 200"));
    stop.cancel();
    serving.join().unwrap();
}

#[test]
fn a_missing_page_says_how_to_build_it() {
    let err = Page::load(std::path::Path::new("/nonexistent-springlock-page")).unwrap_err();
    assert!(err.to_string().contains("web/build.sh"), "{err}");
}
