//! Which of a relay's threads serves a match, told by a QUIC connection's first packet.
//!
//! A relay on several threads owns each match on one of them (its shard) and gives each
//! thread a UDP socket of its own on the shared port. The kernel hands each packet to the
//! socket that the first four bytes of its destination connection id name: their value, big
//! endian, modulo the number of threads. A client's first packets carry the connection id it
//! chooses, so a client that starts it with its match's [`route_key`] lands on the match's
//! thread from its first packet; the relay's own connection ids (every later packet's) name
//! the thread that took the connection. A client that does not is served all the same, its
//! connection's packets on one thread and its match on another.

/// The leading bytes of a connection id that route it.
pub const ROUTE_KEY_LEN: usize = 4;

/// The key that routes a connection to the thread of match `match_id`: FNV-1a over the id's
/// bytes (32 bits; fixed here, since clients and relays of different builds must agree).
pub fn route_key(match_id: &str) -> u32 {
    match_id.bytes().fold(0x811c_9dc5, |hash: u32, byte| {
        (hash ^ u32::from(byte)).wrapping_mul(0x0100_0193)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fnv_1a_as_published() {
        // The reference values of FNV-1a 32 (Fowler, Noll, Vo: the FNV test suite).
        assert_eq!(route_key(""), 0x811c_9dc5);
        assert_eq!(route_key("a"), 0xe40c_292c);
        assert_eq!(route_key("foobar"), 0xbf9c_f968);
    }

    #[test]
    fn matches_spread() {
        let mut threads = [0u32; 4];
        for i in 0..400 {
            threads[(route_key(&format!("match-{i}")) % 4) as usize] += 1;
        }
        assert!(
            threads.iter().all(|&n| (60..=140).contains(&n)),
            "{threads:?}"
        );
    }
}
