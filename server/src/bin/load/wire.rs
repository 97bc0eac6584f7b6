//! A bot's connection to the relay over any of its transports, all async on the load
//! generator's runtime: TCP, TLS, WebSocket (the protocol's bytes in binary messages, over
//! TLS too), and QUIC (a stream and datagrams, decided by net's `QuicClient` as a game's
//! `QuicTransport` decides them; its first connection id routed to the match's shard).

use bytes::BytesMut;
use futures_util::{SinkExt, StreamExt};
use springlock_net::{ClientCodec, ClientMsg, QuicClient, QuicOptions, QuicSend, ServerMsg};
use std::net::SocketAddr;
use tokio::net::TcpStream;
use tokio_tungstenite::WebSocketStream;
use tokio_tungstenite::tungstenite::Message;
use tokio_util::codec::Framed;
use tokio_util::either::Either;

/// How bots reach the relay.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Transport {
    Tcp,
    Tls,
    Ws,
    Quic,
}

/// Where and how a bot connects.
#[derive(Clone, Debug)]
pub struct Dial {
    /// The relay's address for the transport (its TCP, WebSocket or QUIC port).
    pub addr: SocketAddr,
    pub transport: Transport,
    /// The trust in the relay's certificate: TLS and QUIC need it; with it, WebSocket is wss.
    pub tls: Option<springlock_net::TlsClient>,
    /// QUIC: datagrams on, each input repeating this many unacknowledged ones; None: the
    /// stream alone.
    pub redundancy: Option<u8>,
}

type Plain = Either<tokio_rustls::client::TlsStream<TcpStream>, TcpStream>;

/// One open connection.
pub enum Wire {
    Stream(Box<Framed<Plain, ClientCodec>>),
    WebSocket {
        ws: Box<WebSocketStream<Plain>>,
        codec: ClientCodec,
        read: BytesMut,
        write: BytesMut,
    },
    Quic(Box<Quic>),
}

/// A QUIC connection (on an endpoint of its own: a socket, as a player's own host has),
/// its stream's halves and its client's state.
pub struct Quic {
    endpoint: quinn::Endpoint,
    conn: quinn::Connection,
    send: quinn::SendStream,
    recv: quinn::RecvStream,
    client: QuicClient,
}

impl Dial {
    /// Connects, for a player of `match_id`; the error says what failed.
    pub async fn connect(&self, match_id: &str) -> Result<Wire, &'static str> {
        match self.transport {
            Transport::Tcp | Transport::Tls => {
                let framed = Framed::new(self.plain().await?, ClientCodec::default());
                Ok(Wire::Stream(Box::new(framed)))
            }
            Transport::Ws => {
                let scheme = if self.tls.is_some() { "wss" } else { "ws" };
                let url = format!("{scheme}://{}/", self.addr);
                let config = tokio_tungstenite::tungstenite::protocol::WebSocketConfig::default()
                    .read_buffer_size(springlock_server::WS_READ_BUFFER);
                let stream = self.plain().await?;
                let upgrade =
                    tokio_tungstenite::client_async_with_config(url, stream, Some(config));
                let (ws, _) = upgrade.await.map_err(|_| "upgrade failed")?;
                Ok(Wire::WebSocket {
                    ws: Box::new(ws),
                    codec: ClientCodec::default(),
                    read: BytesMut::new(),
                    write: BytesMut::new(),
                })
            }
            Transport::Quic => self.quic(match_id).await.map(|q| Wire::Quic(Box::new(q))),
        }
    }

    /// TCP, encrypted if there is a trust (always for `Tls`).
    async fn plain(&self) -> Result<Plain, &'static str> {
        let stream = TcpStream::connect(self.addr)
            .await
            .map_err(|_| "connect failed")?;
        let _ = stream.set_nodelay(true);
        match &self.tls {
            Some(tls) => {
                let connector = tokio_rustls::TlsConnector::from(tls.rustls_config());
                let name = tls.server_name(self.addr.ip());
                let encrypted = connector.connect(name, stream).await;
                Ok(Either::Left(encrypted.map_err(|_| "tls failed")?))
            }
            None if self.transport == Transport::Tls => Err("tls without a pin"),
            None => Ok(Either::Right(stream)),
        }
    }

    async fn quic(&self, match_id: &str) -> Result<Quic, &'static str> {
        let Some(tls) = &self.tls else {
            return Err("quic without a pin");
        };
        let endpoint = client_endpoint().map_err(|_| "no quic socket")?;
        let options = QuicOptions {
            datagrams: self.redundancy.is_some(),
            redundancy: self.redundancy.unwrap_or(0),
            route: Some(springlock_net::route_key(match_id)),
        };
        let config = springlock_net::quic_client_config(tls, options.route)
            .map_err(|_| "quic config failed")?;
        let name = match tls.server_name(self.addr.ip()) {
            rustls::pki_types::ServerName::DnsName(name) => name.as_ref().to_owned(),
            _ => self.addr.ip().to_string(),
        };
        let connecting = endpoint
            .connect_with(config, self.addr, &name)
            .map_err(|_| "connect failed")?;
        let conn = connecting.await.map_err(|_| "quic handshake failed")?;
        let (send, recv) = conn.open_bi().await.map_err(|_| "no quic stream")?;
        Ok(Quic {
            endpoint,
            conn,
            send,
            recv,
            client: QuicClient::new(options),
        })
    }
}

