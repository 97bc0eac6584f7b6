//! Shards: one single-threaded runtime per worker thread, each owning whole matches.
//!
//! A match's task and its players' connections all run on its shard, so the messages between
//! them never wake another thread, and nothing on the hot path is shared between threads.
//! The listener reads a connection's hello, then hands the socket (and whatever it has read
//! beyond the hello) to the shard of the hello's match.

use tokio::runtime::Handle;
use tokio::sync::oneshot;

/// The worker threads and their runtimes; dropping them stops the threads.
pub(crate) struct Shards {
    handles: Vec<Handle>,
    /// Each thread runs until its sender is dropped.
    stops: Vec<oneshot::Sender<()>>,
    threads: Vec<std::thread::JoinHandle<()>>,
}

impl Shards {
    /// `n` shards (at least one), each on its own thread.
    pub(crate) fn start(n: usize) -> std::io::Result<Self> {
        let mut shards = Self {
            handles: Vec::new(),
            stops: Vec::new(),
            threads: Vec::new(),
        };
        for i in 0..n.max(1) {
            let runtime = tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()?;
            let (stop, stopped) = oneshot::channel::<()>();
            shards.handles.push(runtime.handle().clone());
            shards.stops.push(stop);
            let thread = std::thread::Builder::new()
                .name(format!("relay-worker-{i}"))
                .spawn(move || {
                    runtime.block_on(async {
                        let _ = stopped.await;
                    });
                })?;
            shards.threads.push(thread);
        }
        Ok(shards)
    }

    /// One shard: the current runtime (no threads of its own).
    pub(crate) fn current() -> Self {
        Self {
            handles: vec![Handle::current()],
            stops: Vec::new(),
            threads: Vec::new(),
        }
    }

    /// The runtime of the shard that owns match `id`.
    pub(crate) fn of(&self, id: &str) -> &Handle {
        &self.handles[self.index_of(id)]
    }

    /// The number of the shard that owns match `id`: the same for the same id, always,
    /// chosen by the match's [`springlock_net::route_key`], as the QUIC sockets route its
    /// packets.
    pub(crate) fn index_of(&self, id: &str) -> usize {
        springlock_net::route_key(id) as usize % self.handles.len()
    }

    /// Every shard's runtime, in order (shard `i` owns the matches whose key is `i` modulo
    /// their number).
    pub(crate) fn handles(&self) -> &[Handle] {
        &self.handles
    }
}

impl Drop for Shards {
    fn drop(&mut self) {
        self.stops.clear();
        let here = std::thread::current().id();
        for thread in self.threads.drain(..) {
            // A shard cannot wait for itself to end.
            if thread.thread().id() != here {
                let _ = thread.join();
            }
        }
    }
}
