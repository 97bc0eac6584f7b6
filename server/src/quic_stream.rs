//! QuicStream: one QUIC connection, read and written as a socket by the same connection code
//! as TCP, with its datagrams folded in (see `springlock_net::datagram`).
//!
//! Reading, the stream's bytes pass through as they come, and each new input a client's
//! datagram brings is put between two of the stream's messages, as if the client had sent it
//! there: the handshake, the rate limit and every check see it as any other message.
//! Writing, the stream takes everything but frames: once the client has acknowledged by
//! datagram, each frame goes as a datagram repeating the frames it has not acknowledged, and
//! a frame still unacknowledged after about a round trip and a half goes on the stream (the
//! client hands each tick's frame on once). A refusal, the match's end or a fallback first
//! puts every unacknowledged frame on the stream, so that nothing it must follow arrives
//! after it, and ends the datagrams.

use crate::listener::Socket;
use crate::stats::Stats;
use bytes::{Buf, Bytes, BytesMut};
use springlock_net::datagram::{
    Arrival, DatagramHeader, MAX_HEADER, Peek, Received, Unacked, decode_datagram, peek,
};
use springlock_net::{ClientMsg, Codec, PlayerId, ServerMsg, Tick};
use std::collections::VecDeque;
use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll, ready};
use std::time::{Duration, Instant};
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};

/// How long a closed stream's last bytes (a refusal, the match's end) may take to be
/// acknowledged before the connection is closed under them.
pub(crate) const CLOSE_LINGER: Duration = Duration::from_secs(2);

/// Beyond the estimated round trip and a half, what a frame's acknowledgement may take
/// before the frame goes on the stream: the client acknowledges on its next poll (a game's
/// frame), and the path's delay varies.
const RESEND_SLACK: Duration = Duration::from_millis(25);

/// Frames kept for repeating, at most; a client that acknowledges none of this many gets
/// them on the stream.
const MAX_UNACKED_FRAMES: usize = 256;

/// Inputs from datagrams waiting for the connection to read them, at most; more are
/// dropped (the connection reads them as fast as the rate limit lets any message through).
const MAX_PENDING_INPUTS: usize = 256;

/// Bytes the stream may be behind before a write waits for it: about a socket's buffer.
const WRITE_BEHIND: usize = 256 << 10;

type NextDatagram = Pin<Box<dyn Future<Output = Option<Bytes>> + Send>>;

/// One QUIC connection's stream and datagrams, read and written as a socket.
pub struct QuicStream {
    conn: quinn::Connection,
    send: quinn::SendStream,
    recv: quinn::RecvStream,
    stats: Arc<Stats>,
    /// How many earlier frames each frame datagram repeats; None: datagrams off.
    redundancy: Option<usize>,
    /// The client's slot, from the welcome written to it: its datagrams must name it.
    player: Option<PlayerId>,
    /// Frames go by datagram (the client acknowledged one way or another by datagram).
    frames_by_datagram: bool,
    /// Set by a barrier: datagrams are over for this connection.
    datagrams_ended: bool,
    frames: Unacked,
    inputs: Received,
    next_datagram: Option<NextDatagram>,
    reading: Reading,
    writing: Writing,
}

/// The read side: the stream's bytes, and where its messages end.
#[derive(Default)]
struct Reading {
    stream: BytesMut,
    /// Bytes of the current stream message still to pass on; 0 between messages.
    in_message: usize,
    /// The stream has ended.
    eof: bool,
    /// New inputs from datagrams, framed, to pass on between two stream messages.
    inputs: VecDeque<Bytes>,
}

/// The write side: what the connection wrote that is not a whole message yet, and what
/// the stream has not taken yet.
#[derive(Default)]
struct Writing {
    partial: BytesMut,
    stream: BytesMut,
}

impl QuicStream {
    pub(crate) fn new(
        conn: quinn::Connection,
        (send, recv): (quinn::SendStream, quinn::RecvStream),
        stats: Arc<Stats>,
        redundancy: Option<u8>,
    ) -> Self {
        Self {
            conn,
            send,
            recv,
            stats,
            redundancy: redundancy.map(usize::from),
            player: None,
            frames_by_datagram: false,
            datagrams_ended: false,
            frames: Unacked::default(),
            inputs: Received::default(),
            next_datagram: None,
            reading: Reading::default(),
            writing: Writing::default(),
        }
    }

