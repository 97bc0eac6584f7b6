//! QUIC (feature `quic`): the protocol on one QUIC stream, as over TCP, with inputs and
//! frames as datagrams beside it (see [`crate::datagram`]), driven by a small thread the
//! transport owns (a single-threaded tokio runtime), so that the game needs no async runtime
//! and nothing it calls blocks.

use super::quic_client::{QuicClient, QuicOptions, QuicSend};
use super::{MAX_UNSENT, TlsClient, Transport};
use crate::{ClientMsg, Error, ServerMsg, Traffic};
use bytes::Bytes;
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

/// QUIC to the relay: TLS 1.3 with the trust of a [`TlsClient`] (a pinned fingerprint, or
/// roots), one stream carrying the protocol, and (with [`QuicOptions::datagrams`]) inputs and
/// frames as datagrams, each repeating what the other end has not acknowledged: a lost
/// datagram costs a tick's wait at most while the next arrives, where a lost packet on a
/// stream costs about a round trip, and on TCP perhaps its retransmission timeout. Its thread
/// ends when the transport is dropped.
///
/// Datagrams start once the stream has brought the welcome and a first frame: the transport
/// acknowledges it by datagram, and the relay sends frames that way from then on; inputs go
/// that way once a frame has come by datagram, each for a later tick than the last (the
/// hash an input carries goes on the stream, as a one-hash `Hashes`). An input is never
/// sent both ways, so one whose every copy is lost is lost (the relay's frame goes out
/// without it, the same for every peer); a frame whose datagrams are lost comes again on
/// the stream.
pub struct QuicTransport {
    client: QuicClient,
    /// Encoded messages, to the thread.
    outgoing: UnboundedSender<QuicSend>,
    /// What the relay sent (or why the connection ended), from the thread.
    incoming: Receiver<Result<Incoming, Error>>,
    /// Bytes handed to the thread and not yet written to the stream.
    unsent: Arc<AtomicUsize>,
    /// The largest datagram the connection takes now (0: none), as the thread last saw it.
    max_datagram: Arc<AtomicUsize>,
    /// Why the connection ended, once it has.
    ended: Option<(ErrorKind, String, bool)>,
    /// Dropped with the transport: tells the thread to stop even while a write is blocked.
    _alive: oneshot::Sender<()>,
}

/// From the thread to the transport.
enum Incoming {
    Stream(Bytes),
    Datagram(Bytes),
}

impl QuicTransport {
    /// Starts connecting to the relay's QUIC endpoint at `addr` and returns at once; the
    /// connection completes (or fails, as an error of `try_recv`) in the transport's thread.
    pub fn connect(addr: SocketAddr, tls: &TlsClient) -> Result<Self, Error> {
        Self::connect_with(addr, tls, QuicOptions::default())
    }

    /// [`QuicTransport::connect`], with datagrams as `options` say.
    pub fn connect_with(
        addr: SocketAddr,
        tls: &TlsClient,
        options: QuicOptions,
    ) -> Result<Self, Error> {
        let config = super::quic_client_config(tls, options.route)?;
        let name = match tls.server_name(addr.ip()) {
            rustls::pki_types::ServerName::DnsName(name) => name.as_ref().to_owned(),
            _ => addr.ip().to_string(),
        };
        let (outgoing, to_send) = unbounded_channel();
        let (received, incoming) = tokio::sync::mpsc::channel(READ_AHEAD);
        let (alive, dropped) = oneshot::channel();
        let unsent = Arc::new(AtomicUsize::new(0));
        let max_datagram = Arc::new(AtomicUsize::new(0));
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()?;
        let link = Link {
            to_send,
            received,
            unsent: unsent.clone(),
            max_datagram: max_datagram.clone(),
        };
        std::thread::Builder::new()
            .name("springlock-quic".into())
            .spawn(move || runtime.block_on(link.run(addr, name, config, dropped)))?;
        Ok(Self {
            client: QuicClient::new(options),
            outgoing,
            incoming,
            unsent,
            max_datagram,
            ended: None,
            _alive: alive,
        })
    }

