//! A joined connection's socket, shared by its connection's task and its match's task, so
//! that the match writes a frame to the socket itself and the connection's task is not
//! woken for it.
//!
//! The match writes directly only while nothing waits in the connection's outbox: it writes
//! without waiting (a waker that wakes nobody), and whatever the socket does not take at once
//! (the rest of a piece, or a flush still owed) goes to the outbox, as does everything after
//! it, until the connection's task has written all of it and gives the socket back. A
//! connection about to write messages of its own (a refusal, its goodbye) claims the socket
//! for good first. Both sides hold its lock only for a poll: the two run on the same shard,
//! so it is never contended.

use crate::piece::Piece;
use crate::queue::{self, TrySendError};
use bytes::Bytes;
use std::pin::Pin;
use std::sync::{Arc, Mutex, MutexGuard};
use std::task::{Context, Poll, Waker};
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};

/// The socket; whether its outbox may hold what must be written before anything else; and
/// whether the match writes through here (before, it queued without looking).
#[derive(Debug)]
struct Shared<S> {
    io: S,
    queued: bool,
    held: bool,
}

/// A handle on the shared socket, read and written as the socket itself.
#[derive(Debug)]
pub(crate) struct SharedSocket<S> {
    shared: Arc<Mutex<Shared<S>>>,
}

impl<S> Clone for SharedSocket<S> {
    fn clone(&self) -> Self {
        Self {
            shared: self.shared.clone(),
        }
    }
}

/// What the match holds of a connection's socket.
#[derive(Clone)]
pub(crate) struct Writer(Arc<dyn DirectWrite>);

impl std::fmt::Debug for Writer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Writer")
    }
}

impl Writer {
    /// The match holds the writer: from now on it sends through it alone.
    pub(crate) fn hold(&self) {
        self.0.hold();
    }

    /// Writes `piece` now if nothing waits before it and the socket takes it without
    /// waiting; what it does not take (and a flush still owed) goes to `outbox`, and from
    /// then on everything else, until the connection gives the socket back. The bytes
    /// written now, or why the outbox took none of it.
    pub(crate) fn send(
        &self,
        piece: Piece,
        outbox: &queue::Sender<Piece>,
    ) -> Result<u64, TrySendError<Piece>> {
        self.0.send(piece, outbox)
    }
}

impl<S: AsyncWrite + Send + Unpin + 'static> SharedSocket<S> {
    /// `io`, shared; what its outbox holds already is written first (the connection's task
    /// gives the socket to the match once its outbox is empty).
    pub(crate) fn new(io: S) -> Self {
        let shared = Shared {
            io,
            queued: true,
            held: false,
        };
        Self {
            shared: Arc::new(Mutex::new(shared)),
        }
    }

    /// The match's handle.
    pub(crate) fn writer(&self) -> Writer {
        Writer(self.shared.clone())
    }
}

impl<S> SharedSocket<S> {
    fn lock(&self) -> MutexGuard<'_, Shared<S>> {
        self.shared.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// From now on the match queues everything: the connection writes messages of its own.
    pub(crate) fn claim(&self) {
        self.lock().queued = true;
    }

    /// The connection has written what its outbox held: unless more has come meanwhile,
    /// the match may write directly again. Once the match holds the writer it queues only
    /// while it holds the lock, so the look is in order; before, it queued without it, and
    /// the socket stays the connection's.
    pub(crate) fn release(&self, outbox_empty: impl FnOnce() -> bool) {
        let mut shared = self.lock();
        if shared.held && outbox_empty() {
            shared.queued = false;
        }
    }
}

/// The match's side of a shared socket, whatever the socket: see [`Writer::send`].
trait DirectWrite: Send + Sync {
    fn hold(&self);
    fn send(&self, piece: Piece, outbox: &queue::Sender<Piece>)
    -> Result<u64, TrySendError<Piece>>;
}

impl<S: AsyncWrite + Send + Unpin> DirectWrite for Mutex<Shared<S>> {
    fn hold(&self) {
        self.lock().unwrap_or_else(|e| e.into_inner()).held = true;
    }

    fn send(
        &self,
        piece: Piece,
        outbox: &queue::Sender<Piece>,
    ) -> Result<u64, TrySendError<Piece>> {
        let mut shared = self.lock().unwrap_or_else(|e| e.into_inner());
        if shared.queued {
            return outbox.try_send(piece).map(|()| 0);
        }
        let mut cx = Context::from_waker(Waker::noop());
        let chunks = piece.chunks();
        let mut written = 0;
        for (i, chunk) in chunks.iter().enumerate() {
            let mut at = 0;
            while at < chunk.len() {
                match Pin::new(&mut shared.io).poll_write(&mut cx, &chunk[at..]) {
                    Poll::Ready(Ok(n)) if n > 0 => at += n,
                    // Not now, or not at all (the connection's own write finds out why).
                    _ => {
                        shared.queued = true;
                        let rest = rest_of(chunks, i, at);
                        return outbox.try_send(rest).map(|()| written + at as u64);
                    }
                }
            }
            written += chunk.len() as u64;
        }
        match Pin::new(&mut shared.io).poll_flush(&mut cx) {
            Poll::Ready(Ok(())) => Ok(written),
            _ => {
                shared.queued = true;
                let flush = Piece::One(Bytes::new());
                outbox.try_send(flush).map(|()| written)
            }
        }
    }
}