    /// Takes in the datagrams that have arrived.
    fn poll_datagrams(&mut self, cx: &mut Context<'_>) {
        if self.redundancy.is_none() {
            return;
        }
        loop {
            let conn = &self.conn;
            let next = self.next_datagram.get_or_insert_with(|| {
                let conn = conn.clone();
                Box::pin(async move { conn.read_datagram().await.ok() })
            });
            let Poll::Ready(datagram) = next.as_mut().poll(cx) else {
                return;
            };
            // The connection's end is the stream's to report.
            let Some(datagram) = datagram else {
                self.next_datagram = Some(Box::pin(std::future::pending()));
                return;
            };
            self.next_datagram = None;
            if let Err(reason) = self.take_datagram(&datagram) {
                self.stats.datagram_dropped(reason);
            }
        }
    }

    /// A client's datagram: its acknowledgement of frames, its new inputs; or why it was
    /// dropped.
    fn take_datagram(&mut self, datagram: &[u8]) -> Result<(), &'static str> {
        let player = self.player.ok_or("early")?;
        let (header, messages) = decode_datagram(datagram).map_err(|_| "malformed")?;
        if header.player != Some(player) {
            return Err("other_player");
        }
        let mut inputs = Vec::with_capacity(messages.len());
        for message in &messages {
            let mut bytes = BytesMut::from(*message);
            let mut codec = Codec::<ClientMsg, ServerMsg>::new(datagram.len());
            match codec.decode(&mut bytes) {
                Ok(Some(ClientMsg::Input { tick, .. })) if bytes.is_empty() => {
                    inputs.push((tick, *message));
                }
                _ => return Err("malformed"),
            }
        }
        if let Some(ack) = header.ack {
            self.frames.acked(ack);
        }
        if !self.datagrams_ended {
            self.frames_by_datagram = true;
        }
        let mut new = 0;
        for (tick, message) in inputs {
            // Full: the rest is not marked received, so the client repeats it.
            if self.reading.inputs.len() >= MAX_PENDING_INPUTS {
                return Err("overflow");
            }
            if self.inputs.insert(tick) != Arrival::New {
                continue;
            }
            self.reading
                .inputs
                .push_back(Bytes::copy_from_slice(message));
            new += 1;
        }
        match new {
            0 if !messages.is_empty() => Err("repeat"),
            _ => Ok(()),
        }
    }

    /// Routes the whole messages the connection has written: frames by datagram (once they
    /// may), everything else to the stream.
    fn route(&mut self) {
        let now = Instant::now();
        loop {
            let partial = &self.writing.partial;
            let len = match springlock_net::framed_len(partial) {
                Some(len) if len <= partial.len() => len,
                Some(_) => return,
                // Not framed as the relay frames: passed on as it is.
                None if partial.len() >= 4 => partial.len(),
                None => return,
            };
            let message = self.writing.partial.split_to(len).freeze();
            match peek(&message) {
                Some(Peek::Welcome) => {
                    let mut bytes = BytesMut::from(&message[..]);
                    let mut codec = Codec::<ServerMsg, ClientMsg>::new(usize::MAX);
                    if let Ok(Some(ServerMsg::Welcome(welcome))) = codec.decode(&mut bytes) {
                        self.player = Some(welcome.player);
                    }
                }
                Some(Peek::Frame(tick)) if self.frames_by_datagram => {
                    self.send_frame(tick, message, now);
                    continue;
                }
                Some(Peek::Barrier) => {
                    self.datagrams_ended = true;
                    self.frames_by_datagram = false;
                    for frame in self.frames.take_all() {
                        self.writing.stream.extend_from_slice(&frame);
                    }
                }
                _ => {}
            }
            self.writing.stream.extend_from_slice(&message);
        }
    }

    /// Sends the frame of `tick` by datagram, with the unacknowledged ones before it;
    /// to the stream, those unacknowledged too long, or the frame itself if it is too large.
    fn send_frame(&mut self, tick: Tick, frame: Bytes, now: Instant) {
        let after = self.conn.rtt() * 3 / 2 + RESEND_SLACK;
        let mut overdue = self.frames.overdue(now, after);
        if self.frames.len() >= MAX_UNACKED_FRAMES {
            overdue.extend(self.frames.take_all());
        }
        self.stats.frames_resent.inc_by(overdue.len() as u64);
        for frame in overdue {
            self.writing.stream.extend_from_slice(&frame);
        }
        let max = self.conn.max_datagram_size().unwrap_or(0);
        if frame.len() + MAX_HEADER > max {
            return self.writing.stream.extend_from_slice(&frame);
        }
        self.frames.push(tick, frame, now);
        self.stats.datagram_frames.inc();
        let header = DatagramHeader {
            player: None,
            ack: self.inputs.ack(),
        };
        let repeats = self.redundancy.unwrap_or(0);
        if let Some(datagram) = self.frames.datagram(&header, repeats, max) {
            // One the connection cannot take now is as good as lost: the repeats cover it.
            let _ = self.conn.send_datagram(datagram.into());
        }
    }

    /// Writes what the stream has not taken yet.
    fn poll_drain(&mut self, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        while !self.writing.stream.is_empty() {
            let send = Pin::new(&mut self.send);
            let n = ready!(AsyncWrite::poll_write(send, cx, &self.writing.stream))?;
            self.writing.stream.advance(n);
        }
        Poll::Ready(Ok(()))
    }
}

