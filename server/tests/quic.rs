//! QUIC players: in the same match as TCP players; four peers through a lossy link (5 % and
//! 20 % of datagrams lost, 40 ± 15 ms each way, reordered and duplicated) agreeing on every
//! tick; hostile QUIC clients (garbage datagrams, a connection that opens no stream, garbage
//! on the stream, a wrong pin) each dropped while a match beside them goes on.

mod support;

use springlock_net::{Fingerprint, QuicOptions, QuicTransport, TcpTransport, TlsClient};
use springlock_server::ServerConfig;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;
use support::players::{Played, agree, play};
use support::quic::{four_through as four_through_link, over_quic_with, relay_with};
use support::*;

fn relay(cfg: ServerConfig) -> (tokio::runtime::Runtime, TestServer, SocketAddr, TlsClient) {
    relay_with(cfg, Some(springlock_net::datagram::DEFAULT_REDUNDANCY))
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
    assert_eq!(stats.closed.get(), 0);
}

/// Four QUIC peers through a link losing `loss` of its datagrams for 3000 ticks: every peer
/// applies every tick, every hash equal; frames went by datagram if `options` asked, and no
/// datagram was dropped but repeats. Prints how late frames were applied.
fn four_through_with(loss: f64, seed: u64, options: QuicOptions) {
    let ticks = 3000;
    let k = Some(springlock_net::datagram::DEFAULT_REDUNDANCY);
    let through = four_through_link(loss, seed, ticks, k, options);
    println!(
        "loss {:.0} %: {} of {} datagrams lost; frames applied late by p50 {:?}, p99 {:?}, max {:?}",
        loss * 100.0,
        through.lost,
        through.lost + through.forwarded,
        through.late_at(0.5),
        through.late_at(0.99),
        through.late_at(1.0),
    );
    assert_eq!(through.lost > 0, loss > 0.0, "the link lost as it was told");
    let stats = &through.stats;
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

fn four_through(loss: f64, seed: u64) {
    four_through_with(loss, seed, QuicOptions::default());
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
    use springlock_net::{ClientCodec, CloseReason, ServerMsg};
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
            matches!(said, Some(ServerMsg::Closing(CloseReason::Unreadable { .. }))),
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
            matches!(&said, Some(ServerMsg::Closing(CloseReason::Unreadable { reason })) if reason.contains("exceeds")),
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
    assert_eq!(stats.closed_for("quic_timeout"), 1);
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

/// A QUIC player of the test's own, speaking the protocol by hand on the stream and by
/// datagram: what the relay sends on the stream, as messages.
struct RawQuic {
    conn: quinn::Connection,
    send: quinn::SendStream,
    recv: quinn::RecvStream,
    read: bytes::BytesMut,
}

impl RawQuic {
    async fn write(&mut self, msg: springlock_net::ClientMsg) {
        let mut bytes = bytes::BytesMut::new();
        springlock_net::ClientCodec::default()
            .encode(msg, &mut bytes)
            .unwrap();
        self.send.write_all(&bytes).await.unwrap();
    }

    async fn next(&mut self) -> springlock_net::ServerMsg {
        let mut codec = springlock_net::ClientCodec::default();
        loop {
            if let Some(msg) = codec.decode(&mut self.read).unwrap() {
                return msg;
            }
            let chunk =
                tokio::time::timeout(Duration::from_secs(10), self.recv.read_chunk(1 << 16, true));
            let chunk = chunk
                .await
                .expect("the relay sends")
                .unwrap()
                .expect("more");
            self.read.extend_from_slice(&chunk.bytes);
        }
    }

    fn datagram(&self, player: springlock_net::PlayerId, inputs: &[springlock_net::ClientMsg]) {
        use springlock_net::datagram::{DatagramHeader, encode_datagram};
        let framed: Vec<bytes::BytesMut> = inputs
            .iter()
            .map(|msg| {
                let mut bytes = bytes::BytesMut::new();
                let codec = &mut springlock_net::ClientCodec::default();
                codec.encode(msg.clone(), &mut bytes).unwrap();
                bytes
            })
            .collect();
        let header = DatagramHeader {
            player: Some(player),
            ack: None,
        };
        let datagram = encode_datagram(&header, framed.iter().map(|b| &b[..]));
        self.conn.send_datagram(datagram.into()).unwrap();
    }
}

#[test]
fn hostile_datagrams_are_dropped_and_counted_while_the_match_goes_on() {
    use springlock_net::{ClientMsg, Force, NodeId, PlayerId, ServerMsg};
    use springlock_sim::{Fixed, Scalar, Vec3};
    let (runtime, server, quic, pin) = relay(config());
    let ada = over_quic(quic, &pin, "datagrams", "ada", 300);
    runtime.block_on(async {
        let client = hostile_client(&pin);
        let conn = client.connect(quic, "localhost").unwrap().await.unwrap();
        // Before any hello: nobody to take it from.
        let (send, recv) = conn.open_bi().await.unwrap();
        let mut eve = RawQuic {
            conn,
            send,
            recv,
            read: bytes::BytesMut::new(),
        };
        eve.datagram(PlayerId(0), &[]);
        tokio::time::sleep(Duration::from_millis(200)).await;
        eve.write(hello("datagrams", "eve", None)).await;
        let me = loop {
            if let ServerMsg::Welcome(welcome) = eve.next().await {
                break welcome.player;
            }
        };
        let first = loop {
            if let ServerMsg::Frame { tick, .. } = eve.next().await {
                break tick;
            }
        };
        // Garbage, and an input naming the other player's slot.
        eve.conn.send_datagram(vec![0xff; 50].into()).unwrap();
        let at = first.plus(30);
        let push = |tick| ClientMsg::Input {
            tick,
            forces: vec![Force::new(
                NodeId(0),
                Vec3::new(Fixed::ONE, Fixed::ZERO, Fixed::ZERO),
            )],
            command: Vec::new(),
            hash: None,
        };
        eve.datagram(PlayerId(me.0 ^ 1), &[push(at.plus(1))]);
        // The same input twice: applied once.
        eve.datagram(me, &[push(at)]);
        eve.datagram(me, &[push(at)]);
        // Eve acknowledges nothing: her frames come on the stream after all.
        let frame = loop {
            match eve.next().await {
                ServerMsg::Frame { tick, inputs } if tick == at => break inputs,
                ServerMsg::Frame { tick, .. } => assert!(tick < at, "tick {tick} came first"),
                _ => {}
            }
        };
        let mine: Vec<_> = frame.iter().filter(|(p, _)| *p == me).collect();
        assert_eq!(mine.len(), 1, "{frame:?}");
        assert_eq!(
            mine[0].1.forces.len(),
            1,
            "a repeated input applied twice: {frame:?}"
        );
        // The input under the other slot's name was not taken as Eve's (nor as anyone's).
        let (tick, inputs) = loop {
            if let ServerMsg::Frame { tick, inputs } = eve.next().await {
                break (tick, inputs);
            }
        };
        assert_eq!(tick, at.plus(1));
        assert!(inputs.iter().all(|(p, _)| *p != me), "{inputs:?}");
    });
    let played = ada.join().unwrap().expect("the match goes on");
    agree(&[played], 300);
    let stats = runtime.block_on(server.shutdown());
    for reason in ["early", "malformed", "other_player"] {
        assert_eq!(stats.datagrams_dropped_for(reason), 1, "{reason}");
    }
    assert!(stats.datagrams_dropped_for("repeat") >= 1);
    let resent = stats.frames_resent.get();
    assert!(
        resent > 0,
        "Eve acknowledged nothing, yet no frame went on the stream"
    );
}

/// Found by review: a crowd of QUIC handshakes from forged addresses cost the relay its
/// cryptography for each. Once a share of the handshake limit is in use, an unvalidated
/// client is asked to prove its address first (a Retry), and a real client still connects.
#[test]
fn crowded_quic_handshakes_are_retried_and_real_clients_still_connect() {
    let mut cfg = config();
    cfg.max_connections = 4;
    let (runtime, server, quic, pin) = relay(cfg);
    let bystanders = [
        over_quic(quic, &pin, "bystanders", "ada", 200),
        over_quic(quic, &pin, "bystanders", "bob", 200),
    ];
    let played = bystanders.map(|p| p.join().unwrap().expect("the match went on"));
    agree(&played, 200);
    runtime.block_on(async {
        let client = hostile_client(&pin);
        // Two connections that open no stream hold their handshakes (until the 2 s timeout).
        let idle = [
            client.connect(quic, "localhost").unwrap().await.unwrap(),
            client.connect(quic, "localhost").unwrap().await.unwrap(),
        ];
        // A third is retried, proves its address, and connects.
        let third = client.connect(quic, "localhost").unwrap().await;
        assert!(third.is_ok(), "{third:?}");
        drop(idle);
    });
    let stats = runtime.block_on(server.shutdown());
    assert!(stats.quic_retries.get() >= 1, "no Retry was asked for");
}
