//! One client connection: the handshake (time limit, version, name, token), then relaying
//! between its socket and its match under a message-rate limit (an allowance its match tops
//! up, at a rate that follows the tick rate). What a joined player's messages mean is the
//! match's business ([`crate::Match::handle`]); this file only moves them.
//!
//! What the match sends arrives already encoded (one encoding per message, shared by every
//! recipient); everything queued is written with one write, and only a write the socket
//! cannot take at once runs against the write timeout.
//!
//! Once joined, the connection's task no longer enters its span: entering it on every poll
//! costs more than relaying a message. Its events name the span as their parent instead.

use crate::admission::Admission;
use crate::listener::Socket;
use crate::piece::Piece;
use crate::queue;
use crate::registry::Registry;
use crate::shared_socket::SharedSocket;
use crate::to_match::{ConnectionId, ToMatch};
use crate::upkeep::Allowance;
use crate::{ServerConfig, Stats};
use bytes::BytesMut;
use futures_util::{SinkExt, StreamExt};
use springlock_net::{
    ClientMsg, CloseReason, MAX_NAME_LEN, MAX_SETTINGS_LEN, PROTOCOL_VERSION, PlayerId, Role,
    ServerCodec, ServerMsg, TokenError, Traffic, settings_digest,
};
use std::sync::Arc;
use std::task::Poll;
use std::time::SystemTime;
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};
use tokio::runtime::Handle;
use tokio::sync::oneshot;
use tokio_util::codec::{Framed, FramedParts};
use tracing::{Span, debug, info};

type Wire<T> = Framed<T, ServerCodec>;

/// Serves one connection until it closes, the match ends or the server shuts down: reads its
/// hello here, then moves it to its match's shard. `admission` counts it against the
/// connection limit for as long as it lives.
pub(crate) async fn serve<S: Socket>(
    stream: S,
    conn: ConnectionId,
    registry: Arc<Registry>,
    mut admission: Admission,
) {
    let config = &registry.config;
    let mut wire = Framed::new(stream, ServerCodec::new(config.max_message));
    let hello = tokio::select! {
        hello = tokio::time::timeout(config.handshake_timeout, wire.next()) => hello,
        _ = registry.shutdown.cancelled() => return,
    };
    admission.handshake_over();
    let joined = match hello {
        Ok(Some(Ok(hello))) => admit(hello, conn, &registry).await,
        // The connection is gone (reset): nobody to tell.
        Ok(Some(Err(springlock_net::Error::Io(_)))) | Ok(None) => return,
        Ok(Some(Err(e))) => Err(CloseReason::Unreadable {
            reason: e.to_string(),
        }),
        Err(_) => Err(CloseReason::HelloTimeout),
    };
    let (player, queue, (outbox, allowance), shard) = match joined {
        Ok(joined) => joined,
        Err(refusal) => {
            debug!(?refusal, "refused");
            registry.stats.count_closing(&refusal);
            let mut link = Link::new(wire, &registry, Span::current());
            link.send(ServerMsg::Closing(refusal)).await;
            link.linger().await;
            return;
        }
    };
    Span::current().record("player", player.0);
    info!("joined");
    // The socket and what was read beyond the hello go to the match's shard. Should the
    // move fail, the outbox closes with this task and the match drops the player.
    let parts = wire.into_parts();
    let Ok(socket) = parts.io.detach() else {
        return;
    };
    let (codec, read_buf, write_buf) = (parts.codec, parts.read_buf, parts.write_buf);
    let moved = registry.clone();
    let span = Span::current();
    let relay = async move {
        let _admission = admission;
        let Ok(io) = S::attach(socket) else {
            return;
        };
        // The match writes to the socket itself from now on, whenever it can.
        let socket = SharedSocket::new(io);
        let writer = socket.writer();
        let mut parts = FramedParts::new::<ServerMsg>(socket.clone(), codec);
        (parts.read_buf, parts.write_buf) = (read_buf, write_buf);
        let mut link = Link::new(Framed::from_parts(parts), &moved, span);
        // From here the match ends the connection, on shutdown too: it says so, then closes.
        // (A match already over has left its goodbye in the outbox, which the relay writes.)
        let _ = queue
            .send(ToMatch::Writer {
                player,
                conn,
                writer,
            })
            .await;
        link.relay(player, conn, &queue, outbox, &allowance).await;
        let _ = queue.send(ToMatch::Gone { player, conn }).await;
        socket.claim();
        link.linger().await;
    };
    if shard.id() != Handle::current().id() {
        registry.stats.connections_moved.inc();
    }
    registry.tracker.spawn_on(relay, &shard);
}

