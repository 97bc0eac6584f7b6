//! TCP on a non-blocking std socket, with TLS over it if asked (feature `tls`): no async
//! runtime in the game.

use super::{MAX_UNSENT, Transport};
use crate::{ClientCodec, ClientMsg, Error, ServerMsg, Traffic};
use bytes::BytesMut;
use socket2::{Domain, Protocol, Socket, TcpKeepalive, Type};
use std::io::{ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpStream};

/// TCP on a non-blocking std socket: no runtime needed, and nothing blocks, connecting
/// included. What is sent before the connection is up waits in the transport.
pub struct TcpTransport {
    pipe: Pipe,
    connected: bool,
    codec: ClientCodec,
    read: BytesMut,
    unsent: BytesMut,
    /// Why writing failed, once it has: nothing more is written, and reading goes on until
    /// what the relay sent before it closed (its `MatchEnded`, say) has been read.
    write_failed: Option<(ErrorKind, String)>,
}

/// TCP keepalive, as both ends set it: probes after 10 s without traffic, 2 s apart where
/// the platform lets that be said. It keeps NAT mappings open and lets the kernel find a dead
/// peer at last; a session's silence timer ([`crate::DEFAULT_SILENCE_TIMEOUT`]) finds one
/// sooner.
pub fn tcp_keepalive() -> TcpKeepalive {
    let keepalive = TcpKeepalive::new().with_time(std::time::Duration::from_secs(10));
    #[cfg(any(
        target_os = "android",
        target_os = "freebsd",
        target_os = "ios",
        target_os = "linux",
        target_os = "macos",
        target_os = "windows"
    ))]
    let keepalive = keepalive.with_interval(std::time::Duration::from_secs(2));
    keepalive
}

impl TcpTransport {
    /// Starts connecting to `addr` and returns at once; the connection completes (or fails,
    /// as an error of `send` or `try_recv`) while the session is polled. Resolving a host
    /// name blocks, so it is the caller's: `"host:port".to_socket_addrs()` off the game loop.
    pub fn connect(addr: SocketAddr) -> Result<Self, Error> {
        let socket = Socket::new(Domain::for_address(addr), Type::STREAM, Some(Protocol::TCP))?;
        socket.set_nonblocking(true)?;
        socket.set_tcp_nodelay(true)?;
        socket.set_tcp_keepalive(&tcp_keepalive())?;
        match socket.connect(&addr.into()) {
            Ok(()) => {}
            Err(e) if in_progress(&e) => {}
            Err(e) => return Err(e.into()),
        }
        Ok(Self {
            pipe: Pipe {
                stream: socket.into(),
                #[cfg(feature = "tls")]
                tls: None,
            },
            connected: false,
            codec: ClientCodec::default(),
            read: BytesMut::new(),
            unsent: BytesMut::new(),
            write_failed: None,
        })
    }

    /// As [`TcpTransport::connect`], with TLS over the connection, trusting the relay as
    /// `tls` says. The handshake advances as the session polls (`try_recv`), which is also
    /// where a refused certificate shows, as [`Error::Tls`]. The traffic counted is the
    /// protocol's, before encryption (TLS 1.3 adds 22 bytes to each record).
    #[cfg(feature = "tls")]
    pub fn connect_tls(addr: SocketAddr, tls: &super::TlsClient) -> Result<Self, Error> {
        let mut transport = Self::connect(addr)?;
        transport.pipe.tls = Some(Box::new(tls.connection(addr.ip())?));
        Ok(transport)
    }

    /// Whether the connection is up; an error if connecting failed.
    fn check_connected(&mut self) -> Result<bool, Error> {
        if !self.connected {
            if let Some(e) = self.pipe.stream.take_error()? {
                return Err(e.into());
            }
            match self.pipe.stream.peer_addr() {
                Ok(_) => self.connected = true,
                Err(e) if e.kind() == ErrorKind::NotConnected => {}
                Err(e) => return Err(e.into()),
            }
        }
        Ok(self.connected)
    }

    /// Writes what is queued, as far as the socket takes it. A write error stops writing
    /// for good and is returned by every later call.
    fn flush(&mut self) -> Result<(), Error> {
        if let Some(e) = self.write_error() {
            return Err(e);
        }
        if !self.check_connected()? {
            return Ok(());
        }
        while !self.unsent.is_empty() {
            match self.pipe.write(&self.unsent) {
                Ok(0) => return Err(self.fail_writing(ErrorKind::WriteZero.into())),
                Ok(n) => drop(self.unsent.split_to(n)),
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => return Err(self.fail_writing(e)),
            }
        }
        match self.pipe.send_pending() {
            Ok(()) => Ok(()),
            Err(e) => Err(self.fail_writing(e)),
        }
    }

