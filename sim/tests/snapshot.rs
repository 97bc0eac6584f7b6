//! Snapshots restore a world bit-exactly, and refuse malformed or hostile input.

mod common;

use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use springlock_sim::Tick;
use springlock_sim::scenarios::{cube_on_plate, spinning_bar};
use springlock_sim::{Error, Fixed, NodeId, Pipeline, Scalar, Snapshot, SnapshotError};

#[test]
fn restored_at_a_random_tick_continues_identically_for_500_steps() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for _ in 0..3 {
        let at = rng.random_range(1..400);
        let mut original = spinning_bar::<Fixed>(Pipeline::standard).unwrap();
        original.run_to(Tick(at));
        let bytes = original.sim.snapshot().to_bytes();

        let mut restored = spinning_bar::<Fixed>(Pipeline::standard).unwrap();
        restored
            .sim
            .restore(&Snapshot::from_bytes(&bytes).unwrap())
            .unwrap();
        assert_eq!(restored.sim.world().tick(), Tick(at));
        assert_eq!(restored.sim.state_hash(), original.sim.state_hash());
        for _ in 0..500 {
            original.step();
            restored.step();
            assert_eq!(
                restored.sim.state_hash(),
                original.sim.state_hash(),
                "after tick {at}"
            );
        }
    }
}

#[test]
fn keeps_storage_order_so_float_worlds_restore_exactly_too() {
    let mut original = cube_on_plate::<f64>(Pipeline::standard).unwrap();
    common::shuffle_storage(original.sim.world_mut(), 3);
    original.run_to(Tick(100));
    let mut restored = cube_on_plate::<f64>(Pipeline::standard).unwrap();
    restored.sim.restore(&original.sim.snapshot()).unwrap();
    original.run_to(Tick(400));
    restored.run_to(Tick(400));
    assert_eq!(restored.sim.state_hash(), original.sim.state_hash());
    assert_eq!(
        restored.sim.world().nodes().positions(),
        original.sim.world().nodes().positions()
    );
}

#[test]
fn pending_inputs_are_part_of_the_snapshot() {
    let mut original = spinning_bar::<Fixed>(Pipeline::standard).unwrap();
    let node = original.sim.world().nodes().ids()[5];
    original
        .sim
        .world_mut()
        .apply_force(node, springlock_sim::Vec3::from_int(3, 0, 0))
        .unwrap();
    let mut restored = spinning_bar::<Fixed>(Pipeline::standard).unwrap();
    restored.sim.restore(&original.sim.snapshot()).unwrap();
    assert_eq!(restored.sim.state_hash(), original.sim.state_hash());
    original.sim.step();
    restored.sim.step();
    assert_eq!(restored.sim.state_hash(), original.sim.state_hash());
}

fn snapshot_bytes() -> Vec<u8> {
    let mut scene = cube_on_plate::<Fixed>(Pipeline::standard).unwrap();
    scene.run_to(Tick(10));
    scene.sim.snapshot().to_bytes()
}

#[test]
fn truncated_or_padded_bytes_are_refused() {
    let bytes = snapshot_bytes();
    for cut in [0, 1, 8, bytes.len() / 2, bytes.len() - 1] {
        assert_eq!(
            Snapshot::<Fixed>::from_bytes(&bytes[..cut]),
            Err(Error::Snapshot(SnapshotError::Truncated)),
            "cut at {cut}"
        );
    }
    let mut padded = bytes.clone();
    padded.push(0);
    assert_eq!(
        Snapshot::<Fixed>::from_bytes(&padded),
        Err(Error::Snapshot(SnapshotError::TrailingBytes { count: 1 }))
    );
}

#[test]
fn oversized_input_is_refused_before_decoding() {
    let huge = vec![0u8; springlock_sim::MAX_SNAPSHOT_BYTES + 1];
    assert_eq!(
        Snapshot::<Fixed>::from_bytes(&huge),
        Err(Error::Snapshot(SnapshotError::TooLarge {
            len: huge.len(),
            max: springlock_sim::MAX_SNAPSHOT_BYTES
        }))
    );
}

#[test]
fn a_hostile_length_prefix_does_not_allocate_or_panic() {
    // format 1, scalar name claiming 2^60 bytes.
    let mut bytes = 1u32.to_le_bytes().to_vec();
    bytes.extend((1u64 << 60).to_le_bytes());
    assert!(
        matches!(
            Snapshot::<Fixed>::from_bytes(&bytes),
            Err(Error::Snapshot(SnapshotError::Undecodable { .. }))
        ),
        "{:?}",
        Snapshot::<Fixed>::from_bytes(&bytes)
    );
}

#[test]
fn a_snapshot_of_another_scalar_is_refused() {
    let floats = cube_on_plate::<f64>(Pipeline::standard)
        .unwrap()
        .sim
        .snapshot()
        .to_bytes();
    // The layouts match (both scalars are eight bytes), so the bytes read; the restore refuses.
    let snap = Snapshot::<Fixed>::from_bytes(&floats).unwrap();
    let err = cube_on_plate::<Fixed>(Pipeline::standard)
        .unwrap()
        .sim
        .restore(&snap);
    assert_eq!(
        err,
        Err(Error::Snapshot(SnapshotError::ScalarMismatch {
            found: f64::NAME.into(),
            expected: Fixed::NAME
        }))
    );
}

