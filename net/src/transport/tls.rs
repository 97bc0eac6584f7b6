//! TLS under the TCP transport (feature `tls`): rustls driven by hand over the non-blocking
//! socket, so a TLS connection never blocks either, its handshake included.

use crate::{Error, Fingerprint};
use rustls::client::danger::{HandshakeSignatureValid, ServerCertVerified, ServerCertVerifier};
use rustls::crypto::{CryptoProvider, WebPkiSupportedAlgorithms};
use rustls::pki_types::pem::PemObject;
use rustls::pki_types::{CertificateDer, ServerName, UnixTime};
use rustls::{ClientConfig, ClientConnection, DigitallySignedStruct, RootCertStore};
use std::io::{ErrorKind, Read, Write};
use std::net::{IpAddr, TcpStream};
use std::sync::Arc;

/// How a client trusts a relay over TLS, and the name it checks the relay's certificate
/// against. Made once and shared by every connection (it is cheap to clone).
#[derive(Clone)]
pub struct TlsClient {
    config: Arc<ClientConfig>,
    /// `None`: the address's IP (a pinned certificate names nothing the client checks).
    name: Option<ServerName<'static>>,
}

/// Why a [`TlsClient`] could not be made.
#[derive(Debug, thiserror::Error)]
pub enum TlsSetupError {
    /// The relay's name is neither a DNS name nor an IP address.
    #[error("{0:?} is not a DNS name or an IP address")]
    BadName(String),
    /// The roots are not PEM certificates.
    #[error("the root certificates are not PEM: {0}")]
    BadRoots(String),
    /// The PEM holds no certificate.
    #[error("no root certificate given")]
    NoRoots,
}

impl TlsClient {
    /// Trusts exactly the certificate with this fingerprint: a relay's self-signed one,
    /// whose fingerprint it printed. Name and dates are not checked (the pin is the trust);
    /// the relay must still prove it holds the certificate's key.
    pub fn pinned(fingerprint: Fingerprint) -> Self {
        let provider = provider();
        let verifier = Arc::new(Pinned {
            fingerprint,
            algorithms: provider.signature_verification_algorithms,
        });
        let config = ClientConfig::builder_with_provider(provider)
            .with_safe_default_protocol_versions()
            .expect("ring supports the default versions")
            .dangerous()
            .with_custom_certificate_verifier(verifier)
            .with_no_client_auth();
        Self {
            config: Arc::new(config),
            name: None,
        }
    }

    /// Trusts a certificate for `name` issued by one of the PEM certificates in `roots_pem`
    /// (a deployment's own certificate authority), checking dates and name as browsers do.
    pub fn with_roots(name: &str, roots_pem: &[u8]) -> Result<Self, TlsSetupError> {
        let mut roots = RootCertStore::empty();
        for cert in CertificateDer::pem_slice_iter(roots_pem) {
            let cert = cert.map_err(|e| TlsSetupError::BadRoots(e.to_string()))?;
            roots
                .add(cert)
                .map_err(|e| TlsSetupError::BadRoots(e.to_string()))?;
        }
        if roots.is_empty() {
            return Err(TlsSetupError::NoRoots);
        }
        Self::verified(name, roots)
    }

    /// Trusts a certificate for `name` issued by a public certificate authority (the
    /// Mozilla root program's, as `webpki-roots` carries them).
    pub fn public(name: &str) -> Result<Self, TlsSetupError> {
        let roots = RootCertStore::from_iter(webpki_roots::TLS_SERVER_ROOTS.iter().cloned());
        Self::verified(name, roots)
    }

    fn verified(name: &str, roots: RootCertStore) -> Result<Self, TlsSetupError> {
        let name = ServerName::try_from(name.to_owned())
            .map_err(|_| TlsSetupError::BadName(name.to_owned()))?;
        let config = ClientConfig::builder_with_provider(provider())
            .with_safe_default_protocol_versions()
            .expect("ring supports the default versions")
            .with_root_certificates(roots)
            .with_no_client_auth();
        Ok(Self {
            config: Arc::new(config),
            name: Some(name),
        })
    }

