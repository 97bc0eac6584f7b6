//! QUIC (feature `quic`): the protocol on one QUIC stream, as over TCP, driven by a small
//! thread the transport owns (a single-threaded tokio runtime), so that the game needs no
//! async runtime and nothing it calls blocks.

use super::{MAX_UNSENT, TlsClient, Transport};
use crate::{ClientCodec, ClientMsg, Error, QUIC_ALPN, ServerMsg, Traffic};
use bytes::{Bytes, BytesMut};
use std::io::ErrorKind;
use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;
use tokio::sync::mpsc::error::TryRecvError;
use tokio::sync::mpsc::{Receiver, Sender, UnboundedReceiver, UnboundedSender, unbounded_channel};
use tokio::sync::oneshot;

/// How long a closing transport waits for the relay to acknowledge its last bytes.
const CLOSE_LINGER: Duration = Duration::from_secs(2);

/// Chunks of at most 64 KiB read ahead of a game that does not poll: then the thread stops
/// reading, and QUIC's flow control makes the relay see a slow reader, as over TCP.
const READ_AHEAD: usize = 64;

/// What the connection buffers each way (per stream and in all), about a TCP socket's share.
const WINDOW: u32 = 1 << 20;

/// QUIC to the relay: TLS 1.3 with the trust of a [`TlsClient`] (a pinned fingerprint, or
/// roots), one stream carrying the protocol. A lost packet costs about a round trip, where
/// TCP may wait out its retransmission timeout. Its thread ends when the transport is
/// dropped.
pub struct QuicTransport {
    codec: ClientCodec,
    read: BytesMut,
    /// Encoded messages, to the thread.
    outgoing: UnboundedSender<Bytes>,
    /// What the relay sent (or why the connection ended), from the thread.
    incoming: Receiver<Result<Bytes, Error>>,
    /// Bytes handed to the thread and not yet written to the stream.
    unsent: Arc<AtomicUsize>,
    /// Why the connection ended, once it has.
    ended: Option<(ErrorKind, String, bool)>,
    /// Dropped with the transport: tells the thread to stop even while a write is blocked.
    _alive: oneshot::Sender<()>,
}

impl QuicTransport {
    /// Starts connecting to the relay's QUIC endpoint at `addr` and returns at once; the
    /// connection completes (or fails, as an error of `try_recv`) in the transport's thread.
    pub fn connect(addr: SocketAddr, tls: &TlsClient) -> Result<Self, Error> {
        let mut crypto = (*tls.rustls_config()).clone();
        crypto.alpn_protocols = vec![QUIC_ALPN.to_vec()];
        let crypto = quinn::crypto::rustls::QuicClientConfig::try_from(crypto)
            .map_err(|e| Error::Tls(e.to_string()))?;
        let mut config = quinn::ClientConfig::new(Arc::new(crypto));
        let mut transport = quinn::TransportConfig::default();
        transport
            .keep_alive_interval(Some(Duration::from_secs(5)))
            .max_concurrent_bidi_streams(0u32.into())
            .max_concurrent_uni_streams(0u32.into())
            .stream_receive_window(WINDOW.into())
            .receive_window(WINDOW.into())
            .send_window(u64::from(WINDOW));
        config.transport_config(Arc::new(transport));
        let name = match tls.server_name(addr.ip()) {
            rustls::pki_types::ServerName::DnsName(name) => name.as_ref().to_owned(),
            _ => addr.ip().to_string(),
        };
        let (outgoing, to_send) = unbounded_channel();
        let (received, incoming) = tokio::sync::mpsc::channel(READ_AHEAD);
        let (alive, dropped) = oneshot::channel();
        let unsent = Arc::new(AtomicUsize::new(0));
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()?;
        let link = Link {
            to_send,
            received,
            unsent: unsent.clone(),
        };
        std::thread::Builder::new()
            .name("springlock-quic".into())
            .spawn(move || runtime.block_on(link.run(addr, name, config, dropped)))?;
        Ok(Self {
            codec: ClientCodec::default(),
            read: BytesMut::new(),
            outgoing,
            incoming,
            unsent,
            ended: None,
            _alive: alive,
        })
    }

    fn ended_error(&self) -> Option<Error> {
        let (kind, why, tls) = self.ended.as_ref()?;
        Some(match tls {
            true => Error::Tls(why.clone()),
            false => Error::Io(std::io::Error::new(*kind, why.clone())),
        })
    }
}

impl Transport for QuicTransport {
    fn send(&mut self, msg: ClientMsg) -> Result<(), Error> {
        if let Some(e) = self.ended_error() {
            return Err(e);
        }
        let mut bytes = BytesMut::new();
        self.codec.encode(msg, &mut bytes)?;
        let queued = self.unsent.fetch_add(bytes.len(), Ordering::Relaxed) + bytes.len();
        if self.outgoing.send(bytes.freeze()).is_err() {
            return Err(Error::Io(ErrorKind::NotConnected.into()));
        }
        if queued > MAX_UNSENT {
            return Err(Error::Io(std::io::Error::other("the relay is not reading")));
        }
        Ok(())
    }

