//! The shared episode runner: many team environments stepped in lockstep, every active
//! agent's action chosen in one batched call per step.
//!
//! A kernel step is only a few microseconds, so what must be amortised is the per-call cost
//! of the policy (a candle forward pass has tens of microseconds of fixed overhead): the
//! chooser sees the inputs of every agent of every unfinished environment at once. Stepping
//! the environments is spread over rayon's threads only when there are enough of them to pay
//! for the fork-join (each is independent, so the result does not depend on the thread
//! count). The runner does not know which team it plays: victims in a bare world or traitors
//! in the kernel's traitor environment (see [`crate::env`]).

use anyhow::{ensure, Result};
use rayon::prelude::*;
use turncoat_kernel::capacity::{MAX_ACTIONS, MAX_ALLIES};
use turncoat_kernel::Scenario;

use super::episode::{Episode, EpisodeShape};
use crate::env::{TeamEnv, VictimWorld};

/// Below this many unfinished environments a step runs on the calling thread.
const PARALLEL_MIN_WORLDS: usize = 8;

/// Picks the actions of a batch of agents.
pub trait ActionChooser {
    /// The rows are the agents of environments `envs` (increasing indices of the round's
    /// environments, each reset at the round's start), agent by agent: `inputs` holds their
    /// inputs (observation then agent id) end to end and `avail` their masks (1 =
    /// available); write one available action per row into `actions`.
    fn choose(&mut self, envs: &[usize], inputs: &[f32], avail: &[u8], actions: &mut [u32]) -> Result<()>;
}

/// Sees every environment of a round after its reset and after each step (in environment
/// order): the released RND recipe's predictor learns there, one state at a time.
pub trait StepObserver {
    /// `envs` and `episodes` are the round's; `fresh` lists the environments (increasing)
    /// whose newest state was just reached: every one after the resets, the stepped ones
    /// after a step. Each episode's `rnd_inputs` ends with its newest state's input.
    fn observe(&mut self, envs: &mut [Box<dyn TeamEnv>], episodes: &[Episode], fresh: &[usize]) -> Result<()>;
}

/// Wall seconds a runner spent, since it was last asked.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RunnerTimes {
    /// Building the policy's inputs and choosing actions (the candle forward passes).
    pub choose: f64,
    /// Stepping the kernel environments (the victims' forward passes and the RND potential
    /// of a traitor environment run inside it) and recording the views.
    pub step: f64,
}

/// Runs episodes of one team in parallel environments.
pub struct EpisodeRunner {
    pub shape: EpisodeShape,
    /// Where the time went so far (see [`EpisodeRunner::take_times`]).
    times: RunnerTimes,
    envs: Vec<Box<dyn TeamEnv>>,
    /// Whether episodes record the RND input of every visited state.
    record_rnd: bool,
}

impl EpisodeRunner {
    /// Victim episodes (no traitors) in `worlds` parallel worlds.
    pub fn new(scenario: Scenario, worlds: usize) -> Self {
        let envs = (0..worlds.max(1)).map(|_| Box::new(VictimWorld::new(scenario)) as Box<dyn TeamEnv>).collect();
        Self::from_envs(envs).expect("victim worlds of one scenario share a shape")
    }

    /// Episodes of `envs`, which must all have the same shape.
    pub fn from_envs(envs: Vec<Box<dyn TeamEnv>>) -> Result<Self> {
        ensure!(!envs.is_empty(), "a runner needs at least one environment");
        let shape = envs[0].shape();
        ensure!(envs.iter().all(|e| e.shape() == shape), "every environment of a runner must have the same shape");
        Ok(Self { shape, envs, record_rnd: false, times: RunnerTimes::default() })
    }

    /// Records the RND input of every visited state in the episodes (for RND training).
    pub fn record_rnd_inputs(mut self, on: bool) -> Self {
        self.record_rnd = on;
        self
    }

    /// The time spent since the last call.
    pub fn take_times(&mut self) -> RunnerTimes {
        std::mem::take(&mut self.times)
    }

    /// Environments run together (the most episodes one [`EpisodeRunner::run`] returns).
    pub fn parallel_worlds(&self) -> usize {
        self.envs.len()
    }

    /// Width of the RND input the environments give (0: none).
    pub fn rnd_input_width(&self) -> usize {
        self.envs[0].rnd_input_width()
    }

    /// Refreshes every environment's RND predictor.
    pub fn replace_predictor(&mut self, blob: &[u8]) -> Result<()> {
        crate::env::replace_predictor_in(&mut self.envs, blob)
    }

    /// Refreshes every environment's RND statistics and scale.
    pub fn replace_rnd_settings(&mut self, settings: &turncoat_kernel::tmdp::rnd_rules::RndSettings) -> Result<()> {
        self.envs.iter_mut().try_for_each(|env| env.replace_rnd_settings(settings))
    }

