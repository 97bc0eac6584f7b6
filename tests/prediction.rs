//! Predicting peers in whole matches over jittery links: they agree with lockstep peers and
//! with a match where nobody predicts, at three and four players with corrections at the
//! window's edge, through late joins, rejoins and spectators; and a perturbed predicting peer
//! is caught and traced as a lockstep one is.

mod common;

use common::{build, random_input};
use springlock::harness::{BuildFn, DelayPolicy, Harness, Link, Options};
use springlock::net::{Event, Prediction, Tick};
use springlock::sim::NodeId;

/// `predicting.len()` peers, the `i`th predicting if `predicting[i]`, each on its own jittery
/// link and pushing at random.
fn harness(predicting: &[bool], options: Options) -> Harness {
    let players = predicting.len() as u8;
    let mut h = Harness::new(Options { players, ..options }, vec![], build as BuildFn);
    for (i, &predicts) in predicting.iter().enumerate() {
        let input = random_input(100 + i as u64);
        match predicts {
            true => h.add_predicting_peer(input, Prediction::default()),
            false => h.add_peer(input),
        };
        let link = Link {
            latency_ms: 10 + 7 * i as u32,
            jitter_ms: 30,
            bytes_per_ms: None,
            loss_percent: 0,
        };
        h.set_link(i, link);
    }
    h
}

#[test]
fn predicting_and_lockstep_peers_agree_and_hash_as_a_match_where_nobody_predicts() {
    let options = || Options {
        seed: 5,
        ..Options::default()
    };
    let mut mixed = harness(&[true, false, true, false], options());
    let mut nobody = harness(&[false; 4], options());
    mixed.run_until_tick(600);
    nobody.run_until_tick(600);
    assert!(mixed.desyncs().is_empty(), "{:?}", mixed.desyncs());
    assert!(mixed.all_agree());
    let mut compared = 0;
    for peer in 0..4 {
        for tick in 0..600 {
            if let (Some(a), Some(b)) = (mixed.hash_of(peer, tick), nobody.hash_of(peer, tick)) {
                assert_eq!(a, b, "peer {peer}, tick {tick}");
                compared += 1;
            }
        }
    }
    assert!(compared > 1000, "{compared} hashes compared");
    for peer in [0, 2] {
        let stats = mixed.prediction_stats(peer);
        assert!(
            stats.rollbacks > 100 && stats.resimulated_ticks > 100,
            "{stats:?}"
        );
    }
    assert_eq!(mixed.prediction_stats(1), Default::default());
}

/// The case GGRS got wrong for three and more players (ggrs#70, #75): every confirmed frame
/// undoes the whole window, a correction arriving just as the window fills; over jittery
/// links that lose 2 % of their messages (each held up a retransmission).
#[test]
fn three_and_four_predicting_players_agree_with_corrections_at_the_windows_edge() {
    for players in [3, 4] {
        // Inputs owed 7 ticks ahead: the world is 8 ticks (the window) past its frames.
        let options = Options {
            seed: players as u64,
            input_delay: DelayPolicy::Fixed(7),
            ..Options::default()
        };
        let mut h = harness(&vec![true; players], options);
        for i in 0..players {
            let link = Link {
                latency_ms: 40,
                jitter_ms: 40,
                bytes_per_ms: None,
                loss_percent: 2,
            };
            h.set_link(i, link);
        }
        h.run_until_tick(600);
        assert!(h.desyncs().is_empty(), "{players}: {:?}", h.desyncs());
        assert!(h.all_agree(), "{players} players");
        for peer in 0..players {
            let stats = h.prediction_stats(peer);
            assert_eq!(stats.max_rollback_depth, 8, "{players}, {peer}: {stats:?}");
            assert!(h.tick_of(peer) >= 600);
        }
    }
}

#[test]
fn a_late_joiner_a_rejoiner_and_a_spectator_agree_with_predicting_players() {
    let options = Options {
        seed: 11,
        players: 2,
        checkpoint_every: 100,
        ..Options::default()
    };
    let mut h = harness(&[true, true], options);
    h.run_until_tick(250);
    let late = h.add_predicting_peer(random_input(7), Prediction::default());
    let watcher = h.add_spectator();
    h.run_until_tick(400);
    h.crash(1);
    h.run_ms(500);
    h.rejoin(1);
    h.run_until_tick(800);
    assert!(h.desyncs().is_empty(), "{:?}", h.desyncs());
    assert!(h.all_agree());
    for peer in [0, 1, late, watcher] {
        assert!(h.tick_of(peer) >= 800, "peer {peer}: {}", h.tick_of(peer));
    }
    assert!(h.prediction_stats(late).predicted_ticks > 100);
    assert!(
        h.prediction_stats(1).predicted_ticks > 100,
        "the rejoined peer predicts"
    );
    assert_eq!(h.prediction_stats(watcher), Default::default());
}

#[test]
fn a_perturbed_predicting_peer_is_caught_at_its_tick_and_traced_to_its_node() {
    let mut h = harness(&[true, true, false], Options::default());
    h.run_until_tick(100);
    h.perturb(0, 250, NodeId(13));
    h.run_until_tick(300);
    assert_eq!(h.desyncs(), vec![(Tick(250), vec![h.player(0)])]);
    for peer in 0..3 {
        let report = h.events(peer).iter().find_map(|e| match e {
            Event::DesyncReport(r) => Some(r),
            _ => None,
        });
        let report = report.expect("every peer hears the report");
        let comparison = report.comparison.as_ref().expect("both dumps are readable");
        let node = comparison.state.as_ref().and_then(|s| s.node);
        assert_eq!(node, Some(NodeId(13)), "peer {peer}");
    }
}
