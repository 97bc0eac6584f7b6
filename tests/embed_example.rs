//! The embedding example runs: two players of it on a relay on loopback play to the end and
//! agree, their hops applied on both, one of them rejoining after its link is cut.

#[allow(dead_code)]
#[path = "../examples/embed.rs"]
mod embed;

#[test]
fn the_embedding_example_plays_a_match_with_a_rejoin_and_both_players_agree() {
    let [mine, theirs] = embed::local_match(400, Some(150)).unwrap();
    for p in [&mine, &theirs] {
        assert_eq!(p.final_tick, 400, "player {}", p.player);
        assert!(p.desyncs.is_empty(), "player {}: {:?}", p.player, p.desyncs);
        assert_eq!(p.ended, None, "player {}", p.player);
    }
    assert_eq!(mine.final_hash, theirs.final_hash);
    assert_eq!(mine.rejoins, 1, "the cut link was rejoined");
    assert_eq!(theirs.rejoins, 0);
    // Both players hop every 90 ticks, and every peer applies every hop.
    assert!(mine.commands >= 6, "{mine:?}");
    assert_eq!(mine.commands, theirs.commands);
}
