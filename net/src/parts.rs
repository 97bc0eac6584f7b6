//! Large payloads (checkpoints, state dumps) in parts: no single message is larger than
//! [`MAX_PART`], and the receiver bounds the whole before it keeps anything.

use bytes::Bytes;
use serde::{Deserialize, Serialize};

/// The most payload bytes one part carries: well under the codec's message limit.
pub const MAX_PART: usize = 256 << 10;

/// One piece of a payload of `total` bytes, starting at `offset`.
#[derive(Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Part {
    /// The whole payload's length.
    pub total: u32,
    /// Where this piece starts.
    pub offset: u32,
    /// The piece: a view of the payload's bytes, so that cutting a payload into parts (for
    /// every joiner, every fetcher) copies nothing. Encoded as one run of bytes.
    pub bytes: Bytes,
}

impl std::fmt::Debug for Part {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (offset, len, total) = (self.offset, self.bytes.len(), self.total);
        write!(f, "Part({offset}+{len} of {total})")
    }
}

/// Why a part was not taken.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, thiserror::Error)]
pub enum PartError {
    /// The payload is larger than the receiver accepts.
    #[error("a payload of {total} bytes exceeds the limit of {max}")]
    TooLarge {
        /// Its announced length.
        total: u32,
        /// The limit.
        max: u32,
    },
    /// A part out of order, too long, past the end, or announcing another total.
    #[error("part at {offset} does not continue the payload (expected {expected})")]
    Misplaced {
        /// Where the part said it starts.
        offset: u32,
        /// Where the next part must start.
        expected: u32,
    },
}

/// Cuts `bytes` into parts, each a view of them (nothing is copied); an empty payload is
/// one empty part.
pub fn split(bytes: Bytes) -> Vec<Part> {
    let total = bytes.len() as u32;
    if bytes.is_empty() {
        return vec![Part {
            total,
            offset: 0,
            bytes,
        }];
    }
    let starts = (0..bytes.len()).step_by(MAX_PART);
    let part = |start: usize| Part {
        total,
        offset: start as u32,
        bytes: bytes.slice(start..bytes.len().min(start + MAX_PART)),
    };
    starts.map(part).collect()
}

/// A payload being received, part after part, in order.
#[derive(Clone, Debug)]
pub struct Assembly {
    total: u32,
    bytes: Vec<u8>,
}

impl Assembly {
    /// Starts from the first part, refusing payloads over `max` bytes; `Some` when that part
    /// was the whole payload.
    pub fn start(first: Part, max: usize) -> Result<(Self, Option<Vec<u8>>), PartError> {
        let max = max.min(u32::MAX as usize) as u32;
        if first.total > max {
            let total = first.total;
            return Err(PartError::TooLarge { total, max });
        }
        let mut assembly = Self {
            total: first.total,
            bytes: Vec::new(),
        };
        let done = assembly.push(first)?;
        Ok((assembly, done))
    }

    /// Adds `part` to the payload being received in `held`, starting one if it holds none;
    /// `Some` with the whole payload once the last part is in. `held` keeps what is still
    /// incomplete, and is emptied when the payload is whole or a part is rejected.
    pub fn receive(
        held: &mut Option<Assembly>,
        part: Part,
        max: usize,
    ) -> Result<Option<Vec<u8>>, PartError> {
        let (assembly, whole) = match held.take() {
            Some(mut assembly) => assembly.push(part).map(|whole| (assembly, whole))?,
            None => Assembly::start(part, max)?,
        };
        if whole.is_none() {
            *held = Some(assembly);
        }
        Ok(whole)
    }

    /// Adds the next part; `Some` with the whole payload once the last has arrived.
    pub fn push(&mut self, part: Part) -> Result<Option<Vec<u8>>, PartError> {
        let expected = self.bytes.len() as u32;
        let fits = part.bytes.len() <= MAX_PART
            && u64::from(expected) + part.bytes.len() as u64 <= u64::from(self.total);
        if part.total != self.total || part.offset != expected || !fits {
            let offset = part.offset;
            return Err(PartError::Misplaced { offset, expected });
        }
        if self.bytes.is_empty() {
            // Reserve only what has arrived, not what a part claims is coming.
            self.bytes.reserve(part.bytes.len());
        }
        self.bytes.extend_from_slice(&part.bytes);
        if self.bytes.len() as u32 == self.total {
            // Grown by doubling, it may hold up to twice the payload: held for long (a
            // checkpoint, a dump), it keeps only what it needs.
            let mut whole = std::mem::take(&mut self.bytes);
            whole.shrink_to_fit();
            return Ok(Some(whole));
        }
        Ok(None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn assemble(parts: Vec<Part>, max: usize) -> Result<Option<Vec<u8>>, PartError> {
        let mut parts = parts.into_iter();
        let (mut assembly, mut done) = Assembly::start(parts.next().expect("a part"), max)?;
        for p in parts {
            assert!(done.is_none(), "nothing after the last part");
            done = assembly.push(p)?;
        }
        Ok(done)
    }

    #[test]
    fn a_payload_survives_its_parts() {
        for len in [
            0,
            1,
            MAX_PART - 1,
            MAX_PART,
            MAX_PART + 1,
            3 * MAX_PART + 17,
        ] {
            let bytes: Vec<u8> = (0..len).map(|i| (i * 7 % 251) as u8).collect();
            let parts = split(Bytes::from(bytes.clone()));
            assert_eq!(parts.len(), len.div_ceil(MAX_PART).max(1));
            assert!(parts.iter().all(|p| p.bytes.len() <= MAX_PART));
            assert_eq!(assemble(parts, 1 << 30), Ok(Some(bytes)), "{len}");
        }
    }

    #[test]
    fn parts_are_views_of_the_payload() {
        let payload = Bytes::from(vec![5u8; 2 * MAX_PART + 1]);
        let parts = split(payload.clone());
        let offset = |p: &Part| p.bytes.as_ptr() as usize - payload.as_ptr() as usize;
        assert_eq!(
            parts.iter().map(offset).collect::<Vec<_>>(),
            [0, MAX_PART, 2 * MAX_PART]
        );
    }

    #[test]
    fn oversized_misplaced_and_inconsistent_parts_are_refused() {
        let parts = split(Bytes::from(vec![1u8; 2 * MAX_PART + 5]));
        let too_large = assemble(parts.clone(), MAX_PART);
        assert!(matches!(too_large, Err(PartError::TooLarge { .. })));
        let mut skipped = parts.clone();
        skipped.remove(1);
        assert!(matches!(
            assemble(skipped, 1 << 30),
            Err(PartError::Misplaced { .. })
        ));
        let mut other_total = parts.clone();
        other_total[1].total += 1;
        assert!(assemble(other_total, 1 << 30).is_err());
        let mut overlong = parts;
        overlong[2].bytes = Bytes::from(vec![0; 15]);
        assert!(
            assemble(overlong, 1 << 30).is_err(),
            "past the announced end"
        );
        let huge_claim = Part {
            total: u32::MAX,
            offset: 0,
            bytes: Bytes::from_static(&[0; 3]),
        };
        let (assembly, done) = Assembly::start(huge_claim, usize::MAX).expect("a claim only");
        assert!(done.is_none());
        assert!(
            assembly.bytes.capacity() < 1024,
            "nothing reserved for the claim"
        );
    }
}