    fn fail_writing(&mut self, e: std::io::Error) -> Error {
        self.unsent.clear();
        self.write_failed = Some((e.kind(), e.to_string()));
        self.pipe.error(e)
    }

    fn write_error(&self) -> Option<Error> {
        let (kind, why) = self.write_failed.as_ref()?;
        Some(Error::Io(std::io::Error::new(*kind, why.clone())))
    }
}

impl Transport for TcpTransport {
    fn send(&mut self, msg: ClientMsg) -> Result<(), Error> {
        if let Some(e) = self.write_error() {
            return Err(e);
        }
        self.codec.encode(msg, &mut self.unsent)?;
        self.flush()?;
        if self.unsent.len() > MAX_UNSENT {
            return Err(Error::Io(std::io::Error::other("the relay is not reading")));
        }
        Ok(())
    }

    /// What the relay sent, in order. Once writing has failed, what is still to be read is
    /// read before the write error is returned.
    fn try_recv(&mut self) -> Result<Option<ServerMsg>, Error> {
        let flushed = self.flush();
        if !self.connected {
            return flushed.map(|()| None);
        }
        if let Some(msg) = self.codec.decode(&mut self.read)? {
            return Ok(Some(msg));
        }
        let mut chunk = [0u8; 16 * 1024];
        loop {
            match self.pipe.read(&mut chunk) {
                Ok(0) => return Err(Error::Io(ErrorKind::UnexpectedEof.into())),
                Ok(n) => {
                    self.read.extend_from_slice(&chunk[..n]);
                    if let Some(msg) = self.codec.decode(&mut self.read)? {
                        return Ok(Some(msg));
                    }
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock => return flushed.map(|()| None),
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => return Err(self.pipe.error(e)),
            }
        }
    }

    fn traffic(&self) -> Traffic {
        self.codec.traffic()
    }
}

/// Dropped, a TLS connection says goodbye (close_notify), as far as the socket takes it.
impl Drop for TcpTransport {
    fn drop(&mut self) {
        self.pipe.close();
    }
}

/// The socket, and the TLS connection over it if there is one.
struct Pipe {
    stream: TcpStream,
    #[cfg(feature = "tls")]
    tls: Option<Box<rustls::ClientConnection>>,
}

impl Pipe {
    /// Writes some of `buf`, as a socket's `write`.
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        #[cfg(feature = "tls")]
        if let Some(tls) = &mut self.tls {
            return super::tls::write(tls, &mut self.stream, buf);
        }
        self.stream.write(buf)
    }

    /// Reads into `buf`, as a socket's `read`.
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        #[cfg(feature = "tls")]
        if let Some(tls) = &mut self.tls {
            return super::tls::read(tls, &mut self.stream, buf);
        }
        self.stream.read(buf)
    }

    /// Sends what TLS has ready to send even when no message is (its handshake).
    fn send_pending(&mut self) -> std::io::Result<()> {
        #[cfg(feature = "tls")]
        if let Some(tls) = &mut self.tls {
            return super::tls::send_records(tls, &mut self.stream);
        }
        Ok(())
    }

    /// Ends TLS cleanly, if there is TLS.
    fn close(&mut self) {
        #[cfg(feature = "tls")]
        if let Some(tls) = &mut self.tls {
            tls.send_close_notify();
            let _ = super::tls::send_records(tls, &mut self.stream);
        }
    }

    /// The transport's error for a failed read or write.
    fn error(&self, e: std::io::Error) -> Error {
        #[cfg(feature = "tls")]
        if self.tls.is_some() {
            return super::tls::error(e);
        }
        Error::Io(e)
    }
}

/// Whether a non-blocking connect's error only says "under way" (`EINPROGRESS` on Unix,
/// which std's stable `ErrorKind` does not name yet; `WouldBlock` on Windows).
fn in_progress(e: &std::io::Error) -> bool {
    #[cfg(unix)]
    let started = e.raw_os_error() == Some(libc::EINPROGRESS);
    #[cfg(not(unix))]
    let started = false;
    started || e.kind() == ErrorKind::WouldBlock
}
