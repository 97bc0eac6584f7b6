//! QUIC players: in the same match as TCP players; four peers through a lossy link (5 % and
//! 20 % of datagrams lost, 40 ± 15 ms each way, reordered and duplicated) agreeing on every
//! tick; hostile QUIC clients (garbage datagrams, a connection that opens no stream, garbage
//! on the stream, a wrong pin) each dropped while a match beside them goes on.

mod support;

use springlock_net::{Fingerprint, QuicOptions, QuicTransport, TcpTransport, TlsClient};
use springlock_server::{Quic, ServerConfig, Tls};
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;
use support::players::{Played, agree, play};
use support::*;

/// A relay with a QUIC endpoint (its own self-signed certificate) and the pin for it, on a
/// runtime of its own; `cfg` as given.
fn relay(mut cfg: ServerConfig) -> (tokio::runtime::Runtime, TestServer, SocketAddr, TlsClient) {
    let tls = Tls::self_signed(vec!["localhost".into()]).unwrap();
    let pin = TlsClient::pinned(tls.fingerprint());
    let socket = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let quic = socket.local_addr().unwrap();
    cfg.quic = Some(Quic {
        socket: Arc::new(socket),
        tls,
        datagrams: Some(springlock_net::datagram::DEFAULT_REDUNDANCY),
    });
    // A QUIC handshake in a debug build on a loaded machine takes more than TCP's 300 ms.
    cfg.handshake_timeout = cfg.handshake_timeout.max(Duration::from_secs(2));
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let server = runtime.block_on(start(cfg));
    (runtime, server, quic, pin)
}

fn over_quic(
    addr: SocketAddr,
    pin: &TlsClient,
    match_id: &'static str,
    name: &'static str,
    ticks: u64,
) -> std::thread::JoinHandle<Result<Played, String>> {
    over_quic_with(addr, pin, match_id, name, ticks, QuicOptions::default())
}

fn over_quic_with(
    addr: SocketAddr,
    pin: &TlsClient,
    match_id: &'static str,
    name: &'static str,
    ticks: u64,
    options: QuicOptions,
) -> std::thread::JoinHandle<Result<Played, String>> {
    let pin = pin.clone();
    std::thread::spawn(move || {
        let transport =
            QuicTransport::connect_with(addr, &pin, options).map_err(|e| e.to_string())?;
        play(
            Box::new(transport),
            match_id,
            name,
            ticks,
            Duration::from_secs(60),
        )
    })
}

#[test]
fn a_quic_player_and_a_tcp_player_play_in_step() {
    let (runtime, server, quic, pin) = relay(config());
    let tcp = server.addr;
    let on_tcp = std::thread::spawn(move || {
        let transport = TcpTransport::connect(tcp).unwrap();
        play(
            Box::new(transport),
            "mixed",
            "tcp",
            300,
            Duration::from_secs(30),
        )
    });
    let on_quic = over_quic(quic, &pin, "mixed", "quic", 300);
    let played = [on_tcp, on_quic].map(|p| p.join().unwrap().expect("plays"));
    agree(&played, 300);
    let stats = runtime.block_on(server.shutdown());
    assert_eq!(stats.refused.get(), 0);
}

/// Four QUIC peers through a link losing `loss` of its datagrams each way (40 ± 15 ms each
/// way, 2 % duplicated) for 3000 ticks at 200 Hz: every peer applies every tick, every hash
/// equal; prints how late frames were applied.
fn four_through(loss: f64, seed: u64) {
    four_through_with(loss, seed, QuicOptions::default());
}