/// Checks the hello and joins the match (creating it on its first valid join).
async fn admit(
    hello: ClientMsg,
    conn: ConnectionId,
    registry: &Registry,
) -> Result<
    (
        PlayerId,
        queue::Sender<ToMatch>,
        (queue::Receiver<Piece>, Arc<Allowance>),
        Handle,
    ),
    CloseReason,
> {
    let ClientMsg::Hello {
        protocol,
        match_id,
        token,
        settings,
        rejoin,
    } = hello
    else {
        return Err(CloseReason::NotHello);
    };
    if protocol != PROTOCOL_VERSION {
        let server = PROTOCOL_VERSION;
        return Err(CloseReason::Version {
            client: protocol,
            server,
        });
    }
    if match_id.is_empty() || match_id.len() > MAX_NAME_LEN {
        let max_len = MAX_NAME_LEN;
        return Err(CloseReason::BadName { max_len });
    }
    if settings.len() > MAX_SETTINGS_LEN {
        let max_len = MAX_SETTINGS_LEN;
        return Err(CloseReason::SettingsTooLarge { max_len });
    }
    Span::current().record("match_id", match_id.as_str());
    // An expired token may still rejoin its player's own slot, if it expired during the
    // match (the match decides): a long match outlives its tokens.
    let expired = match token.check(&registry.config.secret.0, &match_id, SystemTime::now()) {
        Err(TokenError::Expired) if rejoin.is_some() && token.role() == Role::Player => {
            token.expires()
        }
        checked => {
            checked.map_err(|e| match e {
                TokenError::Forged => CloseReason::BadToken,
                TokenError::OtherMatch => CloseReason::TokenForOtherMatch,
                TokenError::Expired => CloseReason::TokenExpired,
                TokenError::TooLong => CloseReason::BadName {
                    max_len: MAX_NAME_LEN,
                },
            })?;
            None
        }
    };
    // A token that binds settings admits only a hello with those (and, in the match, only
    // a match started with them).
    let bound = token.settings().copied();
    if bound.is_some_and(|digest| digest != settings_digest(&settings)) {
        return Err(CloseReason::SettingsMismatch);
    }
    let name = token.player().to_owned();
    let role = token.role();
    // A match that has ended (or is ending: its queue is closed) is over; a spectator
    // starts none.
    let queue = registry.find_or_create(&match_id, &settings, role == Role::Player)?;
    let (reply, answer) = oneshot::channel();
    let join = ToMatch::Join {
        name,
        rejoin,
        role,
        settings: bound,
        expired,
        conn,
        reply,
    };
    queue.send(join).await.map_err(|_| CloseReason::MatchOver)?;
    match answer.await {
        Ok(Ok((player, outbox, allowance))) => {
            let shard = registry.shards.of(&match_id).clone();
            Ok((player, queue, (outbox, allowance), shard))
        }
        Ok(Err(refusal)) => Err(refusal),
        Err(_) => Err(CloseReason::MatchOver),
    }
}

