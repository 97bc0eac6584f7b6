//! Checkpoints over a simulated network: a match of hours holds only a checkpoint interval of
//! frames, a late joiner starts from the newest checkpoint, and a forged checkpoint is caught
//! by the joiner, which falls back and still agrees.

mod common;

use springlock::harness::{Harness, InputFn, Options};
use springlock::net::{Event, Force, Tick, Transfer};
use springlock::sim::{NodeId, Vec3};

/// A push every few ticks, different per player, so the world keeps moving.
fn pusher() -> InputFn {
    Box::new(|_world, player, tick| {
        if (tick + u64::from(player.0)) % 7 != 0 {
            return Vec::new();
        }
        let node = NodeId(u32::from(player.0) % 8);
        let sign = if tick % 14 == 0 { 1 } else { -1 };
        vec![Force::new(node, Vec3::from_int(sign, 0, 0))]
    })
}

fn options(players: u8, checkpoint_every: u64) -> Options {
    Options {
        seed: 7,
        tick_rate: 30,
        players,
        checkpoint_every,
        ..Options::default()
    }
}

/// The tick of the last checkpoint a peer received (welcomed with, or fell back to).
fn restored_checkpoint(h: &Harness, peer: usize) -> Option<Tick> {
    let mut restored = h.events(peer).iter().filter_map(|e| match e {
        Event::Transfer(Transfer::Checkpoint { tick, .. }) => Some(*tick),
        _ => None,
    });
    restored.next_back()
}

#[test]
fn a_two_hour_match_holds_one_interval_of_frames_and_a_late_joiner_starts_from_a_checkpoint() {
    const TWO_HOURS: u64 = 2 * 3600 * 30;
    const EVERY: u64 = 300;
    let mut h = Harness::new(options(2, EVERY), vec![], common::small_body);
    h.add_peer(pusher());
    h.add_peer(pusher());
    let mut most_held = 0;
    let mut tick = 0;
    while tick < TWO_HOURS {
        tick += 1000;
        h.run_until_tick(tick);
        most_held = most_held.max(h.relay_held().frames);
    }
    // Frames after the older of the two kept checkpoints: two intervals, plus the few ticks
    // it takes the players' hashes to confirm a checkpoint.
    assert!(
        most_held <= 2 * EVERY as usize + 30,
        "held {most_held} frames"
    );
    assert!(h.relay_held().bytes < 2 << 20, "{:?}", h.relay_held());
    let newest = h.checkpoint().expect("checkpoints were taken");
    assert!(newest.0 > TWO_HOURS - 2 * EVERY, "{newest:?}");

    let late = h.add_peer(pusher());
    h.run_until_tick(TWO_HOURS + 300);
    let from = restored_checkpoint(&h, late).expect("the joiner restored a checkpoint");
    assert!(from >= newest, "{from:?} {newest:?}");
    let resimulated = TWO_HOURS - from.0;
    assert!(resimulated < 2 * EVERY, "re-simulated {resimulated} ticks");
    assert!(h.desyncs().is_empty(), "{:?}", h.desyncs());
    assert!(h.all_agree());
}

#[test]
fn a_forged_checkpoint_is_caught_by_the_joiner_which_falls_back_and_agrees() {
    let mut h = Harness::new(options(3, 100), vec![], common::small_body);
    let peers: Vec<usize> = (0..3).map(|_| h.add_peer(pusher())).collect();
    // Checkpoints go round: the second one (tick 199) is uploaded by the second player.
    let forger = peers[1];
    h.forge_checkpoints(forger);
    h.run_until_tick(230);
    assert_eq!(
        h.checkpoint(),
        Some(Tick(199)),
        "the relay cannot tell a forgery"
    );

    let late = h.add_peer(pusher());
    h.run_until_tick(400);
    let fell_back = h
        .events(late)
        .contains(&Event::Transfer(Transfer::Fallback(Some(Tick(99)))));
    assert!(fell_back, "the joiner fell back to the previous checkpoint");
    let named = |peer: usize| {
        h.events(peer).iter().any(|e| {
            matches!(e, Event::Transfer(Transfer::CheckpointDisputed { tick: Tick(199), uploader, reporter })
                if *uploader == h.player(forger) && *reporter == h.player(late))
        })
    };
    assert!(
        peers.iter().all(|&p| named(p)),
        "every player hears who uploaded it"
    );
    assert_eq!(restored_checkpoint(&h, late), Some(Tick(99)));
    assert!(h.desyncs().is_empty(), "{:?}", h.desyncs());
    assert!(h.all_agree(), "the joiner agrees with everyone");
}

#[test]
fn without_checkpoints_every_frame_is_held_and_a_joiner_replays_from_tick_zero() {
    let mut h = Harness::new(options(2, 0), vec![], common::small_body);
    h.add_peer(pusher());
    h.add_peer(pusher());
    h.run_until_tick(900);
    assert!(h.relay_held().frames >= 900);
    assert_eq!(h.checkpoint(), None);
    let late = h.add_peer(pusher());
    h.run_until_tick(1000);
    assert_eq!(restored_checkpoint(&h, late), None);
    assert!(h.all_agree());
}

#[test]
fn a_forged_first_checkpoint_is_survived_the_joiner_starting_from_tick_zero() {
    let mut h = Harness::new(options(2, 100), vec![], common::small_body);
    let peers: Vec<usize> = (0..2).map(|_| h.add_peer(pusher())).collect();
    // The first checkpoint (tick 99) is uploaded by the first player.
    h.forge_checkpoints(peers[0]);
    h.run_until_tick(130);
    assert_eq!(h.checkpoint(), Some(Tick(99)));
    let late = h.add_peer(pusher());
    h.run_until_tick(260);
    assert!(
        h.events(late)
            .contains(&Event::Transfer(Transfer::Fallback(None))),
        "the joiner started again from tick 0: {:?}",
        h.events(late)
    );
    assert!(h.desyncs().is_empty(), "{:?}", h.desyncs());
    assert!(h.all_agree(), "the joiner agrees with everyone");
}