fn four_through_with(loss: f64, seed: u64, options: QuicOptions) {
    let mut cfg = config();
    cfg.matches.tick_rate = 200;
    cfg.matches.start_players = 4;
    // The handshake crosses the lossy link too.
    cfg.handshake_timeout = Duration::from_secs(10);
    cfg.write_timeout = Duration::from_secs(10);
    let (runtime, server, quic, pin) = relay(cfg);
    let link = lossy::Link {
        loss,
        delay: Duration::from_millis(40),
        jitter: Duration::from_millis(15),
        duplicate: 0.02,
        seed,
    };
    let proxy = runtime.block_on(lossy::start(quic, link));
    let ticks = 3000;
    let peers = ["ada", "bob", "cyd", "dee"]
        .map(|name| over_quic_with(proxy.addr, &pin, "lossy", name, ticks, options));
    let played = peers.map(|p| p.join().unwrap().expect("plays through the lossy link"));
    agree(&played, ticks);
    let mut late: Vec<Duration> = played.iter().flat_map(|p| p.lateness(200)).collect();
    late.sort();
    let at = |q: f64| late[((late.len() - 1) as f64 * q) as usize];
    let counts = &proxy.counts;
    let lost = counts.lost.load(std::sync::atomic::Ordering::Relaxed);
    let forwarded = counts.forwarded.load(std::sync::atomic::Ordering::Relaxed);
    println!(
        "loss {:.0} %: {lost} of {} datagrams lost; frames applied late by p50 {:?}, p99 {:?}, max {:?}",
        loss * 100.0,
        lost + forwarded,
        at(0.5),
        at(0.99),
        late[late.len() - 1],
    );
    assert_eq!(lost > 0, loss > 0.0, "the link lost as it was told");
    let stats = runtime.block_on(server.shutdown());
    let (by_datagram, resent) = (stats.datagram_frames.get(), stats.frames_resent.get());
    println!("{by_datagram} frames sent by datagram, {resent} of them resent on the stream");
    match options.datagrams {
        // Each peer's frames go by datagram once its first frame is acknowledged.
        true => assert!(by_datagram > 4 * (ticks - 100), "{by_datagram} by datagram"),
        false => assert_eq!(by_datagram, 0),
    }
    for reason in ["early", "malformed", "other_player", "overflow"] {
        assert_eq!(stats.datagrams_dropped_for(reason), 0, "{reason}");
    }
}

#[test]
fn four_quic_peers_agree_through_a_link_that_loses_nothing() {
    four_through(0.0, 0);
}

#[test]
fn four_quic_peers_agree_through_a_link_that_loses_nothing_on_the_stream_alone() {
    let stream_only = QuicOptions {
        datagrams: false,
        ..QuicOptions::default()
    };
    four_through_with(0.0, 0, stream_only);
}

#[test]
fn four_quic_peers_agree_through_a_link_losing_5_percent() {
    four_through(0.05, 5);
}

#[test]
fn four_quic_peers_agree_through_a_link_losing_20_percent() {
    four_through(0.20, 20);
}

/// A QUIC client of the test's own (quinn), trusting the relay as `pin` says: it plays the
/// hostile clients.
fn hostile_client(pin: &TlsClient) -> quinn::Endpoint {
    let mut endpoint = quinn::Endpoint::client("127.0.0.1:0".parse().unwrap()).unwrap();
    let mut crypto = (*pin.rustls_config()).clone();
    crypto.alpn_protocols = vec![springlock_net::QUIC_ALPN.to_vec()];
    let crypto = quinn::crypto::rustls::QuicClientConfig::try_from(crypto).unwrap();
    endpoint.set_default_client_config(quinn::ClientConfig::new(Arc::new(crypto)));
    endpoint
}

