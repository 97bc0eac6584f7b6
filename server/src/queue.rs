//! A queue between two tasks, bounded by a count of what it holds rather than by a semaphore.
//!
//! tokio's bounded channel takes a permit from a semaphore for every message and gives it
//! back under the semaphore's lock; on the relay's path (every input to its match, every
//! frame to every player) that cost more than the message. Here a message costs one atomic
//! addition on each side, and only a sender that finds the queue full waits, on a [`Notify`]
//! the receiver rings as it makes room. The bound is soft by at most one message per sender
//! racing another, which is all a bound on memory needs.

use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use tokio::sync::{Notify, mpsc};

/// Why [`Sender::try_send`] did not queue its message (given back).
#[derive(Debug)]
pub(crate) enum TrySendError<T> {
    /// As many messages as the bound are queued.
    Full(T),
    /// The receiver is gone.
    Closed(T),
}

/// What the two sides share: how many messages are queued, the bound, and the wait for room.
#[derive(Debug)]
struct Depth {
    queued: AtomicUsize,
    limit: usize,
    room: Notify,
}

/// A queue holding at most `limit` messages (at least one).
pub(crate) fn channel<T>(limit: usize) -> (Sender<T>, Receiver<T>) {
    let (tx, rx) = mpsc::unbounded_channel();
    let depth = Arc::new(Depth {
        queued: AtomicUsize::new(0),
        limit: limit.max(1),
        room: Notify::new(),
    });
    let receiver = Receiver {
        rx,
        depth: depth.clone(),
    };
    (Sender { tx, depth }, receiver)
}

/// The sending side; clones send into the same queue.
#[derive(Debug)]
pub(crate) struct Sender<T> {
    tx: mpsc::UnboundedSender<T>,
    depth: Arc<Depth>,
}

impl<T> Clone for Sender<T> {
    fn clone(&self) -> Self {
        Self {
            tx: self.tx.clone(),
            depth: self.depth.clone(),
        }
    }
}

impl<T> Sender<T> {
    /// Queues `msg` at once, or says why not.
    pub(crate) fn try_send(&self, msg: T) -> Result<(), TrySendError<T>> {
        if self.depth.queued.load(Ordering::Acquire) >= self.depth.limit {
            return Err(match self.tx.is_closed() {
                true => TrySendError::Closed(msg),
                false => TrySendError::Full(msg),
            });
        }
        self.push(msg).map_err(TrySendError::Closed)
    }

    /// Queues `msg`, waiting while the queue is full; gives it back if the receiver is gone.
    pub(crate) async fn send(&self, msg: T) -> Result<(), T> {
        while self.depth.queued.load(Ordering::Acquire) >= self.depth.limit {
            let room = self.depth.room.notified();
            tokio::pin!(room);
            // Registered before looking again: room made after the look rings this wait.
            room.as_mut().enable();
            if self.tx.is_closed() {
                return Err(msg);
            }
            if self.depth.queued.load(Ordering::Acquire) < self.depth.limit {
                break;
            }
            room.await;
        }
        self.push(msg)
    }

    fn push(&self, msg: T) -> Result<(), T> {
        self.depth.queued.fetch_add(1, Ordering::AcqRel);
        self.tx.send(msg).map_err(|e| {
            self.depth.queued.fetch_sub(1, Ordering::AcqRel);
            e.0
        })
    }

    /// Whether the receiver is gone.
    pub(crate) fn is_closed(&self) -> bool {
        self.tx.is_closed()
    }
}

/// The receiving side. Dropped, it wakes every sender waiting for room (which then finds the
/// queue closed).
#[derive(Debug)]
pub(crate) struct Receiver<T> {
    rx: mpsc::UnboundedReceiver<T>,
    depth: Arc<Depth>,
}

impl<T> Receiver<T> {
    /// The next message; `None` once every sender is gone and the queue is empty.
    pub(crate) async fn recv(&mut self) -> Option<T> {
        let msg = self.rx.recv().await?;
        self.took(1);
        Some(msg)
    }

    /// Every message queued, up to `limit`, appended to `into`, waiting for one if none is
    /// (one wait and one look at the queue for a run of messages); 0 once every sender is
    /// gone and the queue is empty.
    pub(crate) async fn recv_many(&mut self, into: &mut Vec<T>, limit: usize) -> usize {
        let n = self.rx.recv_many(into, limit).await;
        if n > 0 {
            self.took(n);
        }
        n
    }

    /// Whether nothing is queued.
    pub(crate) fn is_empty(&self) -> bool {
        self.depth.queued.load(Ordering::Acquire) == 0
    }

