//! Whole matches over loopback TCP: peers agree tick after tick, a dropped peer and a late
//! joiner catch up, the server's replay verifies, and a corrupted peer is caught on the tick
//! and resyncs.

use client_demo::arena::Settings;
use client_demo::bots::BotKind;
use client_demo::local::{self, LocalOptions};
use client_demo::peer::PeerReport;

fn options(ticks: u64) -> LocalOptions {
    LocalOptions {
        peers: 4,
        ticks,
        tick_rate: 200,
        seed: 3,
        ..LocalOptions::new()
    }
}

fn all_agree(reports: &[PeerReport], ticks: u64) {
    assert_eq!(reports.len(), 4);
    for r in reports {
        assert_eq!(r.final_tick, ticks, "player {}", r.player);
        assert!(
            r.desyncs.is_empty(),
            "player {} saw {:?}",
            r.player,
            r.desyncs
        );
        assert_eq!(r.final_hash, reports[0].final_hash, "player {}", r.player);
    }
}

#[test]
fn four_peers_run_1000_ticks_with_every_hash_equal() {
    four_over(local::Over::Tcp, 1000);
}

/// The demo's bots predict by default: each one's input shows in its world the moment it
/// is pushed; in lockstep, the input delay and one tick later.
#[test]
fn predicting_bots_see_their_inputs_at_once_and_lockstep_bots_a_frame_later() {
    let predicting = local::run(&options(400), |_| {}).unwrap();
    all_agree(&predicting, 400);
    for r in &predicting {
        let p = &r.prediction;
        assert_eq!(p.own_input_latency_ticks, 0, "player {}: {p:?}", r.player);
        assert!(
            p.rollbacks > 0 && p.resimulated_ticks > 0,
            "player {}: {p:?}",
            r.player
        );
        assert!(p.max_depth <= 8, "player {}: {p:?}", r.player);
    }
    let lockstep = LocalOptions {
        predict: false,
        ..options(400)
    };
    let lockstep = local::run(&lockstep, |_| {}).unwrap();
    all_agree(&lockstep, 400);
    for r in &lockstep {
        let p = &r.prediction;
        assert!(p.own_input_latency_ticks >= 2, "player {}: {p:?}", r.player);
        assert_eq!(p.rollbacks, 0, "player {}", r.player);
    }
}

#[test]
fn a_peer_that_drops_rejoins_catches_up_and_agrees() {
    let reports = local::run(
        &LocalOptions {
            drop: Some((1, 300)),
            ..options(800)
        },
        |_| {},
    )
    .unwrap();
    all_agree(&reports, 800);
    assert_eq!(reports.iter().map(|r| r.reconnects).sum::<u32>(), 1);
}

#[test]
fn a_joiner_5000_ticks_late_at_300_hz_starts_from_a_checkpoint_and_nobody_is_dropped() {
    let reports = local::run(
        &LocalOptions {
            peers: 3,
            tick_rate: 300,
            late: Some((2, 5000)),
            ..options(5400)
        },
        |_| {},
    )
    .unwrap();
    assert_eq!(reports.len(), 3);
    for r in &reports {
        assert_eq!(r.final_tick, 5400, "player {}", r.player);
        assert_eq!(r.final_hash, reports[0].final_hash, "player {}", r.player);
        assert!(r.desyncs.is_empty(), "player {}: {:?}", r.player, r.desyncs);
        assert_eq!(r.reconnects, 0, "player {} was dropped", r.player);
    }
    let late = reports
        .iter()
        .find(|r| r.catch_up.0 > 0)
        .expect("the late joiner");
    // Checkpoints fall at ticks 299, 599, ...; which one is newest when the joiner arrives
    // depends on how far behind the slower player is on a loaded machine.
    let from = late.checkpoint.expect("it joined from a checkpoint");
    assert!(from >= 3899, "from checkpoint {from}");
    let resimulated = late.catch_up.0 - from;
    assert!(
        resimulated < 1500,
        "re-simulated {resimulated} of {} ticks",
        late.catch_up.0
    );
}

