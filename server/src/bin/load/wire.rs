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
    Stream(Framed<Plain, ClientCodec>),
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
            Transport::Tcp | Transport::Tls => Ok(Wire::Stream(Framed::new(
                self.plain().await?,
                ClientCodec::default(),
            ))),
            Transport::Ws => {
                let scheme = if self.tls.is_some() { "wss" } else { "ws" };
                let url = format!("{scheme}://{}/", self.addr);
                let (ws, _) = tokio_tungstenite::client_async(url, self.plain().await?)
                    .await
                    .map_err(|_| "upgrade failed")?;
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
        let endpoint = quinn::Endpoint::client((std::net::Ipv4Addr::UNSPECIFIED, 0).into())
            .map_err(|_| "no quic socket")?;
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

impl Wire {
    /// The relay's next message; None when the connection ends, an error if it breaks.
    pub async fn next(&mut self) -> Option<Result<ServerMsg, ()>> {
        match self {
            Wire::Stream(wire) => wire.next().await.map(|m| m.map_err(drop)),
            Wire::WebSocket {
                ws, codec, read, ..
            } => loop {
                match codec.decode(read) {
                    Ok(Some(msg)) => return Some(Ok(msg)),
                    Ok(None) => {}
                    Err(_) => return Some(Err(())),
                }
                match ws.next().await? {
                    Ok(Message::Binary(bytes)) => read.extend_from_slice(&bytes),
                    Ok(Message::Close(_)) => return None,
                    Ok(_) => {}
                    Err(_) => return Some(Err(())),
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
            Wire::Quic(quic) => quic.flush().await,
        }
    }
}

impl Quic {
    async fn next(&mut self) -> Option<Result<ServerMsg, ()>> {
        loop {
            match self.client.recv() {
                Ok(Some(msg)) => return Some(Ok(msg)),
                Ok(None) => {}
                Err(_) => return Some(Err(())),
            }
            self.client
                .set_max_datagram(self.conn.max_datagram_size().unwrap_or(0));
            self.client.caught_up();
            if self.flush().await.is_err() {
                return None;
            }
            tokio::select! {
                chunk = self.recv.read_chunk(64 * 1024, true) => match chunk {
                    Ok(Some(chunk)) => self.client.stream_received(&chunk.bytes),
                    Ok(None) => return None,
                    Err(_) => return Some(Err(())),
                },
                datagram = self.conn.read_datagram() => match datagram {
                    Ok(datagram) => self.client.datagram_received(&datagram),
                    Err(_) => return None,
                },
            }
        }
    }

    /// Writes what the client has to send: the stream's bytes in order, datagrams as they
    /// come (one the connection cannot take now is lost, as on the network).
    async fn flush(&mut self) -> Result<(), ()> {
        self.client
            .set_max_datagram(self.conn.max_datagram_size().unwrap_or(0));
        while let Some(out) = self.client.to_send() {
            match out {
                QuicSend::Stream(bytes) => self.send.write_all(&bytes).await.map_err(drop)?,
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
