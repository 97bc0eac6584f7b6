//! QuicClient: what a springlock QUIC client decides, without its I/O. It reads the stream's
//! bytes and the datagrams its driver hands it, gives back the relay's messages (frames in
//! tick order, each once, whichever way it came), and turns each message to send into bytes
//! for the stream or a datagram. [`QuicTransport`](super::QuicTransport) drives one from
//! its thread; an async client (the relay's load generator) drives one itself.

use super::frame_order::FrameOrder;
use crate::datagram::{
    DEFAULT_REDUNDANCY, DatagramHeader, MAX_HEADER, decode_datagram, encode_datagram,
};
use crate::unacked::Unacked;
use crate::{ClientCodec, ClientMsg, Error, PlayerId, ServerMsg, Tick, Traffic};
use bytes::{Bytes, BytesMut};
use std::collections::VecDeque;
use web_time::Instant;

/// The most inputs kept for repeating: an input older than this behind the newest is late
/// for its tick, and its acknowledgement could not name it.
const MAX_UNACKED_INPUTS: u64 = 64;

/// How a [`QuicTransport`](super::QuicTransport) (or a [`QuicClient`]) uses datagrams.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct QuicOptions {
    /// Inputs and frames as datagrams beside the stream (the default); false keeps
    /// everything on the stream.
    pub datagrams: bool,
    /// How many earlier unacknowledged inputs each input datagram repeats (at most
    /// [`MAX_REDUNDANCY`](crate::datagram::MAX_REDUNDANCY); the relay chooses its own for
    /// frames).
    pub redundancy: u8,
    /// The [`route_key`](crate::route_key) of the match this connection joins: a relay on
    /// several threads then takes the connection on the match's own thread. None: any.
    pub route: Option<u32>,
}

impl Default for QuicOptions {
    fn default() -> Self {
        Self {
            datagrams: true,
            redundancy: DEFAULT_REDUNDANCY,
            route: None,
        }
    }
}

/// What a [`QuicClient`] has to send.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum QuicSend {
    /// Bytes for the stream, in order.
    Stream(Bytes),
    /// One datagram (dropped, as the network might, if the connection cannot take it now).
    Datagram(Bytes),
}

/// One QUIC connection's protocol state, driven by its owner: see the module's doc, and
/// [`QuicTransport`](super::QuicTransport) for what goes which way.
#[derive(Debug)]
pub struct QuicClient {
    codec: ClientCodec,
    read: BytesMut,
    options: QuicOptions,
    /// The largest datagram the connection takes now (0: none), as its driver last said.
    max_datagram: usize,
    /// Frames in tick order, from either path.
    frames: FrameOrder,
    /// Inputs sent by datagram and not acknowledged.
    inputs: Unacked,
    /// This connection's slot, from the welcome: datagrams name it.
    player: Option<PlayerId>,
    /// Whether a frame came by datagram: then inputs go that way too.
    relay_datagrams: bool,
    /// The tick of the last input sent by datagram.
    last_input: Option<Tick>,
    /// An acknowledgement is owed: since this poll (false) or a poll before (true).
    ack_owed: Option<bool>,
    /// Bytes of the frames taken from datagrams (each once).
    datagram_bytes: u64,
    to_send: VecDeque<QuicSend>,
}

impl QuicClient {
    /// A client that uses datagrams as `options` say (redundancy capped at the protocol's).
    pub fn new(options: QuicOptions) -> Self {
        Self {
            codec: ClientCodec::default(),
            read: BytesMut::new(),
            options: QuicOptions {
                redundancy: options.redundancy.min(crate::datagram::MAX_REDUNDANCY),
                ..options
            },
            max_datagram: 0,
            frames: FrameOrder::default(),
            inputs: Unacked::default(),
            player: None,
            relay_datagrams: false,
            last_input: None,
            ack_owed: None,
            datagram_bytes: 0,
            to_send: VecDeque::new(),
        }
    }

    /// The largest datagram the connection takes now (`Connection::max_datagram_size`; 0
    /// for none): the driver says so when it changes.
    pub fn set_max_datagram(&mut self, size: usize) {
        self.max_datagram = size;
    }

    /// Queues `msg`: an input by datagram once the relay sends frames that way (its hash on
    /// the stream), everything else on the stream. Take what to send with
    /// [`QuicClient::to_send`].
    pub fn send(&mut self, msg: ClientMsg) -> Result<(), Error> {
        let msg = match msg {
            ClientMsg::Input {
                tick,
                forces,
                command,
                hash,
            } if self.input_by_datagram(tick) => {
                // The hash goes on the stream: every hash must reach the relay, in order.
                if let Some((first, hash)) = hash {
                    let hashes = vec![hash];
                    self.send(ClientMsg::Hashes { first, hashes })?;
                }
                let input = ClientMsg::Input {
                    tick,
                    forces,
                    command,
                    hash: None,
                };
                let mut bytes = BytesMut::new();
                self.codec.encode(input.clone(), &mut bytes)?;
                if self.send_input_datagram(tick, &bytes) {
                    return Ok(());
                }
                input
            }
            msg => msg,
        };
        let mut bytes = BytesMut::new();
        self.codec.encode(msg, &mut bytes)?;
        self.to_send.push_back(QuicSend::Stream(bytes.freeze()));
        Ok(())
    }

