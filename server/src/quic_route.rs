//! QUIC on every shard: a UDP socket per shard on the one QUIC port (`SO_REUSEPORT`), a
//! classic BPF program that gives each packet to the socket its destination connection id
//! names, and connection ids that name the shard that issued them (the layout is
//! `springlock_net::route_key`'s). A connection's packets, its cryptography and its driver
//! then run on one shard, and a client that routes by its match's key lands on the match's.
//!
//! Routing by connection id, not by address, keeps a connection on its shard when a NAT
//! gives it a new port. Where that cannot be set up (not Linux, a socket not bound to be
//! shared, a kernel that refuses the program), QUIC is served from one socket on the first
//! shard, and the log says why.

use springlock_net::ROUTE_KEY_LEN;
use std::net::UdpSocket;

/// The length of the relay's connection ids: the key, then 64 random bits.
const CID_LEN: usize = ROUTE_KEY_LEN + 8;

/// What each QUIC socket asks the kernel to buffer each way: a busy shard that falls behind
/// for a moment (a burst of handshakes) loses no packets to a full buffer, which would cost
/// a handshake seconds of retransmission backoff. The kernel caps it (`net.core.rmem_max`).
const SOCKET_BUFFER: usize = 4 << 20;

/// Binds `addr` for QUIC with `SO_REUSEPORT` (where there is one), so that each shard can
/// bind a socket of its own beside it. Port 0 is first resolved to a port nobody uses: the
/// kernel may give a shared socket any port another shared socket of the same user holds,
/// and the two would then split each other's packets.
pub(crate) fn bind(mut addr: std::net::SocketAddr) -> std::io::Result<UdpSocket> {
    if addr.port() == 0 {
        addr.set_port(UdpSocket::bind(addr)?.local_addr()?.port());
    }
    shared(addr)
}

/// A socket bound to `addr` with `SO_REUSEPORT`.
fn shared(addr: std::net::SocketAddr) -> std::io::Result<UdpSocket> {
    let socket = socket2::Socket::new(
        socket2::Domain::for_address(addr),
        socket2::Type::DGRAM,
        Some(socket2::Protocol::UDP),
    )?;
    // Smaller buffers than asked for still work.
    let _ = socket.set_recv_buffer_size(SOCKET_BUFFER);
    let _ = socket.set_send_buffer_size(SOCKET_BUFFER);
    #[cfg(target_os = "linux")]
    socket.set_reuse_port(true)?;
    socket.bind(&addr.into())?;
    Ok(socket.into())
}

/// One socket per shard (`shards` of them, the first `first`) with the packets routed
/// between them; or `first` alone, if they cannot be.
pub(crate) fn sockets(first: &UdpSocket, shards: usize) -> std::io::Result<Vec<UdpSocket>> {
    let one = || Ok(vec![first.try_clone()?]);
    // The relay's ids leave 16 bits of the key random.
    if shards <= 1 || shards > usize::from(u16::MAX) {
        return one();
    }
    #[cfg(target_os = "linux")]
    match linux::group(first, shards) {
        Ok(sockets) => return Ok(sockets),
        Err(e) => tracing::warn!(cause = %e, "QUIC is served on one thread"),
    }
    #[cfg(not(target_os = "linux"))]
    tracing::info!("QUIC is served on one thread (routing packets needs Linux)");
    one()
}

/// The relay's connection ids for shard `shard` of `shards`: the key (its value modulo
/// `shards` is `shard`, the rest of it random), then random bytes.
pub(crate) struct ShardIds {
    pub(crate) shard: u32,
    pub(crate) shards: u32,
}

impl quinn::ConnectionIdGenerator for ShardIds {
    fn generate_cid(&mut self) -> quinn::ConnectionId {
        let mut id: [u8; CID_LEN] = rand::random();
        // A random multiple of `shards` below 2^32 (shards < 2^16), plus the shard.
        let multiple = u32::from(u16::from_be_bytes([id[0], id[1]]));
        let key = multiple * self.shards + self.shard;
        id[..ROUTE_KEY_LEN].copy_from_slice(&key.to_be_bytes());
        quinn::ConnectionId::new(&id)
    }

