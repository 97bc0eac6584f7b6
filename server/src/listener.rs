//! Where connections come from: TCP, or in-memory streams for a harness on a paused clock.
//!
//! A connection's socket moves from the listener's runtime to its match's shard once its
//! hello is read; a TCP socket is taken off one runtime's reactor and put on the other's, an
//! in-memory stream just moves.

use std::future::Future;
use std::net::SocketAddr;
use tokio::io::{AsyncRead, AsyncWrite, DuplexStream};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::mpsc;

/// A connection's byte stream.
pub trait Socket: AsyncRead + AsyncWrite + Send + Unpin + Sized + 'static {
    /// The socket between runtimes.
    type Moving: Send + Unpin + 'static;
    /// Takes the socket off this runtime.
    fn detach(self) -> std::io::Result<Self::Moving>;
    /// Puts it on the current runtime.
    fn attach(moving: Self::Moving) -> std::io::Result<Self>;
}

/// A source of connections.
pub trait Listener: Send {
    /// The connections' streams.
    type Socket: Socket;
    /// The next connection, and where it is from if that is known.
    fn accept(
        &mut self,
    ) -> impl Future<Output = std::io::Result<(Self::Socket, Option<SocketAddr>)>> + Send;
    /// Where it listens, if on a network.
    fn local_addr(&self) -> Option<SocketAddr>;
}

impl Socket for TcpStream {
    type Moving = std::net::TcpStream;
    fn detach(self) -> std::io::Result<Self::Moving> {
        self.into_std()
    }
    fn attach(moving: Self::Moving) -> std::io::Result<Self> {
        TcpStream::from_std(moving)
    }
}

impl Listener for TcpListener {
    type Socket = TcpStream;
    async fn accept(&mut self) -> std::io::Result<(TcpStream, Option<SocketAddr>)> {
        let (stream, peer) = TcpListener::accept(self).await?;
        tune(&stream);
        Ok((stream, Some(peer)))
    }
    fn local_addr(&self) -> Option<SocketAddr> {
        TcpListener::local_addr(self).ok()
    }
}

impl Socket for DuplexStream {
    type Moving = Self;
    fn detach(self) -> std::io::Result<Self> {
        Ok(self)
    }
    fn attach(moving: Self) -> std::io::Result<Self> {
        Ok(moving)
    }
}

/// In-memory connections: each stream sent on the channel is the relay's end of one. Once
/// every sender is gone, no more connections come (and the server waits for its shutdown).
impl Listener for mpsc::UnboundedReceiver<DuplexStream> {
    type Socket = DuplexStream;
    async fn accept(&mut self) -> std::io::Result<(DuplexStream, Option<SocketAddr>)> {
        match self.recv().await {
            Some(stream) => Ok((stream, None)),
            None => std::future::pending().await,
        }
    }
    fn local_addr(&self) -> Option<SocketAddr> {
        None
    }
}

/// What every accepted TCP stream is set to: no delay (frames are small and urgent), and
/// keepalive as clients set it ([`springlock_net::tcp_keepalive`]).
pub(crate) fn tune(stream: &TcpStream) {
    let _ = stream.set_nodelay(true);
    let keepalive = springlock_net::tcp_keepalive();
    let _ = socket2::SockRef::from(stream).set_tcp_keepalive(&keepalive);
}
