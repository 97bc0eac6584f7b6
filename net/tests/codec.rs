//! The codec round-trips every message, in any split of the byte stream, and refuses
//! oversized, malformed and hostile input without panicking or over-allocating.

use bytes::BytesMut;
use proptest::prelude::*;
use springlock_net::{
    ClientCodec, ClientMsg, CloseReason, Codec, Desync, EndReason, Error, Force, Input, NodeId,
    Part, PlayerId, Rejection, ServerCodec, ServerMsg, Tick, Token, encoded_len, framed_part,
    whole_messages,
};

fn force() -> impl Strategy<Value = Force> {
    (any::<u32>(), any::<[i64; 3]>()).prop_map(|(n, bits)| Force {
        node: NodeId(n),
        bits,
    })
}

fn input() -> impl Strategy<Value = Input> {
    (
        prop::collection::vec(force(), 0..8),
        prop::collection::vec(any::<u8>(), 0..80),
    )
        .prop_map(|(forces, command)| Input { forces, command })
}

fn client_msg() -> impl Strategy<Value = ClientMsg> {
    prop_oneof![
        (
            any::<u32>(),
            ".{0,40}",
            ".{0,20}",
            any::<u64>(),
            prop::collection::vec(any::<u8>(), 0..64),
            any::<Option<u8>>()
        )
            .prop_map(|(protocol, match_id, name, secs, settings, rejoin)| {
                let expires = std::time::UNIX_EPOCH + std::time::Duration::from_secs(secs >> 2);
                ClientMsg::Hello {
                    protocol,
                    token: Token::mint(b"secret", &match_id, &name, expires),
                    match_id,
                    settings,
                    rejoin: rejoin.map(PlayerId),
                }
            }),
        (any::<u64>(), input(), any::<Option<(u64, u64)>>()).prop_map(|(tick, input, hash)| {
            ClientMsg::Input {
                tick: Tick(tick),
                forces: input.forces,
                command: input.command,
                hash: hash.map(|(t, h)| (Tick(t), h)),
            }
        }),
        Just(ClientMsg::Start),
        (any::<u64>(), prop::collection::vec(any::<u64>(), 0..600)).prop_map(|(t, hashes)| {
            ClientMsg::Hashes {
                first: Tick(t),
                hashes,
            }
        }),
        Just(ClientMsg::Leave),
        any::<u64>().prop_map(|nonce| ClientMsg::Pong { nonce }),
        (any::<u64>(), part()).prop_map(|(t, part)| ClientMsg::Dump {
            tick: Tick(t),
            part
        }),
        (any::<u64>(), any::<u64>(), part()).prop_map(|(t, hash, part)| {
            ClientMsg::Checkpoint {
                tick: Tick(t),
                hash,
                part,
            }
        }),
        any::<u64>().prop_map(|t| ClientMsg::BadCheckpoint { tick: Tick(t) }),
    ]
}

fn part() -> impl Strategy<Value = Part> {
    (
        any::<u32>(),
        any::<u32>(),
        prop::collection::vec(any::<u8>(), 0..300),
    )
        .prop_map(|(total, offset, bytes)| Part {
            total,
            offset,
            bytes: bytes.into(),
        })
}

