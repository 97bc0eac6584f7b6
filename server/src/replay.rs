//! Replay files: everything needed to re-simulate a match and check its hashes.
//!
//! Layout (format 4; 4 added commands to the frames' inputs): the 16 bytes `SPRINGLOCK-RPLY\n`, a little-endian `u32` format number,
//! then records, each framed like a wire message (varint length, bincode body). The first
//! record is the [`Header`]; then [`Record`]s in the order they happened. The server flushes
//! before it sends each frame, so a crash loses nothing a client has seen, and a reader stops
//! cleanly at a record cut short.

use bytes::BytesMut;
use serde::{Deserialize, Serialize};
use sha2::Digest;
use springlock_net::{Codec, Error as WireError, Input, PlayerId, Tick};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

/// The file's first bytes.
pub const REPLAY_MAGIC: &[u8; 16] = b"SPRINGLOCK-RPLY\n";
/// The layout version this build writes and reads.
pub const REPLAY_FORMAT: u32 = 4;
/// The largest record accepted when reading.
const MAX_RECORD: usize = 16 << 20;

/// What a replay keeps: everything needed to re-simulate the match and check its hashes.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Record {
    /// A player took a slot (or took it back).
    Joined(PlayerId, String),
    /// A player left or dropped.
    Left(PlayerId),
    /// The frame of a tick, as sent.
    Frame(Tick, Vec<(PlayerId, Input)>),
    /// A player's state hash of a tick.
    Hash(Tick, PlayerId, u64),
    /// Hashes of this tick disagreed; these players differed from the majority (every
    /// reporter, when there was none).
    Desync(Tick, Vec<PlayerId>),
    /// From this tick's frame on, this player's input delay is this many ticks.
    InputDelay(PlayerId, Tick, u16),
}

/// A file name for a match's replay that any match id maps to safely: the id's safe
/// characters, then a digest of the whole id, so that ids differing only in unsafe
/// characters do not share a file.
pub fn replay_file_name(match_id: &str) -> String {
    let safe: String = match_id
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    let digest = sha2::Sha256::digest(match_id.as_bytes());
    format!("{safe}-{}.replay", hex::encode(&digest[..4]))
}

/// What a replay starts with.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Header {
    /// The wire protocol version of the match.
    pub protocol: u32,
    /// The match id.
    pub match_id: String,
    /// The match settings (the game's scenario and seed).
    pub settings: Vec<u8>,
    /// Ticks per second.
    pub tick_rate: u16,
    /// The input delay the match started with, in ticks (changes are records).
    pub input_delay: u16,
}

/// One replay item, as framed in the file.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
enum Item {
    Header(Header),
    Record(Record),
}

/// Why a replay could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The file does not start with [`REPLAY_MAGIC`] and a format number.
    #[error("not a springlock replay (no magic bytes)")]
    NotAReplay,
    /// A replay of another layout.
    #[error("a replay of format {found}; this build reads format {REPLAY_FORMAT}")]
    Format {
        /// The file's format number.
        found: u32,
    },
    /// The records do not start with exactly one header.
    #[error("the replay's header is missing or repeated")]
    NoHeader,
    /// The bytes are corrupt (not merely cut short).
    #[error("corrupt replay: {0}")]
    Corrupt(#[from] WireError),
    /// Reading failed.
    #[error("reading the replay: {0}")]
    Io(#[from] std::io::Error),
}

/// Appends a match's records to a file (or to any writer: [`ReplayWriter::new`]).
pub struct ReplayWriter<W: Write = std::io::BufWriter<std::fs::File>> {
    file: W,
    codec: Codec<Item, Item>,
    buf: BytesMut,
}

/// How many numbered names [`ReplayWriter::create`] tries beside the first.
const NUMBERED: u32 = 9999;

impl ReplayWriter {
    /// Creates a new file at `path` and writes the header, never over an existing file:
    /// when `path` is taken (a match id used again after its end was forgotten), the first
    /// free of `NAME.1.replay`, `NAME.2.replay`, and so on. Returns the path written.
    pub fn create(path: &Path, header: Header) -> std::io::Result<(Self, PathBuf)> {
        let mut open = std::fs::OpenOptions::new();
        open.write(true).create_new(true);
        let names = (0..=NUMBERED).map(|n| match n {
            0 => path.to_owned(),
            n => path.with_extension(format!("{n}.replay")),
        });
        for name in names {
            match open.open(&name) {
                Ok(file) => return Ok((Self::new(std::io::BufWriter::new(file), header)?, name)),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
                Err(e) => return Err(e),
            }
        }
        let taken = std::io::ErrorKind::AlreadyExists;
        Err(std::io::Error::new(
            taken,
            "every numbered replay name is taken",
        ))
    }
}

impl<W: Write> ReplayWriter<W> {
    /// Writes the magic and the header to `out`, flushed; the records follow.
    pub fn new(mut out: W, header: Header) -> std::io::Result<Self> {
        out.write_all(REPLAY_MAGIC)?;
        out.write_all(&REPLAY_FORMAT.to_le_bytes())?;
        let mut w = Self {
            file: out,
            codec: Codec::new(MAX_RECORD),
            buf: BytesMut::new(),
        };
        w.item(Item::Header(header))?;
        w.file.flush()?;
        Ok(w)
    }

    /// Appends a record (buffered: [`ReplayWriter::flush`] puts it in the file).
    pub fn append(&mut self, record: Record) -> std::io::Result<()> {
        self.item(Item::Record(record))
    }

    /// Flushes everything written.
    pub fn flush(&mut self) -> std::io::Result<()> {
        self.file.flush()
    }

    fn item(&mut self, item: Item) -> std::io::Result<()> {
        self.buf.clear();
        self.codec
            .encode(item, &mut self.buf)
            .map_err(std::io::Error::other)?;
        self.file.write_all(&self.buf)
    }
}

/// A replay as read back.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Replay {
    /// The header.
    pub header: Header,
    /// The records, in order.
    pub records: Vec<Record>,
    /// Whether the file ended inside a record (a crash mid-write).
    pub truncated: bool,
}

impl Replay {
    /// Reads a replay file.
    pub fn read(path: &Path) -> Result<Self, ReplayError> {
        let mut bytes = Vec::new();
        std::fs::File::open(path)?.read_to_end(&mut bytes)?;
        Self::parse(&bytes)
    }

    /// Parses replay bytes.
    pub fn parse(bytes: &[u8]) -> Result<Self, ReplayError> {
        let rest = bytes
            .strip_prefix(REPLAY_MAGIC.as_slice())
            .ok_or(ReplayError::NotAReplay)?;
        let (format, rest) = rest
            .split_first_chunk::<4>()
            .ok_or(ReplayError::NotAReplay)?;
        let found = u32::from_le_bytes(*format);
        if found != REPLAY_FORMAT {
            return Err(ReplayError::Format { found });
        }
        let mut codec: Codec<Item, Item> = Codec::new(MAX_RECORD);
        let mut buf = BytesMut::from(rest);
        let header = match codec.decode(&mut buf)? {
            Some(Item::Header(h)) => h,
            _ => return Err(ReplayError::NoHeader),
        };
        let mut records = Vec::new();
        while let Some(item) = codec.decode(&mut buf)? {
            match item {
                Item::Record(r) => records.push(r),
                Item::Header(_) => return Err(ReplayError::NoHeader),
            }
        }
        Ok(Self {
            header,
            records,
            truncated: !buf.is_empty(),
        })
    }
}
