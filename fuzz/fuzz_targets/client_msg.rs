//! What the relay reads from a stranger: a stream of framed `ClientMsg`s (decoded as the
//! connection does, in whatever pieces the bytes arrive), the token of every hello (checked
//! as the handshake does), tokens in their text form, and QUIC datagrams (split, and their
//! messages decoded, as a QUIC connection does).
//!
//! Invariants: no panic; decoding stops at the first error, as the connection does; every
//! message decoded re-encodes to bytes that decode to the same message.

#![no_main]

use bytes::BytesMut;
use libfuzzer_sys::fuzz_target;
use springlock_net::{ClientCodec, ClientMsg, ServerCodec, Token};
use std::time::{Duration, SystemTime};

/// A small limit, so the fuzzer reaches it.
const MAX_MESSAGE: usize = 4096;

fuzz_target!(|data: &[u8]| {
    // The first byte cuts the stream into two reads, as a socket may deliver it.
    let (cut, stream) = data
        .split_first()
        .map_or((0, data), |(c, s)| (*c as usize, s));
    let cut = cut.min(stream.len());
    let mut codec = ServerCodec::new(MAX_MESSAGE);
    let mut buf = BytesMut::from(&stream[..cut]);
    let mut rest = &stream[cut..];
    loop {
        match codec.decode(&mut buf) {
            Ok(Some(msg)) => check(msg),
            Ok(None) if !rest.is_empty() => {
                buf.extend_from_slice(rest);
                rest = &[];
            }
            Ok(None) | Err(_) => break,
        }
    }
    if let Ok((_, messages)) = springlock_net::datagram::decode_datagram(data) {
        for message in messages {
            let mut codec = ServerCodec::new(data.len());
            if let Ok(Some(msg)) = codec.decode(&mut BytesMut::from(message)) {
                check(msg);
            }
        }
    }
    if let Ok(text) = std::str::from_utf8(stream) {
        if let Ok(token) = text.parse::<Token>() {
            assert_eq!(token.to_text().parse::<Token>().ok(), Some(token));
        }
    }
});

fn check(msg: ClientMsg) {
    if let ClientMsg::Hello {
        token, match_id, ..
    } = &msg
    {
        let now = SystemTime::UNIX_EPOCH + Duration::from_secs(1_800_000_000);
        // A forged token never passes: the fuzzer cannot know the secret.
        assert!(token.check(b"fuzz secret", match_id, now).is_err());
    }
    let mut bytes = BytesMut::new();
    // What decoded within the limit also encodes within it.
    ClientCodec::new(MAX_MESSAGE)
        .encode(msg.clone(), &mut bytes)
        .expect("a decoded message encodes");
    let again = ServerCodec::new(MAX_MESSAGE).decode(&mut bytes);
    assert_eq!(again.ok().flatten(), Some(msg));
    assert!(bytes.is_empty());
}
