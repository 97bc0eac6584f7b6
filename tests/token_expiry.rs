//! A long match outlives its tokens: in a two-hour match on the real server, a peer whose
//! one token expired during the match crashes, rejoins its slot with that token, catches up
//! and agrees. The token's expiry is on the system clock, which the real server reads; the
//! match's two hours are virtual.

mod common;

use springlock::harness::{Harness, InputFn, Options, Stack};
use springlock::net::{Disconnect, Event, Force};
use springlock::sim::{NodeId, Vec3};
use std::time::{Duration, Instant};

fn pusher() -> InputFn {
    Box::new(|_, player, tick| match (tick + u64::from(player.0)) % 5 {
        0 => vec![Force::new(
            NodeId(u32::from(player.0)),
            Vec3::from_int(1, 0, 0),
        )],
        _ => Vec::new(),
    })
}

#[test]
fn a_peer_rejoins_with_a_token_that_expired_during_a_two_hour_match() {
    const TWO_HOURS: u64 = 2 * 3600 * 30;
    let ttl = Duration::from_secs(1);
    let options = Options {
        tick_rate: 30,
        stack: Stack::Server,
        token_ttl: ttl,
        ..Options::default()
    };
    let minted = Instant::now();
    let mut h = Harness::new(options, vec![], common::small_body);
    h.add_peer(pusher());
    h.add_peer(pusher());
    h.run_until_tick(TWO_HOURS);
    // However fast the virtual hours ran, the tokens are past their expiry now.
    if let Some(left) = (ttl + Duration::from_millis(100)).checked_sub(minted.elapsed()) {
        std::thread::sleep(left);
    }
    h.crash(1);
    h.run_ms(2000);
    h.rejoin(1);
    h.run_until_tick(TWO_HOURS + 600);
    let closed = h
        .events(1)
        .iter()
        .find(|e| matches!(e, Event::Disconnected(Disconnect::Closed(_))));
    assert_eq!(closed, None, "the relay closed the rejoin");
    assert!(
        h.tick_of(1) >= TWO_HOURS + 590,
        "peer 1 at {}",
        h.tick_of(1)
    );
    assert!(h.all_agree());
    assert!(h.desyncs().is_empty());
}
