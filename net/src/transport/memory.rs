//! An in-memory transport, with the relay's end in a test's hands.

use super::Transport;
use crate::{ClientMsg, Error, ServerMsg, Traffic, encoded_len};
use std::collections::VecDeque;
use std::io::ErrorKind;
use std::sync::mpsc;

/// A client end whose messages go to a [`MemoryRelay`] instead of a socket.
pub struct MemoryTransport {
    to_relay: mpsc::Sender<ClientMsg>,
    from_relay: mpsc::Receiver<ServerMsg>,
    traffic: Traffic,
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
        let client = Self {
            to_relay,
            from_relay,
            traffic: Traffic::default(),
        };
        let relay = MemoryRelay {
            from_client,
            to_client,
        };
        (client, relay)
    }
}

impl MemoryRelay {
    /// What the client has sent since the last drain, oldest first.
    pub fn drain(&self) -> VecDeque<ClientMsg> {
        self.from_client.try_iter().collect()
    }
}

impl Transport for MemoryTransport {
    fn send(&mut self, msg: ClientMsg) -> Result<(), Error> {
        self.traffic.sent += encoded_len(&msg) as u64;
        self.to_relay
            .send(msg)
            .map_err(|_| Error::Io(ErrorKind::BrokenPipe.into()))
    }

    fn try_recv(&mut self) -> Result<Option<ServerMsg>, Error> {
        match self.from_relay.try_recv() {
            Ok(msg) => {
                self.traffic.received += encoded_len(&msg) as u64;
                Ok(Some(msg))
            }
            Err(mpsc::TryRecvError::Empty) => Ok(None),
            Err(mpsc::TryRecvError::Disconnected) => Err(Error::Io(ErrorKind::BrokenPipe.into())),
        }
    }

    fn traffic(&self) -> Traffic {
        self.traffic
    }
}
