//! The admin endpoint: metrics after a real match over loopback, health and readiness, and
//! hostile HTTP clients that must not disturb the relay.

mod support;

use futures_util::SinkExt;
use springlock_net::{ClientMsg, CloseReason, PROTOCOL_VERSION, ServerMsg, Token};
use std::time::Duration;
use support::*;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

/// Sends `hello` on a new connection and returns the refusal it gets.
async fn refused(addr: std::net::SocketAddr, hello: ClientMsg) -> CloseReason {
    let mut wire = connect(addr).await;
    wire.send(hello).await.unwrap();
    match next(&mut wire).await {
        Some(ServerMsg::Closing(r)) => r,
        other => panic!("expected a refusal, got {other:?}"),
    }
}

#[tokio::test]
async fn metrics_after_a_match_show_its_frames_bytes_and_each_refusal() {
    let mut config = config();
    let admin = with_admin(&mut config);
    let server = start(config).await;
    let (mut a, _) = join(server.addr, "metered", "a").await;
    let (b, _) = join(server.addr, "metered", "b").await;
    frame_at_least(&mut a, 10).await;

    let forged = Token::mint_for(b"another secret", "metered", "c", Duration::from_secs(60));
    let mut bad_token = hello("metered", "c", None);
    if let ClientMsg::Hello { token, .. } = &mut bad_token {
        *token = forged;
    }
    assert_eq!(refused(server.addr, bad_token).await, CloseReason::BadToken);
    let mut old = hello("metered", "c", None);
    if let ClientMsg::Hello { protocol, .. } = &mut old {
        *protocol = PROTOCOL_VERSION - 1;
    }
    assert!(matches!(
        refused(server.addr, old).await,
        CloseReason::Version { .. }
    ));
    assert_eq!(
        refused(server.addr, ClientMsg::Start).await,
        CloseReason::NotHello
    );
    assert_eq!(
        refused(server.addr, hello("metered", "a", None)).await,
        CloseReason::NameTaken
    );
    let mut silent = TcpStream::connect(server.addr).await.unwrap();
    let mut sink = Vec::new();
    let _ = tokio::time::timeout(Duration::from_secs(2), silent.read_to_end(&mut sink)).await;

    // The players leave, so their connections add what they moved to the byte counters.
    drop((a, b));
    tokio::time::sleep(Duration::from_millis(300)).await;
    let (status, metrics) = get(admin, "/metrics").await;
    assert_eq!(status, 200);
    let frames = sample(&metrics, "springlock_frames_total").expect("frames");
    assert!(frames >= 10.0, "{frames} frames");
    // Seven hellos came in; every frame (of at least 4 bytes) went out to two players.
    let received = sample(&metrics, "springlock_received_bytes_total").expect("bytes in");
    let sent = sample(&metrics, "springlock_sent_bytes_total").expect("bytes out");
    assert!(received > 7.0 * 40.0, "{received} bytes received");
    assert!(
        sent > 2.0 * frames * 4.0,
        "{sent} bytes sent for {frames} frames"
    );
    for reason in [
        "bad_token",
        "version",
        "not_hello",
        "name_taken",
        "hello_timeout",
    ] {
        let name = format!("springlock_connections_closed_total{{reason=\"{reason}\"}}");
        assert_eq!(sample(&metrics, &name), Some(1.0), "{name}\n{metrics}");
    }
    for histogram in ["frame_lateness", "tick"] {
        let count = format!("springlock_{histogram}_seconds_count");
        assert!(
            sample(&metrics, &count).is_some_and(|n| n >= frames),
            "{count}"
        );
    }
    assert!(
        metrics.ends_with("# EOF\n"),
        "OpenMetrics text ends with # EOF"
    );
    assert_eq!(get(admin, "/healthz").await.0, 200);
    assert_eq!(get(admin, "/readyz").await.0, 200);
    assert_eq!(get(admin, "/nothing").await.0, 404);
    server.shutdown().await;
}

/// Writes `bytes` to the admin endpoint and reads what comes back until it closes (at most
/// `within`): the bytes read, or `None` if it stayed open.
async fn send_raw(admin: std::net::SocketAddr, bytes: &[u8], within: Duration) -> Option<Vec<u8>> {
    let mut stream = TcpStream::connect(admin).await.unwrap();
    let _ = stream.write_all(bytes).await;
    let mut answer = Vec::new();
    let read = tokio::time::timeout(within, stream.read_to_end(&mut answer)).await;
    read.ok().map(|_| answer)
}

#[tokio::test]
async fn hostile_http_clients_do_not_disturb_the_relay() {
    let mut config = config();
    let admin = with_admin(&mut config);
    let server = start(config).await;
    let mut bystander = Bystander::new(server.addr).await;

    // Garbage, a head too large, and a method it does not serve are answered and closed.
    let garbage = send_raw(
        admin,
        b"\x00\x01\x02 not http at all\r\n\r\n",
        Duration::from_secs(2),
    );
    let answer = garbage.await.expect("garbage is closed");
    assert!(
        answer.is_empty() || answer.starts_with(b"HTTP/1.1 400"),
        "{answer:?}"
    );
    let mut huge = b"GET /metrics HTTP/1.1\r\nX-Padding: ".to_vec();
    huge.extend(std::iter::repeat_n(b'a', 64 << 10));
    huge.extend(b"\r\n\r\n");
    let answer = send_raw(admin, &huge, Duration::from_secs(2))
        .await
        .expect("closed");
    assert!(
        answer.is_empty() || answer.starts_with(b"HTTP/1.1 431"),
        "{answer:?}"
    );
    let post = b"POST /metrics HTTP/1.1\r\nHost: a\r\nConnection: close\r\n\r\n";
    let answer = send_raw(admin, post, Duration::from_secs(2))
        .await
        .expect("closed");
    assert!(answer.starts_with(b"HTTP/1.1 405"), "{answer:?}");

    // Idle connections beyond the endpoint's limit are closed at once.
    let mut idle = Vec::new();
    for _ in 0..16 {
        idle.push(TcpStream::connect(admin).await.unwrap());
    }
    let beyond = send_raw(
        admin,
        b"GET /healthz HTTP/1.1\r\n\r\n",
        Duration::from_secs(2),
    );
    assert_eq!(
        beyond.await,
        Some(Vec::new()),
        "a connection beyond the limit is closed"
    );
    bystander.still_ticking().await;
    drop(idle);
    tokio::time::sleep(Duration::from_millis(200)).await;

    // A client that never finishes its head is cut off by the head timeout (5 s) while the
    // relay ticks on.
    let started = std::time::Instant::now();
    let slow = send_raw(
        admin,
        b"GET /metrics HTTP/1.1\r\nHost:",
        Duration::from_secs(8),
    );
    let (slow, ()) = tokio::join!(slow, bystander.still_ticking());
    assert!(
        slow.is_some(),
        "a client that never finishes its head is cut off"
    );
    assert!(
        started.elapsed() >= Duration::from_secs(4),
        "cut off by the timeout, not at once"
    );
    bystander.still_ticking().await;
    let (status, metrics) = get(admin, "/metrics").await;
    assert_eq!(status, 200);
    assert!(sample(&metrics, "springlock_matches").is_some_and(|m| m >= 1.0));
    server.shutdown().await;
}