/// A snapshot whose content was edited through serde (as a hostile peer could), to `edit`.
fn edited_snapshot(edit: impl FnOnce(&mut serde_json::Value)) -> Snapshot<Fixed> {
    let mut scene = cube_on_plate::<Fixed>(Pipeline::standard).unwrap();
    scene.run_to(Tick(10));
    let mut json = serde_json::to_value(scene.sim.snapshot()).unwrap();
    edit(&mut json);
    serde_json::from_value(json).unwrap()
}

#[test]
fn an_invalid_item_is_refused_by_the_checks_adding_it_makes() {
    let mut scene = spinning_bar::<Fixed>(Pipeline::standard).unwrap();
    let before = scene.sim.state_hash();
    let mut refused = |snap: Snapshot<Fixed>| {
        let err = scene.sim.restore(&snap).unwrap_err();
        assert_eq!(
            scene.sim.state_hash(),
            before,
            "a failed restore changes nothing"
        );
        match err {
            Error::Snapshot(e) => e,
            other => panic!("not a snapshot error: {other:?}"),
        }
    };

    let mut node = NodeId(u32::MAX);
    let bad_mass = edited_snapshot(|j| {
        node = serde_json::from_value(j["nodes"][3][0].clone()).unwrap();
        j["nodes"][3][1]["mass"] = 0.into();
    });
    match refused(bad_mass) {
        SnapshotError::InvalidNode { id, cause } => {
            assert_eq!(id, node);
            assert!(
                matches!(*cause, Error::InvalidParameter { name: "mass", .. }),
                "{cause}"
            );
        }
        other => panic!("{other:?}"),
    }

    let self_spring = edited_snapshot(|j| {
        let a = j["springs"][0]["ends"][0].clone();
        j["springs"][0]["ends"][1] = a;
    });
    match refused(self_spring) {
        SnapshotError::InvalidSpring { cause, .. } => {
            assert!(matches!(*cause, Error::SelfSpring(_)), "{cause}");
        }
        other => panic!("{other:?}"),
    }

    let bad_stiffness = edited_snapshot(|j| j["springs"][2]["params"]["stiffness"] = (-1).into());
    match refused(bad_stiffness) {
        SnapshotError::InvalidSpring { cause, .. } => assert!(
            matches!(
                *cause,
                Error::InvalidParameter {
                    name: "stiffness",
                    ..
                }
            ),
            "{cause}"
        ),
        other => panic!("{other:?}"),
    }

    let bad_format = edited_snapshot(|j| j["format"] = 99.into());
    assert_eq!(
        refused(bad_format),
        SnapshotError::UnsupportedFormat {
            found: 99,
            supported: springlock_sim::SNAPSHOT_FORMAT
        }
    );
}

#[test]
fn a_mobility_byte_naming_nothing_does_not_decode() {
    let scene = cube_on_plate::<Fixed>(Pipeline::standard).unwrap();
    let mut json = serde_json::to_value(scene.sim.snapshot()).unwrap();
    json["nodes"][0][1]["mobility"] = 4.into();
    let err = serde_json::from_value::<Snapshot<Fixed>>(json).unwrap_err();
    assert!(err.to_string().contains("mobility 4 is none of"), "{err}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    /// Any byte flipped or garbled: an error or a valid restore, never a panic, and a failed
    /// restore leaves the world as it was.
    #[test]
    fn corrupted_bytes_never_panic(index in any::<prop::sample::Index>(), byte in any::<u8>()) {
        let mut bytes = snapshot_bytes();
        let i = index.index(bytes.len());
        bytes[i] = byte;
        let mut scene = spinning_bar::<Fixed>(Pipeline::standard).unwrap();
        let before = scene.sim.state_hash();
        if let Ok(snap) = Snapshot::<Fixed>::from_bytes(&bytes)
            && scene.sim.restore(&snap).is_err()
        {
            prop_assert_eq!(scene.sim.state_hash(), before);
        }
    }

    #[test]
    fn random_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..512)) {
        let _ = Snapshot::<Fixed>::from_bytes(&bytes);
    }
}

#[test]
fn the_diff_names_the_first_differing_node_and_field() {
    let mut scene = spinning_bar::<Fixed>(Pipeline::standard).unwrap();
    scene.run_to(Tick(40));
    let a = scene.sim.snapshot();
    assert_eq!(a.first_difference(&a.clone()), None);
    let world = scene.sim.world_mut();
    let victim = world.nodes().ids()[23];
    let mut v = world.velocity(victim).unwrap();
    v.y += Fixed::ULP;
    world.set_velocity(victim, v).unwrap();
    common::shuffle_storage(world, 1);
    let d = a
        .first_difference(&scene.sim.snapshot())
        .expect("a difference");
    assert_eq!((d.node, d.field), (Some(victim), "vel.y"));
    assert!(
        d.to_string().starts_with(&format!("node {victim} vel.y: ")),
        "{d}"
    );
}