    /// What the relay sent, in order; once the connection has ended, what arrived before is
    /// read before the end is returned.
    fn try_recv(&mut self) -> Result<Option<ServerMsg>, Error> {
        loop {
            if let Some(msg) = self.codec.decode(&mut self.read)? {
                return Ok(Some(msg));
            }
            if let Some(e) = self.ended_error() {
                return Err(e);
            }
            match self.incoming.try_recv() {
                Ok(Ok(chunk)) => self.read.extend_from_slice(&chunk),
                Ok(Err(e)) => {
                    self.ended = Some(match &e {
                        Error::Tls(why) => (ErrorKind::InvalidData, why.clone(), true),
                        Error::Io(io) => (io.kind(), io.to_string(), false),
                        e => (ErrorKind::ConnectionAborted, e.to_string(), false),
                    });
                }
                Err(TryRecvError::Empty) => return Ok(None),
                Err(TryRecvError::Disconnected) => {
                    let why = "the QUIC thread ended".to_owned();
                    self.ended = Some((ErrorKind::NotConnected, why, false));
                }
            }
        }
    }

    fn traffic(&self) -> Traffic {
        self.codec.traffic()
    }
}

/// The thread's side: the connection and its stream.
struct Link {
    to_send: UnboundedReceiver<Bytes>,
    received: Sender<Result<Bytes, Error>>,
    unsent: Arc<AtomicUsize>,
}

impl Link {
    async fn run(
        self,
        addr: SocketAddr,
        name: String,
        config: quinn::ClientConfig,
        mut dropped: oneshot::Receiver<()>,
    ) {
        // The endpoint lives as long as its one connection. A relay that never answers is
        // given up on when the transport is dropped.
        let opened = tokio::select! {
            opened = self.open(addr, &name, config) => opened,
            _ = &mut dropped => return,
        };
        let (endpoint, conn, mut send, mut recv) = match opened {
            Ok(opened) => opened,
            Err(e) => {
                let _ = self.received.send(Err(e)).await;
                return;
            }
        };
        // Writing and reading go on side by side, so that a relay slow to read never stops
        // this side reading what it sends.
        let unsent = self.unsent.clone();
        let mut to_send = self.to_send;
        let write = async move {
            while let Some(bytes) = to_send.recv().await {
                // A write the relay does not take is abandoned once the transport is gone.
                let written = tokio::select! {
                    biased;
                    written = send.write_all(&bytes) => written,
                    _ = &mut dropped => return,
                };
                unsent.fetch_sub(bytes.len(), Ordering::Relaxed);
                if written.is_err() {
                    return;
                }
            }
            // The transport was dropped: say goodbye once the relay has what was sent.
            let _ = send.finish();
            let _ = tokio::time::timeout(CLOSE_LINGER, send.stopped()).await;
        };
        let received = self.received;
        let read = async move {
            loop {
                match recv.read_chunk(64 * 1024, true).await {
                    Ok(Some(chunk)) => {
                        if received.send(Ok(chunk.bytes)).await.is_err() {
                            return;
                        }
                    }
                    Ok(None) => {
                        let eof = Error::Io(ErrorKind::UnexpectedEof.into());
                        let _ = received.send(Err(eof)).await;
                        return;
                    }
                    Err(e) => {
                        let _ = received.send(Err(read_error(e))).await;
                        return;
                    }
                }
            }
        };
        // Once the transport is gone and the goodbye acknowledged, what the relay still sends
        // is nobody's: stop after a moment even if it never closes.
        let write = async move {
            write.await;
            tokio::time::sleep(CLOSE_LINGER).await;
        };
        tokio::select! {
            () = write => {}
            () = read => {}
        }
        // The close itself must reach the relay before the runtime ends with this thread.
        conn.close(0u32.into(), b"");
        let _ = tokio::time::timeout(CLOSE_LINGER, endpoint.wait_idle()).await;
    }

    async fn open(
        &self,
        addr: SocketAddr,
        name: &str,
        config: quinn::ClientConfig,
    ) -> Result<Opened, Error> {
        let bind: SocketAddr = match addr {
            SocketAddr::V4(_) => (std::net::Ipv4Addr::UNSPECIFIED, 0).into(),
            SocketAddr::V6(_) => (std::net::Ipv6Addr::UNSPECIFIED, 0).into(),
        };
        let endpoint = quinn::Endpoint::client(bind)?;
        let connecting = endpoint
            .connect_with(config, addr, name)
            .map_err(|e| Error::Io(std::io::Error::other(e)))?;
        let conn = connecting.await.map_err(connection_error)?;
        let (send, recv) = conn.open_bi().await.map_err(connection_error)?;
        Ok((endpoint, conn, send, recv))
    }
}

/// An open connection: its endpoint, itself, and its stream's two halves.
type Opened = (
    quinn::Endpoint,
    quinn::Connection,
    quinn::SendStream,
    quinn::RecvStream,
);

/// A connection's end as the transport reports it: [`Error::Tls`] if the handshake's
/// cryptography refused, on either side (a certificate, say), else an I/O error naming
/// QUIC's reason.
fn connection_error(e: quinn::ConnectionError) -> Error {
    // QUIC carries TLS alerts as the transport error codes 0x100 to 0x1ff.
    let tls = |code: quinn::TransportErrorCode| (0x100..0x200).contains(&u64::from(code));
    let kind = match &e {
        quinn::ConnectionError::TransportError(t) if tls(t.code) => {
            return Error::Tls(t.to_string());
        }
        quinn::ConnectionError::ConnectionClosed(c) if tls(c.error_code) => {
            return Error::Tls(c.to_string());
        }
        quinn::ConnectionError::TimedOut => ErrorKind::TimedOut,
        quinn::ConnectionError::Reset => ErrorKind::ConnectionReset,
        _ => ErrorKind::ConnectionAborted,
    };
    Error::Io(std::io::Error::new(kind, e))
}

fn read_error(e: quinn::ReadError) -> Error {
    match e {
        quinn::ReadError::ConnectionLost(e) => connection_error(e),
        e => Error::Io(std::io::Error::new(ErrorKind::ConnectionAborted, e)),
    }
}
