//! The env-step benches' loop, shared by `benches/env_step.rs`, `examples/profile_step.rs` and
//! `examples/collision_floor.rs` so that all three time exactly the same work.
//!
//! Random actions are drawn as a learner draws them: uniformly over the masks of the previous
//! step (`heuristic::random_from_mask`, the same `KernelRng` draw and the same action as
//! `random_action` would give), so the loop does not compute availability twice.

use std::hint::black_box;

use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::sim::heuristic::random_from_mask;
use turncoat_kernel::{Scenario, StepError, StepReport, Team, World};

/// Random play of the allies of one scenario, with every buffer a learner reads.
pub struct RandomPlay {
    world: World,
    rng: KernelRng,
    obs: Vec<f32>,
    state: Vec<f32>,
    masks: Vec<bool>,
    actions: Vec<u8>,
    n_actions: usize,
    episodes: u64,
}

impl RandomPlay {
    /// Episode 0 of `scenario` (world seed 0, action seed (1, 2)); later episodes reset with
    /// their number as the seed.
    pub fn new(scenario: Scenario) -> Self {
        let agents = scenario.allies();
        let mut play = Self {
            world: World::new(scenario, 0),
            rng: KernelRng::new(1, 2),
            obs: vec![0.0; scenario.obs_size(Team::Allies) * agents],
            state: vec![0.0; scenario.state_size(Team::Allies)],
            masks: vec![false; scenario.n_actions() * agents],
            actions: vec![0; agents],
            n_actions: scenario.n_actions(),
            episodes: 0,
        };
        play.read_masks();
        play
    }

    /// One env step: a new episode if the last one ended, random valid actions, the step, then
    /// every agent's observation, the global state and every mask.
    #[inline]
    pub fn step(&mut self) -> StepReport {
        self.step_noting_episodes(|_| ())
    }

    /// `step`, showing `finished` each ended episode's final world before it is reset.
    #[inline]
    pub fn step_noting_episodes(&mut self, finished: impl FnOnce(&World)) -> StepReport {
        self.step_by(finished, |world, actions| world.step(actions))
    }

    /// `step_noting_episodes` with the push-apart pass watched by `probe` (the collision
    /// tape).
    #[cfg(feature = "collision-tape")]
    #[inline]
    pub fn step_with_probe<P: turncoat_kernel::CollisionProbe>(
        &mut self,
        probe: &mut P,
        finished: impl FnOnce(&World),
    ) -> StepReport {
        self.step_by(finished, |world, actions| world.step_with_probe(actions, probe))
    }

    /// One step of the loop, the world stepped by `step_world`.
    #[inline(always)]
    fn step_by(
        &mut self,
        finished: impl FnOnce(&World),
        step_world: impl FnOnce(&mut World, &[u8]) -> Result<StepReport, StepError>,
    ) -> StepReport {
        if self.world.outcome().is_done() {
            finished(&self.world);
            self.episodes += 1;
            self.world.reset(self.episodes);
            self.read_masks();
        }
        for (slot, mask) in self.actions.iter_mut().zip(self.masks.chunks_exact(self.n_actions)) {
            *slot = random_from_mask(mask, &mut self.rng);
        }
        let report = step_world(&mut self.world, &self.actions).expect("actions drawn from the masks");
        self.world.observations(Team::Allies, &mut self.obs).expect("sized");
        self.world.state(Team::Allies, &mut self.state).expect("sized");
        self.read_masks();
        black_box((&self.obs, &self.state, &self.masks));
        report
    }

    /// Episodes ended so far.
    pub fn episodes(&self) -> u64 {
        self.episodes
    }

    pub fn world(&self) -> &World {
        &self.world
    }

    fn read_masks(&mut self) {
        self.world.avail_masks(Team::Allies, &mut self.masks).expect("sized");
    }
}
