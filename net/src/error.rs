//! Errors of the protocol layer.

/// A stream that cannot be read on: the connection should close.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A message claims more bytes than allowed.
    #[error("message of {len} bytes exceeds the {max}-byte limit")]
    MessageTooLarge {
        /// The claimed length.
        len: usize,
        /// The limit.
        max: usize,
    },
    /// The length prefix runs past four bytes.
    #[error("message length prefix is longer than four bytes")]
    BadLength,
    /// The bytes are not a message (bincode's reason, for people).
    #[error("malformed message: {0}")]
    Malformed(String),
    /// A message this side built could not be encoded (bincode's reason, for people).
    #[error("message cannot be encoded: {0}")]
    Unencodable(String),
    /// The transport failed.
    #[error("i/o: {0}")]
    Io(#[from] std::io::Error),
    /// TLS refused the connection: the relay's certificate (expired, for another name, not
    /// the pinned one, from an unknown authority), or the relay refused this client's TLS.
    /// rustls's reason, for people.
    #[error("tls: {0}")]
    Tls(String),
}
