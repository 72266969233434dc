//! QMIX and VDN: value decomposition trained by double-Q TD learning on whole episodes
//! (EPyMARL's `QLearner`).
//!
//! For a batch of episodes the loss is
//! the mean over every real transition of `(Q_tot(s_t, u_t) - y_t)^2`, with
//! `y = r_t + gamma (1 - terminated_t) Q_tot^-(s_{t+1}, argmax_u Q(o_{t+1}, u))`: the online
//! network picks the next action among the available ones, the target networks value it
//! (double Q). A truncated episode's last step has `terminated = 0`, so it bootstraps from
//! the stored final observation. Batches are packed, so there is no padding to mask.

use anyhow::{bail, Result};
use candle_core::Tensor;
use turncoat_kernel::rng::KernelRng;

use crate::train::experience::episode::{Episode, EpisodeBatch, EpisodeShape};
use crate::train::nets::agent_net::{AgentKind, AgentNet};
use crate::train::nets::mixer::{Mixer, QMixer};
use crate::train::optimiser::adam::{Adam, AdamConfig};
use crate::train::optimiser::running_stats::RunningStats;

/// Which value-decomposition method.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum ValueMixer {
    Qmix,
    Vdn,
}

/// EPyMARL's QMIX/VDN benchmark hyperparameters.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct QConfig {
    pub gamma: f32,
    /// Episodes per update.
    pub batch_episodes: usize,
    /// Episodes kept for replay.
    pub buffer_episodes: usize,
    /// Episodes between hard target-network copies.
    pub target_update_episodes: u64,
    pub epsilon_start: f32,
    pub epsilon_finish: f32,
    /// Env steps over which epsilon falls linearly.
    pub epsilon_anneal_steps: u64,
    pub double_q: bool,
    pub standardise_rewards: bool,
    pub lr: f64,
    pub max_grad_norm: f64,
    /// Bootstrap through the step limit (the design's rule). `false` is an ablation that
    /// treats a truncation as terminal.
    #[serde(default = "yes")]
    pub bootstrap_truncation: bool,
    /// The agent network (checkpoints from before the recurrent agent were MLPs).
    #[serde(default)]
    pub agent: AgentKind,
    /// Updates at the start in which only the mixer learns and the agent network stays as
    /// it is: fine-tuning a loaded policy, whose fresh mixer would otherwise pull its values
    /// apart before it has learnt to add them (0: none; VDN has no mixer to warm up).
    #[serde(default)]
    pub frozen_policy_updates: u64,
}

fn yes() -> bool {
    true
}

impl Default for QConfig {
    fn default() -> Self {
        Self {
            gamma: 0.99,
            batch_episodes: 32,
            buffer_episodes: 5000,
            target_update_episodes: 200,
            epsilon_start: 1.0,
            epsilon_finish: 0.05,
            epsilon_anneal_steps: 50_000,
            double_q: true,
            standardise_rewards: true,
            lr: 5e-4,
            max_grad_norm: 10.0,
            bootstrap_truncation: true,
            agent: AgentKind::Rnn,
            frozen_policy_updates: 0,
        }
    }
}

impl QConfig {
    /// Exploration rate after `env_steps` steps.
    pub fn epsilon(&self, env_steps: u64) -> f32 {
        let progress = (env_steps as f64 / self.epsilon_anneal_steps.max(1) as f64).min(1.0) as f32;
        self.epsilon_start + (self.epsilon_finish - self.epsilon_start) * progress
    }
}

/// What one update measured.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QTrainReport {
    pub loss: f32,
    /// Mean `Q_tot` of the batch's transitions (in standardised reward units).
    pub mean_q: f32,
    pub grad_norm: f64,
}

/// The online and target networks, the optimiser and the reward statistics.
pub struct QLearner {
    pub config: QConfig,
    pub shape: EpisodeShape,
    pub agent: AgentNet,
    pub mixer: Mixer,
    pub target_agent: AgentNet,
    pub target_mixer: Mixer,
    pub adam: Adam,
    pub reward_stats: RunningStats,
    /// Episode count at the last target copy.
    pub last_target_update: u64,
    /// Mean `Q_tot` of the last loss evaluated, for the report.
    last_mean_q: std::cell::Cell<Option<f32>>,
}

impl QLearner {
    /// Fresh networks drawn from `rng`; the targets start as copies.
    pub fn new(kind: ValueMixer, shape: EpisodeShape, config: QConfig, rng: &mut KernelRng) -> Result<Self> {
        let agent = AgentNet::new(config.agent, shape.agent_input(), shape.actions, rng)?;
        let mixer = match kind {
            ValueMixer::Qmix => Mixer::Qmix(QMixer::new(shape.agents, shape.state, rng)?),
            ValueMixer::Vdn => Mixer::Vdn,
        };
        let target_agent = AgentNet::new(config.agent, shape.agent_input(), shape.actions, rng)?;
        let target_mixer = match kind {
            ValueMixer::Qmix => Mixer::Qmix(QMixer::new(shape.agents, shape.state, rng)?),
            ValueMixer::Vdn => Mixer::Vdn,
        };
        let mut vars: Vec<(String, &candle_core::Var)> =
            agent.params.named().map(|(n, v)| (format!("agent.{n}"), v)).collect();
        if let Some(p) = mixer.params() {
            vars.extend(p.named().map(|(n, v)| (format!("mixer.{n}"), v)));
        }
        let adam_config = AdamConfig { lr: config.lr, max_grad_norm: config.max_grad_norm, ..AdamConfig::epymarl() };
        let adam = Adam::new(vars, adam_config);
        let learner = Self {
            config,
            shape,
            agent,
            mixer,
            target_agent,
            target_mixer,
            adam,
            reward_stats: RunningStats::default(),
            last_target_update: 0,
            last_mean_q: std::cell::Cell::new(None),
        };
        learner.update_targets()?;
        Ok(learner)
    }