    /// The next thing to send, in order.
    pub fn to_send(&mut self) -> Option<QuicSend> {
        self.to_send.pop_front()
    }

    /// Bytes read from the stream.
    pub fn stream_received(&mut self, bytes: &[u8]) {
        self.read.extend_from_slice(bytes);
    }

    /// A datagram from the relay: its acknowledgement of inputs, its frames.
    pub fn datagram_received(&mut self, datagram: &[u8]) {
        let Ok((header, messages)) = decode_datagram(datagram) else {
            return;
        };
        if let Some(ack) = header.ack {
            self.inputs.acked(ack);
        }
        for message in messages {
            let mut bytes = BytesMut::from(message);
            let mut codec = ClientCodec::default();
            if let Ok(Some(frame @ ServerMsg::Frame { tick, .. })) = codec.decode(&mut bytes)
                && self.frames.take_datagram(tick, frame)
            {
                self.relay_datagrams = true;
                self.datagram_bytes += message.len() as u64;
                self.ack_owed.get_or_insert(false);
            }
        }
    }

    /// The relay's next message, in order (frames in tick order, whichever way they came),
    /// if what has been received holds one; an error if the stream breaks the protocol.
    pub fn recv(&mut self) -> Result<Option<ServerMsg>, Error> {
        loop {
            if let Some(frame) = self.frames.ready() {
                return Ok(Some(frame));
            }
            let Some(msg) = self.codec.decode(&mut self.read)? else {
                return Ok(None);
            };
            match &msg {
                ServerMsg::Welcome(welcome) => self.player = Some(welcome.player),
                ServerMsg::Frame { .. } => _ = self.ack_owed.get_or_insert(false),
                _ => {}
            }
            if let Some(msg) = self.frames.take_streamed(msg) {
                return Ok(Some(msg));
            }
        }
    }

    /// Everything received so far has been read (a poll's end): frames no input has
    /// acknowledged since the poll before are acknowledged by a datagram of their own (a
    /// spectator's, a peer catching up).
    pub fn caught_up(&mut self) {
        match self.ack_owed {
            Some(true) => {}
            Some(false) => return self.ack_owed = Some(true),
            None => return,
        }
        self.ack_owed = None;
        let Some(player) = self.datagrams_on() else {
            return;
        };
        let header = DatagramHeader {
            player: Some(player),
            ack: self.frames.ack(),
        };
        let datagram = encode_datagram(&header, []);
        self.to_send.push_back(QuicSend::Datagram(datagram.into()));
    }

    /// The protocol's bytes: each input once, whichever way it went, and each frame once,
    /// whichever way it came first (a datagram's headers and repeats not counted).
    pub fn traffic(&self) -> Traffic {
        let traffic = self.codec.traffic();
        Traffic {
            received: traffic.received + self.datagram_bytes,
            ..traffic
        }
    }

    /// Whether datagrams may go to the relay: asked for, taken by the relay, welcomed,
    /// frames begun.
    fn datagrams_on(&self) -> Option<PlayerId> {
        let taken = self.max_datagram > 0;
        let on = self.options.datagrams && taken && self.frames.started();
        self.player.filter(|_| on)
    }

    /// Whether the input of `tick` goes by datagram: once the relay sends frames that way,
    /// and only for a tick after the last one sent so (the relay drops a tick it has seen,
    /// where the stream would add a second input of a tick to the first).
    fn input_by_datagram(&self, tick: Tick) -> bool {
        let after_last = self.last_input.is_none_or(|last| tick > last);
        self.relay_datagrams && after_last && self.datagrams_on().is_some()
    }

    /// Queues `input` (of `tick`, framed) as a datagram, with the inputs before it that the
    /// relay has not acknowledged; false if it must go on the stream.
    fn send_input_datagram(&mut self, tick: Tick, input: &BytesMut) -> bool {
        let Some(player) = self.datagrams_on() else {
            return false;
        };
        if input.len() + MAX_HEADER > self.max_datagram {
            return false;
        }
        self.last_input = Some(tick);
        self.inputs
            .push(tick, Bytes::copy_from_slice(input), Instant::now());
        self.inputs.forget_before(tick.minus(MAX_UNACKED_INPUTS));
        let header = DatagramHeader {
            player: Some(player),
            ack: self.frames.ack(),
        };
        let repeats = usize::from(self.options.redundancy);
        let Some(datagram) = self.inputs.datagram(&header, repeats, self.max_datagram) else {
            return false;
        };
        self.ack_owed = None;
        self.to_send.push_back(QuicSend::Datagram(datagram.into()));
        true
    }
}