/// A connection's framed stream, with what it needs to enforce limits and count bytes.
struct Link<'a, T> {
    wire: Wire<T>,
    config: &'a ServerConfig,
    stats: &'a Stats,
    /// The codec's traffic already added to the server's counters.
    counted: Traffic,
    /// Bytes written around the codec (the match's, already encoded), not yet added.
    written: u64,
    /// What is written next: every message queued, in one buffer.
    batch: BytesMut,
    /// The connection's span, the parent of what it logs.
    span: Span,
}

/// How long a closing connection keeps reading what its client still sends.
const LINGER: std::time::Duration = std::time::Duration::from_secs(1);

/// The most bytes gathered into one write (more waits for the next).
const MAX_BATCH: usize = 256 << 10;

impl<'a, T> Link<'a, T> {
    fn new(wire: Wire<T>, registry: &'a Registry, span: Span) -> Self {
        Self {
            wire,
            config: &registry.config,
            stats: &registry.stats,
            counted: Traffic::default(),
            written: 0,
            batch: BytesMut::new(),
            span,
        }
    }
}

impl<S: Socket> Link<'_, SharedSocket<S>> {
    /// Relays until the connection ends: the client's messages to the match, the match's
    /// messages to the client (most of which the match writes to the socket itself: here
    /// only what it queued, after which the socket is given back to it). Each message
    /// spends one of `allowance`, which the match tops up; once it is spent the client is
    /// refused for its rate. The match also closes the connection if it falls silent (see
    /// [`crate::upkeep`]), so nothing here runs a timer.
    async fn relay(
        &mut self,
        player: PlayerId,
        conn: ConnectionId,
        queue: &queue::Sender<ToMatch>,
        mut outbox: queue::Receiver<Piece>,
        allowance: &Allowance,
    ) {
        let max_per_second = self.config.message_rate();
        loop {
            // In a fixed order, which spares drawing a random one every turn: what the match
            // sends goes out before more is read.
            tokio::select! {
                biased;
                // The match closes the outbox after its goodbye (a refusal or the end).
                out = outbox.recv() => match out {
                    Some(first) => {
                        if !self.write_queued(first, &mut outbox).await {
                            return;
                        }
                        self.wire.get_ref().release(|| outbox.is_empty());
                    }
                    None => return,
                },
                incoming = self.wire.next() => {
                    self.count();
                    let msg = match incoming {
                        Some(Ok(msg)) => msg,
                        // The connection is gone (reset): nobody to tell.
                        Some(Err(springlock_net::Error::Io(e))) => {
                            debug!(parent: &self.span, cause = %e, "connection lost");
                            return;
                        }
                        Some(Err(e)) => {
                            debug!(parent: &self.span, cause = %e, "unreadable stream");
                            let reason = e.to_string();
                            self.wire.get_ref().claim();
                            self.refuse(CloseReason::Unreadable { reason }).await;
                            return;
                        }
                        None => return,
                    };
                    if !allowance.spend() {
                        self.wire.get_ref().claim();
                        self.refuse(CloseReason::MessageRate { max_per_second }).await;
                        return;
                    }
                    if queue.send(ToMatch::Message { player, conn, msg }).await.is_err() {
                        // The match has ended: its goodbye is still in the outbox.
                        while let Some(first) = outbox.recv().await {
                            if !self.write_queued(first, &mut outbox).await {
                                return;
                            }
                        }
                        return;
                    }
                }
            }
        }
    }
}