    /// The rustls configuration, for a client that does its own I/O (tokio-rustls, say).
    pub fn rustls_config(&self) -> Arc<ClientConfig> {
        self.config.clone()
    }

    /// The name to check the relay at `ip` by: the one given, or (pinned) the IP itself.
    pub fn server_name(&self, ip: IpAddr) -> ServerName<'static> {
        let ip = ServerName::IpAddress(ip.into());
        self.name.clone().unwrap_or(ip)
    }

    /// A client connection to the relay at `ip`, its hello queued.
    pub(super) fn connection(&self, ip: IpAddr) -> Result<ClientConnection, Error> {
        ClientConnection::new(self.config.clone(), self.server_name(ip)).map_err(tls_error)
    }
}

impl std::fmt::Debug for TlsClient {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TlsClient")
            .field("name", &self.name)
            .finish_non_exhaustive()
    }
}

/// The crypto provider of both ends (the relay's too): ring, named rather than taken as
/// the process default, so that another crate enabling a second provider cannot make the
/// choice ambiguous. ring is plain C and Rust and builds for every target the engine runs
/// on; rustls deprecates it only for lacking post-quantum key exchange, which its other
/// provider (aws-lc-rs, a CMake build) has.
#[allow(deprecated)]
pub fn provider() -> Arc<CryptoProvider> {
    Arc::new(rustls::crypto::ring::default_provider())
}

/// The host of an address written `host:port`, for a certificate's name: `[::1]:7777` and
/// `::1` give `::1`, `example.com:7777` and `example.com` give `example.com`. Only a
/// bracketed IPv6 address carries a port after its colons; a bare one is all host.
pub fn certificate_host(address: &str) -> &str {
    if let Some(rest) = address.strip_prefix('[') {
        return rest.split_once(']').map_or(rest, |(host, _)| host);
    }
    match address.split_once(':') {
        Some((host, port)) if !port.contains(':') => host,
        _ => address,
    }
}

fn tls_error(e: rustls::Error) -> Error {
    Error::Tls(e.to_string())
}

/// Accepts the one certificate whose fingerprint is pinned, and checks the handshake's
/// signatures against it (so only the holder of its key passes).
#[derive(Debug)]
struct Pinned {
    fingerprint: Fingerprint,
    algorithms: WebPkiSupportedAlgorithms,
}

/// The relay's certificate is not the pinned one.
#[derive(Debug, thiserror::Error)]
#[error("the relay's certificate has fingerprint {found}, not the pinned {pinned}")]
struct WrongPin {
    found: Fingerprint,
    pinned: Fingerprint,
}

