//! The WebSocket endpoint: a browser's way in. A WebSocket player and a TCP player share a
//! match; every relay message arrives whole in its binary message; and hostile WebSocket
//! clients (oversized, garbled, text, silent, flooding, not reading) are each closed while a
//! match beside them keeps ticking.

mod support;

use bytes::BytesMut;
use futures_util::{SinkExt, StreamExt};
use springlock_net::{
    ClientCodec, ClientMsg, CloseReason, Force, NodeId, ServerMsg, Tick, Welcome,
};
use std::net::SocketAddr;
use std::time::Duration;
use support::*;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::protocol::frame::coding::CloseCode;
use tokio_tungstenite::{MaybeTlsStream, WebSocketStream};

/// A client speaking the protocol over a WebSocket.
struct WsClient {
    ws: WebSocketStream<MaybeTlsStream<TcpStream>>,
    codec: ClientCodec,
    read: BytesMut,
}

/// How the relay ended a WebSocket connection.
#[derive(Debug, PartialEq)]
enum Closed {
    /// A close frame with this code.
    Code(CloseCode),
    /// The stream ended or failed without one.
    Abruptly,
}

impl WsClient {
    async fn connect(addr: SocketAddr) -> Self {
        let url = format!("ws://{addr}/");
        let (ws, _) = tokio_tungstenite::connect_async(url).await.unwrap();
        Self::over(ws)
    }

    fn over(ws: WebSocketStream<MaybeTlsStream<TcpStream>>) -> Self {
        Self {
            ws,
            codec: ClientCodec::default(),
            read: BytesMut::new(),
        }
    }

    async fn send(&mut self, msg: ClientMsg) {
        let mut bytes = BytesMut::new();
        self.codec.encode(msg, &mut bytes).unwrap();
        self.send_bytes(&bytes).await;
    }

    async fn send_bytes(&mut self, bytes: &[u8]) {
        let msg = Message::Binary(bytes.to_vec().into());
        let _ = self.ws.send(msg).await;
    }

    /// The next protocol message, or how the connection ended; fails after two seconds.
    async fn next(&mut self) -> Result<ServerMsg, Closed> {
        loop {
            if let Some(msg) = self.codec.decode(&mut self.read).unwrap() {
                return Ok(msg);
            }
            assert!(
                self.read.is_empty(),
                "a relay message was split across WebSocket messages"
            );
            let next = tokio::time::timeout(Duration::from_secs(2), self.ws.next());
            match next.await.expect("no message within 2 s") {
                Some(Ok(Message::Binary(bytes))) => self.read.extend_from_slice(&bytes),
                Some(Ok(Message::Close(frame))) => {
                    return Err(frame.map_or(Closed::Abruptly, |f| Closed::Code(f.code)));
                }
                Some(Ok(_)) => {}
                Some(Err(_)) | None => return Err(Closed::Abruptly),
            }
        }
    }

    /// Reads until the relay closes the connection; how it did.
    async fn closed(&mut self) -> Closed {
        loop {
            if let Err(closed) = self.next().await {
                return closed;
            }
        }
    }

    /// Reads until a refusal comes, skipping frames; then the connection must close.
    async fn refusal(&mut self) -> CloseReason {
        loop {
            match self.next().await {
                Ok(ServerMsg::Closing(r)) => return r,
                Ok(_) => {}
                Err(closed) => panic!("closed ({closed:?}) without a refusal"),
            }
        }
    }

    async fn join(addr: SocketAddr, match_id: &str, name: &str) -> (Self, Welcome) {
        let mut client = Self::connect(addr).await;
        client.send(hello(match_id, name, None)).await;
        match client.next().await {
            Ok(ServerMsg::Welcome(w)) => (client, w),
            other => panic!("expected a welcome, got {other:?}"),
        }
    }
}