impl<T: AsyncRead + AsyncWrite + Unpin> Link<'_, T> {
    /// Ends the connection without losing what was written last (a refusal, the match's
    /// end): shuts the sending side, so the client reads everything and then the end, and
    /// reads and discards what the client still sends, for at most [`LINGER`]. Closed with
    /// unread input in its buffer, the socket would be reset, and a reset makes the client's
    /// kernel discard what it had received but its program not yet read.
    async fn linger(&mut self) {
        let _ = self.wire.flush().await;
        let stream = self.wire.get_mut();
        if stream.shutdown().await.is_err() {
            return;
        }
        let mut sink = [0u8; 4096];
        let drain = async { while stream.read(&mut sink).await.is_ok_and(|n| n > 0) {} };
        let _ = tokio::time::timeout(LINGER, drain).await;
    }

    /// Closes the connection for misbehaving, saying why.
    async fn refuse(&mut self, refusal: CloseReason) {
        self.stats.count_closing(&refusal);
        self.send(ServerMsg::Closing(refusal)).await;
    }

    /// Writes `first` and whatever else is queued behind it with one write; false if the
    /// client does not take it within the write timeout (it stopped reading). A chunk of
    /// [`MAX_BATCH`] or more (a catch-up, a payload's part) is written as it is, shared with
    /// every other recipient: copied into the batch, it would grow the batch to its size for
    /// the connection's life.
    async fn write_queued(&mut self, first: Piece, outbox: &mut queue::Receiver<Piece>) -> bool {
        let mut batch = std::mem::take(&mut self.batch);
        batch.clear();
        let (mut written, mut wrote_large) = (true, false);
        let mut next = Some(first);
        while let Some(piece) = next.take() {
            for chunk in piece.chunks() {
                if chunk.len() < MAX_BATCH {
                    batch.extend_from_slice(chunk);
                    continue;
                }
                written = self.write(&batch).await && self.write(chunk).await;
                batch.clear();
                wrote_large = true;
                if !written {
                    break;
                }
            }
            // After a large write, the client's messages get their turn before more is sent.
            if written && !wrote_large && batch.len() < MAX_BATCH {
                next = outbox.try_recv();
            }
        }
        written = written && self.write(&batch).await;
        self.batch = batch;
        written
    }

    /// Writes `bytes` whole, in steps of at most [`MAX_BATCH`], false if the client does
    /// not take a step within the write timeout: a slow reader taking a large catch-up is
    /// not dropped while it keeps reading, one that stops is.
    async fn write(&mut self, bytes: &[u8]) -> bool {
        // Nothing but a flush (the match wrote the rest, and the socket still held some).
        if bytes.is_empty() {
            return self.write_step(bytes).await;
        }
        for step in bytes.chunks(MAX_BATCH) {
            if !self.write_step(step).await {
                return false;
            }
        }
        true
    }

    /// Writes `bytes` whole, false if the client does not take them within the write
    /// timeout. Most writes complete at once and never start a timer.
    async fn write_step(&mut self, bytes: &[u8]) -> bool {
        self.written += bytes.len() as u64;
        self.count();
        let stream = self.wire.get_mut();
        let write = async {
            stream.write_all(bytes).await?;
            stream.flush().await
        };
        tokio::pin!(write);
        match futures_util::poll!(&mut write) {
            Poll::Ready(done) => done.is_ok(),
            Poll::Pending => match tokio::time::timeout(self.config.write_timeout, write).await {
                Ok(done) => done.is_ok(),
                Err(_) => {
                    self.stats.count_closed("write_timeout");
                    false
                }
            },
        }
    }

    /// Writes a message of the connection's own (a refusal), giving up (false) if the client
    /// does not take it in time.
    async fn send(&mut self, msg: ServerMsg) -> bool {
        let timeout = self.config.write_timeout;
        let sent = tokio::time::timeout(timeout, self.wire.send(msg)).await;
        self.count();
        matches!(sent, Ok(Ok(())))
    }
}

/// Bytes a connection moves before it adds them to the server's counters.
const COUNT_EVERY: u64 = 16 << 10;

impl<T> Link<'_, T> {
    /// Adds the bytes moved since the last count to the server's counters, once there are
    /// enough of them: the counters are shared by every worker thread, and touching them for
    /// every message costs more than the message.
    fn count(&mut self) {
        if self.uncounted() >= COUNT_EVERY {
            self.flush_count();
        }
    }

    fn uncounted(&self) -> u64 {
        let now = self.wire.codec().traffic();
        now.received - self.counted.received + now.sent - self.counted.sent + self.written
    }

    fn flush_count(&mut self) {
        let now = self.wire.codec().traffic();
        let stats = self.stats;
        stats.bytes_in.inc_by(now.received - self.counted.received);
        stats
            .bytes_out
            .inc_by(now.sent - self.counted.sent + self.written);
        self.counted = now;
        self.written = 0;
    }
}

