//! A world and the pipeline that steps it.

use crate::error::check;
use crate::parallel::Pool;
use crate::{Effect, Error, Pipeline, Save, Scalar, Snapshot, StepTrace, Vec3, World};
use std::sync::Arc;

/// A [`World`] together with the [`Pipeline`] of effects that advances it one tick at a time.
///
/// The user decides when a step runs; a step is never interrupted and cannot fail.
pub struct Simulation<S: Scalar> {
    world: World<S>,
    pipeline: Pipeline<S>,
    /// The threads a step runs on, when more than one ([`Simulation::with_threads`]).
    pool: Option<Arc<Pool>>,
}

impl<S: Scalar> Simulation<S> {
    /// Pairs a world with a pipeline, letting each effect attach its columns to the world.
    pub fn new(mut world: World<S>, mut pipeline: Pipeline<S>) -> Result<Self, Error> {
        for effect in pipeline.effects_mut() {
            effect.attach(&mut world)?;
        }
        Ok(Self {
            world,
            pipeline,
            pool: None,
        })
    }

    /// This simulation, stepping on `threads` threads: see [`Simulation::set_threads`].
    pub fn with_threads(mut self, threads: usize) -> Result<Self, Error> {
        self.set_threads(threads)?;
        Ok(self)
    }

    /// Runs every step on `threads` threads: the caller's and `threads − 1` workers, started
    /// here once and kept until the simulation is dropped or this is called again (between
    /// steps they spin for 50 µs, then sleep). With [`crate::Fixed`] a
    /// step gives the same bits on any number of threads (wrapping sums do not depend on their
    /// order); with floats only on the same number. It pays for worlds of thousands of
    /// springs. `threads` must be at least 1 (1, the default: no pool). Fails on a platform
    /// without threads (wasm32).
    pub fn set_threads(&mut self, threads: usize) -> Result<(), Error> {
        check(threads >= 1, "threads", threads, "must be at least 1")?;
        self.pool = match threads {
            1 => None,
            n => Some(Arc::new(Pool::new(n).map_err(|e| Error::Threads {
                threads,
                reason: e.to_string(),
            })?)),
        };
        Ok(())
    }

    /// The threads a step runs on.
    pub fn threads(&self) -> usize {
        self.pool.as_ref().map_or(1, |p| p.threads())
    }

    /// A world stepped by [`Pipeline::standard`] with gravity `g`.
    pub fn standard(world: World<S>, g: Vec3<S>) -> Result<Self, Error> {
        Self::new(world, Pipeline::standard(g))
    }

    /// The world.
    pub fn world(&self) -> &World<S> {
        &self.world
    }
    /// The world, to edit between steps.
    pub fn world_mut(&mut self) -> &mut World<S> {
        &mut self.world
    }
    /// The pipeline.
    pub fn pipeline(&self) -> &Pipeline<S> {
        &self.pipeline
    }

    /// Replaces the effect named `name` (attaching the new one to the world), returning the
    /// old one; on error nothing changes.
    pub fn replace_effect(
        &mut self,
        name: &str,
        mut effect: Box<dyn Effect<S>>,
    ) -> Result<Box<dyn Effect<S>>, Error> {
        self.pipeline.check_replace(name, effect.as_ref())?;
        effect.attach(&mut self.world)?;
        self.pipeline.replace(name, effect)
    }

    /// Appends an effect to the pipeline (attaching it to the world); on error nothing changes.
    pub fn push_effect(&mut self, mut effect: Box<dyn Effect<S>>) -> Result<(), Error> {
        self.pipeline.check_push(effect.as_ref())?;
        effect.attach(&mut self.world)?;
        self.pipeline.push(effect)
    }

    /// Advances the world by one tick.
    pub fn step(&mut self) {
        self.step_with(|_, _| {});
    }

    /// Advances the world by one tick exactly as [`Simulation::step`] does, hashing the world
    /// as the step begins and after every effect ("heavy mode"): comparing two peers' traces
    /// of a tick names the first effect whose output differs. Costs a hash per effect.
    pub fn step_traced(&mut self) -> StepTrace {
        let mut trace = StepTrace::new(self.world.tick);
        self.step_with(|effect, world| match effect {
            None => trace.start = world.step_hash(),
            Some(effect) => trace.push(effect.name(), world.step_hash()),
        });
        trace
    }

