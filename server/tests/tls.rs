//! TLS on the relay's TCP listener: players over TLS trusting it by a pinned fingerprint or
//! by a certificate authority; wrong, expired and unknown certificates refused with a clear
//! error; clients that do not speak TLS, or stop halfway, dropped and counted while a match
//! over TLS goes on; the settings' errors.

mod support;

use rcgen::{BasicConstraints, CertificateParams, CertifiedIssuer, IsCa, KeyPair};
use springlock_net::{Event, Fingerprint, Session, TcpTransport, TlsClient};
use springlock_server::{ServerOptions, Tls};
use std::net::SocketAddr;
use std::time::{Duration, Instant};
use support::*;
use tokio::io::{AsyncReadExt, AsyncWriteExt};

/// One player over TLS (see `players::play`).
fn play(
    addr: SocketAddr,
    tls: &TlsClient,
    match_id: &str,
    name: &str,
    ticks: u64,
) -> Result<players::Played, String> {
    let transport = TcpTransport::connect_tls(addr, tls).map_err(|e| e.to_string())?;
    players::play(
        Box::new(transport),
        match_id,
        name,
        ticks,
        Duration::from_secs(30),
    )
}

/// Two players of `match_id` on their own threads; both must play `ticks` ticks.
fn two_play(addr: SocketAddr, tls: &TlsClient, match_id: &'static str, ticks: u64) {
    let players = ["ada", "bob"].map(|name| {
        let tls = tls.clone();
        std::thread::spawn(move || play(addr, &tls, match_id, name, ticks))
    });
    let played = players.map(|p| p.join().unwrap().expect("plays over TLS"));
    players::agree(&played, ticks);
}

/// A relay with `tls` on a loopback port, on a runtime of its own (the players are threads).
fn relay(tls: Tls) -> (tokio::runtime::Runtime, TestServer) {
    let mut cfg = config();
    cfg.tls = Some(tls);
    relay_with(cfg)
}

fn relay_with(cfg: springlock_server::ServerConfig) -> (tokio::runtime::Runtime, TestServer) {
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let server = runtime.block_on(start(cfg));
    (runtime, server)
}

/// The first line of `refused`: the error a player saw.
fn refused(addr: SocketAddr, tls: &TlsClient, match_id: &str) -> String {
    play(addr, tls, match_id, "eve", 10).expect_err("refused")
}

#[test]
fn players_pinning_the_relays_self_signed_certificate_play_in_step() {
    let tls = Tls::self_signed(vec!["localhost".into()]).unwrap();
    let pin = TlsClient::pinned(tls.fingerprint());
    let (runtime, server) = relay(tls);
    two_play(server.addr, &pin, "pinned", 200);
    let stats = runtime.block_on(server.shutdown());
    assert_eq!(stats.closed.get(), 0);
}

#[test]
fn a_wrong_pin_is_refused_naming_both_fingerprints() {
    let tls = Tls::self_signed(vec!["localhost".into()]).unwrap();
    let real = tls.fingerprint();
    let (_runtime, server) = relay(tls);
    let wrong = Fingerprint([7; 32]);
    let why = refused(server.addr, &TlsClient::pinned(wrong), "wrong-pin");
    assert!(why.contains("tls:"), "{why}");
    assert!(
        why.contains(&real.to_string()) && why.contains(&wrong.to_string()),
        "{why}"
    );
}

/// A certificate authority, and a certificate it signs for `names`, valid from `from` to
/// `until` (years): PEM of the authority, and the relay's `Tls`.
fn issued(names: &[&str], from: i32, until: i32) -> (String, Tls) {
    let mut ca = CertificateParams::new(vec![]).unwrap();
    ca.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    // Its own name: by rcgen's default name it would pass for the issuer of any rcgen
    // certificate (and fail on the signature instead).
    ca.distinguished_name
        .push(rcgen::DnType::CommonName, "springlock test authority");
    let ca = CertifiedIssuer::self_signed(ca, KeyPair::generate().unwrap()).unwrap();
    let mut leaf =
        CertificateParams::new(names.iter().map(|n| n.to_string()).collect::<Vec<_>>()).unwrap();
    leaf.not_before = rcgen::date_time_ymd(from, 1, 1);
    leaf.not_after = rcgen::date_time_ymd(until, 1, 1);
    let key = KeyPair::generate().unwrap();
    let cert = leaf.signed_by(&key, &ca).unwrap();
    let tls = Tls::from_pem(cert.pem().as_bytes(), key.serialize_pem().as_bytes()).unwrap();
    (ca.pem(), tls)
}