    /// Plays one episode per seed (at most `parallel_worlds` seeds) to its end.
    pub fn run(&mut self, seeds: &[u64], chooser: &mut dyn ActionChooser) -> Result<Vec<Episode>> {
        self.run_observed(seeds, chooser, None)
    }

    /// [`Self::run`] with `observer` shown every reset and step.
    pub fn run_observed(
        &mut self,
        seeds: &[u64],
        chooser: &mut dyn ActionChooser,
        mut observer: Option<&mut dyn StepObserver>,
    ) -> Result<Vec<Episode>> {
        let shape = self.shape;
        let record_rnd = self.record_rnd;
        let count = seeds.len().min(self.envs.len());
        let mut episodes: Vec<Episode> = (0..count).map(|_| Episode::new(&shape)).collect();
        for ((env, episode), &seed) in self.envs.iter_mut().zip(&mut episodes).zip(seeds) {
            env.reset(seed)?;
            record_view(env.as_ref(), &shape, record_rnd, episode)?;
        }
        let (n, input, a) = (shape.agents, shape.agent_input(), shape.actions);
        let mut active: Vec<usize> = (0..count).collect();
        if let Some(observer) = observer.as_deref_mut() {
            observer.observe(&mut self.envs[..count], &episodes, &active)?;
        }
        let mut inputs = Vec::new();
        let mut avail = Vec::new();
        let mut actions = Vec::new();
        while !active.is_empty() {
            let choosing = std::time::Instant::now();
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
            chooser.choose(&active, &inputs, &avail, &mut actions)?;
            let stepping = std::time::Instant::now();
            self.times.choose += (stepping - choosing).as_secs_f64();

            let step_one = |(env, episode, chosen): (&mut Box<dyn TeamEnv>, &mut Episode, &[u32])| -> Result<()> {
                step_env(env.as_mut(), &shape, record_rnd, episode, chosen)
            };
            let mut jobs: Vec<(&mut Box<dyn TeamEnv>, &mut Episode, &[u32])> = Vec::with_capacity(active.len());
            // `active` is increasing, so walking both vectors once pairs each index with its
            // environment and episode without aliasing.
            let mut want = active.iter().peekable();
            let mut chunks = actions.chunks_exact(n);
            for (k, (env, episode)) in self.envs.iter_mut().zip(episodes.iter_mut()).enumerate() {
                if want.peek() == Some(&&k) {
                    want.next();
                    jobs.push((env, episode, chunks.next().expect("one chunk per active environment")));
                }
            }
            if jobs.len() >= PARALLEL_MIN_WORLDS {
                jobs.into_par_iter().try_for_each(step_one)?;
            } else {
                jobs.into_iter().try_for_each(step_one)?;
            }
            self.times.step += stepping.elapsed().as_secs_f64();
            // The observer's time is its own (the session counts it as the hook's).
            if let Some(observer) = observer.as_deref_mut() {
                observer.observe(&mut self.envs[..count], &episodes, &active)?;
            }
            active.retain(|&k| !episodes[k].outcome.is_done());
        }
        Ok(episodes)
    }
}

/// Steps `env` with `chosen` and records the rewards and the new view in `episode`.
fn step_env(
    env: &mut dyn TeamEnv,
    shape: &EpisodeShape,
    record_rnd: bool,
    episode: &mut Episode,
    chosen: &[u32],
) -> Result<()> {
    let step = env.step(chosen)?;
    if !(step.reward.is_finite() && step.unshaped.is_finite()) {
        anyhow::bail!(
            "non-finite reward ({}, unshaped {}) at step {} of an episode",
            step.reward,
            step.unshaped,
            episode.len + 1
        );
    }
    episode.actions.extend_from_slice(chosen);
    episode.rewards.push(step.reward);
    episode.unshaped.push(step.unshaped);
    episode.len += 1;
    record_view(env, shape, record_rnd, episode)?;
    if step.outcome.is_done() {
        episode.outcome = step.outcome;
        episode.deaths = env.deaths();
    }
    Ok(())
}

/// Appends the team's observations, state and masks (and the RND input) to `episode`.
fn record_view(env: &dyn TeamEnv, shape: &EpisodeShape, record_rnd: bool, episode: &mut Episode) -> Result<()> {
    let n = shape.agents;
    let at = episode.obs.len();
    episode.obs.resize(at + n * shape.obs, 0.0);
    env.observations(&mut episode.obs[at..])?;
    let at = episode.state.len();
    episode.state.resize(at + shape.state, 0.0);
    env.state(&mut episode.state[at..])?;
    let mut mask = [false; MAX_ACTIONS * MAX_ALLIES];
    let mask = &mut mask[..n * shape.actions];
    env.avail_masks(mask)?;
    episode.avail.extend(mask.iter().map(|&m| u8::from(m)));
    if record_rnd {
        env.push_rnd_input(&mut episode.rnd_inputs)?;
    }
    Ok(())
}