/// A test server with a WebSocket endpoint: the server and the endpoint's address.
async fn start_ws(mut cfg: springlock_server::ServerConfig) -> (TestServer, SocketAddr) {
    let ws = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = ws.local_addr().unwrap();
    cfg.websocket = Some(std::sync::Arc::new(ws));
    (start(cfg).await, addr)
}

fn push(node: u32) -> Vec<Force> {
    vec![Force {
        node: NodeId(node),
        bits: [1 << 20, 0, 0],
    }]
}

#[tokio::test]
async fn a_websocket_player_and_a_tcp_player_share_a_match() {
    let (server, ws_addr) = start_ws(config()).await;
    let (mut tcp, wt) = join(server.addr, "mixed", "tcp").await;
    let (mut web, ww) = WsClient::join(ws_addr, "mixed", "web").await;
    assert_ne!(wt.player, ww.player);
    // Inputs for a tick well ahead (0.4 s at 100 Hz), so that neither arrives late.
    let input = |node| ClientMsg::Input {
        tick: Tick(40),
        forces: push(node),
        command: Vec::new(),
        hash: None,
    };
    tcp.send(input(1)).await.unwrap();
    web.send(input(2)).await;
    // Both see that tick's frame with both players' inputs, in the same order.
    let (tick, on_tcp) = frame_at_least(&mut tcp, 40).await;
    assert_eq!(tick, Tick(40), "tick 40 skipped");
    let on_web = loop {
        if let ServerMsg::Frame {
            tick: Tick(40),
            inputs,
        } = web.next().await.unwrap()
        {
            break inputs;
        }
    };
    assert_eq!(on_tcp, on_web);
    assert_eq!(on_tcp.len(), 2, "{on_tcp:?}");
    assert!(on_tcp.contains(&(wt.player, push(1).into())));
    assert!(on_tcp.contains(&(ww.player, push(2).into())));
    server.shutdown().await;
}

/// The relay reads a WebSocket 4 KiB at a time (`WS_READ_BUFFER`): a binary message ten
/// times that, of several protocol messages each larger than a read, arrives whole and in
/// order, and the input after them is played.
#[tokio::test]
async fn a_websocket_message_larger_than_a_read_arrives_whole() {
    let (server, ws_addr) = start_ws(config()).await;
    let (_tcp, _) = join(server.addr, "large", "tcp").await;
    let (mut web, ww) = WsClient::join(ws_addr, "large", "web").await;
    let (mut codec, mut bytes) = (ClientCodec::default(), BytesMut::new());
    // Hashes of ticks far ahead, which the match ignores: 512 of nine bytes per message.
    for run in 0..12u64 {
        let hashes = ClientMsg::Hashes {
            first: Tick(100_000 + 512 * run),
            hashes: vec![u64::MAX; springlock_net::MAX_HASHES_PER_MESSAGE],
        };
        codec.encode(hashes, &mut bytes).unwrap();
    }
    let input = ClientMsg::Input {
        tick: Tick(40),
        forces: push(3),
        command: Vec::new(),
        hash: None,
    };
    codec.encode(input, &mut bytes).unwrap();
    assert!(
        bytes.len() > 10 * springlock_server::WS_READ_BUFFER,
        "{}",
        bytes.len()
    );
    web.send_bytes(&bytes).await;
    let inputs = loop {
        match web.next().await {
            Ok(ServerMsg::Frame {
                tick: Tick(40),
                inputs,
            }) => break inputs,
            Ok(_) => {}
            Err(closed) => panic!("closed: {closed:?}"),
        }
    };
    assert_eq!(inputs, vec![(ww.player, push(3).into())]);
    server.shutdown().await;
}