#[test]
fn a_certificate_from_the_trusted_authority_for_the_name_plays() {
    let (ca, tls) = issued(&["localhost"], 2020, 2200);
    let (runtime, server) = relay(tls);
    let client = TlsClient::with_roots("localhost", ca.as_bytes()).unwrap();
    two_play(server.addr, &client, "authority", 60);
    runtime.block_on(server.shutdown());
}

#[test]
fn expired_misnamed_and_unknown_certificates_are_refused_with_their_reason() {
    let (ca, expired) = issued(&["localhost"], 2020, 2021);
    let (_rt, server) = relay(expired);
    let client = TlsClient::with_roots("localhost", ca.as_bytes()).unwrap();
    let why = refused(server.addr, &client, "expired");
    assert!(
        why.contains("tls:") && why.contains("certificate expired"),
        "{why}"
    );

    let (ca, other) = issued(&["relay.example.org"], 2020, 2200);
    let (_rt, server) = relay(other);
    let client = TlsClient::with_roots("localhost", ca.as_bytes()).unwrap();
    let why = refused(server.addr, &client, "misnamed");
    assert!(
        why.contains("tls:") && why.contains("not valid for name"),
        "{why}"
    );

    let (_rt, server) = relay(Tls::self_signed(vec!["localhost".into()]).unwrap());
    let (ca, _) = issued(&["localhost"], 2020, 2200);
    let client = TlsClient::with_roots("localhost", ca.as_bytes()).unwrap();
    let why = refused(server.addr, &client, "unknown");
    assert!(
        why.contains("tls:") && why.contains("UnknownIssuer"),
        "{why}"
    );
}

#[test]
fn a_tls_client_at_a_plain_relay_fails_with_a_tls_error() {
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let server = runtime.block_on(start(config()));
    let client = TlsClient::pinned(Fingerprint([0; 32]));
    let why = refused(server.addr, &client, "plain");
    assert!(why.contains("tls:"), "{why}");
}

/// Reads until the relay closes `stream` (end or reset); fails after `within`.
async fn closed(stream: &mut tokio::net::TcpStream, within: Duration) {
    let mut sink = [0u8; 4096];
    let read = async { while stream.read(&mut sink).await.is_ok_and(|n| n > 0) {} };
    tokio::time::timeout(within, read)
        .await
        .expect("the relay closes the connection");
}

