//! Errors of the protocol layer.

/// A stream that cannot be read on: the connection should close.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A frame claims more bytes than allowed.
    #[error("frame of {len} bytes exceeds the {max}-byte limit")]
    FrameTooLarge {
        /// The claimed length.
        len: usize,
        /// The limit.
        max: usize,
    },
    /// The length prefix runs past four bytes.
    #[error("frame length prefix is longer than four bytes")]
    BadLength,
    /// The bytes are not a message.
    #[error("malformed message: {0}")]
    Malformed(String),
    /// The transport failed.
    #[error("i/o: {0}")]
    Io(#[from] std::io::Error),
}