fn server_msg() -> impl Strategy<Value = ServerMsg> {
    prop_oneof![
        (
            any::<u64>(),
            prop::collection::vec((any::<u8>(), input()), 0..8)
        )
            .prop_map(|(t, inputs)| ServerMsg::Frame {
                tick: Tick(t),
                inputs: inputs.into_iter().map(|(p, i)| (PlayerId(p), i)).collect(),
            }),
        (
            any::<u64>(),
            prop::collection::vec(prop::collection::vec(any::<u8>(), 1..4), 0..4)
        )
            .prop_map(|(t, groups)| {
                ServerMsg::Desync(Desync {
                    tick: Tick(t),
                    groups: groups
                        .into_iter()
                        .map(|g| g.into_iter().map(PlayerId).collect())
                        .collect(),
                })
            }),
        (any::<u64>(), any::<u64>(), any::<u64>()).prop_map(|(t, n, window)| {
            ServerMsg::Rejected(Rejection::BeyondWindow {
                tick: Tick(t),
                next_tick: Tick(n),
                window,
            })
        }),
        ".{0,30}".prop_map(|reason| ServerMsg::Closing(CloseReason::Unreadable { reason })),
        Just(ServerMsg::MatchEnded(EndReason::TickLimit)),
        (any::<u64>(), any::<u64>(), part()).prop_map(|(t, hash, part)| {
            ServerMsg::Checkpoint {
                tick: Tick(t),
                hash,
                part,
            }
        }),
        (any::<u8>(), any::<u64>(), part()).prop_map(|(p, t, part)| ServerMsg::Dump {
            player: PlayerId(p),
            tick: Tick(t),
            part,
        }),
        any::<Option<u64>>().prop_map(|t| ServerMsg::Fallback {
            checkpoint: t.map(Tick)
        }),
        any::<u64>().prop_map(|t| ServerMsg::Resync {
            checkpoint: Tick(t)
        }),
        (any::<u64>(), any::<u8>(), any::<u8>()).prop_map(|(t, u, r)| {
            ServerMsg::CheckpointDisputed {
                tick: Tick(t),
                uploader: PlayerId(u),
                reporter: PlayerId(r),
            }
        }),
        (any::<u64>(), any::<Option<u32>>())
            .prop_map(|(nonce, rtt_us)| ServerMsg::Ping { nonce, rtt_us }),
        (any::<u64>(), any::<u16>()).prop_map(|(t, delay)| ServerMsg::InputDelay {
            from: Tick(t),
            delay
        }),
    ]
}

proptest! {
    #[test]
    fn client_messages_round_trip_in_any_split(msgs in prop::collection::vec(client_msg(), 1..6), cut in any::<prop::sample::Index>()) {
        let mut codec = ClientCodec::default();
        let mut wire = BytesMut::new();
        for m in &msgs {
            codec.encode(m.clone(), &mut wire).unwrap();
        }
        let mut server = ServerCodec::default();
        let cut = cut.index(wire.len() + 1);
        let mut stream = BytesMut::from(&wire[..cut]);
        let mut got = Vec::new();
        while let Some(m) = server.decode(&mut stream).unwrap() {
            got.push(m);
        }
        stream.extend_from_slice(&wire[cut..]);
        while let Some(m) = server.decode(&mut stream).unwrap() {
            got.push(m);
        }
        prop_assert_eq!(got, msgs);
        prop_assert!(stream.is_empty());
    }

    #[test]
    fn server_messages_round_trip(m in server_msg()) {
        let mut wire = BytesMut::new();
        ServerCodec::default().encode(m.clone(), &mut wire).unwrap();
        prop_assert_eq!(wire.len(), encoded_len(&m));
        prop_assert_eq!(ClientCodec::default().decode(&mut wire).unwrap(), Some(m));
    }

    #[test]
    fn whole_messages_cuts_a_stream_only_between_messages(msgs in prop::collection::vec(server_msg(), 1..6), cut in any::<prop::sample::Index>()) {
        let mut codec = ServerCodec::default();
        let mut wire = BytesMut::new();
        let mut ends = vec![0];
        for m in msgs {
            codec.encode(m, &mut wire).unwrap();
            ends.push(wire.len());
        }
        let cut = cut.index(wire.len() + 1);
        let whole = whole_messages(&wire[..cut]);
        prop_assert_eq!(whole, ends.into_iter().filter(|&e| e <= cut).max().unwrap());
    }

    #[test]
    fn random_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..256)) {
        let mut stream = BytesMut::from(&bytes[..]);
        let mut codec = ServerCodec::default();
        while let Ok(Some(_)) = codec.decode(&mut stream) {}
        prop_assert!(whole_messages(&bytes) <= bytes.len());
    }
}