#[test]
fn clients_without_tls_are_dropped_and_counted_while_a_match_over_tls_goes_on() {
    let tls = Tls::self_signed(vec!["localhost".into()]).unwrap();
    let pin = TlsClient::pinned(tls.fingerprint());
    let mut cfg = config();
    cfg.tls = Some(tls);
    let admin = with_admin(&mut cfg);
    let (runtime, server) = relay_with(cfg);
    let addr = server.addr;
    let match_over_tls = std::thread::spawn(move || two_play(addr, &pin, "bystanders", 150));
    runtime.block_on(async {
        // A plain hello, then garbage, then a megabyte of it: each ends the handshake.
        let mut plain = tokio::net::TcpStream::connect(addr).await.unwrap();
        let mut wire = bytes::BytesMut::new();
        let mut codec = springlock_net::ClientCodec::default();
        codec
            .encode(hello("bystanders", "mallory", None), &mut wire)
            .unwrap();
        plain.write_all(&wire).await.unwrap();
        closed(&mut plain, Duration::from_secs(5)).await;
        for garbage in [vec![0xff; 64], vec![0x16; 1 << 20]] {
            let mut stream = tokio::net::TcpStream::connect(addr).await.unwrap();
            let _ = stream.write_all(&garbage).await;
            closed(&mut stream, Duration::from_secs(5)).await;
        }
        // Silent: dropped at the handshake timeout (300 ms here).
        let mut silent = tokio::net::TcpStream::connect(addr).await.unwrap();
        let started = Instant::now();
        closed(&mut silent, Duration::from_secs(5)).await;
        assert!(started.elapsed() >= Duration::from_millis(250));
        // A port probe: connected and gone, never counted as refused.
        drop(tokio::net::TcpStream::connect(addr).await.unwrap());
        // Every failed handshake gave its place under the connection limit back.
        let deadline = Instant::now() + Duration::from_secs(5);
        loop {
            let (_, metrics) = get(admin, "/metrics").await;
            let open = sample(&metrics, "springlock_connections");
            if open == Some(2.0) {
                break;
            }
            assert!(
                Instant::now() < deadline,
                "{open:?} connections open, not the 2 players"
            );
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    });
    match_over_tls.join().expect("the match over TLS went on");
    let stats = runtime.block_on(server.shutdown());
    assert_eq!(stats.closed_for("tls_handshake"), 3);
    assert_eq!(stats.closed_for("tls_timeout"), 1);
    assert_eq!(stats.closed.get(), 4, "the probe is not a refusal");
}

type TlsTcp = tokio_rustls::client::TlsStream<tokio::net::TcpStream>;

/// A tokio TLS client trusting `ca` for "localhost", framed with the client's codec.
async fn tls_wire(
    addr: SocketAddr,
    ca: &str,
) -> tokio_util::codec::Framed<TlsTcp, springlock_net::ClientCodec> {
    let stream = tls_connect(addr, ca).await;
    tokio_util::codec::Framed::new(stream, springlock_net::ClientCodec::default())
}

/// A TLS connection to `addr`, trusting `ca` for "localhost".
async fn tls_connect(addr: SocketAddr, ca: &str) -> TlsTcp {
    use rustls::pki_types::pem::PemObject;
    let mut roots = rustls::RootCertStore::empty();
    let cert = rustls::pki_types::CertificateDer::from_pem_slice(ca.as_bytes()).unwrap();
    roots.add(cert).unwrap();
    let config = rustls::ClientConfig::builder_with_provider(springlock_net::tls_provider())
        .with_safe_default_protocol_versions()
        .unwrap()
        .with_root_certificates(roots)
        .with_no_client_auth();
    let connector = tokio_rustls::TlsConnector::from(std::sync::Arc::new(config));
    let tcp = tokio::net::TcpStream::connect(addr).await.unwrap();
    let name = rustls::pki_types::ServerName::try_from("localhost").unwrap();
    connector.connect(name, tcp).await.unwrap()
}

#[test]
fn the_websocket_endpoint_speaks_wss_and_refuses_plain_ws() {
    use futures_util::{SinkExt, StreamExt};
    use tokio_tungstenite::tungstenite::Message;
    let (ca, tls) = issued(&["localhost"], 2020, 2200);
    let mut cfg = config();
    cfg.tls = Some(tls);
    let ws = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let ws_addr = ws.local_addr().unwrap();
    cfg.websocket = Some(std::sync::Arc::new(ws));
    let (runtime, server) = relay_with(cfg);
    runtime.block_on(async {
        let stream = tls_connect(ws_addr, &ca).await;
        let (mut wss, _) = tokio_tungstenite::client_async("wss://localhost/", stream)
            .await
            .expect("a WebSocket over TLS");
        let mut bytes = bytes::BytesMut::new();
        let mut codec = springlock_net::ClientCodec::default();
        codec.encode(hello("wss", "ada", None), &mut bytes).unwrap();
        wss.send(Message::Binary(bytes.freeze())).await.unwrap();
        let reply = tokio::time::timeout(Duration::from_secs(2), wss.next()).await;
        let Ok(Some(Ok(Message::Binary(reply)))) = reply else {
            panic!("no reply: {reply:?}");
        };
        let mut reply = bytes::BytesMut::from(&reply[..]);
        let welcome = codec.decode(&mut reply).unwrap();
        assert!(
            matches!(welcome, Some(springlock_net::ServerMsg::Welcome(_))),
            "{welcome:?}"
        );
        // A plain WebSocket at a TLS endpoint gets no upgrade.
        let plain = tokio_tungstenite::connect_async(format!("ws://{ws_addr}/")).await;
        assert!(plain.is_err(), "upgraded without TLS");
    });
    let stats = runtime.block_on(server.shutdown());
    assert_eq!(stats.closed_for("tls_handshake"), 1);
}

/// The next message through TLS, failing the test after two seconds.
async fn next_over_tls<T: tokio::io::AsyncRead + tokio::io::AsyncWrite + Unpin>(
    wire: &mut tokio_util::codec::Framed<T, springlock_net::ClientCodec>,
) -> Option<springlock_net::ServerMsg> {
    use futures_util::StreamExt;
    tokio::time::timeout(Duration::from_secs(2), wire.next())
        .await
        .expect("no message within 2 s")
        .map(|r| r.expect("a readable stream"))
}

#[test]
fn inside_tls_the_relay_refuses_as_over_plain_tcp_and_carries_big_messages() {
    use futures_util::SinkExt;
    use springlock_net::{ClientMsg, CloseReason, ServerMsg};
    let (ca, tls) = issued(&["localhost"], 2020, 2200);
    let (runtime, server) = relay(tls);
    let addr = server.addr;
    runtime.block_on(async {
        // Silent after the handshake: refused for its hello, in words it can read.
        let mut silent = tls_wire(addr, &ca).await;
        let said = next_over_tls(&mut silent).await;
        assert!(
            matches!(said, Some(ServerMsg::Closing(CloseReason::HelloTimeout))),
            "{said:?}"
        );
        // Garbage for a hello: refused as unreadable.
        let mut garbage = tls_wire(addr, &ca).await;
        garbage.get_mut().write_all(&[0xff; 16]).await.unwrap();
        let said = next_over_tls(&mut garbage).await;
        assert!(
            matches!(
                said,
                Some(ServerMsg::Closing(CloseReason::Unreadable { .. }))
            ),
            "{said:?}"
        );
        // A hello carrying the longest settings (64 KiB), echoed in the welcome: several TLS
        // records each way, more than TLS buffers (64 KiB) before its handshake ends.
        let mut big = tls_wire(addr, &ca).await;
        let settings: Vec<u8> = (0..springlock_net::MAX_SETTINGS_LEN)
            .map(|i| (i % 251) as u8)
            .collect();
        let hello = ClientMsg::Hello {
            protocol: springlock_net::PROTOCOL_VERSION,
            match_id: "big".into(),
            token: token("big", "ada"),
            settings: settings.clone(),
            rejoin: None,
        };
        big.send(hello).await.unwrap();
        match next_over_tls(&mut big).await {
            Some(ServerMsg::Welcome(welcome)) => assert!(welcome.settings == settings),
            other => panic!("expected a welcome, got {other:?}"),
        }
        // Garbage once the connection has moved to its match's thread: refused the same.
        big.get_mut().write_all(&[0xff; 16]).await.unwrap();
        loop {
            match next_over_tls(&mut big).await {
                Some(ServerMsg::Closing(CloseReason::Unreadable { .. })) => break,
                Some(ServerMsg::Closing(other)) => panic!("refused for {other:?}"),
                Some(_) => {}
                None => panic!("closed without a word"),
            }
        }
    });
    let stats = runtime.block_on(server.shutdown());
    assert_eq!(stats.closed_for("hello_timeout"), 1);
}

/// A relay that accepts one connection and does `act` with it (on a thread of its own).
fn fake_relay(act: impl FnOnce(std::net::TcpStream) + Send + 'static) -> SocketAddr {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap();
    std::thread::spawn(move || {
        if let Ok((stream, _)) = listener.accept() {
            act(stream);
        }
    });
    addr
}

/// What a session joining over TLS at `addr` ends with, within `timeout`.
fn joined(addr: SocketAddr, timeout: Duration) -> Event {
    let pin = TlsClient::pinned(Fingerprint([1; 32]));
    let transport = TcpTransport::connect_tls(addr, &pin).unwrap();
    let request = request("fake", "ada");
    let mut session = Session::join(Box::new(transport), request, timeout);
    let deadline = Instant::now() + timeout + Duration::from_secs(5);
    loop {
        if let Some(event) = session.poll().pop() {
            return event;
        }
        assert!(Instant::now() < deadline, "the session ends by its timeout");
        std::thread::sleep(Duration::from_millis(1));
    }
}

#[test]
fn a_hostile_relay_cannot_hang_or_fool_a_tls_client() {
    use springlock_net::Disconnect;
    use std::io::{Read, Write};
    let timeout = Duration::from_millis(500);
    // Garbage, and a megabyte of it, for a server hello.
    for garbage in [vec![0xffu8; 64], vec![0x16; 1 << 20]] {
        let addr = fake_relay(move |mut s| {
            let _ = s.write_all(&garbage);
            std::thread::sleep(Duration::from_secs(1));
        });
        let event = joined(addr, timeout);
        assert!(
            matches!(&event, Event::Disconnected(Disconnect::Lost(why)) if why.contains("tls:")),
            "{event:?}"
        );
    }
    // Gone halfway through the handshake.
    let addr = fake_relay(|mut s| {
        let mut hello = [0u8; 64];
        let _ = s.read(&mut hello);
    });
    let event = joined(addr, timeout);
    assert!(
        matches!(event, Event::Disconnected(Disconnect::Lost(_))),
        "{event:?}"
    );
    // Silent: the join's own timeout.
    let addr = fake_relay(|s| {
        std::thread::sleep(Duration::from_secs(3));
        drop(s);
    });
    let event = joined(addr, timeout);
    assert_eq!(event, Event::Disconnected(Disconnect::NoWelcome(timeout)));
}

fn options(
    tls: bool,
    cert: Option<&std::path::Path>,
    key: Option<&std::path::Path>,
) -> ServerOptions {
    ServerOptions {
        secret: Some(springlock_server::Redacted(
            "a secret of at least thirty-two bytes".into(),
        )),
        tls,
        cert: cert.map(Into::into),
        key: key.map(Into::into),
        ..ServerOptions::default()
    }
}

/// The error `options` gives, as people read it.
fn problem(options: ServerOptions) -> String {
    options.to_config().expect_err("refused").to_string()
}

#[test]
fn options_take_pem_files_and_say_what_is_wrong_with_them() {
    let dir = std::env::temp_dir().join(format!("springlock-tls-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let made = rcgen::generate_simple_self_signed(vec!["localhost".to_owned()]).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let other = KeyPair::generate().unwrap();
    let write = |name: &str, text: &str| {
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        path
    };
    let cert = write("cert.pem", &made.cert.pem());
    let key = write("key.pem", &made.signing_key.serialize_pem());
    let wrong_key = write("other.pem", &other.serialize_pem());
    let garbage = write(
        "garbage.pem",
        "-----BEGIN CERTIFICATE-----\nnot base64 !!\n",
    );
    let missing = dir.join("missing.pem");

    let config = options(true, Some(&cert), Some(&key)).to_config().unwrap();
    let tls = config.tls.expect("tls");
    assert_eq!(tls.fingerprint(), Fingerprint::of(made.cert.der()));
    assert!(!tls.is_self_signed());
    let made_at_start = options(true, None, None).to_config().unwrap().tls.unwrap();
    assert!(made_at_start.is_self_signed());
    assert!(
        options(false, None, None)
            .to_config()
            .unwrap()
            .tls
            .is_none()
    );

    let cases = [
        (
            options(true, Some(&cert), None),
            "key: cert is given without key",
        ),
        (
            options(true, None, Some(&key)),
            "cert: key is given without cert",
        ),
        (
            options(false, Some(&cert), Some(&key)),
            "cert: a certificate is used only with tls",
        ),
        (options(true, Some(&missing), Some(&key)), "missing.pem"),
        (
            options(true, Some(&garbage), Some(&key)),
            "cert: the certificate is not",
        ),
        (
            options(true, Some(&cert), Some(&garbage)),
            "key: the key is not",
        ),
        (
            options(true, Some(&key), Some(&key)),
            "cert: the certificate is not",
        ),
        (
            options(true, Some(&cert), Some(&wrong_key)),
            "cert: the certificate and key cannot be used",
        ),
    ];
    for (settings, expected) in cases {
        let said = problem(settings);
        assert!(said.contains(expected), "{said:?} should say {expected:?}");
    }
}

#[test]
fn a_client_is_told_what_is_wrong_with_its_trust() {
    use springlock_net::TlsSetupError;
    let (ca, _) = issued(&["localhost"], 2020, 2200);
    for name in ["", "not a name!", "relay..example"] {
        let made = TlsClient::with_roots(name, ca.as_bytes());
        assert!(
            matches!(made, Err(TlsSetupError::BadName(_))),
            "{name:?}: {made:?}"
        );
    }
    let made = TlsClient::with_roots("localhost", b"");
    assert!(matches!(made, Err(TlsSetupError::NoRoots)), "{made:?}");
    let garbage = b"-----BEGIN CERTIFICATE-----\n!!!\n-----END CERTIFICATE-----\n";
    let made = TlsClient::with_roots("localhost", garbage);
    assert!(matches!(made, Err(TlsSetupError::BadRoots(_))), "{made:?}");
    let made = TlsClient::with_roots("localhost", &[0xff; 4096]);
    assert!(matches!(made, Err(TlsSetupError::NoRoots)), "{made:?}");
    assert!(TlsClient::public("relay.example.org").is_ok());
    assert!(
        TlsClient::with_roots("127.0.0.1", ca.as_bytes()).is_ok(),
        "an IP address names it too"
    );
}
