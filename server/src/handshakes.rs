//! Connections still in their handshake (TLS, QUIC, the hello), counted per address: one
//! address may hold only so many at once, so that one host opening slow handshakes cannot
//! fill the connection limit for everyone else. Behind a proxy every client shares the
//! proxy's address; such a deployment raises the limit or turns it off (0).

use std::collections::HashMap;
use std::net::{IpAddr, SocketAddr};
use std::sync::{Arc, Mutex};

/// The handshakes under way, by address.
#[derive(Debug)]
pub(crate) struct Handshakes {
    /// The most one address may hold at once (0: no limit).
    per_address: usize,
    under_way: Mutex<HashMap<IpAddr, usize>>,
}

/// One handshake under way; dropped when it ends, however it ends.
#[derive(Debug)]
pub(crate) struct Handshake {
    of: Option<(Arc<Handshakes>, IpAddr)>,
}

impl Handshakes {
    /// At most `per_address` handshakes per address at once (0: no limit).
    pub(crate) fn new(per_address: usize) -> Arc<Self> {
        let under_way = Mutex::new(HashMap::new());
        Arc::new(Self {
            per_address,
            under_way,
        })
    }

    /// A handshake from `peer`, or `None` if its address holds the most it may. A
    /// connection with no address (in memory) is not counted.
    pub(crate) fn begin(self: &Arc<Self>, peer: Option<SocketAddr>) -> Option<Handshake> {
        let Some(ip) = peer.map(|p| p.ip()).filter(|_| self.per_address > 0) else {
            return Some(Handshake { of: None });
        };
        let mut under_way = self.under_way.lock().unwrap_or_else(|e| e.into_inner());
        let count = under_way.entry(ip).or_default();
        if *count >= self.per_address {
            return None;
        }
        *count += 1;
        Some(Handshake {
            of: Some((self.clone(), ip)),
        })
    }

    /// Handshakes under way from `ip`.
    #[cfg(test)]
    fn from(&self, ip: IpAddr) -> usize {
        let under_way = self.under_way.lock().unwrap_or_else(|e| e.into_inner());
        under_way.get(&ip).copied().unwrap_or(0)
    }
}

impl Drop for Handshake {
    fn drop(&mut self) {
        let Some((handshakes, ip)) = self.of.take() else {
            return;
        };
        let mut under_way = handshakes
            .under_way
            .lock()
            .unwrap_or_else(|e| e.into_inner());
        if let Some(count) = under_way.get_mut(&ip) {
            *count -= 1;
            if *count == 0 {
                under_way.remove(&ip);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_address_holds_at_most_its_share_and_ended_handshakes_free_it() {
        let handshakes = Handshakes::new(2);
        let a: SocketAddr = "10.0.0.1:5000".parse().unwrap();
        let a_again: SocketAddr = "10.0.0.1:5001".parse().unwrap();
        let b: SocketAddr = "[::1]:5000".parse().unwrap();
        let first = handshakes.begin(Some(a)).expect("first");
        let second = handshakes
            .begin(Some(a_again))
            .expect("second, another port");
        assert!(
            handshakes.begin(Some(a)).is_none(),
            "a third from one address"
        );
        assert!(
            handshakes.begin(Some(b)).is_some(),
            "another address is not held back"
        );
        drop(first);
        let third = handshakes.begin(Some(a)).expect("room again");
        drop((second, third));
        assert_eq!(handshakes.from(a.ip()), 0);
        assert!(
            handshakes.under_way.lock().unwrap().is_empty(),
            "nothing kept"
        );
        let unlimited = Handshakes::new(0);
        let many: Vec<_> = (0..100).map(|_| unlimited.begin(Some(a))).collect();
        assert!(many.iter().all(Option::is_some));
        assert!(handshakes.begin(None).is_some(), "in memory: not counted");
    }
}
