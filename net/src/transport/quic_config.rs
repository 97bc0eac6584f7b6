//! What both ends of a springlock QUIC connection configure alike: windows about a TCP
//! socket's, loss detection that tolerates the reordering of a jittery path, and a
//! congestion window with a floor.
//!
//! Inputs and frames come every tick, in packets of a few dozen bytes, and a path's delay
//! varies by more than a tick: QUIC's defaults (a packet counted lost once 3 later ones or
//! 9/8 of a round trip have passed it) take a jittery path's reordering for loss. Lost
//! packets shrink the congestion window, and at a tick rate of 200 a few random losses
//! would leave a window of two packets per round trip, too small for the frames themselves,
//! which would then queue behind it (at 20 % loss, seconds). The datagrams' own repeats
//! recover what is really lost, so QUIC's loss detection waits longer, and the window never
//! falls below the 10 full packets TCP starts with (RFC 6928): several times what a match
//! sends in a round trip, while checkpoints and dumps (bulk) still follow Cubic above it.

use super::TlsClient;
use crate::{Error, QUIC_ALPN, ROUTE_KEY_LEN};
use quinn::congestion::{Controller, ControllerFactory, CubicConfig};
use quinn_proto::{ConnectionId, ConnectionIdGenerator, RandomConnectionIdGenerator, RttEstimator};
use std::any::Any;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// What the connection buffers each way (per stream and in all), about a TCP socket's share,
/// so that a peer that stops reading is seen as slow, not buffered for.
const WINDOW: u32 = 1 << 20;

/// How many later packets, and what share of the round trip, may pass a packet before QUIC
/// counts it lost.
const REORDERING_PACKETS: u32 = 16;
const REORDERING_TIME: f32 = 2.0;

/// The least congestion window, in bytes: 10 packets of 1200 bytes.
const FLOOR: u64 = 10 * 1200;

/// The shared part of both ends' transport configuration (each adds its own).
pub fn quic_transport_config() -> quinn::TransportConfig {
    let mut transport = quinn::TransportConfig::default();
    transport
        .stream_receive_window(WINDOW.into())
        .receive_window(WINDOW.into())
        .send_window(u64::from(WINDOW))
        .packet_threshold(REORDERING_PACKETS)
        .time_threshold(REORDERING_TIME)
        .congestion_controller_factory(Arc::new(Floored(CubicConfig::default())));
    transport
}

/// A client's configuration: TLS 1.3 with `tls`'s trust and springlock's ALPN, the shared
/// transport, a keep-alive, no streams opened by the relay; with `route`, every connection's
/// first destination id starts with it (see [`crate::route_key`]), the rest random.
pub fn quic_client_config(
    tls: &TlsClient,
    route: Option<u32>,
) -> Result<quinn::ClientConfig, Error> {
    let mut crypto = (*tls.rustls_config()).clone();
    crypto.alpn_protocols = vec![QUIC_ALPN.to_vec()];
    let crypto = quinn::crypto::rustls::QuicClientConfig::try_from(crypto)
        .map_err(|e| Error::Tls(e.to_string()))?;
    let mut config = quinn::ClientConfig::new(Arc::new(crypto));
    let mut transport = quic_transport_config();
    transport
        .keep_alive_interval(Some(Duration::from_secs(5)))
        .max_concurrent_bidi_streams(0u32.into())
        .max_concurrent_uni_streams(0u32.into());
    config.transport_config(Arc::new(transport));
    if let Some(route) = route {
        config.initial_dst_cid_provider(Arc::new(move || {
            // 16 bytes: the key, then 96 random bits (RFC 9000 asks at least 8 unpredictable
            // bytes of a client's first destination id).
            let mut id = RandomConnectionIdGenerator::new(16).generate_cid().to_vec();
            id[..ROUTE_KEY_LEN].copy_from_slice(&route.to_be_bytes());
            ConnectionId::new(&id)
        }));
    }
    Ok(config)
}

/// Cubic, its window never below [`FLOOR`].
struct Floored<T>(T);

impl ControllerFactory for Floored<CubicConfig> {
    fn build(self: Arc<Self>, now: Instant, current_mtu: u16) -> Box<dyn Controller> {
        let inner = Arc::new(self.0.clone()).build(now, current_mtu);
        Box::new(Floored(inner))
    }
}

impl Controller for Floored<Box<dyn Controller>> {
    fn on_sent(&mut self, now: Instant, bytes: u64, last_packet_number: u64) {
        self.0.on_sent(now, bytes, last_packet_number);
    }

    fn on_ack(&mut self, now: Instant, sent: Instant, bytes: u64, app: bool, rtt: &RttEstimator) {
        self.0.on_ack(now, sent, bytes, app, rtt);
    }

    fn on_end_acks(&mut self, now: Instant, in_flight: u64, app: bool, largest: Option<u64>) {
        self.0.on_end_acks(now, in_flight, app, largest);
    }

    fn on_congestion_event(&mut self, now: Instant, sent: Instant, persistent: bool, lost: u64) {
        self.0.on_congestion_event(now, sent, persistent, lost);
    }

    fn on_mtu_update(&mut self, new_mtu: u16) {
        self.0.on_mtu_update(new_mtu);
    }

    fn window(&self) -> u64 {
        self.0.window().max(FLOOR)
    }

    fn clone_box(&self) -> Box<dyn Controller> {
        Box::new(Floored(self.0.clone_box()))
    }

    fn initial_window(&self) -> u64 {
        self.0.initial_window().max(FLOOR)
    }

    fn into_any(self: Box<Self>) -> Box<dyn Any> {
        self
    }
}
