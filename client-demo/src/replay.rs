//! Checking a replay: re-simulate every frame from the match settings and compare each
//! recorded hash with the one computed.

use crate::arena::{self, Settings};
use serde::Serialize;
use springlock_net::{PlayerId, Tick};
use springlock_server::{Record, Replay};
use std::collections::BTreeMap;
use std::path::Path;

/// The first recorded hash that the re-simulation does not reproduce.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Mismatch {
    /// The tick.
    pub tick: u64,
    /// Whose hash it was.
    pub player: u8,
    /// The hash in the replay.
    pub recorded: String,
    /// The hash re-simulated.
    pub computed: String,
}

/// What a verification found.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Verification {
    /// Frames re-simulated.
    pub frames: u64,
    /// Recorded hashes compared.
    pub hashes_checked: u64,
    /// Whether the file ended inside a record.
    pub truncated: bool,
    /// The first hash that differs, if any.
    pub first_mismatch: Option<Mismatch>,
}

/// Verifies the replay at `path`.
pub fn verify(path: &Path) -> anyhow::Result<Verification> {
    let replay = Replay::read(path)?;
    let settings = Settings::from_bytes(&replay.header.settings)?;
    let mut sim = arena::build(&settings, replay.header.tick_rate)?.sim;
    let mut recorded: BTreeMap<Tick, Vec<(PlayerId, u64)>> = BTreeMap::new();
    for r in &replay.records {
        if let Record::Hash(t, p, h) = r {
            recorded.entry(*t).or_default().push((*p, *h));
        }
    }
    let mut v = Verification {
        frames: 0,
        hashes_checked: 0,
        truncated: replay.truncated,
        first_mismatch: None,
    };
    for r in &replay.records {
        let Record::Frame(tick, inputs) = r else {
            continue;
        };
        springlock_net::apply_frame(sim.world_mut(), inputs, crate::brace::command);
        sim.step();
        v.frames += 1;
        let hash = sim.state_hash();
        for &(player, h) in recorded.get(tick).into_iter().flatten() {
            v.hashes_checked += 1;
            if h != hash && v.first_mismatch.is_none() {
                let (recorded, computed) = (format!("{h:016x}"), format!("{hash:016x}"));
                v.first_mismatch = Some(Mismatch {
                    tick: tick.0,
                    player: player.0,
                    recorded,
                    computed,
                });
            }
        }
    }
    Ok(v)
}
