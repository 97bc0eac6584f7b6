//! The world as drawn, mirrored into the ECS each redraw: an entity per node with its
//! `Transform`, and the springs as lines. Only these are written, so nothing gameplay reads
//! changes when the lockstep rolls back.

use crate::{Springlock, SpringlockPlugin};
use bevy::ecs::component::Component;
use bevy::ecs::entity::Entity;
use bevy::ecs::resource::Resource;
use bevy::ecs::system::{Commands, Query, Res, ResMut};
use bevy::math::Vec3;
use bevy::time::Time;
use bevy::transform::components::Transform;
use springlock_net::{NodeId, Smoothing};
use springlock_sim::StructureId;

/// A node of the world, drawn at its entity's `Transform` (its translation; rotation and
/// scale are the game's). Spawned when the node first shows and despawned when it is
/// removed; give it a mesh in a system on `Added<MirroredNode>`.
#[derive(Component, Clone, Copy, Debug, PartialEq, Eq)]
pub struct MirroredNode {
    /// The node.
    pub id: NodeId,
    /// The structure it belongs to now: a piece that breaks off becomes a structure of its
    /// own.
    pub structure: StructureId,
}

/// One spring as drawn, from one end's drawn position to the other's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpringLine {
    /// Its ends.
    pub ends: [Vec3; 2],
    /// The structure of its first end.
    pub structure: StructureId,
}

/// Every spring of the world as drawn this redraw (draw them with `Gizmos::line`).
#[derive(Resource, Clone, Debug, Default, PartialEq)]
pub struct SpringLines(pub Vec<SpringLine>);

/// The mirror's own state: the match it mirrors, its smoothing, and the entity of each node
/// row.
#[derive(Resource, Default)]
pub(crate) struct Mirror {
    generation: Option<u64>,
    smoothing: Smoothing,
    ids: Vec<NodeId>,
    entities: Vec<Entity>,
}

/// Mirrors the world drawn this redraw.
pub(crate) fn mirror(
    mut springlock: Option<ResMut<Springlock>>,
    options: Res<SpringlockPlugin>,
    mut mirror: ResMut<Mirror>,
    mut lines: ResMut<SpringLines>,
    mut nodes: Query<(&mut Transform, &mut MirroredNode)>,
    time: Res<Time>,
    mut commands: Commands,
) {
    let Some(springlock) = springlock.as_mut() else {
        return;
    };
    let generation = Some(springlock.generation());
    let Some(lockstep) = springlock.lockstep() else {
        return;
    };
    let Mirror {
        generation: mirrored,
        smoothing,
        ids,
        entities,
    } = &mut *mirror;
    if *mirrored != generation {
        // Another match: its nodes are not the last one's.
        for gone in entities.drain(..) {
            commands.entity(gone).try_despawn();
        }
        ids.clear();
        *smoothing = options.smoothing.clone();
        *mirrored = generation;
    }
    // Bevy's glam is not the engine's: each position crosses as an array, read in place.
    let drawn = smoothing.positions(lockstep, time.elapsed());
    let drawn = |row: usize| Vec3::from_array(drawn[row].to_array());
    let world = lockstep.sim().world();
    let (live, structures) = (world.nodes().ids(), world.nodes().structures());
    if ids.as_slice() != live {
        // Rows moved or nodes went: keep each live node's entity, spawn the new ones.
        let mut kept: std::collections::HashMap<NodeId, Entity> =
            ids.iter().copied().zip(entities.iter().copied()).collect();
        let mut next = Vec::with_capacity(live.len());
        for (row, &id) in live.iter().enumerate() {
            let entity = kept.remove(&id).unwrap_or_else(|| {
                let node = MirroredNode {
                    id,
                    structure: structures[row],
                };
                let at = Transform::from_translation(drawn(row));
                commands.spawn((node, at)).id()
            });
            next.push(entity);
        }
        for (_, gone) in kept {
            commands.entity(gone).try_despawn();
        }
        *ids = live.to_vec();
        *entities = next;
    }
    for (row, &entity) in entities.iter().enumerate() {
        if let Ok((mut at, mut node)) = nodes.get_mut(entity) {
            at.translation = drawn(row);
            if node.structure != structures[row] {
                node.structure = structures[row];
            }
        }
    }
    // The last redraw's list is refilled, not made again.
    let springs = world.springs().ends().iter();
    lines.0.clear();
    lines.0.extend(springs.map(|&[a, b]| SpringLine {
        ends: [drawn(a as usize), drawn(b as usize)],
        structure: structures[a as usize],
    }));
}