#[test]
fn a_message_over_the_limit_is_refused_before_it_arrives() {
    let mut codec: Codec<ClientMsg, ServerMsg> = Codec::new(1000);
    // Claims 2^27 bytes; only the prefix has arrived.
    let mut stream = BytesMut::from(&[0x80, 0x80, 0x80, 0x40][..]);
    match codec.decode(&mut stream) {
        Err(Error::MessageTooLarge { len, max: 1000 }) => assert_eq!(len, 1 << 27),
        other => panic!("{other:?}"),
    }
    assert!(
        stream.capacity() < 1 << 20,
        "nothing reserved for the claimed message"
    );
}

/// A message is appended after what the buffer holds, its LEB128 prefix as long as its body
/// needs (one, two, three bytes), the body bincode's own; one over the limit leaves the
/// buffer as it was.
#[test]
fn a_message_is_appended_with_the_shortest_prefix_and_one_too_large_leaves_nothing() {
    let config = bincode::config::standard();
    let mut codec = ServerCodec::new(1 << 20);
    let mut buf = BytesMut::from(&b"before"[..]);
    let mut expected = b"before".to_vec();
    for (size, prefix) in [(10, 1), (200, 2), (20_000, 3)] {
        let msg = ServerMsg::PlayerJoined(PlayerId(3), "x".repeat(size));
        let body = bincode::serde::encode_to_vec(&msg, config).unwrap();
        let mut len = body.len();
        let before = expected.len();
        loop {
            let byte = (len & 0x7f) as u8;
            len >>= 7;
            expected.push(if len == 0 { byte } else { byte | 0x80 });
            if len == 0 {
                break;
            }
        }
        assert_eq!(expected.len() - before, prefix, "a {size}-byte message");
        expected.extend_from_slice(&body);
        codec.encode(msg, &mut buf).unwrap();
        assert_eq!(&buf[..], &expected[..], "a {size}-byte message");
    }
    let mut small = ServerCodec::new(100);
    let too_large = ServerMsg::PlayerJoined(PlayerId(3), "x".repeat(200));
    assert!(matches!(
        small.encode(too_large, &mut buf),
        Err(Error::MessageTooLarge { max: 100, .. })
    ));
    assert_eq!(&buf[..], &expected[..], "nothing appended");
    assert_eq!(small.traffic().sent, 0);
}

/// The claimed length of a message within the limit is a claim: the buffer grows as its
/// bytes arrive, not all at once when its prefix does.
#[test]
fn a_message_within_the_limit_reserves_only_as_its_bytes_arrive() {
    let max = 64 << 20;
    let mut codec: Codec<ClientMsg, ServerMsg> = Codec::new(max);
    let mut stream = BytesMut::new();
    let mut prefix = Vec::new();
    let mut len = max;
    while len >= 0x80 {
        prefix.push((len as u8 & 0x7f) | 0x80);
        len >>= 7;
    }
    prefix.push(len as u8);
    stream.extend_from_slice(&prefix);
    assert!(matches!(codec.decode(&mut stream), Ok(None)));
    assert!(
        stream.capacity() <= 1 << 20,
        "{} bytes reserved for a claim of {max}",
        stream.capacity()
    );
    // A megabyte of it arrives: still no more than a step beyond what is here.
    stream.extend_from_slice(&vec![0; 1 << 20]);
    assert!(matches!(codec.decode(&mut stream), Ok(None)));
    assert!(stream.capacity() <= 3 << 20, "{}", stream.capacity());
}

#[test]
fn a_length_prefix_past_four_bytes_is_refused() {
    let mut stream = BytesMut::from(&[0xff, 0xff, 0xff, 0xff, 0x01][..]);
    assert!(matches!(
        ServerCodec::default().decode(&mut stream),
        Err(Error::BadLength)
    ));
}

