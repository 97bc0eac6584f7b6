//! TCP on a non-blocking std socket: no async runtime in the game.

use super::Transport;
use crate::{ClientCodec, ClientMsg, Error, ServerMsg, Traffic};
use bytes::BytesMut;
use std::io::{ErrorKind, Read, Write};

/// Most bytes a TCP transport buffers for a relay that does not read: room for the largest
/// snapshot (a checkpoint upload queues whole) and a few megabytes of messages behind it.
const MAX_UNSENT: usize = springlock_sim::MAX_SNAPSHOT_BYTES + (4 << 20);

/// TCP on a non-blocking std socket: no runtime needed, nothing blocks once connected.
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

    fn traffic(&self) -> Traffic {
        self.codec.traffic()
    }
}
