//! What a learner is to the run around it: the [`Algorithm`] a session drives round by
//! round, the [`CollectHook`] that sees each round's episodes, the counters and reports
//! they exchange, and the factory that builds QMIX, VDN or MAPPO. The run (`train/run/`)
//! depends on this contract; the learners never depend on the run.

use std::collections::HashMap;
use std::path::Path;

use anyhow::Result;
use candle_core::Tensor;
use serde::{Deserialize, Serialize};
use turncoat_kernel::rng::KernelRng;

use super::mappo::{MappoAlgorithm, MappoConfig};
use super::q_algorithm::QAlgorithm;
use super::q_learner::{QConfig, ValueMixer};
use crate::train::experience::episode::Episode;
use crate::train::experience::runner::{EpisodeRunner, RunnerTimes};

/// The victim learners.
// Lowercase names in specs and checkpoints; the capitalised aliases read older checkpoints.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Algo {
    /// Monotonic hypernetwork mixer over per-agent Q values.
    #[serde(alias = "Qmix")]
    Qmix,
    /// Sum of per-agent Q values.
    #[serde(alias = "Vdn")]
    Vdn,
    /// Clipped PPO with a centralised critic on the global state.
    #[serde(alias = "Mappo")]
    Mappo,
}

impl Algo {
    /// The paper's training budget: 2,050,000 env steps for QMIX/VDN, 20,050,000 for MAPPO.
    pub fn paper_budget(self) -> u64 {
        match self {
            Self::Mappo => 20_050_000,
            Self::Qmix | Self::Vdn => 2_050_000,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::Qmix => "qmix",
            Self::Vdn => "vdn",
            Self::Mappo => "mappo",
        }
    }
}

/// Seed of training episode `index` of a run with seed `seed` (test seeds start at 2^48).
pub fn train_episode_seed(seed: u64, index: u64) -> u64 {
    (seed << 32) ^ index
}

/// Progress of a run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Counters {
    pub env_steps: u64,
    pub episodes: u64,
    pub updates: u64,
    /// The evaluation after which `env_steps` reaches this comes next.
    pub next_eval: u64,
    /// Wall-clock seconds of all sessions of the run.
    pub wall_seconds: f64,
}

/// What one round of collection and learning added.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RoundReport {
    pub steps: u64,
    pub episodes: u64,
    pub updates: u64,
    /// Of `episodes`, those the victims won (played as trained: exploring or sampling).
    pub victim_wins: u64,
}

/// Sees each round's episodes once they are collected, with the runner that played them
/// (the traitors' online RND trains on the visited states and refreshes the predictor).
pub trait CollectHook {
    /// Called before a round collects, with the runner that will play it.
    fn before_round(&mut self, _runner: &mut EpisodeRunner) -> Result<()> {
        Ok(())
    }
    /// Called once a round's episodes are collected.
    fn collected(&mut self, episodes: &[Episode], runner: &mut EpisodeRunner) -> Result<()>;
    /// What sees every step of the round's episodes, if anything (the released RND
    /// recipe's per-step predictor). No default: a hook that wraps another must pass the
    /// inner one's on, and one that forgot would silently stop those updates.
    fn step_observer(&mut self) -> Option<&mut dyn crate::train::experience::runner::StepObserver>;
}

/// A hook that does nothing.
pub struct NoHook;

impl CollectHook for NoHook {
    fn collected(&mut self, _episodes: &[Episode], _runner: &mut EpisodeRunner) -> Result<()> {
        Ok(())
    }
    fn step_observer(&mut self) -> Option<&mut dyn crate::train::experience::runner::StepObserver> {
        None
    }
}

/// A learner as the session drives it (either team).
pub trait Algorithm {
    /// Collects one round of experience, shows it to `hook`, and learns from it.
    fn round(&mut self, counters: &Counters, rng: &mut KernelRng, hook: &mut dyn CollectHook) -> Result<RoundReport>;
    /// The current greedy policy as a kernel blob.
    fn policy_blob(&self) -> Result<Vec<u8>>;
    /// Starts the policy from a kernel blob of the same network (fine-tuning an exported
    /// policy): the agent network, and its target where there is one. The other networks
    /// (mixer, critic) stay freshly initialised: a blob holds none of them.
    fn warm_start(&mut self, blob: &[u8]) -> Result<()>;
    /// Every network and optimiser tensor, by name.
    fn export(&self, into: &mut HashMap<String, Tensor>) -> Result<()>;
    fn import(&mut self, tensors: &HashMap<String, Tensor>) -> Result<()>;
    /// The learner's scalar state (optimiser step, statistics) for the checkpoint JSON.
    fn state(&self) -> Result<serde_json::Value>;
    fn restore_state(&mut self, state: serde_json::Value) -> Result<()>;
    /// Whether the learner keeps a replay buffer, what a resume needs beyond tensors and
    /// state (MAPPO is on-policy and keeps none).
    fn keeps_replay(&self) -> bool {
        false
    }
    /// Writes the replay buffer to `path` atomically (learners that keep one).
    fn save_replay(&self, _path: &Path) -> Result<()> {
        anyhow::bail!("this learner keeps no replay buffer")
    }
    /// Reads what `save_replay` wrote.
    fn load_replay(&mut self, _path: &Path) -> Result<()> {
        anyhow::bail!("this learner keeps no replay buffer")
    }
    /// A short line about the learner's health (loss, gradient norm, exploration).
    fn diagnostics(&self) -> String;
    /// The collection time spent since the last call.
    fn take_runner_times(&mut self) -> RunnerTimes {
        RunnerTimes::default()
    }
}

/// What the factory needs to build a learner: which one, its seed, and its hyperparameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LearnerConfig {
    pub algo: Algo,
    /// The run's seed: network initialisation and the training episodes' seeds.
    pub seed: u64,
    /// QMIX/VDN updates per collected episode.
    pub updates_per_episode: f64,
    pub q: QConfig,
    pub mappo: MappoConfig,
}

/// Generator stream of network initialisation.
const INIT_STREAM: u64 = 31;

/// The learner `config` names, with fresh networks, collecting in `runner`.
pub fn build_algorithm(config: &LearnerConfig, runner: EpisodeRunner) -> Result<Box<dyn Algorithm>> {
    let mut init = KernelRng::new(config.seed, INIT_STREAM);
    let (seed, updates) = (config.seed, config.updates_per_episode);
    Ok(match config.algo {
        Algo::Qmix => Box::new(QAlgorithm::new(ValueMixer::Qmix, runner, seed, updates, config.q, &mut init)?),
        Algo::Vdn => Box::new(QAlgorithm::new(ValueMixer::Vdn, runner, seed, updates, config.q, &mut init)?),
        Algo::Mappo => Box::new(MappoAlgorithm::new(runner, seed, config.mappo, &mut init)?),
    })
}
