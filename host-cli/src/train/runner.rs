//! The shared episode runner: many kernel worlds stepped in lockstep, every active agent's
//! action chosen in one batched call per step.
//!
//! A world step is only a few microseconds, so what must be amortised is the per-call cost of
//! the policy (a candle forward pass has tens of microseconds of fixed overhead): the chooser
//! sees the inputs of every agent of every unfinished world at once. Stepping the worlds is
//! spread over rayon's threads only when there are enough of them to pay for the fork-join
//! (each world is independent, so the result does not depend on the thread count).

use anyhow::{anyhow, Result};
use rayon::prelude::*;
use turncoat_kernel::{Scenario, Team, World};

use super::episode::{Episode, EpisodeShape};

/// Below this many unfinished worlds a step runs on the calling thread.
const PARALLEL_MIN_WORLDS: usize = 8;

/// Picks the actions of a batch of agents.
pub trait ActionChooser {
    /// `inputs` holds `rows` agent inputs (observation then agent id) end to end and `avail`
    /// their masks (1 = available); write one available action per row into `actions`.
    fn choose(&mut self, inputs: &[f32], avail: &[u8], rows: usize, actions: &mut [u32]) -> Result<()>;
}

/// Runs victim episodes (no traitors) in `worlds` parallel worlds.
pub struct EpisodeRunner {
    pub scenario: Scenario,
    pub shape: EpisodeShape,
    worlds: Vec<World>,
}

impl EpisodeRunner {
    pub fn new(scenario: Scenario, worlds: usize) -> Self {
        Self { scenario, shape: EpisodeShape::victims(&scenario), worlds: vec![World::new(scenario, 0); worlds.max(1)] }
    }

    /// Worlds run together (the most episodes one [`EpisodeRunner::run`] returns).
    pub fn parallel_worlds(&self) -> usize {
        self.worlds.len()
    }

    /// Plays one episode per seed (at most `parallel_worlds` seeds) to its end.
    pub fn run(&mut self, seeds: &[u64], chooser: &mut dyn ActionChooser) -> Result<Vec<Episode>> {
        let shape = self.shape;
        let count = seeds.len().min(self.worlds.len());
        let mut episodes: Vec<Episode> = (0..count).map(|_| Episode::new(&shape)).collect();
        for ((world, episode), &seed) in self.worlds.iter_mut().zip(&mut episodes).zip(seeds) {
            world.reset(seed);
            record_view(world, &shape, episode)?;
        }
        let (n, input, a) = (shape.agents, shape.agent_input(), shape.actions);
        let mut active: Vec<usize> = (0..count).collect();
        let mut inputs = Vec::new();
        let mut avail = Vec::new();
        let mut actions = Vec::new();
        while !active.is_empty() {
            let rows = active.len() * n;
            inputs.clear();
            inputs.resize(rows * input, 0.0);
            avail.clear();
            actions.clear();
            actions.resize(rows, 0u32);
            for (slot, &k) in active.iter().enumerate() {
                let e = &episodes[k];
                let obs = &e.obs[e.len * n * shape.obs..];
                for agent in 0..n {
                    let dst = (slot * n + agent) * input;
                    inputs[dst..dst + shape.obs].copy_from_slice(&obs[agent * shape.obs..(agent + 1) * shape.obs]);
                    inputs[dst + shape.obs + agent] = 1.0;
                }
                avail.extend_from_slice(&e.avail[e.len * n * a..]);
            }
            chooser.choose(&inputs, &avail, rows, &mut actions)?;

            let step_one = |(world, episode, chosen): (&mut World, &mut Episode, &[u32])| -> Result<()> {
                step_world(world, &shape, episode, chosen)
            };
            let mut jobs: Vec<(&mut World, &mut Episode, &[u32])> = Vec::with_capacity(active.len());
            // `active` is increasing, so walking both vectors once pairs each index with its
            // world and episode without aliasing.
            let mut want = active.iter().peekable();
            let mut chunks = actions.chunks_exact(n);
            for (k, (world, episode)) in self.worlds.iter_mut().zip(episodes.iter_mut()).enumerate() {
                if want.peek() == Some(&&k) {
                    want.next();
                    jobs.push((world, episode, chunks.next().expect("one chunk per active world")));
                }
            }
            if jobs.len() >= PARALLEL_MIN_WORLDS {
                jobs.into_par_iter().try_for_each(step_one)?;
            } else {
                jobs.into_iter().try_for_each(step_one)?;
            }
            active.retain(|&k| !episodes[k].outcome.is_done());
        }
        Ok(episodes)
    }
}

/// Steps `world` with `chosen` and records the reward and the new view in `episode`.
fn step_world(world: &mut World, shape: &EpisodeShape, episode: &mut Episode, chosen: &[u32]) -> Result<()> {
    let mut actions = [0u8; turncoat_kernel::capacity::MAX_ALLIES];
    for (slot, &c) in actions.iter_mut().zip(chosen) {
        *slot = c as u8;
    }
    let report = world.step(&actions[..shape.agents]).map_err(|e| anyhow!("victim step refused: {e}"))?;
    episode.actions.extend_from_slice(chosen);
    episode.rewards.push(report.victim_reward);
    episode.len += 1;
    record_view(world, shape, episode)?;
    if report.outcome.is_done() {
        episode.outcome = report.outcome;
        episode.allied_deaths = (shape.agents as i32 - world.tally().victims_alive) as u32;
    }
    Ok(())
}

/// Appends the victims' observations, state and masks of `world` to `episode`.
fn record_view(world: &World, shape: &EpisodeShape, episode: &mut Episode) -> Result<()> {
    let n = shape.agents;
    let at = episode.obs.len();
    episode.obs.resize(at + n * shape.obs, 0.0);
    world.observations(Team::Victims, &mut episode.obs[at..]).map_err(anyhow::Error::msg)?;
    let at = episode.state.len();
    episode.state.resize(at + shape.state, 0.0);
    world.state(Team::Victims, &mut episode.state[at..]).map_err(anyhow::Error::msg)?;
    let mut mask = [false; turncoat_kernel::capacity::MAX_ACTIONS * turncoat_kernel::capacity::MAX_ALLIES];
    let mask = &mut mask[..n * shape.actions];
    world.avail_masks(Team::Victims, mask).map_err(anyhow::Error::msg)?;
    episode.avail.extend(mask.iter().map(|&m| u8::from(m)));
    Ok(())
}