/// What is left of `chunks` from byte `at` of chunk `i`.
fn rest_of(chunks: &[Bytes], i: usize, at: usize) -> Piece {
    let first = chunks[i].slice(at..);
    match &chunks[i + 1..] {
        [] => Piece::One(first),
        more => Piece::Chunks(std::iter::once(first).chain(more.iter().cloned()).collect()),
    }
}

impl<S: AsyncRead + Unpin> AsyncRead for SharedSocket<S> {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.lock().io).poll_read(cx, buf)
    }
}

impl<S: AsyncWrite + Unpin> AsyncWrite for SharedSocket<S> {
    fn poll_write(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<std::io::Result<usize>> {
        Pin::new(&mut self.lock().io).poll_write(cx, buf)
    }

    fn poll_flush(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.lock().io).poll_flush(cx)
    }

    fn poll_shutdown(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.lock().io).poll_shutdown(cx)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tokio::io::AsyncReadExt;

    fn piece(chunks: &[&'static [u8]]) -> Piece {
        let chunks: Vec<Bytes> = chunks.iter().map(|c| Bytes::from_static(c)).collect();
        Piece::Chunks(chunks.into())
    }

    #[tokio::test]
    async fn the_match_writes_only_once_the_outbox_is_written_and_the_socket_given_back() {
        let (ours, mut theirs) = tokio::io::duplex(1 << 10);
        let socket = SharedSocket::new(ours);
        let writer = socket.writer();
        let (tx, mut outbox) = queue::channel(8);
        tx.try_send(piece(&[b"welcome"])).unwrap();
        socket.release(|| outbox.is_empty());
        assert!(
            socket.lock().queued,
            "not the match's before it holds the writer"
        );
        writer.hold();
        socket.release(|| outbox.is_empty());
        assert!(
            socket.lock().queued,
            "not given back while the outbox holds a piece"
        );
        let queued = outbox.try_recv().unwrap();
        assert_eq!(queued.chunks(), [Bytes::from_static(b"welcome")]);
        socket.release(|| outbox.is_empty());
        assert_eq!(
            writer.send(piece(&[b"fr", b"ame"]), &tx).unwrap(),
            5,
            "written"
        );
        assert!(outbox.try_recv().is_none());
        let mut got = [0u8; 5];
        theirs.read_exact(&mut got).await.unwrap();
        assert_eq!(&got, b"frame");
        socket.claim();
        assert_eq!(
            writer.send(piece(&[b"late"]), &tx).unwrap(),
            0,
            "claimed: queued"
        );
        assert!(outbox.try_recv().is_some());
    }

    /// A socket that takes part of a piece: the rest, and everything after it, is queued
    /// in order, and nothing is written directly until the connection gives it back.
    #[tokio::test]
    async fn what_the_socket_does_not_take_at_once_is_queued_and_so_is_all_after_it() {
        let (ours, mut theirs) = tokio::io::duplex(4);
        let socket = SharedSocket::new(ours);
        let writer = socket.writer();
        let (tx, mut outbox) = queue::channel(8);
        writer.hold();
        socket.release(|| outbox.is_empty());
        assert_eq!(
            writer.send(piece(&[b"abc", b"defgh", b"ij"]), &tx).unwrap(),
            4
        );
        assert_eq!(writer.send(piece(&[b"kl"]), &tx).unwrap(), 0);
        let rest: Vec<Bytes> = std::iter::from_fn(|| outbox.try_recv())
            .flat_map(|p| p.chunks().to_vec())
            .collect();
        assert_eq!(rest, [&b"efgh"[..], b"ij", b"kl"].map(Bytes::from_static));
        let mut got = [0u8; 4];
        theirs.read_exact(&mut got).await.unwrap();
        assert_eq!(&got, b"abcd");
        assert!(socket.lock().queued);
    }

    #[tokio::test]
    async fn a_full_outbox_refuses_what_the_socket_did_not_take() {
        let (ours, _theirs) = tokio::io::duplex(2);
        let socket = SharedSocket::new(ours);
        let writer = socket.writer();
        let (tx, _outbox) = queue::channel(1);
        writer.hold();
        socket.release(|| true);
        assert_eq!(writer.send(piece(&[b"ab"]), &tx).unwrap(), 2);
        assert!(writer.send(piece(&[b"cd"]), &tx).is_ok(), "the rest queued");
        assert!(matches!(
            writer.send(piece(&[b"ef"]), &tx),
            Err(TrySendError::Full(_))
        ));
    }
}
