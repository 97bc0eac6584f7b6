//! The datagram wire: acknowledgements against a plain set of ticks, datagrams built and
//! split, and hostile datagrams refused without panicking.

use bytes::{Bytes, BytesMut};
use proptest::prelude::*;
use springlock_net::datagram::{
    Ack, Arrival, DatagramHeader, MAX_HEADER, Peek, Received, Unacked, decode_datagram,
    encode_datagram, peek,
};
use springlock_net::{
    ClientCodec, ClientMsg, Error, PlayerId, ServerCodec, ServerMsg, Tick, Welcome,
};
use std::collections::BTreeSet;
use std::time::{Duration, Instant};

proptest! {
    /// Whatever order ticks arrive in, `Received` says new exactly for the first arrival of
    /// each tick within 64 of the newest, and its acknowledgement covers exactly those.
    #[test]
    fn received_ticks_agree_with_a_set(ticks in prop::collection::vec(0u64..300, 1..200)) {
        let mut received = Received::default();
        let mut seen = BTreeSet::new();
        for &t in &ticks {
            let highest = seen.last().copied().unwrap_or(t).max(t);
            let expected = if seen.contains(&t) {
                Arrival::Seen
            } else if highest - t > 64 {
                Arrival::TooOld
            } else {
                Arrival::New
            };
            // Once the newest moves on, what fell out of the window reads as too old.
            let got = received.insert(Tick(t));
            if expected == Arrival::Seen && highest - t > 64 {
                prop_assert_eq!(got, Arrival::TooOld);
            } else {
                prop_assert_eq!(got, expected);
            }
            if got == Arrival::New {
                seen.insert(t);
            }
            let ack = received.ack().unwrap();
            prop_assert_eq!(ack.highest, Tick(highest));
            for back in 0..=70u64 {
                let Some(tick) = highest.checked_sub(back) else { break };
                let covered = back <= 64 && seen.contains(&tick);
                prop_assert_eq!(ack.covers(Tick(tick)), covered, "tick {}", tick);
            }
            prop_assert!(!ack.covers(Tick(highest + 1)));
        }
    }
}

#[test]
fn nothing_is_acknowledged_before_anything_arrives() {
    assert_eq!(Received::default().ack(), None);
}

#[test]
fn a_jump_far_ahead_forgets_what_came_before() {
    let mut received = Received::default();
    for t in 0..10 {
        received.insert(Tick(t));
    }
    assert_eq!(received.insert(Tick(u64::MAX)), Arrival::New);
    let ack = received.ack().unwrap();
    assert_eq!(ack.below, 0);
    assert_eq!(received.insert(Tick(5)), Arrival::TooOld);
}

fn input(tick: u64) -> Bytes {
    let mut bytes = BytesMut::new();
    let msg = ClientMsg::Input {
        tick: Tick(tick),
        forces: Vec::new(),
        command: Vec::new(),
        hash: Some((Tick(tick), tick)),
    };
    ClientCodec::default().encode(msg, &mut bytes).unwrap();
    bytes.freeze()
}

fn ticks_in(datagram: &[u8]) -> Vec<u64> {
    let (_, messages) = decode_datagram(datagram).unwrap();
    let mut codec = ServerCodec::default();
    messages
        .into_iter()
        .map(|m| match codec.decode(&mut BytesMut::from(m)).unwrap() {
            Some(ClientMsg::Input { tick, .. }) => tick.0,
            other => panic!("{other:?}"),
        })
        .collect()
}

