//! Framing: a varint length, then the message in bincode, with a hard limit on the length.
//!
//! The codec never touches I/O (tokio-util's `Decoder`/`Encoder`), checks a frame's length
//! before reserving memory for it, and treats anything malformed as a corrupt stream.

use crate::Error;
use bytes::{Buf, BufMut, BytesMut};
use serde::Serialize;
use serde::de::DeserializeOwned;
use std::marker::PhantomData;

/// The default largest frame: 1 MiB, enough for state dumps of demo-sized worlds.
pub const DEFAULT_MAX_FRAME: usize = 1 << 20;

/// The one bincode configuration of the protocol: little-endian, varint integers.
fn config() -> bincode::config::Configuration {
    bincode::config::standard()
}

/// Encodes `Out` messages and decodes `In` messages, each as `varint length | bincode body`.
#[derive(Debug)]
pub struct Codec<In, Out> {
    max_frame: usize,
    _types: PhantomData<fn(Out) -> In>,
}

impl<In, Out> Default for Codec<In, Out> {
    fn default() -> Self {
        Self::new(DEFAULT_MAX_FRAME)
    }
}

impl<In, Out> Clone for Codec<In, Out> {
    fn clone(&self) -> Self {
        Self::new(self.max_frame)
    }
}

impl<In, Out> Codec<In, Out> {
    /// A codec refusing frames longer than `max_frame` bytes (at most 2^28).
    pub fn new(max_frame: usize) -> Self {
        Self {
            max_frame: max_frame.min(1 << 28),
            _types: PhantomData,
        }
    }
}

/// Reads a LEB128 length of at most four bytes: `Ok(None)` if more bytes are needed.
fn read_length(src: &[u8]) -> Result<Option<(usize, usize)>, Error> {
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

impl<In: DeserializeOwned, Out> tokio_util::codec::Decoder for Codec<In, Out> {
    type Item = In;
    type Error = Error;

    fn decode(&mut self, src: &mut BytesMut) -> Result<Option<In>, Error> {
        let Some((len, prefix)) = read_length(src)? else {
            return Ok(None);
        };
        if len > self.max_frame {
            return Err(Error::FrameTooLarge {
                len,
                max: self.max_frame,
            });
        }
        if src.len() < prefix + len {
            src.reserve(prefix + len - src.len());
            return Ok(None);
        }
        src.advance(prefix);
        let body = src.split_to(len);
        let (msg, used) = bincode::serde::decode_from_slice(&body, config())
            .map_err(|e| Error::Malformed(e.to_string()))?;
        if used != len {
            return Err(Error::Malformed(format!(
                "{} bytes after the message",
                len - used
            )));
        }
        Ok(Some(msg))
    }
}

impl<In, Out: Serialize> tokio_util::codec::Encoder<Out> for Codec<In, Out> {
    type Error = Error;

    fn encode(&mut self, msg: Out, dst: &mut BytesMut) -> Result<(), Error> {
        let body = bincode::serde::encode_to_vec(&msg, config())
            .map_err(|e| Error::Malformed(e.to_string()))?;
        if body.len() > self.max_frame {
            return Err(Error::FrameTooLarge {
                len: body.len(),
                max: self.max_frame,
            });
        }
        let mut len = body.len();
        dst.reserve(body.len() + 4);
        loop {
            let byte = (len & 0x7f) as u8;
            len >>= 7;
            if len == 0 {
                dst.put_u8(byte);
                break;
            }
            dst.put_u8(byte | 0x80);
        }
        dst.extend_from_slice(&body);
        Ok(())
    }
}

/// The encoded size of a message, length prefix included: for budgets and reports.
pub fn encoded_len<M: Serialize>(msg: &M) -> usize {
    let body = bincode::serde::encode_to_vec(msg, config()).map_or(0, |b| b.len());
    let mut prefix = 1;
    while body >> (7 * prefix) > 0 {
        prefix += 1;
    }
    prefix + body
}
