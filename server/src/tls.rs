//! TLS on the TCP listener and the WebSocket endpoint (`--tls`): the relay's certificate from
//! PEM files, or one made at start for local use, self-signed, whose fingerprint clients pin.
//!
//! The handshake runs on the listener's runtime, before the hello (or the WebSocket
//! upgrade); an encrypted TCP stream then moves to its match's shard like a plain socket, its
//! TLS state with it.

use crate::Stats;
use crate::listener::Socket;
use rustls::pki_types::pem::PemObject;
use rustls::pki_types::{CertificateDer, PrivateKeyDer};
use springlock_net::Fingerprint;
use std::path::{Path, PathBuf};
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio_rustls::TlsAcceptor;
use tokio_rustls::server::TlsStream;

/// The relay's TLS: its certificate and key, ready to accept connections.
#[derive(Clone)]
pub struct Tls {
    acceptor: TlsAcceptor,
    /// The same certificate for QUIC: TLS 1.3 only, with the protocol's ALPN.
    quic: Arc<rustls::ServerConfig>,
    fingerprint: Fingerprint,
    self_signed: bool,
}

/// Why the relay's TLS could not be set up; each says which file and what is wrong.
#[derive(Debug, thiserror::Error)]
pub enum TlsConfigError {
    /// A certificate or key file could not be read.
    #[error("reading {path}: {cause}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why not.
        cause: std::io::Error,
    },
    /// The certificate file holds no PEM certificate, or a bad one.
    #[error("the certificate is not a PEM certificate chain: {0}")]
    Certificate(String),
    /// The key file holds no PEM private key, or a bad one.
    #[error("the key is not a PEM private key: {0}")]
    Key(String),
    /// rustls refused the pair (a key that is not the certificate's, say).
    #[error("the certificate and key cannot be used: {0}")]
    Refused(String),
}

impl Tls {
    /// The certificate chain (the relay's first) and private key in the PEM files at
    /// `cert` and `key`.
    pub fn from_files(cert: &Path, key: &Path) -> Result<Self, TlsConfigError> {
        let read = |path: &Path| {
            std::fs::read(path).map_err(|cause| TlsConfigError::Read {
                path: path.to_owned(),
                cause,
            })
        };
        Self::from_pem(&read(cert)?, &read(key)?)
    }

    /// A certificate chain and private key, as PEM.
    pub fn from_pem(cert: &[u8], key: &[u8]) -> Result<Self, TlsConfigError> {
        let chain = CertificateDer::pem_slice_iter(cert)
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| TlsConfigError::Certificate(e.to_string()))?;
        if chain.is_empty() {
            return Err(TlsConfigError::Certificate("none found".into()));
        }
        let key =
            PrivateKeyDer::from_pem_slice(key).map_err(|e| TlsConfigError::Key(e.to_string()))?;
        Self::new(chain, key, false)
    }

    /// A new self-signed certificate for `names` (DNS names or IP addresses), for local use:
    /// clients trust it by its [`Tls::fingerprint`], which changes at every start.
    pub fn self_signed(names: Vec<String>) -> Result<Self, TlsConfigError> {
        let made = rcgen::generate_simple_self_signed(names)
            .map_err(|e| TlsConfigError::Refused(e.to_string()))?;
        let key = PrivateKeyDer::try_from(made.signing_key.serialize_der())
            .map_err(|e| TlsConfigError::Key(e.to_string()))?;
        Self::new(vec![made.cert.der().clone()], key, true)
    }

    fn new(
        chain: Vec<CertificateDer<'static>>,
        key: PrivateKeyDer<'static>,
        self_signed: bool,
    ) -> Result<Self, TlsConfigError> {
        let fingerprint = Fingerprint::of(&chain[0]);
        let refused = |e: rustls::Error| TlsConfigError::Refused(e.to_string());
        let builder = rustls::ServerConfig::builder_with_provider(springlock_net::tls_provider());
        let mut quic = builder
            .clone()
            .with_protocol_versions(&[&rustls::version::TLS13])
            .and_then(|b| {
                b.with_no_client_auth()
                    .with_single_cert(chain.clone(), key.clone_key())
            })
            .map_err(refused)?;
        quic.alpn_protocols = vec![springlock_net::QUIC_ALPN.to_vec()];
        let config = builder
            .with_safe_default_protocol_versions()
            .and_then(|b| b.with_no_client_auth().with_single_cert(chain, key))
            .map_err(refused)?;
        Ok(Self {
            quic: Arc::new(quic),
            acceptor: TlsAcceptor::from(Arc::new(config)),
            fingerprint,
            self_signed,
        })
    }

    /// The SHA-256 fingerprint of the relay's certificate: what a client pins.
    pub fn fingerprint(&self) -> Fingerprint {
        self.fingerprint
    }

    /// The rustls configuration QUIC uses.
    pub(crate) fn quic(&self) -> Arc<rustls::ServerConfig> {
        self.quic.clone()
    }

    /// Whether the certificate was made at start (clients can only pin it).
    pub fn is_self_signed(&self) -> bool {
        self.self_signed
    }

    /// The TLS handshake on `stream`; a failure is counted as refused (`tls_handshake`)
    /// unless the client only went away before a word (a port probe, a health check).
    pub(crate) async fn accept<S: Socket>(
        &self,
        stream: S,
        stats: &Stats,
    ) -> Option<TlsStream<Movable<S>>> {
        use std::io::ErrorKind::*;
        match self.acceptor.accept(Movable::new(stream)).await {
            Ok(stream) => Some(stream),
            Err(e)
                if matches!(
                    e.kind(),
                    UnexpectedEof | ConnectionReset | ConnectionAborted | BrokenPipe
                ) =>
            {
                None
            }
            Err(e) => {
                tracing::debug!(cause = %e, "TLS handshake failed");
                stats.count_closed("tls_handshake");
                None
            }
        }
    }
}