#[tokio::test]
async fn a_websocket_client_hears_the_shutdown() {
    let (server, ws_addr) = start_ws(config()).await;
    let (mut web, _) = WsClient::join(ws_addr, "ending", "web").await;
    web.send(ClientMsg::Start).await;
    let stats = tokio::spawn(server.shutdown());
    let ended = loop {
        match web.next().await {
            Ok(ServerMsg::MatchEnded(why)) => break why,
            Ok(_) => {}
            Err(closed) => panic!("closed ({closed:?}) before the end was told"),
        }
    };
    assert_eq!(ended, springlock_net::EndReason::ServerShutdown);
    assert_eq!(web.closed().await, Closed::Code(CloseCode::Normal));
    stats.await.unwrap();
}

#[tokio::test]
async fn an_oversized_websocket_message_closes_only_that_connection() {
    let mut cfg = config();
    cfg.max_message = 4096;
    let (server, ws_addr) = start_ws(cfg).await;
    let mut bystander = Bystander::new(server.addr).await;
    let (mut web, _) = WsClient::join(ws_addr, "big", "a").await;
    // Beyond the largest message: a 4096-byte body and a 4-byte length prefix.
    web.send_bytes(&vec![0u8; 4101]).await;
    assert_eq!(web.closed().await, Closed::Code(CloseCode::Size));
    // A small message whose length prefix claims 128 MiB: refused as over TCP.
    let (mut web, _) = WsClient::join(ws_addr, "big", "b").await;
    web.send_bytes(&[0x80, 0x80, 0x80, 0x40]).await;
    assert!(
        matches!(web.refusal().await, CloseReason::Unreadable { reason } if reason.contains("exceeds"))
    );
    bystander.still_ticking().await;
    server.shutdown().await;
}

#[tokio::test]
async fn garbled_binary_and_text_messages_close_only_that_connection() {
    let (server, ws_addr) = start_ws(config()).await;
    let mut bystander = Bystander::new(server.addr).await;
    let (mut web, _) = WsClient::join(ws_addr, "garbled", "a").await;
    web.send_bytes(&[5, 0xff, 0xff, 0xff, 0xff, 0xff]).await;
    assert!(matches!(
        web.refusal().await,
        CloseReason::Unreadable { .. }
    ));
    assert_eq!(web.closed().await, Closed::Code(CloseCode::Normal));

    let (mut web, _) = WsClient::join(ws_addr, "garbled", "b").await;
    let _ = web.ws.send(Message::Text("{\"hello\":1}".into())).await;
    assert_eq!(web.closed().await, Closed::Code(CloseCode::Unsupported));
    bystander.still_ticking().await;
    server.shutdown().await;
}

