//! How a session reaches the relay: any byte pipe behind [`Transport`], polled without
//! blocking so it fits a game's own loop.

use crate::{ClientCodec, ClientMsg, Error, ServerMsg};
use bytes::BytesMut;
use std::collections::VecDeque;
use std::io::{ErrorKind, Read, Write};
use std::sync::mpsc;
use tokio_util::codec::{Decoder, Encoder};

/// A message pipe to the relay. Neither call may block.
pub trait Transport: Send {
    /// Queues a message for sending.
    fn send(&mut self, msg: ClientMsg) -> Result<(), Error>;
    /// The next message received, if one is complete; an error means the pipe is gone.
    fn try_recv(&mut self) -> Result<Option<ServerMsg>, Error>;
}

/// Most bytes a TCP transport buffers for a peer that does not read.
const MAX_UNSENT: usize = 4 << 20;

/// TCP on a non-blocking std socket: no runtime needed, nothing blocks.
pub struct TcpTransport {
    stream: std::net::TcpStream,
    codec: ClientCodec,
    read: BytesMut,
    unsent: BytesMut,
}

impl TcpTransport {
    /// Connects (this call blocks until connected), then switches to non-blocking.
    pub fn connect(addr: impl std::net::ToSocketAddrs) -> Result<Self, Error> {
        let stream = std::net::TcpStream::connect(addr)?;
        stream.set_nodelay(true)?;
        stream.set_nonblocking(true)?;
        Ok(Self {
            stream,
            codec: ClientCodec::default(),
            read: BytesMut::new(),
            unsent: BytesMut::new(),
        })
    }

    fn flush(&mut self) -> Result<(), Error> {
        while !self.unsent.is_empty() {
            match self.stream.write(&self.unsent) {
                Ok(0) => return Err(Error::Io(ErrorKind::WriteZero.into())),
                Ok(n) => drop(self.unsent.split_to(n)),
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => return Err(e.into()),
            }
        }
        Ok(())
    }
}

impl Transport for TcpTransport {
    fn send(&mut self, msg: ClientMsg) -> Result<(), Error> {
        self.codec.encode(msg, &mut self.unsent)?;
        self.flush()?;
        if self.unsent.len() > MAX_UNSENT {
            return Err(Error::Io(std::io::Error::other("the relay is not reading")));
        }
        Ok(())
    }

    fn try_recv(&mut self) -> Result<Option<ServerMsg>, Error> {
        self.flush()?;
        if let Some(msg) = self.codec.decode(&mut self.read)? {
            return Ok(Some(msg));
        }
        let mut chunk = [0u8; 16 * 1024];
        loop {
            match self.stream.read(&mut chunk) {
                Ok(0) => return Err(Error::Io(ErrorKind::UnexpectedEof.into())),
                Ok(n) => {
                    self.read.extend_from_slice(&chunk[..n]);
                    if let Some(msg) = self.codec.decode(&mut self.read)? {
                        return Ok(Some(msg));
                    }
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock => return Ok(None),
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => return Err(e.into()),
            }
        }
    }
}

/// An in-memory transport, with the far end in the test's hands.
pub struct MemoryTransport {
    to_relay: mpsc::Sender<ClientMsg>,
    from_relay: mpsc::Receiver<ServerMsg>,
}

/// The relay's end of a [`MemoryTransport`].
pub struct MemoryRelay {
    /// What the client sent.
    pub from_client: mpsc::Receiver<ClientMsg>,
    /// Where to put what the client should receive.
    pub to_client: mpsc::Sender<ServerMsg>,
}

impl MemoryTransport {
    /// A connected pair.
    pub fn pair() -> (Self, MemoryRelay) {
        let (to_relay, from_client) = mpsc::channel();
        let (to_client, from_relay) = mpsc::channel();
        (
            Self {
                to_relay,
                from_relay,
            },
            MemoryRelay {
                from_client,
                to_client,
            },
        )
    }
}

impl MemoryRelay {
    /// Everything the client has sent so far.
    pub fn drain(&self) -> VecDeque<ClientMsg> {
        self.from_client.try_iter().collect()
    }
}

impl Transport for MemoryTransport {
    fn send(&mut self, msg: ClientMsg) -> Result<(), Error> {
        self.to_relay
            .send(msg)
            .map_err(|_| Error::Io(ErrorKind::BrokenPipe.into()))
    }
    fn try_recv(&mut self) -> Result<Option<ServerMsg>, Error> {
        match self.from_relay.try_recv() {
            Ok(msg) => Ok(Some(msg)),
            Err(mpsc::TryRecvError::Empty) => Ok(None),
            Err(mpsc::TryRecvError::Disconnected) => Err(Error::Io(ErrorKind::BrokenPipe.into())),
        }
    }
}
