//! Replay files written off the async workers: one thread per server owns every match's
//! [`ReplayWriter`], takes records in batches (from all matches at once), writes them, flushes
//! each file once per batch, and then says so. A match task waits for that before it sends a
//! frame, so a frame is in the file before any client can have seen it.

use crate::replay::{Header, Record, ReplayWriter};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::mpsc;
use tokio::sync::oneshot;
use tracing::warn;

/// What a match task asks of the thread.
enum Job {
    /// Create the file and write its header.
    Open {
        file: u64,
        path: PathBuf,
        header: Header,
    },
    /// Append records; then flush and answer on `written`, if given.
    Write {
        file: u64,
        records: Vec<Record>,
        written: Option<oneshot::Sender<()>>,
    },
    /// Flush and close.
    Close { file: u64 },
    /// Answer once everything sent before is written and flushed.
    Sync { done: oneshot::Sender<()> },
}

/// The server's replay thread. Dropping every handle (and this) ends it.
#[derive(Clone)]
pub(crate) struct ReplayThread {
    jobs: mpsc::Sender<Job>,
}

/// One match's replay file, written by the thread.
pub(crate) struct ReplayFile {
    jobs: mpsc::Sender<Job>,
    file: u64,
}

impl ReplayThread {
    /// Starts the thread.
    pub(crate) fn start() -> std::io::Result<Self> {
        let (jobs, queue) = mpsc::channel();
        std::thread::Builder::new()
            .name("replay-writer".into())
            .spawn(move || run(queue))?;
        Ok(Self { jobs })
    }

    /// Opens the replay of a match at `path`; `file` must be unique among open files.
    pub(crate) fn open(&self, file: u64, path: PathBuf, header: Header) -> ReplayFile {
        let _ = self.jobs.send(Job::Open { file, path, header });
        let jobs = self.jobs.clone();
        ReplayFile { jobs, file }
    }

    /// Returns once everything sent so far (every record, every close) is in its file.
    pub(crate) async fn sync(&self) {
        let (done, synced) = oneshot::channel();
        if self.jobs.send(Job::Sync { done }).is_ok() {
            let _ = synced.await;
        }
    }
}

impl ReplayFile {
    /// Appends `records`, and returns once they are in the file (or the file has failed:
    /// then the replay stops, and the match goes on without it).
    pub(crate) async fn write(&self, records: Vec<Record>) {
        let (written, done) = oneshot::channel();
        let file = self.file;
        let job = Job::Write {
            file,
            records,
            written: Some(written),
        };
        if self.jobs.send(job).is_ok() {
            let _ = done.await;
        }
    }

    /// Appends `records` without waiting.
    pub(crate) fn append(&self, records: Vec<Record>) {
        let file = self.file;
        let written = None;
        let _ = self.jobs.send(Job::Write {
            file,
            records,
            written,
        });
    }
}

#[cfg(test)]
impl ReplayFile {
    /// A replay whose thread never writes (a disk that hangs); the queue returned with it
    /// keeps it open.
    pub(crate) fn stalled() -> (Self, impl Sized) {
        let (jobs, queue) = mpsc::channel();
        (Self { jobs, file: 0 }, queue)
    }
}

impl Drop for ReplayFile {
    fn drop(&mut self) {
        let _ = self.jobs.send(Job::Close { file: self.file });
    }
}

/// The thread: a batch is everything queued; files are flushed once per batch.
fn run(queue: mpsc::Receiver<Job>) {
    let mut files: BTreeMap<u64, ReplayWriter> = BTreeMap::new();
    while let Ok(first) = queue.recv() {
        let batch = std::iter::once(first).chain(queue.try_iter());
        let mut touched = std::collections::BTreeSet::new();
        let mut answers = Vec::new();
        for job in batch {
            match job {
                Job::Open { file, path, header } => match ReplayWriter::create(&path, header) {
                    Ok((writer, written)) => {
                        if written != path {
                            let name = written.display();
                            warn!(path = %path.display(), %name, "replay name taken: numbered");
                        }
                        files.insert(file, writer);
                    }
                    Err(e) => warn!(path = %path.display(), cause = %e, "cannot write replay"),
                },
                Job::Write {
                    file,
                    records,
                    written,
                } => {
                    if let Some(writer) = files.get_mut(&file) {
                        let result = records.into_iter().try_for_each(|r| writer.append(r));
                        if let Err(e) = result {
                            warn!(file, cause = %e, "replay write failed; replay stops");
                            files.remove(&file);
                        }
                        touched.insert(file);
                    }
                    answers.extend(written);
                }
                Job::Close { file } => {
                    if let Some(mut writer) = files.remove(&file) {
                        let _ = writer.flush();
                    }
                }
                Job::Sync { done } => answers.push(done),
            }
        }
        for file in touched {
            if let Some(writer) = files.get_mut(&file)
                && let Err(e) = writer.flush()
            {
                warn!(file, cause = %e, "replay flush failed; replay stops");
                files.remove(&file);
            }
        }
        for answer in answers {
            let _ = answer.send(());
        }
    }
}
