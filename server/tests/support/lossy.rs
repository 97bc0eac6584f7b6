//! A lossy link for UDP: a proxy on loopback that drops, delays, reorders and duplicates
//! datagrams by a seeded schedule, each way, for every client that sends through it.

use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::net::UdpSocket;

/// What the link does to each datagram, each way.
#[derive(Clone, Copy, Debug)]
pub struct Link {
    /// The share of datagrams lost.
    pub loss: f64,
    /// The one-way delay, at its middle.
    pub delay: Duration,
    /// Each datagram's delay is `delay` ± up to this, uniformly: later datagrams overtake.
    pub jitter: Duration,
    /// The share of datagrams that arrive twice (each copy with its own delay).
    pub duplicate: f64,
    /// The schedule's seed.
    pub seed: u64,
}

/// What the link did.
#[derive(Debug, Default)]
pub struct Counts {
    pub forwarded: AtomicU64,
    pub lost: AtomicU64,
    pub duplicated: AtomicU64,
    /// UDP payload bytes the clients sent (lost ones included), and the relay sent them.
    pub bytes_up: AtomicU64,
    pub bytes_down: AtomicU64,
}

/// A running proxy: clients send to `addr` instead of the target.
pub struct Proxy {
    pub addr: SocketAddr,
    pub counts: Arc<Counts>,
}

/// Starts a proxy to `target` on the current runtime.
pub async fn start(target: SocketAddr, link: Link) -> Proxy {
    let front = Arc::new(UdpSocket::bind("127.0.0.1:0").await.unwrap());
    let addr = front.local_addr().unwrap();
    let counts = Arc::new(Counts::default());
    let schedule = Arc::new(Mutex::new(Xoshiro256PlusPlus::seed_from_u64(link.seed)));
    let (front_, counts_) = (front.clone(), counts.clone());
    tokio::spawn(async move {
        let mut backs: HashMap<SocketAddr, Arc<UdpSocket>> = HashMap::new();
        let mut buf = vec![0u8; 65536];
        while let Ok((n, client)) = front_.recv_from(&mut buf).await {
            let back = match backs.get(&client) {
                Some(back) => back.clone(),
                None => {
                    // A socket of its own towards the target, and its answers back.
                    let back = Arc::new(UdpSocket::bind("127.0.0.1:0").await.unwrap());
                    back.connect(target).await.unwrap();
                    backs.insert(client, back.clone());
                    let (back_, front, counts, schedule) = (
                        back.clone(),
                        front_.clone(),
                        counts_.clone(),
                        schedule.clone(),
                    );
                    tokio::spawn(async move {
                        let mut buf = vec![0u8; 65536];
                        while let Ok(n) = back_.recv(&mut buf).await {
                            let to = Send::To(front.clone(), client);
                            pass(&buf[..n], to, link, &schedule, &counts);
                        }
                    });
                    back
                }
            };
            pass(&buf[..n], Send::Connected(back), link, &schedule, &counts_);
        }
    });
    Proxy { addr, counts }
}

enum Send {
    To(Arc<UdpSocket>, SocketAddr),
    Connected(Arc<UdpSocket>),
}

/// Loses, delays or duplicates one datagram, as the schedule says.
fn pass(data: &[u8], to: Send, link: Link, schedule: &Mutex<Xoshiro256PlusPlus>, counts: &Counts) {
    let sent = match to {
        Send::Connected(_) => &counts.bytes_up,
        Send::To(..) => &counts.bytes_down,
    };
    sent.fetch_add(data.len() as u64, Ordering::Relaxed);
    let (lost, copies, delays) = {
        let mut rng = schedule.lock().unwrap();
        let lost = rng.random_bool(link.loss);
        let copies = if rng.random_bool(link.duplicate) {
            2
        } else {
            1
        };
        let jitter = link.jitter.as_secs_f64();
        let delays: Vec<Duration> = (0..copies)
            .map(|_| {
                let d = link.delay.as_secs_f64() + rng.random_range(-jitter..=jitter);
                Duration::from_secs_f64(d.max(0.0))
            })
            .collect();
        (lost, copies, delays)
    };
    if lost {
        counts.lost.fetch_add(1, Ordering::Relaxed);
        return;
    }
    counts.forwarded.fetch_add(1, Ordering::Relaxed);
    if copies == 2 {
        counts.duplicated.fetch_add(1, Ordering::Relaxed);
    }
    let to = Arc::new(to);
    for delay in delays {
        let (data, to) = (data.to_vec(), to.clone());
        tokio::spawn(async move {
            tokio::time::sleep(delay).await;
            let _ = match &*to {
                Send::To(socket, addr) => socket.send_to(&data, addr).await,
                Send::Connected(socket) => socket.send(&data).await,
            };
        });
    }
}