    /// Hands what the client has to send to the thread.
    fn hand_over(&mut self) -> Result<(), Error> {
        while let Some(out) = self.client.to_send() {
            if let QuicSend::Stream(bytes) = &out {
                let queued = self.unsent.fetch_add(bytes.len(), Ordering::Relaxed) + bytes.len();
                if queued > MAX_UNSENT {
                    return Err(Error::Io(std::io::Error::other("the relay is not reading")));
                }
            }
            if self.outgoing.send(out).is_err() {
                return Err(Error::Io(ErrorKind::NotConnected.into()));
            }
        }
        Ok(())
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
        self.client
            .set_max_datagram(self.max_datagram.load(Ordering::Relaxed));
        self.client.send(msg)?;
        self.hand_over()
    }

    /// What the relay sent, in order (frames in tick order, whichever way they came); once
    /// the connection has ended, what arrived before is read before the end is returned.
    fn try_recv(&mut self) -> Result<Option<ServerMsg>, Error> {
        loop {
            if let Some(msg) = self.client.recv()? {
                return Ok(Some(msg));
            }
            if let Some(e) = self.ended_error() {
                return Err(e);
            }
            match self.incoming.try_recv() {
                Ok(Ok(Incoming::Stream(chunk))) => self.client.stream_received(&chunk),
                Ok(Ok(Incoming::Datagram(datagram))) => self.client.datagram_received(&datagram),
                Ok(Err(e)) => {
                    self.ended = Some(match &e {
                        Error::Tls(why) => (ErrorKind::InvalidData, why.clone(), true),
                        Error::Io(io) => (io.kind(), io.to_string(), false),
                        e => (ErrorKind::ConnectionAborted, e.to_string(), false),
                    });
                }
                Err(TryRecvError::Empty) => {
                    self.client
                        .set_max_datagram(self.max_datagram.load(Ordering::Relaxed));
                    self.client.caught_up();
                    self.hand_over()?;
                    return Ok(None);
                }
                Err(TryRecvError::Disconnected) => {
                    let why = "the QUIC thread ended".to_owned();
                    self.ended = Some((ErrorKind::NotConnected, why, false));
                }
            }
        }
    }

    fn traffic(&self) -> Traffic {
        self.client.traffic()
    }
}

/// The thread's side: the connection and its stream.
struct Link {
    to_send: UnboundedReceiver<QuicSend>,
    received: Sender<Result<Incoming, Error>>,
    unsent: Arc<AtomicUsize>,
    max_datagram: Arc<AtomicUsize>,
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
        let max_datagram = self.max_datagram;
        let datagram_size = |conn: &quinn::Connection| conn.max_datagram_size().unwrap_or(0);
        max_datagram.store(datagram_size(&conn), Ordering::Relaxed);
        let mut to_send = self.to_send;
        let datagram_conn = conn.clone();
        let write = async move {
            while let Some(out) = to_send.recv().await {
                let bytes = match out {
                    QuicSend::Stream(bytes) => bytes,
                    QuicSend::Datagram(datagram) => {
                        // Too large now (the path's size shrank), or the buffer full: lost.
                        let _ = datagram_conn.send_datagram(datagram);
                        max_datagram.store(datagram_size(&datagram_conn), Ordering::Relaxed);
                        continue;
                    }
                };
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
        let datagrams = received.clone();
        let datagram_conn = conn.clone();
        let read_datagrams = async move {
            // A game that does not poll loses datagrams, not the stream's bytes; their
            // end (the connection's) is the stream's to report.
            while let Ok(datagram) = datagram_conn.read_datagram().await {
                let _ = datagrams.try_send(Ok(Incoming::Datagram(datagram)));
            }
            std::future::pending::<()>().await;
        };
        let read = async move {
            loop {
                match recv.read_chunk(64 * 1024, true).await {
                    Ok(Some(chunk)) => {
                        let chunk = Incoming::Stream(chunk.bytes);
                        if received.send(Ok(chunk)).await.is_err() {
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
            () = read_datagrams => {}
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
