//! The match state machine, driven directly: frames, late inputs, desyncs, rejoins, limits.

use springlock_net::{Force, NodeId, PlayerId, Refusal, ServerMsg, Tick};
use springlock_server::room::{Out, Record, Room, RoomConfig, To};

fn config(start_players: u8) -> RoomConfig {
    RoomConfig {
        start_players,
        rejoin_grace: 10,
        tick_limit: Some(1000),
        ..RoomConfig::default()
    }
}

fn push(node: u32, x: i64) -> Force {
    Force {
        node: NodeId(node),
        bits: [x, 0, 0],
    }
}

/// The messages in `out` for `to`.
fn sent(out: &[Out], to: To) -> Vec<ServerMsg> {
    out.iter()
        .filter_map(|o| match o {
            Out::Send(t, m) if *t == to => Some(m.clone()),
            _ => None,
        })
        .collect()
}

fn frame(out: &[Out]) -> (Tick, Vec<(PlayerId, Vec<Force>)>) {
    match &sent(out, To::All)[..] {
        [ServerMsg::Frame { tick, inputs }, ..] => (*tick, inputs.clone()),
        other => panic!("no frame in {other:?}"),
    }
}

fn room_of(n: u8) -> (Room, Vec<PlayerId>) {
    let mut room = Room::new(config(n), b"scenario".to_vec());
    let ids = (0..n)
        .map(|i| room.join(format!("p{i}"), None).unwrap().0)
        .collect();
    (room, ids)
}

#[test]
fn the_match_starts_when_enough_players_join_and_frames_carry_sorted_inputs() {
    let mut room = Room::new(config(2), vec![]);
    let (a, _) = room.join("a".into(), None).unwrap();
    assert!(room.tick().is_empty(), "no frames before the match starts");
    let (b, out) = room.join("b".into(), None).unwrap();
    assert!(
        matches!(&sent(&out, To::One(b))[0], ServerMsg::Welcome(w) if w.roster.len() == 2 && w.player == b)
    );
    assert_eq!(
        sent(&out, To::AllBut(b)),
        [ServerMsg::PlayerJoined(b, "b".into())]
    );
    assert!(room.started());
    room.input(b, Tick(1), vec![push(7, 5)], None);
    room.input(a, Tick(1), vec![push(3, -5)], None);
    assert_eq!(frame(&room.tick()), (Tick(0), vec![]));
    assert_eq!(
        frame(&room.tick()),
        (Tick(1), vec![(a, vec![push(3, -5)]), (b, vec![push(7, 5)])])
    );
}

#[test]
fn a_late_input_moves_to_the_next_open_tick_and_the_sender_is_told() {
    let (mut room, p) = room_of(2);
    for _ in 0..5 {
        room.tick();
    }
    let out = room.input(p[1], Tick(2), vec![push(1, 1)], None);
    assert_eq!(
        sent(&out, To::One(p[1])),
        [ServerMsg::InputMoved {
            requested: Tick(2),
            scheduled: Tick(5)
        }]
    );
    assert_eq!(
        frame(&room.tick()),
        (Tick(5), vec![(p[1], vec![push(1, 1)])])
    );
}

#[test]
fn the_minority_is_named_on_a_desync_and_both_sides_are_asked_for_dumps() {
    let (mut room, p) = room_of(3);
    for _ in 0..4 {
        room.tick();
    }
    for (i, &player) in p.iter().enumerate() {
        let hash = if i == 1 { 0xbad } else { 0x600d };
        let out = room.input(player, Tick(4), vec![], Some((Tick(2), hash)));
        if i < 2 {
            assert!(sent(&out, To::All).is_empty(), "not every hash is in yet");
        } else {
            assert_eq!(
                sent(&out, To::All),
                [ServerMsg::Desync {
                    tick: Tick(2),
                    disagreeing: vec![p[1]]
                }]
            );
            assert_eq!(
                sent(&out, To::One(p[0])),
                [ServerMsg::DumpRequest { tick: Tick(2) }]
            );
            assert_eq!(
                sent(&out, To::One(p[1])),
                [ServerMsg::DumpRequest { tick: Tick(2) }]
            );
        }
    }
    assert_eq!(room.desync(), Some(Tick(2)));
    room.dump(p[0], Tick(2), vec![1, 2]);
    room.dump(p[1], Tick(2), vec![3]);
    let fetched = sent(&room.fetch_dumps(p[2], Tick(2)), To::One(p[2]));
    assert_eq!(fetched.len(), 2);
    assert!(matches!(
        &room.dump(p[0], Tick(3), vec![])[..],
        [Out::Send(_, ServerMsg::Error(_))]
    ));
}