#[test]
fn garbage_and_trailing_bytes_inside_a_message_are_malformed() {
    let mut stream = BytesMut::from(&[3, 0xee, 0xee, 0xee][..]);
    assert!(matches!(
        ServerCodec::default().decode(&mut stream),
        Err(Error::Malformed(_))
    ));
    let mut wire = BytesMut::new();
    ClientCodec::default()
        .encode(ClientMsg::Start, &mut wire)
        .unwrap();
    let mut padded = BytesMut::from(&[wire[0] + 1][..]);
    padded.extend_from_slice(&wire[1..]);
    padded.extend_from_slice(&[0]);
    assert!(matches!(
        ServerCodec::default().decode(&mut padded),
        Err(Error::Malformed(_))
    ));
}

#[test]
fn a_hostile_vector_length_inside_a_message_does_not_allocate() {
    // An Input claiming 2^60 forces, in a 12-byte message.
    let mut body = vec![1u8, 5]; // variant Input, tick 5
    body.extend([0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0x0f].map(|b| b as u8)); // u64 varint marker follows
    let mut stream = BytesMut::from(&[body.len() as u8][..]);
    stream.extend_from_slice(&body);
    assert!(ServerCodec::default().decode(&mut stream).is_err());
}

#[test]
fn the_common_messages_are_tiny() {
    let idle = ClientMsg::Input {
        tick: Tick(1234),
        forces: vec![],
        command: Vec::new(),
        hash: Some((Tick(1230), u64::MAX)),
    };
    // 1 length + 1 variant + 3 tick + 1 no forces + 1 no command + 1 some + 3 tick + 9 hash.
    assert_eq!(
        encoded_len(&idle),
        20,
        "an idle tick: input for a tick plus the hash of an earlier one"
    );
    let empty = ServerMsg::Frame {
        tick: Tick(1234),
        inputs: vec![],
    };
    assert_eq!(
        encoded_len(&empty),
        6,
        "1 length + 1 variant + 3 tick + 1 no inputs"
    );
    let one = ServerMsg::Frame {
        tick: Tick(1234),
        inputs: vec![(
            PlayerId(2),
            Input {
                forces: vec![Force {
                    node: NodeId(40),
                    bits: [1 << 34, 0, -(1 << 33)],
                }],
                command: vec![7, 0, 255],
            },
        )],
    };
    assert_eq!(
        encoded_len(&one),
        32,
        "one player pushing one node, with a 3-byte command: 26 bytes more"
    );
}

proptest! {
    /// A part framed head and bytes apart is the codec's framing of it, byte for byte (at
    /// every width of bincode's varint length and of the frame's LEB128 prefix), and its bytes
    /// are the part's own, not a copy.
    #[test]
    fn a_part_framed_without_copying_is_the_codecs_framing(
        len in prop_oneof![0usize..300, 60_000usize..70_000, Just(springlock_net::MAX_PART)],
        total in any::<u32>(),
        offset in any::<u32>(),
        tick in any::<u64>(),
        hash in any::<u64>(),
        player in any::<u8>(),
    ) {
        let bytes = bytes::Bytes::from(vec![0xa5; len]);
        let part = Part { total, offset, bytes: bytes.clone() };
        let (tick, player) = (Tick(tick), PlayerId(player));
        for msg in [
            ServerMsg::Checkpoint { tick, hash, part: part.clone() },
            ServerMsg::Dump { player, tick, part: part.clone() },
        ] {
            let (head, body) = framed_part(&msg).expect("a part");
            prop_assert_eq!(body.as_ptr(), bytes.as_ptr());
            let mut wire = BytesMut::new();
            ServerCodec::new(usize::MAX).encode(msg, &mut wire).unwrap();
            prop_assert_eq!(&wire[..head.len()], &head[..]);
            prop_assert_eq!(&wire[head.len()..], &body[..]);
        }
        let other = ServerMsg::DumpRequest { tick };
        prop_assert!(framed_part(&other).is_none(), "not a part");
    }
}

