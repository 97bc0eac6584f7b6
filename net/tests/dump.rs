//! Dumps cross the network from peer to peer: they round-trip, compare effect by effect and
//! node by node, and any bytes that are not a dump are refused without a panic.

use springlock_net::{Dump, DumpError, diff_dumps};
use springlock_sim::{
    Fixed, Lattice, NodeId, Perturb, Scalar, Simulation, SpringParams, Tick, TraceDifference, Vec3,
    World,
};

fn sim(perturb_at: u64) -> Simulation<Fixed> {
    let mut world = World::new(Fixed::from_ratio(1, 60)).unwrap();
    let springs = SpringParams::new(Fixed::from_int(100), Fixed::ONE);
    world
        .add_lattice(&Lattice::new([3, 3, 3], Fixed::ONE, Fixed::ONE, springs))
        .unwrap();
    let mut sim = Simulation::standard(world, Vec3::from_int(0, -10, 0)).unwrap();
    let nudge = Perturb {
        tick: Tick(perturb_at),
        node: NodeId(4),
    };
    sim.push_effect(Box::new(nudge)).unwrap();
    sim
}

/// The dump of the step of frame 10 on a peer perturbed at `perturb_at`.
fn dump(perturb_at: u64) -> Dump {
    let mut sim = sim(perturb_at);
    sim.run(10);
    let trace = sim.step_traced();
    Dump {
        snapshot: sim.snapshot(),
        trace,
    }
}

#[test]
fn a_dump_round_trips_and_two_name_the_effect_node_and_field() {
    let (good, bad) = (dump(u64::MAX), dump(10));
    assert_eq!(good.tick(), Tick(10));
    assert_eq!(Dump::from_bytes(&good.to_bytes()), Ok(good.clone()));
    let c = diff_dumps(&good.to_bytes(), &bad.to_bytes()).unwrap();
    assert!(
        matches!(&c.effect, Some(TraceDifference::Effect { name, .. }) if name == "perturb"),
        "{c}"
    );
    let state = c.state.expect("the states differ");
    assert_eq!((state.node, state.field), (Some(NodeId(4)), "vel.x"));
    let same = diff_dumps(&good.to_bytes(), &good.to_bytes()).unwrap();
    assert_eq!((same.effect, same.state), (None, None));
    assert_eq!(same_text(&good), "the dumps agree");
}

fn same_text(d: &Dump) -> String {
    diff_dumps(&d.to_bytes(), &d.to_bytes())
        .unwrap()
        .to_string()
}

#[test]
fn bytes_that_are_not_a_dump_are_refused() {
    let bytes = dump(u64::MAX).to_bytes();
    for cut in (0..bytes.len()).step_by(97) {
        assert!(Dump::from_bytes(&bytes[..cut]).is_err(), "cut at {cut}");
    }
    let mut trailing = bytes.clone();
    trailing.push(0);
    assert!(matches!(
        Dump::from_bytes(&trailing),
        Err(DumpError::Encoding(_))
    ));
    assert!(Dump::from_bytes(&[0xff; 64]).is_err());
    let huge = vec![0u8; springlock_sim::MAX_SNAPSHOT_BYTES + springlock_sim::MAX_TRACE_BYTES + 65];
    assert!(matches!(
        Dump::from_bytes(&huge),
        Err(DumpError::Encoding(_))
    ));
    // Well framed, but what is inside is not a snapshot or not a trace.
    let frame = |snapshot: &[u8], trace: &[u8]| {
        let mut out = Vec::new();
        for part in [snapshot, trace] {
            out.push(part.len() as u8);
            out.extend_from_slice(part);
        }
        out
    };
    assert!(matches!(
        Dump::from_bytes(&frame(b"snap", b"")),
        Err(DumpError::Snapshot(_))
    ));
    let snapshot = dump(u64::MAX).snapshot.to_bytes();
    let mut framed = Vec::new();
    framed.extend_from_slice(&bincode_len(snapshot.len()));
    framed.extend_from_slice(&snapshot);
    framed.push(3);
    framed.extend_from_slice(b"bad");
    assert!(matches!(
        Dump::from_bytes(&framed),
        Err(DumpError::Trace(_))
    ));
}

/// bincode's standard varint length prefix.
fn bincode_len(len: usize) -> Vec<u8> {
    match len {
        0..=250 => vec![len as u8],
        251..=65535 => [&[251u8][..], &(len as u16).to_le_bytes()].concat(),
        _ => [&[252u8][..], &(len as u32).to_le_bytes()].concat(),
    }
}