#[test]
fn agreeing_hashes_raise_nothing() {
    let (mut room, p) = room_of(3);
    room.tick();
    for &player in &p {
        let out = room.input(player, Tick(1), vec![], Some((Tick(0), 42)));
        assert!(
            out.iter()
                .all(|o| matches!(o, Out::Record(Record::Hash(..))))
        );
    }
    assert_eq!(room.desync(), None);
}

#[test]
fn a_dropped_player_rejoins_its_slot_within_the_grace_period_and_catches_up() {
    let (mut room, p) = room_of(2);
    room.tick();
    let out = room.disconnect(p[1], false);
    assert_eq!(sent(&out, To::AllBut(p[1])), [ServerMsg::PlayerLeft(p[1])]);
    for _ in 0..3 {
        room.tick();
    }
    assert_eq!(
        room.join("x".into(), Some(p[0])).unwrap_err(),
        Refusal::NoSuchSlot,
        "p0 never left"
    );
    let (back, out) = room.join("p1".into(), Some(p[1])).unwrap();
    assert_eq!(back, p[1]);
    let to_him = sent(&out, To::One(back));
    assert!(matches!(to_him[0], ServerMsg::Welcome(ref w) if w.next_tick == Tick(4)));
    assert_eq!(
        to_him.len(),
        1 + 4,
        "the welcome, then every frame since tick 0"
    );
    assert_eq!(
        sent(&out, To::AllBut(back)),
        [ServerMsg::PlayerRejoined(back)]
    );
}

#[test]
fn after_the_grace_period_the_slot_is_gone() {
    let (mut room, p) = room_of(3);
    room.disconnect(p[2], false);
    for _ in 0..12 {
        room.tick();
    }
    assert_eq!(
        room.join("p2".into(), Some(p[2])).unwrap_err(),
        Refusal::NoSuchSlot
    );
}

#[test]
fn a_late_joiner_receives_every_frame_so_far() {
    let (mut room, _) = room_of(2);
    for _ in 0..7 {
        room.tick();
    }
    let (late, out) = room.join("late".into(), None).unwrap();
    let frames = sent(&out, To::One(late))
        .into_iter()
        .filter(|m| matches!(m, ServerMsg::Frame { .. }))
        .count();
    assert_eq!(frames, 7);
}

#[test]
fn hostile_inputs_are_refused_and_the_match_goes_on() {
    let (mut room, p) = room_of(2);
    let too_strong = push(1, RoomConfig::default().max_force_bits + 1);
    let errors = |out: Vec<Out>| {
        sent(&out, To::One(p[0]))
            .into_iter()
            .filter(|m| matches!(m, ServerMsg::Error(_)))
            .count()
    };
    assert_eq!(errors(room.input(p[0], Tick(1), vec![too_strong], None)), 1);
    assert_eq!(
        errors(room.input(p[0], Tick(1), vec![push(1, 1); 65], None)),
        1,
        "too many forces"
    );
    assert_eq!(
        errors(room.input(p[0], Tick(1_000_000), vec![push(1, 1)], None)),
        1,
        "far future"
    );
    assert_eq!(
        errors(room.input(p[0], Tick(u32::MAX), vec![], Some((Tick(u32::MAX), 1)))),
        0,
        "a hash of the future is ignored"
    );
    room.input(p[1], Tick(0), vec![push(2, 2)], None);
    assert_eq!(
        frame(&room.tick()),
        (Tick(0), vec![(p[1], vec![push(2, 2)])]),
        "only the valid input"
    );
}

#[test]
fn the_match_ends_at_its_tick_limit_or_when_everyone_leaves() {
    let mut room = Room::new(
        RoomConfig {
            tick_limit: Some(3),
            start_players: 1,
            ..RoomConfig::default()
        },
        vec![],
    );
    let (p, _) = room.join("solo".into(), None).unwrap();
    room.tick();
    room.tick();
    let out = room.tick();
    assert!(sent(&out, To::All).contains(&ServerMsg::MatchEnded("tick limit reached".into())));
    assert!(out.contains(&Out::Close(p)));
    assert!(room.ended() && room.tick().is_empty());
    assert_eq!(
        room.join("late".into(), None).unwrap_err(),
        Refusal::MatchOver
    );

    let (mut room, ids) = room_of(2);
    room.disconnect(ids[0], true);
    let out = room.disconnect(ids[1], true);
    assert!(room.ended() && out.contains(&Out::Close(ids[1])));
}

#[test]
fn a_full_match_refuses_newcomers() {
    let mut room = Room::new(
        RoomConfig {
            max_players: 2,
            ..config(2)
        },
        vec![],
    );
    room.join("a".into(), None).unwrap();
    room.join("b".into(), None).unwrap();
    assert_eq!(room.join("c".into(), None).unwrap_err(), Refusal::MatchFull);
}