#[test]
fn a_late_joiner_catches_up_and_agrees() {
    let reports = local::run(
        &LocalOptions {
            late: Some((3, 300)),
            ..options(800)
        },
        |_| {},
    )
    .unwrap();
    all_agree(&reports, 800);
    let late = reports.iter().map(|r| r.catch_up.0).max().unwrap();
    assert!(
        late >= 300,
        "the late joiner re-simulated the ticks it missed ({late})"
    );
}

#[test]
fn the_servers_replay_verifies() {
    let dir = std::env::temp_dir().join(format!("client-demo-replay-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let reports = local::run(
        &LocalOptions {
            replay_dir: Some(dir.clone()),
            ..options(400)
        },
        |_| {},
    )
    .unwrap();
    all_agree(&reports, 400);
    let file = std::fs::read_dir(&dir)
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let v = client_demo::replay::verify(&file).unwrap();
    assert!(v.frames >= 400, "{v:?}");
    // Every tick's hashes but the last ones: a hash rides on a later input, up to the most
    // input delay (30 ticks) later, which a peer leaving at its last tick never sends.
    assert!(v.hashes_checked >= 4 * (400 - 40), "{v:?}");
    assert_eq!(v.first_mismatch, None);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_corrupted_peer_is_caught_on_the_tick_and_the_diff_names_the_node() {
    let dir = std::env::temp_dir().join(format!("client-demo-corrupt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let dumps = dir.with_extension("dumps");
    let run = LocalOptions {
        corrupt: Some((2, 150)),
        replay_dir: Some(dir.clone()),
        dump_dir: Some(dumps.clone()),
        // Room after the desync for the dumps, the report and the resync on a loaded machine:
        // a match that ends first leaves the minority unresynced.
        ..options(1000)
    };
    let reports = local::run(&run, |_| {}).unwrap();
    let bad = reports.iter().find(|r| r.corrupted_at.is_some()).unwrap();
    // The corrupted peer resynced from the majority's checkpoint and ended on their hash.
    let from = bad.resynced_from.expect("the corrupted peer resynced");
    assert!(from >= 150, "from {from}");
    for r in &reports {
        assert_eq!(r.final_hash, bad.final_hash, "player {}", r.player);
    }
    for r in &reports {
        assert_eq!(
            r.desyncs,
            vec![(150, vec![bad.player])],
            "player {}",
            r.player
        );
    }
    let diff_node = reports
        .iter()
        .find_map(|r| r.diff_node)
        .expect("a peer diffed the dumps");
    assert_eq!(Some(diff_node), bad.corrupted_node);
    let diff = reports.iter().find_map(|r| r.diff.clone()).unwrap();
    assert!(diff.contains("vel.x"), "{diff}");
    // Only the corrupted peer runs the nudging effect, so the steps differ in their pipelines.
    let effect = reports.iter().find_map(|r| r.diff_effect.clone()).unwrap();
    assert!(effect.contains("perturb"), "{effect}");
    // The first peer started (whichever slot it got) wrote both dumps; `client-demo diff`
    // reads them and names the node.
    let writer = reports.iter().find(|r| !r.dump_files.is_empty());
    let files = &writer.expect("the dumps were written").dump_files;
    assert_eq!(files.len(), 2, "{files:?}");
    let read = |i: usize| std::fs::read(&files[i]).unwrap();
    let comparison = springlock_net::diff_dumps(&read(0), &read(1)).unwrap();
    assert_eq!(
        comparison.state.and_then(|d| d.node).map(|n| n.0),
        bad.corrupted_node
    );
    // The replay holds the corrupted peer's hashes: verification points at the same tick.
    let file = std::fs::read_dir(&dir)
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let mismatch = client_demo::replay::verify(&file)
        .unwrap()
        .first_mismatch
        .unwrap();
    assert_eq!((mismatch.tick, mismatch.player), (150, bad.player));
    let _ = std::fs::remove_dir_all(dir);
    let _ = std::fs::remove_dir_all(dumps);
}

#[test]
fn spectators_watch_the_local_match_and_end_on_the_players_hash() {
    let reports = local::run(
        &LocalOptions {
            spectators: 2,
            ..options(800)
        },
        |_| {},
    )
    .unwrap();
    let (watchers, players): (Vec<_>, Vec<_>) = reports.into_iter().partition(|r| r.spectator);
    all_agree(&players, 800);
    assert_eq!(watchers.len(), 2);
    for w in &watchers {
        assert_eq!(w.final_tick, 800, "spectator {}", w.player);
        assert_eq!(
            w.final_hash, players[0].final_hash,
            "spectator {}",
            w.player
        );
        assert!(
            w.desyncs.is_empty(),
            "spectator {}: {:?}",
            w.player,
            w.desyncs
        );
        assert!(
            w.catch_up.0 >= 200,
            "it joined a running match: {:?}",
            w.catch_up
        );
    }
}

/// The default match, whose chasers brace as they close in: the braces go through the relay
/// to every peer alike, and the replay, re-simulated with them, verifies.
#[test]
fn the_default_local_match_breaks_a_ship_braces_and_every_peer_sees_the_same_pieces() {
    let demo = local::DEMO;
    let dir = std::env::temp_dir().join(format!("client-demo-default-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let reports = local::run(
        &LocalOptions {
            peers: demo.peers,
            ticks: demo.ticks,
            tick_rate: demo.tick_rate,
            seed: demo.seed,
            replay_dir: Some(dir.clone()),
            ..options(demo.ticks)
        },
        |_| {},
    )
    .unwrap();
    all_agree(&reports, demo.ticks);
    let braces = reports[0].inputs.commands;
    assert!(braces > 0, "nobody braced");
    for r in &reports {
        assert!(r.inputs.forces_applied > 0, "player {}", r.player);
        assert_eq!(r.inputs.foreign_forces_dropped, 0, "player {}", r.player);
        assert_eq!(r.inputs.commands, braces, "player {}", r.player);
    }
    let pieces = &reports[0].pieces;
    assert!(
        pieces.iter().any(|p| p.len() > 1),
        "no ship broke: {pieces:?}"
    );
    for r in &reports {
        assert_eq!(&r.pieces, pieces, "player {}", r.player);
    }
    let file = std::fs::read_dir(&dir).unwrap().next().unwrap().unwrap();
    let v = client_demo::replay::verify(&file.path()).unwrap();
    assert_eq!(v.first_mismatch, None);
    assert!(v.hashes_checked >= 4 * (demo.ticks - 40), "{v:?}");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn pirates_pushing_each_others_ships_over_tcp_move_nothing_and_every_peer_counts_the_drops() {
    let ticks = 400;
    let o = LocalOptions {
        bot: Some(BotKind::Pirate),
        ..options(ticks)
    };
    let reports = local::run(&o, |_| {}).unwrap();
    all_agree(&reports, ticks);
    // Every push was on another player's ship, so the world is the one nobody pushed.
    let settings = Settings {
        seed: o.seed,
        ships: o.peers,
    };
    let mut untouched = client_demo::arena::build(&settings, o.tick_rate)
        .unwrap()
        .sim;
    for _ in 0..ticks {
        untouched.step();
    }
    let hash = format!("{:016x}", untouched.state_hash());
    let drops = reports[0].inputs.foreign_forces_dropped;
    // Four pirates, four thrusters each, on most ticks (none before the input delay).
    assert!(drops > 4 * 4 * (ticks - 40), "{drops} dropped");
    for r in &reports {
        assert_eq!(r.final_hash, hash, "player {}'s world moved", r.player);
        assert_eq!(r.inputs.forces_applied, 0, "player {}", r.player);
        assert_eq!(
            r.inputs.foreign_forces_dropped, drops,
            "player {}",
            r.player
        );
    }
}

/// Four peers over `over` play `ticks` ticks, agreeing on every tick.
fn four_over(over: local::Over, ticks: u64) {
    let options = LocalOptions {
        over,
        ..options(ticks)
    };
    let mut agreements = 0;
    let reports = local::run(&options, |s| {
        if let Some((_, agree)) = local::agreement(s) {
            assert!(agree, "a tick where hashes differed");
            agreements += 1;
        }
    })
    .unwrap();
    all_agree(&reports, ticks);
    assert!(agreements > 0, "progress saw the peers");
}

#[test]
fn four_peers_over_tls_agree_tick_after_tick() {
    four_over(local::Over::Tls, 300);
}

#[test]
fn four_peers_over_quic_agree_tick_after_tick() {
    four_over(local::Over::Quic, 300);
}
