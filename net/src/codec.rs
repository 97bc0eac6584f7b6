//! Framing: a varint length, then the message in bincode, with a hard limit on the length.
//!
//! The codec never touches I/O, checks a message's length before reserving memory for it,
//! treats anything malformed as a corrupt stream, and counts the bytes it encoded and
//! decoded, so nobody serialises a message a second time to learn its size. With the
//! `tokio-codec` feature it is also a tokio-util `Decoder`/`Encoder`.

use crate::{Error, ServerMsg};
use bytes::{Buf, BufMut, Bytes, BytesMut};
use serde::Serialize;
use serde::de::DeserializeOwned;
use std::marker::PhantomData;

/// The default largest message: 1 MiB, enough for state dumps of demo-sized worlds.
pub const DEFAULT_MAX_MESSAGE: usize = 1 << 20;

/// The one bincode configuration of the protocol: little-endian, varint integers.
pub(crate) fn config() -> bincode::config::Configuration {
    bincode::config::standard()
}

/// Bytes that crossed a codec or a transport each way, length prefixes included.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Traffic {
    /// Bytes sent (encoded).
    pub sent: u64,
    /// Bytes received (decoded).
    pub received: u64,
}

/// Encodes `Out` messages and decodes `In` messages, each as `varint length | bincode body`.
#[derive(Debug)]
pub struct Codec<In, Out> {
    max_message: usize,
    traffic: Traffic,
    _types: PhantomData<fn(Out) -> In>,
}

impl<In, Out> Default for Codec<In, Out> {
    fn default() -> Self {
        Self::new(DEFAULT_MAX_MESSAGE)
    }
}

impl<In, Out> Clone for Codec<In, Out> {
    fn clone(&self) -> Self {
        Self::new(self.max_message)
    }
}

impl<In, Out> Codec<In, Out> {
    /// A codec refusing messages longer than `max_message` bytes. A four-byte LEB128 prefix
    /// holds lengths below 2^28, so larger limits are lowered to that.
    pub fn new(max_message: usize) -> Self {
        Self {
            max_message: max_message.min((1 << 28) - 1),
            traffic: Traffic::default(),
            _types: PhantomData,
        }
    }

    /// Bytes encoded and decoded so far.
    pub fn traffic(&self) -> Traffic {
        self.traffic
    }
}

/// Reads a LEB128 length of at most four bytes: `Ok(None)` if more bytes are needed.
pub(crate) fn read_length(src: &[u8]) -> Result<Option<(usize, usize)>, Error> {
    let mut len = 0usize;
    for (i, &b) in src.iter().enumerate().take(4) {
        len |= usize::from(b & 0x7f) << (7 * i);
        if b & 0x80 == 0 {
            return Ok(Some((len, i + 1)));
        }
    }
    if src.len() >= 4 {
        Err(Error::BadLength)
    } else {
        Ok(None)
    }
}

/// The length of the first message in `src`, its prefix included, once its prefix is
/// complete; None before, or if the prefix is not one.
pub fn framed_len(src: &[u8]) -> Option<usize> {
    let (len, prefix) = read_length(src).ok()??;
    prefix.checked_add(len)
}

/// How many bytes at the front of `src` are whole messages (each a LEB128 length and its
/// body): where a stream of messages may be cut without splitting one. A length prefix that
/// is not one ends the count there.
pub fn whole_messages(src: &[u8]) -> usize {
    let mut at = 0;
    while let Ok(Some((len, prefix))) = read_length(&src[at..]) {
        let end = at + prefix + len;
        if end > src.len() {
            break;
        }
        at = end;
    }
    at
}

/// The most a message still arriving reserves in the read buffer at a time.
const GROWTH_STEP: usize = 64 << 10;

/// Appends `len` as a LEB128 length prefix.
fn put_length(dst: &mut impl BufMut, mut len: usize) {
    loop {
        let byte = (len & 0x7f) as u8;
        len >>= 7;
        if len == 0 {
            dst.put_u8(byte);
            return;
        }
        dst.put_u8(byte | 0x80);
    }
}

/// Bytes of the LEB128 prefix of a body of `len` bytes.
fn prefix_len(len: usize) -> usize {
    let mut prefix = 1;
    while len >> (7 * prefix) > 0 {
        prefix += 1;
    }
    prefix
}