    /// The next message if one is queued.
    pub(crate) fn try_recv(&mut self) -> Option<T> {
        let msg = self.rx.try_recv().ok()?;
        self.took(1);
        Some(msg)
    }

    /// `n` messages fewer: a sender waiting for room may go on.
    fn took(&self, n: usize) {
        if self.depth.queued.fetch_sub(n, Ordering::AcqRel) >= self.depth.limit {
            self.depth.room.notify_waiters();
        }
    }
}

impl<T> Drop for Receiver<T> {
    fn drop(&mut self) {
        self.rx.close();
        self.depth.room.notify_waiters();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[tokio::test]
    async fn a_full_queue_refuses_at_once_and_takes_again_once_a_message_is_taken() {
        let (tx, mut rx) = channel(2);
        tx.try_send(1).unwrap();
        tx.try_send(2).unwrap();
        assert!(matches!(tx.try_send(3), Err(TrySendError::Full(3))));
        assert_eq!(rx.recv().await, Some(1));
        tx.try_send(3).unwrap();
        assert_eq!(rx.try_recv(), Some(2));
        assert_eq!(rx.try_recv(), Some(3));
        assert_eq!(rx.try_recv(), None);
    }

    #[tokio::test]
    async fn a_sender_waits_for_room_and_goes_on_when_a_message_is_taken() {
        let (tx, mut rx) = channel(1);
        tx.send(1).await.unwrap();
        let waiting = tokio::spawn({
            let tx = tx.clone();
            async move { tx.send(2).await }
        });
        tokio::time::sleep(Duration::from_millis(50)).await;
        assert!(!waiting.is_finished(), "waits while the queue is full");
        assert_eq!(rx.recv().await, Some(1));
        waiting.await.unwrap().unwrap();
        assert_eq!(rx.recv().await, Some(2));
    }

    #[tokio::test]
    async fn a_sender_waiting_for_room_is_let_go_when_the_receiver_goes() {
        let (tx, rx) = channel(1);
        tx.send(1).await.unwrap();
        let waiting = tokio::spawn({
            let tx = tx.clone();
            async move { tx.send(2).await }
        });
        tokio::time::sleep(Duration::from_millis(50)).await;
        drop(rx);
        let given_back = tokio::time::timeout(Duration::from_secs(5), waiting).await;
        assert_eq!(given_back.expect("let go").unwrap(), Err(2));
        assert!(tx.is_closed());
        assert!(matches!(tx.try_send(3), Err(TrySendError::Closed(3))));
    }

    #[tokio::test]
    async fn a_run_of_messages_is_taken_at_once_and_makes_room_for_a_waiting_sender() {
        let (tx, mut rx) = channel(3);
        for i in 0..3 {
            tx.send(i).await.unwrap();
        }
        let waiting = tokio::spawn({
            let tx = tx.clone();
            async move { tx.send(3).await }
        });
        tokio::time::sleep(Duration::from_millis(50)).await;
        let mut run = Vec::new();
        assert_eq!(rx.recv_many(&mut run, 2).await, 2, "at most the limit");
        assert_eq!(run, [0, 1]);
        waiting.await.unwrap().unwrap();
        assert_eq!(rx.recv_many(&mut run, 10).await, 2);
        assert_eq!(run, [0, 1, 2, 3]);
        drop(tx);
        assert_eq!(rx.recv_many(&mut run, 10).await, 0, "the end");
    }

    #[tokio::test]
    async fn the_receiver_sees_the_end_once_every_sender_is_gone_and_the_queue_is_empty() {
        let (tx, mut rx) = channel(4);
        tx.send(1).await.unwrap();
        drop(tx);
        assert_eq!(rx.recv().await, Some(1));
        assert_eq!(rx.recv().await, None);
    }

    /// Many senders at once, each waiting for room in turn: nothing is lost or reordered
    /// per sender, and the queue never holds more than the bound and the racers.
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn many_senders_through_a_small_queue_lose_nothing() {
        let (tx, mut rx) = channel(4);
        let senders: Vec<_> = (0..8u64)
            .map(|s| {
                let tx = tx.clone();
                tokio::spawn(async move {
                    for i in 0..500u64 {
                        tx.send((s, i)).await.unwrap();
                    }
                })
            })
            .collect();
        drop(tx);
        let mut next = [0u64; 8];
        while let Some((s, i)) = rx.recv().await {
            assert_eq!(i, next[s as usize], "in order per sender");
            next[s as usize] += 1;
            assert!(rx.depth.queued.load(Ordering::Acquire) <= 4 + 8);
        }
        for s in senders {
            s.await.unwrap();
        }
        assert_eq!(next, [500; 8]);
    }
}