    fn cid_len(&self) -> usize {
        CID_LEN
    }

    fn cid_lifetime(&self) -> Option<std::time::Duration> {
        None
    }
}

#[cfg(target_os = "linux")]
mod linux {
    use libc::{
        BPF_A, BPF_ABS, BPF_ALU, BPF_B, BPF_JGE, BPF_JMP, BPF_JSET, BPF_K, BPF_LD, BPF_MOD,
        BPF_RET, BPF_W, sock_filter, sock_fprog,
    };
    use nix::sys::socket::{setsockopt, sockopt::AttachReusePortCbpf};
    use std::net::UdpSocket;

    /// The shards' sockets, `first` first: the kernel numbers a port's sockets in the order
    /// they were bound, and the program's answer is that number.
    pub(super) fn group(first: &UdpSocket, shards: usize) -> std::io::Result<Vec<UdpSocket>> {
        let addr = first.local_addr()?;
        let mut sockets = vec![first.try_clone()?];
        for _ in 1..shards {
            // Fails unless `first` was bound with SO_REUSEPORT too.
            sockets.push(super::shared(addr)?);
        }
        let shards = u32::try_from(shards).map_err(std::io::Error::other)?;
        let filter = program(shards);
        let program = sock_fprog {
            len: filter.len() as u16,
            filter: filter.as_ptr().cast_mut(),
        };
        // The program belongs to the port's group, whichever socket it is set on.
        setsockopt(first, AttachReusePortCbpf, &program)?;
        Ok(sockets)
    }

    /// Reads the destination connection id's first four bytes (the packet is the UDP
    /// payload): after the first byte in a short header; after the first byte, the version
    /// and the id's length in a long one. Answers their value modulo `shards`; for a long
    /// header whose id is shorter than a key, a number past the sockets, which makes the
    /// kernel choose by the addresses' hash. (A packet too short to read answers 0: a
    /// shard's endpoint drops it.)
    fn program(shards: u32) -> [sock_filter; 11] {
        let op = |code: u32| code as u16;
        let stmt = |code, k| sock_filter {
            code: op(code),
            jt: 0,
            jf: 0,
            k,
        };
        let jump = |code, k, jt, jf| sock_filter {
            code: op(code),
            jt,
            jf,
            k,
        };
        [
            /* 0 */ stmt(BPF_LD | BPF_B | BPF_ABS, 0),
            /* 1 */ jump(BPF_JMP | BPF_JSET | BPF_K, 0x80, 3, 0),
            // Short header: the id from byte 1.
            /* 2 */
            stmt(BPF_LD | BPF_W | BPF_ABS, 1),
            /* 3 */ stmt(BPF_ALU | BPF_MOD | BPF_K, shards),
            /* 4 */ stmt(BPF_RET | BPF_A, 0),
            // Long header: the id's length at byte 5, the id from byte 6.
            /* 5 */
            stmt(BPF_LD | BPF_B | BPF_ABS, 5),
            /* 6 */ jump(BPF_JMP | BPF_JGE | BPF_K, 4, 0, 3),
            /* 7 */ stmt(BPF_LD | BPF_W | BPF_ABS, 6),
            /* 8 */ stmt(BPF_ALU | BPF_MOD | BPF_K, shards),
            /* 9 */ stmt(BPF_RET | BPF_A, 0),
            /* 10 */ stmt(BPF_RET | BPF_K, u32::MAX),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use quinn::ConnectionIdGenerator;

    #[test]
    fn ids_name_their_shard() {
        for shards in [1, 2, 3, 7, 64] {
            for shard in 0..shards {
                let mut ids = ShardIds { shard, shards };
                for _ in 0..50 {
                    let id = ids.generate_cid();
                    assert_eq!(id.len(), CID_LEN);
                    let key = u32::from_be_bytes(id[..ROUTE_KEY_LEN].try_into().unwrap());
                    assert_eq!(key % shards, shard);
                }
            }
        }
    }
}