/// A client endpoint on a socket of its own, whose buffers hold a few seconds of a match
/// while the load generator's thread is busy (a full buffer loses a handshake's packets).
fn client_endpoint() -> std::io::Result<quinn::Endpoint> {
    let socket = socket2::Socket::new(socket2::Domain::IPV4, socket2::Type::DGRAM, None)?;
    let _ = socket.set_recv_buffer_size(1 << 20);
    socket.bind(&std::net::SocketAddr::from((std::net::Ipv4Addr::UNSPECIFIED, 0)).into())?;
    let runtime = quinn::default_runtime().ok_or_else(|| std::io::Error::other("no runtime"))?;
    quinn::Endpoint::new(Default::default(), None, socket.into(), runtime)
}

impl Wire {
    /// The relay's next message, or why there is none: "closed" when the connection ended
    /// in order, "unreadable" if it broke the protocol, QUIC's own reason if it was lost.
    pub async fn next(&mut self) -> Result<ServerMsg, &'static str> {
        match self {
            Wire::Stream(wire) => match wire.next().await {
                Some(Ok(msg)) => Ok(msg),
                Some(Err(_)) => Err("unreadable"),
                None => Err("closed"),
            },
            Wire::WebSocket {
                ws, codec, read, ..
            } => loop {
                if let Some(msg) = codec.decode(read).map_err(|_| "unreadable")? {
                    return Ok(msg);
                }
                match ws.next().await {
                    Some(Ok(Message::Binary(bytes))) => read.extend_from_slice(&bytes),
                    Some(Ok(Message::Close(_))) | None => return Err("closed"),
                    Some(Ok(_)) => {}
                    Some(Err(_)) => return Err("unreadable"),
                }
            },
            Wire::Quic(quic) => quic.next().await,
        }
    }

    /// Queues `msg` behind what is queued.
    pub async fn feed(&mut self, msg: ClientMsg) -> Result<(), ()> {
        match self {
            Wire::Stream(wire) => wire.feed(msg).await.map_err(drop),
            Wire::WebSocket { codec, write, .. } => codec.encode(msg, write).map_err(drop),
            Wire::Quic(quic) => {
                let max = quic.conn.max_datagram_size().unwrap_or(0);
                quic.client.set_max_datagram(max);
                quic.client.send(msg).map_err(drop)
            }
        }
    }

    /// Sends `msg` and everything queued before it.
    pub async fn send(&mut self, msg: ClientMsg) -> Result<(), ()> {
        self.feed(msg).await?;
        match self {
            Wire::Stream(wire) => wire.flush().await.map_err(drop),
            Wire::WebSocket { ws, write, .. } => {
                let whole = Message::Binary(write.split().freeze());
                ws.send(whole).await.map_err(drop)
            }
            Wire::Quic(quic) => quic.flush().await.map_err(drop),
        }
    }
}

impl Quic {
    async fn next(&mut self) -> Result<ServerMsg, &'static str> {
        loop {
            if let Some(msg) = self.client.recv().map_err(|_| "unreadable")? {
                return Ok(msg);
            }
            self.client
                .set_max_datagram(self.conn.max_datagram_size().unwrap_or(0));
            self.client.caught_up();
            self.flush().await?;
            tokio::select! {
                chunk = self.recv.read_chunk(64 * 1024, true) => match chunk {
                    Ok(Some(chunk)) => self.client.stream_received(&chunk.bytes),
                    Ok(None) => return Err("closed"),
                    Err(quinn::ReadError::ConnectionLost(e)) => return Err(lost(&e)),
                    Err(_) => return Err("quic stream reset"),
                },
                datagram = self.conn.read_datagram() => match datagram {
                    Ok(datagram) => self.client.datagram_received(&datagram),
                    Err(e) => return Err(lost(&e)),
                },
            }
        }
    }

    /// Writes what the client has to send: the stream's bytes in order, datagrams as they
    /// come (one the connection cannot take now is lost, as on the network).
    async fn flush(&mut self) -> Result<(), &'static str> {
        self.client
            .set_max_datagram(self.conn.max_datagram_size().unwrap_or(0));
        while let Some(out) = self.client.to_send() {
            match out {
                QuicSend::Stream(bytes) => self
                    .send
                    .write_all(&bytes)
                    .await
                    .map_err(|_| "send failed")?,
                QuicSend::Datagram(datagram) => _ = self.conn.send_datagram(datagram),
            }
        }
        Ok(())
    }
}

impl Drop for Quic {
    /// The relay hears the close at once, as it would a TCP reset, and the socket goes
    /// with the endpoint.
    fn drop(&mut self) {
        self.conn.close(0u32.into(), b"");
        self.endpoint.close(0u32.into(), b"");
    }
}

/// Why a QUIC connection was lost, as the bot counts it.
fn lost(e: &quinn::ConnectionError) -> &'static str {
    match e {
        quinn::ConnectionError::ApplicationClosed(_) => "closed",
        quinn::ConnectionError::TimedOut => "quic timed out",
        quinn::ConnectionError::Reset => "quic reset",
        quinn::ConnectionError::ConnectionClosed(_) => "quic closed by the relay",
        quinn::ConnectionError::TransportError(_) => "quic transport error",
        _ => "quic lost",
    }
}