#[test]
fn the_codec_counts_the_bytes_it_moves_and_encoded_len_agrees() {
    let mut client = ClientCodec::default();
    let mut server = ServerCodec::default();
    let msgs = [
        ClientMsg::Start,
        ClientMsg::Dump {
            tick: Tick(9),
            part: springlock_net::split(vec![7; 300].into()).remove(0),
        },
        ClientMsg::Input {
            tick: Tick(70_000),
            forces: vec![Force::new(
                NodeId(5),
                springlock_sim::Vec3::from_int(1, -2, 3),
            )],
            command: Vec::new(),
            hash: Some((Tick(69_997), u64::MAX)),
        },
    ];
    let mut wire = BytesMut::new();
    let mut expected = 0;
    for m in msgs.clone() {
        expected += encoded_len(&m) as u64;
        client.encode(m, &mut wire).unwrap();
        assert_eq!(client.traffic().sent, expected);
        assert_eq!(
            wire.len() as u64,
            expected,
            "encoded_len is the bytes on the wire"
        );
    }
    for m in msgs {
        assert_eq!(server.decode(&mut wire).unwrap(), Some(m));
    }
    assert_eq!(server.traffic().received, expected);
    assert_eq!(server.traffic().sent, 0);
}

#[test]
fn a_force_keeps_its_exact_bits_on_the_wire() {
    use springlock_sim::{Fixed, Scalar, Vec3};
    let v = Vec3::new(Fixed::from_ratio(-1, 3), Fixed::ULP, Fixed::MIN);
    let f = Force::new(NodeId(42), v);
    assert_eq!(f.vector(), v);
    assert_eq!(f.max_component_bits(), i64::MIN.unsigned_abs());
}

/// Found by the `client_msg` and `server_msg` fuzz targets: a string or byte string whose
/// length prefix claims petabytes, inside a message of a few bytes, made bincode reserve the
/// claimed length before reading it (an abort, for the relay and for a client). Each is now
/// an error, with nothing reserved beyond a small multiple of the message.
#[test]
fn a_hostile_string_length_inside_a_message_does_not_allocate() {
    // A Hello whose match id claims 0x5b2d0020_00000000 bytes.
    let hello = [
        0x0d, 0x00, 0x05, 0xfd, 0x00, 0x00, 0x00, 0x20, 0x00, 0x2d, 0x5b, 0x00, 0x00, 0x04, 0x20,
    ];
    let mut stream = BytesMut::from(&hello[..]);
    assert!(matches!(
        ServerCodec::default().decode(&mut stream),
        Err(Error::Malformed(_))
    ));
    // A server message whose byte string claims about 3.7 GB.
    let mut stream = BytesMut::from(&[0x07, 0x04, 0x27, 0xfc, 0xfe, 0x01, 0x02, 0xe1][..]);
    assert!(matches!(
        ClientCodec::default().decode(&mut stream),
        Err(Error::Malformed(_))
    ));
}

proptest! {
    /// The relay's QUIC connections pick frames and barriers out of what they write by
    /// their first bytes: the peek agrees with the message for every kind.
    #[test]
    fn a_peek_names_what_a_server_message_is(msg in server_msg()) {
        use springlock_net::datagram::{Peek, peek};
        let mut wire = BytesMut::new();
        ServerCodec::default().encode(msg.clone(), &mut wire).unwrap();
        let expected = match msg {
            ServerMsg::Frame { tick, .. } => Peek::Frame(tick),
            ServerMsg::Closing(_)
            | ServerMsg::MatchEnded(_)
            | ServerMsg::Fallback { .. }
            | ServerMsg::Resync { .. } => Peek::Barrier,
            ServerMsg::Welcome(_) => Peek::Welcome,
            _ => Peek::Other,
        };
        prop_assert_eq!(peek(&wire), Some(expected));
        // A message cut short is not peeked at.
        prop_assert_eq!(peek(&wire[..wire.len() - 1]), None);
    }
}