#[test]
fn hostile_quic_clients_are_dropped_while_a_quic_match_goes_on() {
    use springlock_net::{ClientCodec, Refusal, ServerMsg};
    let (runtime, server, quic, pin) = relay(config());
    let bystanders = [
        over_quic(quic, &pin, "bystanders", "ada", 200),
        over_quic(quic, &pin, "bystanders", "bob", 200),
    ];
    runtime.block_on(async {
        // Garbage datagrams, small, full-sized and oversized: not QUIC, ignored.
        let udp = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
        for size in [1, 64, 1200, 1500, 65_000] {
            for _ in 0..20 {
                let _ = udp.send_to(&vec![0xc3; size], quic).await;
            }
        }
        let client = hostile_client(&pin);
        // Connected, and no stream ever opened: cut at the handshake timeout (2 s).
        let idle = client.connect(quic, "localhost").unwrap().await.unwrap();
        let closed = tokio::time::timeout(Duration::from_secs(5), idle.closed()).await;
        assert!(
            closed.is_ok(),
            "the relay closes a connection that opens no stream"
        );
        // Garbage on the stream: refused as unreadable, in words the client can read.
        let conn = client.connect(quic, "localhost").unwrap().await.unwrap();
        let (mut send, mut recv) = conn.open_bi().await.unwrap();
        send.write_all(&[0xff; 16]).await.unwrap();
        let read = tokio::time::timeout(Duration::from_secs(5), recv.read_to_end(1 << 20));
        let bytes = read
            .await
            .expect("the relay answers")
            .expect("and ends the stream");
        let mut bytes = bytes::BytesMut::from(&bytes[..]);
        let said = ClientCodec::default().decode(&mut bytes).unwrap();
        assert!(
            matches!(said, Some(ServerMsg::Refused(Refusal::Unreadable { .. }))),
            "{said:?}"
        );
        // A length prefix claiming 256 MiB: refused before any of it is read.
        let conn = client.connect(quic, "localhost").unwrap().await.unwrap();
        let (mut send, mut recv) = conn.open_bi().await.unwrap();
        send.write_all(&[0xff, 0xff, 0xff, 0x7f]).await.unwrap();
        let read = tokio::time::timeout(Duration::from_secs(5), recv.read_to_end(1 << 20));
        let bytes = read.await.expect("the relay answers").expect("and ends the stream");
        let mut bytes = bytes::BytesMut::from(&bytes[..]);
        let said = ClientCodec::default().decode(&mut bytes).unwrap();
        assert!(
            matches!(&said, Some(ServerMsg::Refused(Refusal::Unreadable { reason })) if reason.contains("exceeds")),
            "{said:?}"
        );
        // A second stream is more than the relay allows: it cannot even be opened.
        let conn = client.connect(quic, "localhost").unwrap().await.unwrap();
        let (mut first, _keep) = conn.open_bi().await.unwrap();
        first.write_all(&[0]).await.unwrap();
        let second = tokio::time::timeout(Duration::from_millis(500), conn.open_bi()).await;
        assert!(second.is_err(), "the relay allowed a second stream");
    });
    // A wrong pin: the handshake fails, with TLS's reason.
    let wrong = TlsClient::pinned(Fingerprint([9; 32]));
    let transport = QuicTransport::connect(quic, &wrong).unwrap();
    let refused = play(
        Box::new(transport),
        "bystanders",
        "eve",
        10,
        Duration::from_secs(10),
    );
    let why = refused.expect_err("a wrong pin is refused");
    // QUIC's reason shows rustls's error as it is written for programmers.
    assert!(why.contains("tls:") && why.contains("pinned"), "{why}");
    let played = bystanders.map(|p| p.join().unwrap().expect("the match beside went on"));
    agree(&played, 200);
    let stats = runtime.block_on(server.shutdown());
    assert_eq!(stats.refused_for("quic_timeout"), 1);
}

#[test]
fn a_quic_player_hears_the_servers_shutdown() {
    use springlock_net::{EndReason, Event, Session};
    let (runtime, server, quic, pin) = relay(config());
    let transport = QuicTransport::connect(quic, &pin).unwrap();
    let request = request("ending", "ada");
    let mut session = Session::join(Box::new(transport), request, Duration::from_secs(10));
    let deadline = std::time::Instant::now() + Duration::from_secs(20);
    while !session
        .poll()
        .iter()
        .any(|e| matches!(e, Event::Welcome(_)))
    {
        assert!(std::time::Instant::now() < deadline, "welcomed");
        std::thread::sleep(Duration::from_millis(5));
    }
    // The relay shuts down under the player: its goodbye still arrives over QUIC.
    let stopping = runtime.spawn(server.shutdown());
    let ended = loop {
        let events = session.poll();
        if let Some(why) = events.iter().find_map(|e| match e {
            Event::Ended(why) => Some(*why),
            _ => None,
        }) {
            break why;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "no end heard: {events:?}"
        );
        std::thread::sleep(Duration::from_millis(5));
    };
    assert_eq!(ended, EndReason::ServerShutdown);
    runtime.block_on(stopping).unwrap();
}