impl std::fmt::Debug for Tls {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Tls")
            .field("fingerprint", &self.fingerprint)
            .field("self_signed", &self.self_signed)
            .finish()
    }
}

/// A socket under TLS that can leave its runtime while the TLS state stays around it.
pub struct Movable<S: Socket>(Place<S>);

enum Place<S: Socket> {
    Here(S),
    Moving(S::Moving),
    /// Between the two (a failed move).
    Gone,
}

impl<S: Socket> Movable<S> {
    /// The socket, on this runtime.
    pub(crate) fn new(socket: S) -> Self {
        Self(Place::Here(socket))
    }

    /// Takes the socket off this runtime; whatever is layered on it stays.
    pub(crate) fn detach(&mut self) -> std::io::Result<()> {
        self.0 = match std::mem::replace(&mut self.0, Place::Gone) {
            Place::Here(socket) => Place::Moving(socket.detach()?),
            _ => return Err(std::io::ErrorKind::NotConnected.into()),
        };
        Ok(())
    }

    /// Puts the socket on the current runtime.
    pub(crate) fn attach(&mut self) -> std::io::Result<()> {
        self.0 = match std::mem::replace(&mut self.0, Place::Gone) {
            Place::Moving(socket) => Place::Here(S::attach(socket)?),
            _ => return Err(std::io::ErrorKind::NotConnected.into()),
        };
        Ok(())
    }

    fn here(self: Pin<&mut Self>) -> std::io::Result<Pin<&mut S>> {
        match &mut self.get_mut().0 {
            Place::Here(socket) => Ok(Pin::new(socket)),
            _ => Err(std::io::ErrorKind::NotConnected.into()),
        }
    }
}

impl<S: Socket> AsyncRead for Movable<S> {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<std::io::Result<()>> {
        match self.here() {
            Ok(socket) => socket.poll_read(cx, buf),
            Err(e) => Poll::Ready(Err(e)),
        }
    }
}

impl<S: Socket> AsyncWrite for Movable<S> {
    fn poll_write(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<std::io::Result<usize>> {
        match self.here() {
            Ok(socket) => socket.poll_write(cx, buf),
            Err(e) => Poll::Ready(Err(e)),
        }
    }

    fn poll_flush(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        match self.here() {
            Ok(socket) => socket.poll_flush(cx),
            Err(e) => Poll::Ready(Err(e)),
        }
    }

    fn poll_shutdown(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        match self.here() {
            Ok(socket) => socket.poll_shutdown(cx),
            Err(e) => Poll::Ready(Err(e)),
        }
    }
}

/// The TLS stream moves whole: its socket is taken off one runtime and put on the other
/// inside it.
impl<S: Socket> Socket for TlsStream<Movable<S>> {
    type Moving = Self;

    fn detach(mut self) -> std::io::Result<Self> {
        self.get_mut().0.detach()?;
        Ok(self)
    }

    fn attach(mut moving: Self) -> std::io::Result<Self> {
        moving.get_mut().0.attach()?;
        Ok(moving)
    }
}