impl<In: DeserializeOwned, Out> Codec<In, Out> {
    /// The next message in `src`, consuming its bytes; `Ok(None)` if it is not complete yet.
    pub fn decode(&mut self, src: &mut BytesMut) -> Result<Option<In>, Error> {
        let Some((len, prefix)) = read_length(src)? else {
            return Ok(None);
        };
        if len > self.max_message {
            return Err(Error::MessageTooLarge {
                len,
                max: self.max_message,
            });
        }
        if src.len() < prefix + len {
            // Room for what is still to come, but no more than a step of it at once: the
            // claimed length is only a claim, and a stranger's claims must not reserve
            // memory before the bytes arrive.
            src.reserve((prefix + len - src.len()).min(GROWTH_STEP));
            return Ok(None);
        }
        src.advance(prefix);
        // Decoded in place, then skipped: splitting the body off would make the buffer shared
        // (an allocation, then atomic counts on every message).
        let decoded = springlock_sim::decode_bounded(&src[..len], config());
        src.advance(len);
        let (msg, used) = decoded.map_err(|e| Error::Malformed(e.to_string()))?;
        if used != len {
            return Err(Error::Malformed(format!(
                "{} bytes after the message",
                len - used
            )));
        }
        self.traffic.received += (prefix + len) as u64;
        Ok(Some(msg))
    }
}

impl<In, Out: Serialize> Codec<In, Out> {
    /// Appends `msg`, framed, to `dst` (left as it was if `msg` cannot be).
    ///
    /// The body is encoded in place, after room for the longest prefix, and moved up to its
    /// prefix once its length is known: encoding it into a vector of its own first cost an
    /// allocation, and a few more as it grew, for every message.
    pub fn encode(&mut self, msg: Out, dst: &mut BytesMut) -> Result<(), Error> {
        let start = dst.len();
        dst.put_bytes(0, LONGEST_PREFIX);
        let encoded = bincode::serde::encode_into_writer(&msg, Appender(dst), config());
        let len = dst.len() - start - LONGEST_PREFIX;
        if let Err(e) = encoded {
            dst.truncate(start);
            return Err(Error::Unencodable(e.to_string()));
        }
        if len > self.max_message {
            dst.truncate(start);
            let max = self.max_message;
            return Err(Error::MessageTooLarge { len, max });
        }
        let prefix = prefix_len(len);
        dst.copy_within(start + LONGEST_PREFIX.., start + prefix);
        dst.truncate(start + prefix + len);
        let mut at = &mut dst[start..start + prefix];
        put_length(&mut at, len);
        self.traffic.sent += (prefix + len) as u64;
        Ok(())
    }
}

/// The longest LEB128 prefix of any length.
const LONGEST_PREFIX: usize = usize::BITS.div_ceil(7) as usize;

/// Encodes onto the end of a buffer.
struct Appender<'a>(&'a mut BytesMut);

impl bincode::enc::write::Writer for Appender<'_> {
    fn write(&mut self, bytes: &[u8]) -> Result<(), bincode::error::EncodeError> {
        self.0.extend_from_slice(bytes);
        Ok(())
    }
}

#[cfg(feature = "tokio-codec")]
impl<In: DeserializeOwned, Out> tokio_util::codec::Decoder for Codec<In, Out> {
    type Item = In;
    type Error = Error;

    fn decode(&mut self, src: &mut BytesMut) -> Result<Option<In>, Error> {
        Codec::decode(self, src)
    }
}

#[cfg(feature = "tokio-codec")]
impl<In, Out: Serialize> tokio_util::codec::Encoder<Out> for Codec<In, Out> {
    type Error = Error;

    fn encode(&mut self, msg: Out, dst: &mut BytesMut) -> Result<(), Error> {
        Codec::encode(self, msg, dst)
    }
}

/// The encoded size of a message, length prefix included, measured without allocating: for
/// budgets and simulated links, where no codec carries the message.
pub fn encoded_len<M: Serialize>(msg: &M) -> usize {
    let mut size = bincode::enc::write::SizeWriter::default();
    let body = bincode::serde::encode_into_writer(msg, &mut size, config())
        .map_or(0, |()| size.bytes_written);
    prefix_len(body) + body
}

/// A message carrying a payload's part, framed as on the wire without copying the part's
/// bytes: the head (the length prefix and every byte before the part's bytes) and those
/// bytes, to be written one after the other. A relay sends a payload to many this way, every
/// recipient's parts views of the one payload. None for other messages.
pub fn framed_part(msg: &ServerMsg) -> Option<(Bytes, Bytes)> {
    // Asked of every message the relay sends: a frame is not cloned to learn it is no part.
    if !matches!(msg, ServerMsg::Checkpoint { .. } | ServerMsg::Dump { .. }) {
        return None;
    }
    let mut hollow = msg.clone();
    let (ServerMsg::Checkpoint { part, .. } | ServerMsg::Dump { part, .. }) = &mut hollow else {
        return None;
    };
    let bytes = std::mem::take(&mut part.bytes);
    // The part's bytes are the message's last field: a hollow part ends in their length,
    // 0, one byte, which the real length replaces.
    let mut head = bincode::serde::encode_to_vec(&hollow, config()).ok()?;
    head.pop();
    let len = bincode::serde::encode_to_vec(bytes.len() as u64, config()).ok()?;
    head.extend_from_slice(&len);
    let mut framed = BytesMut::with_capacity(head.len() + 4);
    put_length(&mut framed, head.len() + bytes.len());
    framed.extend_from_slice(&head);
    Some((framed.freeze(), bytes))
}