impl ServerCertVerifier for Pinned {
    fn verify_server_cert(
        &self,
        end_entity: &CertificateDer<'_>,
        _intermediates: &[CertificateDer<'_>],
        _name: &ServerName<'_>,
        _ocsp: &[u8],
        _now: UnixTime,
    ) -> Result<ServerCertVerified, rustls::Error> {
        let found = Fingerprint::of(end_entity);
        if found == self.fingerprint {
            return Ok(ServerCertVerified::assertion());
        }
        let wrong = WrongPin {
            found,
            pinned: self.fingerprint,
        };
        Err(rustls::Error::InvalidCertificate(
            rustls::CertificateError::Other(rustls::OtherError(Arc::new(wrong))),
        ))
    }

    fn verify_tls12_signature(
        &self,
        message: &[u8],
        cert: &CertificateDer<'_>,
        dss: &DigitallySignedStruct,
    ) -> Result<HandshakeSignatureValid, rustls::Error> {
        rustls::crypto::verify_tls12_signature(message, cert, dss, &self.algorithms)
    }

    fn verify_tls13_signature(
        &self,
        message: &[u8],
        cert: &CertificateDer<'_>,
        dss: &DigitallySignedStruct,
    ) -> Result<HandshakeSignatureValid, rustls::Error> {
        rustls::crypto::verify_tls13_signature(message, cert, dss, &self.algorithms)
    }

    fn supported_verify_schemes(&self) -> Vec<rustls::SignatureScheme> {
        self.algorithms.supported_schemes()
    }
}

/// Takes as much of `buf` as TLS buffers now (it holds what is written before the
/// handshake ends) and sends what the socket takes; `WouldBlock` if it took nothing.
pub(super) fn write(
    tls: &mut ClientConnection,
    stream: &mut TcpStream,
    buf: &[u8],
) -> std::io::Result<usize> {
    let mut taken = tls.writer().write(buf)?;
    send_records(tls, stream)?;
    if taken == 0 {
        // TLS's buffer was full; sending may have made room.
        taken = tls.writer().write(buf)?;
        send_records(tls, stream)?;
    }
    if taken == 0 && !buf.is_empty() {
        return Err(ErrorKind::WouldBlock.into());
    }
    Ok(taken)
}

/// Sends the records TLS has ready (handshake, alerts, data), as far as the socket takes
/// them; the rest waits for the next call.
pub(super) fn send_records(
    tls: &mut ClientConnection,
    stream: &mut TcpStream,
) -> std::io::Result<()> {
    while tls.wants_write() {
        match tls.write_tls(stream) {
            Ok(0) => return Err(ErrorKind::WriteZero.into()),
            Ok(_) => {}
            Err(e) if e.kind() == ErrorKind::WouldBlock => return Ok(()),
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

/// Reads decrypted bytes into `buf`, as a socket's `read` would: `Ok(0)` once the relay
/// has closed (with TLS's close_notify), `WouldBlock` when nothing is there yet. A TLS
/// failure (a certificate refused, a record forged) is an `InvalidData` error holding
/// [`Refused`].
pub(super) fn read(
    tls: &mut ClientConnection,
    stream: &mut TcpStream,
    buf: &mut [u8],
) -> std::io::Result<usize> {
    loop {
        match tls.reader().read(buf) {
            Err(e) if e.kind() == ErrorKind::WouldBlock => {}
            done => return done,
        }
        // Nothing decrypted yet: read records (at the end of the stream, the reader says
        // whether it ended cleanly).
        tls.read_tls(stream)?;
        let processed = tls.process_new_packets();
        // The handshake's answers, or the alert that says why it failed. A failed write is
        // the write side's to report; what arrived is still read.
        let _ = send_records(tls, stream);
        if let Err(e) = processed {
            return Err(std::io::Error::new(ErrorKind::InvalidData, Refused(e)));
        }
    }
}

/// What TLS refused, carried inside an I/O error until [`error`] unwraps it.
#[derive(Debug, thiserror::Error)]
#[error(transparent)]
pub(super) struct Refused(rustls::Error);

/// The transport's error for `e`: [`Error::Tls`] if TLS refused, else [`Error::Io`].
pub(super) fn error(e: std::io::Error) -> Error {
    match e
        .get_ref()
        .and_then(|inner| inner.downcast_ref::<Refused>())
    {
        Some(Refused(refused)) => tls_error(refused.clone()),
        None => Error::Io(e),
    }
}

#[cfg(test)]
mod tests {
    use super::certificate_host;

    #[test]
    fn the_host_of_an_address_drops_its_port_and_brackets_only() {
        for (address, host) in [
            ("example.com:7777", "example.com"),
            ("example.com", "example.com"),
            ("127.0.0.1:7777", "127.0.0.1"),
            ("[::1]:7777", "::1"),
            ("[::1]", "::1"),
            ("::1", "::1"),
            ("fe80::1:2", "fe80::1:2"),
            ("[fe80::1", "fe80::1"),
            (":7777", ""),
            ("", ""),
        ] {
            assert_eq!(certificate_host(address), host, "{address}");
        }
    }
}