#[test]
fn a_datagram_carries_the_newest_entry_and_the_unacknowledged_before_it() {
    let header = DatagramHeader {
        player: Some(PlayerId(3)),
        ack: None,
    };
    let mut unacked = Unacked::default();
    let now = Instant::now();
    for t in 0..10 {
        unacked.push(Tick(t), input(t), now);
    }
    let datagram = unacked.datagram(&header, 3, 1200).unwrap();
    assert_eq!(ticks_in(&datagram), [6, 7, 8, 9]);
    assert_eq!(decode_datagram(&datagram).unwrap().0, header);
    // Acknowledged entries are not repeated.
    unacked.acked(Ack {
        highest: Tick(8),
        below: 0b11,
    });
    let datagram = unacked.datagram(&header, 3, 1200).unwrap();
    assert_eq!(ticks_in(&datagram), [3, 4, 5, 9]);
    // As many as fit: here the header and two entries.
    let size = encode_datagram(&header, []).len() + 2 * input(0).len();
    assert_eq!(
        ticks_in(&unacked.datagram(&header, 3, size).unwrap()),
        [5, 9]
    );
    assert!(
        unacked
            .datagram(&header, 3, size - 2 * input(0).len())
            .is_none()
    );
}

#[test]
fn unacknowledged_entries_come_due_oldest_first() {
    let mut unacked = Unacked::default();
    let start = Instant::now();
    for t in 0..5 {
        unacked.push(Tick(t), input(t), start + Duration::from_millis(10 * t));
    }
    let due = unacked.overdue(start + Duration::from_millis(25), Duration::from_millis(10));
    assert_eq!(due, [input(0), input(1)]);
    assert_eq!(unacked.len(), 3);
    unacked.forget_before(Tick(4));
    assert_eq!(unacked.take_all(), [input(4)]);
    assert!(unacked.is_empty());
}

#[test]
fn a_header_never_exceeds_its_stated_size() {
    let largest = DatagramHeader {
        player: Some(PlayerId(u8::MAX)),
        ack: Some(Ack {
            highest: Tick(u64::MAX),
            below: u64::MAX,
        }),
    };
    assert!(encode_datagram(&largest, []).len() <= MAX_HEADER);
}

#[test]
fn hostile_datagrams_are_refused_without_panicking() {
    let header = DatagramHeader {
        player: Some(PlayerId(1)),
        ack: None,
    };
    let good = encode_datagram(&header, [&input(7)[..]]);
    assert_eq!(ticks_in(&good), [7]);
    let malformed = |bytes: &[u8]| matches!(decode_datagram(bytes), Err(Error::Malformed(_)));
    assert!(malformed(&[]), "empty");
    assert!(malformed(&[0xff; 40]), "garbage");
    assert!(malformed(&good[..good.len() - 1]), "a message cut short");
    let mut claims_more = encode_datagram(&header, []);
    claims_more.extend_from_slice(&[0xff, 0xff, 0xff, 0x7f, 1, 2, 3]);
    assert!(
        malformed(&claims_more),
        "a length of 256 MiB in a few bytes"
    );
    let mut bad_length = encode_datagram(&header, []);
    bad_length.extend_from_slice(&[0x80; 8]);
    assert!(malformed(&bad_length), "a length that never ends");
    // Whatever the bytes, no panic.
    let mut state = 0x2545_f491_4f6c_dd1du64;
    for len in 0..2000 {
        let bytes: Vec<u8> = (0..len % 300)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                state as u8
            })
            .collect();
        let _ = decode_datagram(&bytes);
        let _ = peek(&bytes);
    }
}

#[test]
fn a_welcome_is_peeked_at_as_one() {
    let welcome = ServerMsg::Welcome(Welcome {
        player: PlayerId(2),
        role: springlock_net::Role::Player,
        tick_rate: 30,
        input_delay: 3,
        settings: vec![1, 2, 3],
        limits: springlock_net::InputLimits {
            max_forces_per_tick: 64,
            max_force_bits: i64::MAX,
            max_command_bytes: 64,
        },
        roster: vec![(PlayerId(2), "ada".into())],
        next_tick: Tick(0),
        checkpoint: None,
    });
    let mut wire = BytesMut::new();
    ServerCodec::default().encode(welcome, &mut wire).unwrap();
    assert_eq!(peek(&wire), Some(Peek::Welcome));
    assert_eq!(peek(&[0x00]), None, "an empty body");
}