    /// The one body of a step. `observe` sees the world with `None` once forces and events
    /// are cleared, then after each effect with that effect; it only reads, so a traced step
    /// is the same step.
    #[inline(always)]
    fn step_with(&mut self, observe: impl FnMut(Option<&dyn Effect<S>>, &World<S>)) {
        crate::parallel::in_pool(self.pool.clone(), || self.step_here(observe))
    }

    /// A step on this thread, its loops split over the pool's threads inside `in_pool`.
    #[inline(always)]
    fn step_here(&mut self, mut observe: impl FnMut(Option<&dyn Effect<S>>, &World<S>)) {
        self.world.events.clear();
        self.world.nodes.force.fill(Vec3::ZERO);
        observe(None, &self.world);
        for effect in self.pipeline.effects_mut() {
            effect.apply(&mut self.world);
            observe(Some(effect.as_ref()), &self.world);
        }
        self.world.external.clear();
        self.world.tick = self.world.tick.plus(1);
    }

    /// Advances the world by `ticks` ticks.
    pub fn run(&mut self, ticks: u64) {
        for _ in 0..ticks {
            self.step();
        }
    }

    /// The world's state hash: see [`World::state_hash`].
    pub fn state_hash(&self) -> u64 {
        self.world.state_hash()
    }

    /// A snapshot of the world.
    pub fn snapshot(&self) -> Snapshot<S> {
        self.world.snapshot()
    }

    /// Replaces the world's state with a snapshot's; on error nothing changes.
    pub fn restore(&mut self, snapshot: &Snapshot<S>) -> Result<(), Error> {
        self.world.restore(snapshot)
    }

    /// The simulation as it is now, in memory, for [`Simulation::load`]: what rollback and
    /// a peer's history keep. It copies what a step writes (positions, velocities,
    /// forces) and shares everything else with the live world until one of them writes it;
    /// see [`Save`].
    pub fn save(&self) -> Save<S> {
        Save {
            world: self.world.clone(),
            effects: self.effect_states(),
        }
    }

    /// As [`Simulation::save`], into `save`'s buffers: a ring of saves reused tick after
    /// tick allocates nothing for the node columns.
    pub fn save_into(&self, save: &mut Save<S>) {
        save.world.clone_from(&self.world);
        save.effects = self.effect_states();
    }

    /// The simulation as it was at `save`: the world (its caches and last events included)
    /// and each effect's own state, given back by name (an effect the save has no state of
    /// gets `None`: a pipeline may change between a save and its load, as a desync
    /// investigation's perturbation does). Fails, changing nothing, if the save's columns are
    /// not this world's (a column key would then read the wrong values).
    pub fn load(&mut self, save: &Save<S>) -> Result<(), Error> {
        let w = &self.world;
        if !w.node_columns.same_layout(&save.world.node_columns)
            || !w
                .structure_columns
                .same_layout(&save.world.structure_columns)
        {
            return Err(Error::SaveMismatch("its columns are not this world's"));
        }
        self.world.clone_from(&save.world);
        for effect in self.pipeline.effects_mut() {
            let state = save.effects.iter().find(|(name, _)| name == effect.name());
            effect.load_state(state.map(|(_, state)| state));
        }
        Ok(())
    }

    /// The state of each effect that keeps any, by name (nothing allocated when none does).
    fn effect_states(&self) -> Vec<(String, crate::EffectState)> {
        let effects = self.pipeline.effects().iter();
        let states = effects.filter_map(|e| Some((e.name().to_owned(), e.save_state()?)));
        states.collect()
    }
}

impl<S: Scalar> std::fmt::Debug for Simulation<S> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Simulation")
            .field("tick", &self.world.tick)
            .field("nodes", &self.world.nodes.len())
            .field("springs", &self.world.springs.len())
            .field("pipeline", &self.pipeline)
            .field("threads", &self.threads())
            .finish()
    }
}