impl<T> Drop for Link<'_, T> {
    fn drop(&mut self) {
        self.flush_count();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bytes::Bytes;
    use tokio_util::task::TaskTracker;

    /// Found by review: a connection's batch kept the size of the largest catch-up it ever
    /// wrote (a whole checkpoint copied into it) for the rest of its life.
    #[tokio::test]
    async fn a_large_piece_is_written_without_growing_the_batch() {
        let mut config = ServerConfig::new(b"a secret of at least thirty-two bytes".to_vec());
        config.same_runtime = true;
        let registry = Registry::new(config, TaskTracker::new()).unwrap();
        let (ours, mut theirs) = tokio::io::duplex(64 << 10);
        let wire = Framed::new(ours, ServerCodec::new(1 << 20));
        let mut link = Link::new(wire, &registry, Span::none());
        let (tx, mut outbox) = queue::channel(8);
        let large = Bytes::from(vec![7u8; 4 << 20]);
        let small = |b: &'static [u8]| Bytes::from_static(b);
        let parts = [small(b"head"), large.clone(), small(b"tail")];
        for piece in [
            Piece::One(small(b"abc")),
            Piece::Chunks(parts.into()),
            Piece::One(small(b"after")),
        ] {
            tx.send(piece).await.unwrap();
        }
        let read = tokio::spawn(async move {
            let mut got = vec![0u8; (4 << 20) + 3 + 4 + 4 + 5];
            theirs.read_exact(&mut got).await.map(|_| got)
        });
        while let Some(first) = outbox.try_recv() {
            assert!(link.write_queued(first, &mut outbox).await);
        }
        let got = read.await.unwrap().unwrap();
        assert_eq!(&got[..7], b"abchead");
        let (middle, end) = got[7..].split_at(4 << 20);
        assert!(middle == &large[..], "the large chunk, whole and in order");
        assert_eq!(end, b"tailafter");
        assert!(
            link.batch.capacity() < 2 * MAX_BATCH,
            "the batch holds {} bytes",
            link.batch.capacity()
        );
    }

    /// Found by review: a whole catch-up or dump was one write under the write timeout, so
    /// a reader taking 64 MiB at a steady, honest pace was dropped after 5 s of it.
    #[tokio::test]
    async fn a_slow_reader_that_keeps_reading_takes_a_large_piece_whole() {
        let mut config = ServerConfig::new(b"a secret of at least thirty-two bytes".to_vec());
        config.same_runtime = true;
        config.write_timeout = std::time::Duration::from_millis(200);
        let registry = Registry::new(config, TaskTracker::new()).unwrap();
        let (ours, mut theirs) = tokio::io::duplex(64 << 10);
        let wire = Framed::new(ours, ServerCodec::new(1 << 20));
        let mut link = Link::new(wire, &registry, Span::none());
        let (_tx, mut outbox) = queue::channel(1);
        let large = Bytes::from(vec![9u8; 4 << 20]);
        // 64 KiB every 20 ms: 1.3 s for the whole piece, 80 ms for each step of it.
        let read = tokio::spawn(async move {
            let (mut got, mut buf) = (0, vec![0u8; 64 << 10]);
            while got < 4 << 20 {
                got += theirs.read(&mut buf).await.unwrap();
                tokio::time::sleep(std::time::Duration::from_millis(20)).await;
            }
            got
        });
        assert!(
            link.write_queued(Piece::One(large), &mut outbox).await,
            "dropped while reading"
        );
        assert_eq!(read.await.unwrap(), 4 << 20);
    }
}