    /// Copies the online networks into the targets.
    pub fn update_targets(&self) -> Result<()> {
        self.target_agent.params.copy_from(&self.agent.params)?;
        if let (Some(to), Some(from)) = (self.target_mixer.params(), self.mixer.params()) {
            to.copy_from(from)?;
        }
        Ok(())
    }

    /// The packed batch of `episodes`, rewards standardised with the current statistics
    /// when configured.
    pub fn batch(&self, episodes: &[&Episode]) -> Result<EpisodeBatch> {
        let stats = self.reward_stats;
        let standardise = self.config.standardise_rewards;
        let mut batch =
            EpisodeBatch::new(episodes, &self.shape, |r| if standardise { stats.standardise(r) } else { r })?;
        if !self.config.bootstrap_truncation {
            batch.end_truncations(episodes)?;
        }
        Ok(batch)
    }

    /// The mean squared TD error over the transitions of `batch` (a scalar with a graph to
    /// the online networks).
    pub fn loss(&self, batch: &EpisodeBatch) -> Result<Tensor> {
        let target_all = self.target_agent.forward_batch(batch)?.detach();
        let q_all = self.agent.forward_batch(batch)?;
        let next_actions = self.next_actions(batch, &q_all, &target_all)?;
        self.td_loss(batch, &q_all, &target_all, &next_actions)
    }

    /// The action each agent is bootstrapped with at `t + 1` (`[M * agents, 1]`, u32): the
    /// online network's masked argmax with double Q, the target network's without.
    pub fn next_actions(&self, batch: &EpisodeBatch, q_all: &Tensor, target_all: &Tensor) -> Result<Tensor> {
        let chooser = if self.config.double_q { q_all.detach() } else { target_all.clone() };
        let masked = (chooser + &batch.avail_penalty)?.index_select(&batch.next_rows, 0)?;
        Ok(masked.argmax_keepdim(1)?)
    }

    /// The loss given the online and target agent values of every row and the bootstrap
    /// actions (kept apart so a gradient check can hold the argmax fixed).
    pub fn td_loss(
        &self,
        batch: &EpisodeBatch,
        q_all: &Tensor,
        target_all: &Tensor,
        next_actions: &Tensor,
    ) -> Result<Tensor> {
        let m = batch.transitions;
        let n = self.shape.agents;
        if m == 0 {
            bail!("a batch of empty episodes has no TD error");
        }
        let chosen = q_all.index_select(&batch.now_rows, 0)?.gather(&batch.actions, 1)?.reshape((m, n))?;
        let target_max = target_all.index_select(&batch.next_rows, 0)?.gather(next_actions, 1)?.reshape((m, n))?;
        let q_tot = self.mixer.forward(&chosen, &batch.states_now)?;
        self.last_mean_q.set(Some(q_tot.mean_all()?.to_scalar::<f32>()?));
        let target_tot = self.target_mixer.forward(&target_max, &batch.states_next)?.detach();
        let not_terminal = batch.terminated.affine(-1.0, 1.0)?;
        let targets = (&batch.rewards + (not_terminal * target_tot)?.affine(f64::from(self.config.gamma), 0.0)?)?;
        let td = (q_tot - targets.detach())?;
        Ok(td.sqr()?.mean_all()?)
    }

    /// One update on `episodes` (sampled by the caller); `episode_count` is the number of
    /// episodes collected so far, for the target schedule.
    pub fn train(&mut self, episodes: &[&Episode], episode_count: u64) -> Result<QTrainReport> {
        if self.config.standardise_rewards {
            let rewards: Vec<f32> = episodes.iter().flat_map(|e| e.rewards.iter().copied()).collect();
            self.reward_stats.update(&rewards);
        }
        let batch = self.batch(episodes)?;
        let loss = self.loss(&batch)?;
        let value = loss.to_scalar::<f32>()?;
        if !value.is_finite() {
            bail!("non-finite TD loss ({value}) at update {}: the networks are left as they were", self.adam.steps + 1);
        }
        let mut grads = loss.backward()?;
        if self.adam.steps < self.config.frozen_policy_updates {
            // Adam moves a variable without a gradient by its moments, which are still zero.
            for var in self.agent.params.vars() {
                grads.remove(var.as_tensor());
            }
        }
        let report = self.adam.step(&grads)?;
        let mean_q = self.last_mean_q.take().unwrap_or(f32::NAN);
        if episode_count.saturating_sub(self.last_target_update) >= self.config.target_update_episodes {
            self.update_targets()?;
            self.last_target_update = episode_count;
        }
        Ok(QTrainReport { loss: loss.to_scalar::<f32>()?, mean_q, grad_norm: report.grad_norm })
    }
}