impl AsyncRead for QuicStream {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<std::io::Result<()>> {
        let this = self.get_mut();
        this.poll_datagrams(cx);
        let reading = &mut this.reading;
        loop {
            if reading.in_message == 0 {
                if let Some(input) = reading.inputs.front_mut() {
                    let n = input.len().min(buf.remaining());
                    buf.put_slice(&input.split_to(n));
                    if input.is_empty() {
                        reading.inputs.pop_front();
                    }
                    return Poll::Ready(Ok(()));
                }
                reading.in_message = match springlock_net::framed_len(&reading.stream) {
                    Some(len) => len,
                    // Not a length the codec takes either: it refuses what follows.
                    None if reading.stream.len() >= 4 || reading.eof => reading.stream.len(),
                    None => 0,
                };
            }
            if !reading.stream.is_empty() && reading.in_message > 0 {
                let n = reading
                    .in_message
                    .min(reading.stream.len())
                    .min(buf.remaining());
                buf.put_slice(&reading.stream.split_to(n));
                reading.in_message -= n;
                return Poll::Ready(Ok(()));
            }
            if reading.eof {
                return Poll::Ready(Ok(()));
            }
            reading.stream.reserve(16 << 10);
            let recv = Pin::new(&mut this.recv);
            let read = ready!(tokio_util::io::poll_read_buf(recv, cx, &mut reading.stream))?;
            reading.eof = read == 0;
        }
    }
}

impl AsyncWrite for QuicStream {
    fn poll_write(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<std::io::Result<usize>> {
        let this = self.get_mut();
        if this.writing.stream.len() >= WRITE_BEHIND {
            ready!(this.poll_drain(cx))?;
        }
        this.writing.partial.extend_from_slice(buf);
        this.route();
        // What the stream does not take now waits for the next write or the flush.
        if let Poll::Ready(Err(e)) = this.poll_drain(cx) {
            return Poll::Ready(Err(e));
        }
        Poll::Ready(Ok(buf.len()))
    }

    fn poll_flush(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        let this = self.get_mut();
        ready!(this.poll_drain(cx))?;
        AsyncWrite::poll_flush(Pin::new(&mut this.send), cx)
    }

    fn poll_shutdown(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        let this = self.get_mut();
        ready!(this.poll_drain(cx))?;
        AsyncWrite::poll_shutdown(Pin::new(&mut this.send), cx)
    }
}

/// A QUIC stream moves between runtimes as it is.
impl Socket for QuicStream {
    type Moving = Self;
    fn detach(self) -> std::io::Result<Self> {
        Ok(self)
    }
    fn attach(moving: Self) -> std::io::Result<Self> {
        Ok(moving)
    }
}

/// Closing a QUIC connection discards what its peer has not acknowledged, so the
/// connection is closed only once the stream's last bytes are (or after `CLOSE_LINGER`).
impl Drop for QuicStream {
    fn drop(&mut self) {
        let _ = self.send.finish();
        let (conn, acknowledged) = (self.conn.clone(), self.send.stopped());
        let close = async move {
            let _ = tokio::time::timeout(CLOSE_LINGER, acknowledged).await;
            conn.close(0u32.into(), b"");
        };
        match tokio::runtime::Handle::try_current() {
            Ok(runtime) => drop(runtime.spawn(close)),
            Err(_) => self.conn.close(0u32.into(), b""),
        }
    }
}
