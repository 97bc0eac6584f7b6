//! In-memory saves of a simulation, for rollback and for a peer's history: a copy of the
//! world in which every part that did not change since the last save is shared with it
//! (springs, structures, columns), with the caches and the last step's events, and each
//! effect's own state. Not for the wire: a [`crate::Snapshot`] is what crosses it.

use crate::{Scalar, Tick, World};
use std::any::Any;
use std::collections::BTreeSet;
use std::sync::Arc;

/// A simulation as it was, from [`crate::Simulation::save`], for
/// [`crate::Simulation::load`]. Cheap to make: it copies what a step writes (positions,
/// velocities, forces) and shares the rest until the live world writes it (springs when one
/// breaks or is edited, masses and mobility when they are set, ids when nodes come or go).
/// The spring digest and the collision filter come back with it, so the first hash after a
/// load digests no spring again.
#[derive(Clone)]
pub struct Save<S: Scalar> {
    pub(crate) world: World<S>,
    /// The [`crate::Effect::save_state`] of each effect that keeps any, by name.
    pub(crate) effects: Vec<(String, EffectState)>,
}

impl<S: Scalar> Save<S> {
    /// The tick whose frame the saved world comes after, the last it stepped; `None` for a
    /// world that never stepped. Every saved state is labelled so: a snapshot, a keyframe, a
    /// checkpoint and a dump of tick t are all the world after tick t's frame.
    pub fn after(&self) -> Option<Tick> {
        self.world.after()
    }

    /// The saved world, to read (hash, draw, compare, snapshot).
    pub fn world(&self) -> &World<S> {
        &self.world
    }

    /// The heap bytes this save holds, as if it were the only one (inline bytes: a column
    /// value's own heap, like a `String`'s text, is not counted).
    pub fn bytes(&self) -> usize {
        let mut total = 0;
        self.parts(|_, bytes| total += bytes);
        total
    }

    /// The heap bytes `saves` hold together, a part shared by several counted once.
    pub fn bytes_together<'a>(saves: impl IntoIterator<Item = &'a Save<S>>) -> usize
    where
        S: 'a,
    {
        let mut seen = BTreeSet::new();
        let mut total = 0;
        for save in saves {
            save.parts(|addr, bytes| {
                if addr == OWNED || seen.insert(addr) {
                    total += bytes;
                }
            });
        }
        total
    }

    /// Every part's address ([`OWNED`] for what only this save holds) and heap bytes.
    fn parts(&self, mut visit: impl FnMut(usize, usize)) {
        let w = &self.world;
        let n = &w.nodes;
        let nodes = vec_bytes(&n.pos) + vec_bytes(&n.vel) + vec_bytes(&n.force);
        visit(n.id.addr(), vec_bytes(&n.id));
        visit(n.mass.addr(), vec_bytes(&n.mass));
        visit(n.inv_mass.addr(), vec_bytes(&n.inv_mass));
        visit(n.radius.addr(), vec_bytes(&n.radius));
        visit(n.mobility.addr(), vec_bytes(&n.mobility));
        visit(n.structure.addr(), vec_bytes(&n.structure));
        visit(n.ids.addr(), n.ids.heap_bytes());
        let events = vec_bytes(&w.events.contacts)
            + vec_bytes(&w.events.breaks)
            + w.events
                .splits
                .iter()
                .map(|s| vec_bytes(&s.pieces))
                .sum::<usize>()
            + vec_bytes(&w.events.splits);
        visit(OWNED, nodes + events + vec_bytes(&w.external));
        for (_, state) in &self.effects {
            visit(Arc::as_ptr(&state.value) as *const () as usize, state.bytes);
        }
        let s = &w.springs;
        let joined = s.joined.get().map_or(0, vec_bytes);
        let springs = vec_bytes(&s.id)
            + vec_bytes(&s.ends)
            + vec_bytes(&s.rest)
            + vec_bytes(&s.params)
            + s.ids.heap_bytes()
            + joined;
        visit(w.springs.addr(), springs);
        let structures = vec_bytes(&w.structures.id) + w.structures.ids.heap_bytes();
        visit(w.structures.addr(), structures);
        for (addr, bytes) in w.node_columns.parts().chain(w.structure_columns.parts()) {
            visit(addr, bytes);
        }
    }
}

impl<S: Scalar> std::fmt::Debug for Save<S> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Save")
            .field("tick", &self.world.tick)
            .field("effects", &self.effects)
            .field("bytes", &self.bytes())
            .finish()
    }
}

/// The address of a part only one save holds.
const OWNED: usize = 0;

fn vec_bytes<T>(v: &Vec<T>) -> usize {
    v.capacity() * std::mem::size_of::<T>()
}

/// What an effect keeps outside the world's columns, for [`crate::Effect::save_state`]:
/// any value, shared by the saves that hold it.
#[derive(Clone)]
pub struct EffectState {
    value: Arc<dyn Any + Send + Sync>,
    bytes: usize,
}

impl EffectState {
    /// `value`, counted as its inline size.
    pub fn new<T: Any + Send + Sync>(value: T) -> Self {
        Self::with_bytes(value, std::mem::size_of::<T>())
    }

    /// `value`, counted as `bytes` (for a value that owns heap memory).
    pub fn with_bytes<T: Any + Send + Sync>(value: T, bytes: usize) -> Self {
        Self {
            value: Arc::new(value),
            bytes,
        }
    }

    /// The value, if it is a `T`.
    pub fn get<T: Any>(&self) -> Option<&T> {
        self.value.downcast_ref()
    }

    /// The bytes it is counted as.
    pub fn bytes(&self) -> usize {
        self.bytes
    }
}

impl std::fmt::Debug for EffectState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "EffectState({} bytes)", self.bytes)
    }
}

#[cfg(test)]
mod tests {
    use crate::{Fixed, Lattice, Pipeline, Scalar, Simulation, SpringParams, Vec3, World};

    #[test]
    fn a_load_keeps_the_spring_digest_so_the_next_hash_digests_no_spring() {
        let mut world = World::new(Fixed::from_ratio(1, 60)).unwrap();
        let springs = SpringParams::new(Fixed::from_int(100), Fixed::ONE);
        world
            .add_lattice(&Lattice::new([3, 3, 3], Fixed::ONE, Fixed::ONE, springs))
            .unwrap();
        let mut sim = Simulation::new(world, Pipeline::standard(Vec3::ZERO)).unwrap();
        sim.state_hash();
        let save = sim.save();
        sim.run(5);
        let springs = sim.world().springs().ids()[..2].to_vec();
        sim.world_mut().remove_springs(&springs).unwrap();
        assert!(sim.world().springs.digest.get().is_none());
        sim.load(&save).unwrap();
        assert!(sim.world().springs.digest.get().is_some());
        assert_eq!(sim.world().springs.addr(), save.world.springs.addr());
    }
}
