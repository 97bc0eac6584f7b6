//! A half-open link: a userland proxy between one peer and the relay stops forwarding
//! without closing either side, as a dead NAT mapping or a pulled cable would. The peer's
//! silence timer notices, it rejoins (through the proxy, on a new connection that is
//! forwarded), the relay gives it its slot back over the connection it still holds, and
//! every peer agrees to the end.

use client_demo::local::{self, LocalOptions, Route};
use springlock_net::DEFAULT_SILENCE_TIMEOUT;
use std::io::{ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// A TCP proxy that forwards each connection both ways until [`Proxy::stall`]: from then on
/// the connections it has stop moving bytes but stay open; later ones forward as before.
struct Proxy {
    addr: SocketAddr,
    /// Connections numbered below this are stalled.
    stalled_below: Arc<AtomicU64>,
    accepted: Arc<AtomicU64>,
}

impl Proxy {
    fn start(to: SocketAddr) -> Proxy {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let proxy = Proxy {
            addr: listener.local_addr().unwrap(),
            stalled_below: Arc::new(AtomicU64::new(0)),
            accepted: Arc::new(AtomicU64::new(0)),
        };
        let (stalled, accepted) = (proxy.stalled_below.clone(), proxy.accepted.clone());
        std::thread::spawn(move || {
            for client in listener.incoming() {
                let Ok(client) = client else { return };
                let Ok(relay) = TcpStream::connect(to) else {
                    return;
                };
                let n = accepted.fetch_add(1, Ordering::SeqCst);
                for (from, into) in [
                    (client.try_clone().unwrap(), relay.try_clone().unwrap()),
                    (relay, client),
                ] {
                    let stalled = stalled.clone();
                    std::thread::spawn(move || pump(from, into, n, &stalled));
                }
            }
        });
        proxy
    }

    /// Stalls every connection made so far.
    fn stall(&self) {
        let made = self.accepted.load(Ordering::SeqCst);
        self.stalled_below.store(made, Ordering::SeqCst);
    }
}

/// Copies `from` into `into` until either end closes, or holds both open, moving nothing,
/// once connection `n` is stalled.
fn pump(mut from: TcpStream, mut into: TcpStream, n: u64, stalled: &AtomicU64) {
    from.set_read_timeout(Some(Duration::from_millis(20)))
        .unwrap();
    let mut buf = [0u8; 16 * 1024];
    loop {
        if n < stalled.load(Ordering::SeqCst) {
            // Half-open: nothing moves and nothing closes, while the test runs.
            let _keep = (from, into);
            loop {
                std::thread::sleep(Duration::from_secs(1));
            }
        }
        match from.read(&mut buf) {
            Ok(0) => return,
            Ok(len) => {
                if into.write_all(&buf[..len]).is_err() {
                    return;
                }
            }
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
            Err(_) => return,
        }
    }
}

#[test]
fn a_half_open_link_is_noticed_within_the_silence_timeout_and_the_peer_rejoins_and_agrees() {
    let proxy: Arc<Mutex<Option<Proxy>>> = Arc::default();
    let route = {
        let proxy = proxy.clone();
        // Peer 1 goes through the proxy; peer 0 straight to the relay.
        Route(Arc::new(move |i, relay| match i {
            1 => {
                let started = Proxy::start(relay);
                let addr = started.addr;
                *proxy.lock().unwrap() = Some(started);
                addr
            }
            _ => relay,
        }))
    };
    let (ticks, rate) = (1200, 60);
    let options = LocalOptions {
        peers: 2,
        ticks,
        tick_rate: rate,
        seed: 5,
        route: Some(route),
        ..LocalOptions::new()
    };
    let stalled = AtomicBool::new(false);
    // Per player: when its peer last applied a new tick, and the longest it went without.
    let mut progress: std::collections::BTreeMap<u8, (u64, Instant, Duration)> = Default::default();
    let reports = local::run(&options, |status| {
        let now = Instant::now();
        for (player, peer) in &status.peers {
            let seen = progress.entry(player.0).or_insert((0, now, Duration::ZERO));
            if peer.next_tick.0 > seen.0 {
                seen.2 = seen.2.max(now - seen.1);
                (seen.0, seen.1) = (peer.next_tick.0, now);
            }
        }
        let reached = status.peers.values().map(|p| p.next_tick.0).min();
        if reached.is_some_and(|t| t >= 120) && !stalled.swap(true, Ordering::SeqCst) {
            proxy.lock().unwrap().as_ref().expect("the proxy").stall();
        }
    })
    .unwrap();
    assert!(stalled.load(Ordering::SeqCst), "the link was stalled");
    for r in &reports {
        assert_eq!(r.final_tick, ticks, "player {}", r.player);
        assert_eq!(r.final_hash, reports[0].final_hash, "player {}", r.player);
        assert!(r.desyncs.is_empty(), "player {}: {:?}", r.player, r.desyncs);
    }
    let cut: Vec<_> = reports.iter().filter(|r| r.reconnects > 0).collect();
    assert_eq!(cut.len(), 1, "one peer lost its link: {reports:?}");
    let silent = springlock_net::Disconnect::Silent(DEFAULT_SILENCE_TIMEOUT).to_string();
    assert_eq!(cut[0].reconnects, 1);
    assert_eq!(cut[0].disconnects, [silent]);
    // The stalled peer stood still for the silence timeout, then caught up within two
    // seconds more; the other never stopped.
    let still = |p: u8| progress[&p].2;
    let gap = still(cut[0].player);
    assert!(
        gap >= DEFAULT_SILENCE_TIMEOUT && gap < DEFAULT_SILENCE_TIMEOUT + Duration::from_secs(2),
        "the stalled peer stood still for {gap:?}"
    );
    let other = reports.iter().find(|r| r.reconnects == 0).unwrap().player;
    assert!(still(other) < Duration::from_secs(1), "{:?}", still(other));
}