#[tokio::test]
async fn silence_before_and_after_the_upgrade_is_cut_off() {
    let (server, ws_addr) = start_ws(config()).await;
    let mut bystander = Bystander::new(server.addr).await;
    // Upgraded, then no hello: refused like a silent TCP client.
    let mut web = WsClient::connect(ws_addr).await;
    assert_eq!(web.refusal().await, CloseReason::HelloTimeout);
    // A TCP connection that never sends its upgrade request, and one that sends half of it.
    let mut silent = TcpStream::connect(ws_addr).await.unwrap();
    let mut half = TcpStream::connect(ws_addr).await.unwrap();
    half.write_all(b"GET / HTTP/1.1\r\nHost: x\r\n")
        .await
        .unwrap();
    for stream in [&mut silent, &mut half] {
        let mut buf = [0u8; 64];
        let read = tokio::time::timeout(Duration::from_secs(2), stream.read(&mut buf));
        assert!(
            matches!(read.await, Ok(Ok(0) | Err(_))),
            "the connection stayed open"
        );
    }
    // A plain HTTP request is answered and closed, not upgraded.
    let mut plain = TcpStream::connect(ws_addr).await.unwrap();
    plain
        .write_all(b"GET / HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
        .await
        .unwrap();
    let mut answer = Vec::new();
    let read = tokio::time::timeout(Duration::from_secs(2), plain.read_to_end(&mut answer));
    let _ = read.await.expect("closed within 2 s");
    assert!(!answer.starts_with(b"HTTP/1.1 101"), "upgraded a plain GET");
    bystander.still_ticking().await;
    server.shutdown().await;
}

#[tokio::test]
async fn a_websocket_flood_beyond_the_rate_closes_the_flooder() {
    let cfg = rate_limited();
    let (server, ws_addr) = start_ws(cfg).await;
    let mut bystander = Bystander::new(server.addr).await;
    let (mut web, _) = WsClient::join(ws_addr, "flood", "a").await;
    // Many messages in one WebSocket message count one by one.
    let mut bytes = BytesMut::new();
    let mut codec = ClientCodec::default();
    for nonce in 0..200 {
        codec.encode(ClientMsg::Pong { nonce }, &mut bytes).unwrap();
    }
    web.send_bytes(&bytes).await;
    assert_eq!(
        web.refusal().await,
        CloseReason::MessageRate { max_per_second: 50 }
    );
    bystander.still_ticking().await;
    server.shutdown().await;
}

#[tokio::test]
async fn a_websocket_client_that_stops_reading_is_dropped_and_the_others_go_on() {
    let mut cfg = config();
    cfg.outbox = 16;
    let (server, ws_addr) = start_ws(cfg).await;
    let (mut a, wa) = join(server.addr, "stalled", "a").await;
    let socket = tokio::net::TcpSocket::new_v4().unwrap();
    socket.set_recv_buffer_size(4096).unwrap();
    let stream = socket.connect(ws_addr).await.unwrap();
    let url = format!("ws://{ws_addr}/");
    let (ws, _) = tokio_tungstenite::client_async(url, MaybeTlsStream::Plain(stream))
        .await
        .unwrap();
    let mut stalled = WsClient::over(ws);
    stalled.send(hello("stalled", "s", None)).await;
    let Ok(ServerMsg::Welcome(ws)) = stalled.next().await else {
        panic!("no welcome")
    };
    // `a` sends heavy frames that the stalled client never reads.
    let (dropped, _) = push_until_dropped(&mut a, ws.player).await;
    assert!(dropped, "the stalled WebSocket client was never dropped");
    goes_on_with_only(&mut a, wa.player).await;
    drop(stalled);
    server.shutdown().await;
}

/// As over TCP: a client still sending when the relay closes it reads why, since the bridge
/// forwards what the relay wrote before it stopped reading.
#[tokio::test]
async fn a_websocket_client_still_sending_when_closed_reads_why() {
    let cfg = rate_limited();
    let (server, ws_addr) = start_ws(cfg).await;
    for round in 0..3 {
        let (web, _) = WsClient::join(ws_addr, &format!("flood-on-{round}"), "a").await;
        let (mut sink, mut stream) = web.ws.split();
        let flood = async {
            let mut codec = ClientCodec::default();
            for nonce in (0..).step_by(100) {
                let mut bytes = BytesMut::new();
                for n in nonce..nonce + 100 {
                    codec
                        .encode(ClientMsg::Pong { nonce: n }, &mut bytes)
                        .unwrap();
                }
                if sink.send(Message::Binary(bytes.freeze())).await.is_err() {
                    break;
                }
            }
        };
        let read = async {
            let (mut codec, mut read) = (ClientCodec::default(), BytesMut::new());
            while let Some(Ok(msg)) = stream.next().await {
                if let Message::Binary(bytes) = msg {
                    read.extend_from_slice(&bytes);
                }
                while let Some(msg) = codec.decode(&mut read).unwrap() {
                    if let ServerMsg::Closing(r) = msg {
                        return Some(r);
                    }
                }
            }
            None
        };
        tokio::pin!(read);
        let refused = tokio::select! {
            r = &mut read => r,
            () = flood => read.await,
        };
        assert_eq!(
            refused,
            Some(CloseReason::MessageRate { max_per_second: 50 }),
            "round {round}"
        );
    }
    server.shutdown().await;
}
