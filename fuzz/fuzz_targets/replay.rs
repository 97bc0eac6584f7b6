//! A replay file from anywhere (a player shares one to report a desync): parsed as
//! `springlock-demo replay` does.
//!
//! Invariants: no panic; what parses writes back to the same header and records.

#![no_main]

use libfuzzer_sys::fuzz_target;
use springlock_server::{Replay, ReplayWriter};

fuzz_target!(|data: &[u8]| {
    let Ok(replay) = Replay::parse(data) else {
        return;
    };
    let mut again = Vec::new();
    let mut writer = ReplayWriter::new(&mut again, replay.header.clone()).expect("writes");
    for record in &replay.records {
        writer.append(record.clone()).expect("writes");
    }
    drop(writer);
    let reread = Replay::parse(&again).expect("what was written parses");
    assert_eq!(
        (reread.header, reread.records),
        (replay.header, replay.records)
    );
});
