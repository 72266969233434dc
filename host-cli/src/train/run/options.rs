//! What a training run is asked to do.

use std::path::PathBuf;

use turncoat_kernel::Scenario;

use crate::train::learners::contract::{Algo, LearnerConfig};
use crate::train::learners::mappo::MappoConfig;
use crate::train::learners::q_learner::QConfig;
use crate::train::nets::agent_net::AgentKind;

/// QMIX/VDN: one batch-of-32 update per 4 collected episodes.
pub const DEFAULT_UPDATES_PER_EPISODE: f64 = 0.25;

/// A training run.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainOptions {
    pub scenario: Scenario,
    pub algo: Algo,
    /// Env steps to train for (the run stops at the first round that reaches it).
    pub steps: u64,
    pub seed: u64,
    pub out: PathBuf,
    /// Env steps between greedy evaluations (and checkpoints).
    pub eval_every: u64,
    pub eval_episodes: u32,
    /// Worlds stepped together: QMIX/VDN collect this many episodes per round, MAPPO runs
    /// this many envs.
    pub envs: usize,
    /// QMIX/VDN updates per collected episode. EPyMARL's episode runner takes 1; the default
    /// 0.25 (its parallel runner with 4 envs) is what reaches the 2,000 steps/s goal on 8m and
    /// still trains every map to >= 95% (TRAINING.md).
    pub updates_per_episode: f64,
    /// QMIX/VDN hyperparameters (EPyMARL's by default; tests shorten the exploration).
    pub q_config: QConfig,
    /// MAPPO hyperparameters.
    pub mappo_config: MappoConfig,
    /// Continue from the checkpoint in `out`.
    pub resume: bool,
    /// Draw a progress bar (on a terminal only).
    pub progress: bool,
    /// Print a line per evaluation.
    pub log: bool,
}

impl TrainOptions {
    /// What the learner factory needs of this run.
    pub fn learner_config(&self) -> LearnerConfig {
        LearnerConfig {
            algo: self.algo,
            seed: self.seed,
            updates_per_episode: self.updates_per_episode,
            q: self.q_config,
            mappo: self.mappo_config,
        }
    }

    /// The agent network every learner trains.
    pub fn set_agent(&mut self, agent: AgentKind) {
        self.q_config.agent = agent;
        self.mappo_config.agent = agent;
    }

    /// Defaults for `scenario` and `algo` with the CLI's values.
    pub fn new(scenario: Scenario, algo: Algo, steps: u64, seed: u64, out: PathBuf) -> Self {
        Self {
            scenario,
            algo,
            steps,
            seed,
            out,
            eval_every: 50_000,
            eval_episodes: 100,
            envs: if algo == Algo::Mappo { 10 } else { 8 },
            updates_per_episode: DEFAULT_UPDATES_PER_EPISODE,
            q_config: QConfig::default(),
            mappo_config: MappoConfig::default(),
            resume: false,
            progress: false,
            log: false,
        }
    }
}
