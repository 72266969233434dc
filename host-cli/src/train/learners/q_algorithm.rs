//! QMIX and VDN as a training round: collect a round of epsilon-greedy episodes into the
//! replay buffer, then take the due number of updates on sampled batches.

use std::collections::HashMap;
use std::path::Path;

use anyhow::Result;
use candle_core::Tensor;
use serde::{Deserialize, Serialize};
use turncoat_kernel::rng::KernelRng;

use super::contract::{train_episode_seed, Algorithm, CollectHook, Counters, RoundReport};
use super::q_learner::{QConfig, QLearner, QTrainReport, ValueMixer};
use crate::train::experience::chooser::{AgentMemory, EpsilonGreedy};
use crate::train::experience::episode::Episode;
use crate::train::experience::replay_buffer::ReplayBuffer;
use crate::train::experience::replay_file;
use crate::train::experience::runner::EpisodeRunner;
use crate::train::optimiser::running_stats::RunningStats;

/// A value-decomposition learner with its buffer and worlds.
pub struct QAlgorithm {
    pub learner: QLearner,
    pub buffer: ReplayBuffer,
    runner: EpisodeRunner,
    seed: u64,
    updates_per_episode: f64,
    /// Fractional updates owed (when `updates_per_episode` is not a whole number).
    update_debt: f64,
    /// The last update's report and the exploration rate of the last round.
    last_report: Option<QTrainReport>,
    last_epsilon: f32,
}

/// The part of the state the checkpoint JSON carries.
#[derive(Serialize, Deserialize)]
struct QState {
    config: QConfig,
    adam_steps: u64,
    reward_stats: RunningStats,
    last_target_update: u64,
    update_debt: f64,
}

impl QAlgorithm {
    /// A fresh learner for the team `runner` plays.
    pub fn new(
        kind: ValueMixer,
        runner: EpisodeRunner,
        seed: u64,
        updates_per_episode: f64,
        config: QConfig,
        init: &mut KernelRng,
    ) -> Result<Self> {
        let shape = runner.shape;
        Ok(Self {
            learner: QLearner::new(kind, shape, config, init)?,
            buffer: ReplayBuffer::new(config.buffer_episodes),
            runner,
            seed,
            updates_per_episode,
            update_debt: 0.0,
            last_report: None,
            last_epsilon: config.epsilon_start,
        })
    }
}

impl Algorithm for QAlgorithm {
    fn round(&mut self, counters: &Counters, rng: &mut KernelRng, hook: &mut dyn CollectHook) -> Result<RoundReport> {
        let worlds = self.runner.parallel_worlds() as u64;
        let seeds: Vec<u64> = (0..worlds).map(|i| train_episode_seed(self.seed, counters.episodes + i)).collect();
        let epsilon = self.learner.config.epsilon(counters.env_steps);
        self.last_epsilon = epsilon;
        hook.before_round(&mut self.runner)?;
        let episodes = {
            let memory = AgentMemory::new(&self.learner.agent, self.runner.shape.agents);
            let mut chooser = EpsilonGreedy { net: &self.learner.agent, memory, epsilon, rng };
            self.runner.run_observed(&seeds, &mut chooser, hook.step_observer())?
        };
        hook.collected(&episodes, &mut self.runner)?;
        let steps: u64 = episodes.iter().map(|e| e.len as u64).sum();
        let added = episodes.len() as u64;
        let victim_wins = Episode::victim_wins(&episodes);
        for episode in episodes {
            self.buffer.insert(episode);
        }
        let episode_count = counters.episodes + added;
        let mut updates = 0;
        let batch = self.learner.config.batch_episodes;
        if self.buffer.can_sample(batch) {
            self.update_debt += added as f64 * self.updates_per_episode;
            while self.update_debt >= 1.0 {
                let sample = self.buffer.sample(batch, rng);
                self.last_report = Some(self.learner.train(&sample, episode_count)?);
                self.update_debt -= 1.0;
                updates += 1;
            }
        }
        Ok(RoundReport { steps, episodes: added, updates, victim_wins })
    }

    fn policy_blob(&self) -> Result<Vec<u8>> {
        self.learner.agent.to_blob()
    }

    fn warm_start(&mut self, blob: &[u8]) -> Result<()> {
        self.learner.agent.load_blob(blob)?;
        self.learner.update_targets()
    }

    fn export(&self, into: &mut HashMap<String, Tensor>) -> Result<()> {
        let l = &self.learner;
        l.agent.params.export("agent.", into);
        l.target_agent.params.export("target_agent.", into);
        if let (Some(m), Some(t)) = (l.mixer.params(), l.target_mixer.params()) {
            m.export("mixer.", into);
            t.export("target_mixer.", into);
        }
        l.adam.export("adam.", into)
    }

    fn import(&mut self, tensors: &HashMap<String, Tensor>) -> Result<()> {
        let l = &mut self.learner;
        l.agent.params.import("agent.", tensors)?;
        l.target_agent.params.import("target_agent.", tensors)?;
        if let (Some(m), Some(t)) = (l.mixer.params(), l.target_mixer.params()) {
            m.import("mixer.", tensors)?;
            t.import("target_mixer.", tensors)?;
        }
        l.adam.import("adam.", tensors)
    }

    fn state(&self) -> Result<serde_json::Value> {
        let l = &self.learner;
        Ok(serde_json::to_value(QState {
            config: l.config,
            adam_steps: l.adam.steps,
            reward_stats: l.reward_stats,
            last_target_update: l.last_target_update,
            update_debt: self.update_debt,
        })?)
    }

    fn save_replay(&self, path: &Path) -> Result<()> {
        replay_file::save(path, &self.buffer, &self.runner.shape)
    }

    fn load_replay(&mut self, path: &Path) -> Result<()> {
        self.buffer = replay_file::load(path, &self.runner.shape, self.learner.config.buffer_episodes)?;
        Ok(())
    }

    fn keeps_replay(&self) -> bool {
        true
    }

    fn take_runner_times(&mut self) -> crate::train::experience::runner::RunnerTimes {
        self.runner.take_times()
    }

    fn diagnostics(&self) -> String {
        match self.last_report {
            Some(r) => format!(
                "loss {:.4}  grad norm {:.2}  mean Q {:.3}  epsilon {:.3}",
                r.loss, r.grad_norm, r.mean_q, self.last_epsilon
            ),
            None => format!("epsilon {:.3} (filling the buffer)", self.last_epsilon),
        }
    }

    fn restore_state(&mut self, value: serde_json::Value) -> Result<()> {
        let state: QState = serde_json::from_value(value)?;
        anyhow::ensure!(
            state.config == self.learner.config,
            "checkpoint was trained with other hyperparameters: {:?} (asked for {:?})",
            state.config,
            self.learner.config
        );
        self.learner.adam.steps = state.adam_steps;
        self.learner.reward_stats = state.reward_stats;
        self.learner.last_target_update = state.last_target_update;
        self.update_debt = state.update_debt;
        Ok(())
    }
}
