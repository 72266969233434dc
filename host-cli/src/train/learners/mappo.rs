//! MAPPO: clipped PPO for the shared agent network (the actor) with a centralised critic
//! `V(s)` on the victims' global state (EPyMARL's `ppo_learner` with a central-V critic).
//!
//! Each round runs `envs` worlds to the end of an episode with actions sampled from the
//! masked softmax, then takes `epochs` full-batch steps of each network on those episodes.
//! Returns are `n`-step from the target critic (soft-updated, tau 0.01), bootstrapping
//! through truncations; advantages are those returns minus the online critic's values. The
//! critic here outputs one value per state shared by every agent (EPyMARL's central-V gives
//! one per agent from state and agent id). Being on-policy, a resumed run holds everything
//! the uninterrupted one would: networks, both Adams, statistics and generator.

use std::collections::HashMap;

use anyhow::Result;
use candle_core::{Device, Tensor, D};
use serde::{Deserialize, Serialize};
use turncoat_kernel::rng::KernelRng;

use super::contract::{train_episode_seed, Algorithm, CollectHook, Counters, RoundReport};
use crate::train::experience::chooser::{greedy_action, random_available, AgentMemory};
use crate::train::experience::episode::{Episode, EpisodeBatch, EpisodeShape};
use crate::train::experience::runner::{ActionChooser, EpisodeRunner};
use crate::train::nets::agent_net::{AgentKind, AgentNet};
use crate::train::nets::params::{Dense, ParamSet};
use crate::train::optimiser::adam::{Adam, AdamConfig};
use crate::train::optimiser::running_stats::RunningStats;

/// EPyMARL's MAPPO benchmark settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MappoConfig {
    pub gamma: f32,
    pub epochs: usize,
    pub clip: f32,
    pub entropy_coef: f32,
    /// Steps of reward before bootstrapping from the target critic.
    pub n_step: usize,
    /// Soft target-critic update rate per round.
    pub target_tau: f64,
    pub lr: f64,
    pub max_grad_norm: f64,
    pub standardise_rewards: bool,
    /// Scale the advantages to zero mean and unit variance over the round's transitions, in
    /// every epoch (they are recomputed from the critic each epoch; Yu et al.'s MAPPO).
    /// Checkpoints from before this option trained on raw advantages, hence the serde
    /// default `false`: resuming one asks for `--raw-advantages` instead of failing to parse.
    #[serde(default)]
    pub normalise_advantages: bool,
    /// The actor network (checkpoints from before the recurrent agent were MLPs).
    #[serde(default)]
    pub agent: AgentKind,
    /// Where the entropy weight ends: it falls linearly from `entropy_coef` to this over
    /// the first `entropy_anneal_steps` env steps, then stays. `None` keeps it constant
    /// (and is what checkpoints from before the schedule read as).
    #[serde(default)]
    pub entropy_coef_final: Option<f32>,
    #[serde(default)]
    pub entropy_anneal_steps: u64,
    /// Critic updates (epochs) at the start in which the actor stays as it is: fine-tuning
    /// a loaded policy, whose fresh critic's advantages are noise until it has learnt (0: none).
    #[serde(default)]
    pub frozen_policy_updates: u64,
}

impl MappoConfig {
    /// The entropy weight after `env_steps` env steps.
    pub fn entropy_coef_at(&self, env_steps: u64) -> f32 {
        match self.entropy_coef_final {
            None => self.entropy_coef,
            Some(end) if env_steps >= self.entropy_anneal_steps => end,
            Some(end) => {
                let done = env_steps as f64 / self.entropy_anneal_steps as f64;
                (f64::from(self.entropy_coef) + (f64::from(end) - f64::from(self.entropy_coef)) * done) as f32
            }
        }
    }
}

impl Default for MappoConfig {
    fn default() -> Self {
        Self {
            gamma: 0.99,
            epochs: 4,
            clip: 0.2,
            entropy_coef: 0.01,
            n_step: 5,
            target_tau: 0.01,
            lr: 5e-4,
            max_grad_norm: 10.0,
            // docs/DESIGN.md section 6 standardises rewards for QMIX/VDN only, as EPyMARL's MAPPO
            // config does (`standardise_rewards: False`); raw SMAC rewards keep the
            // advantages on the scale the entropy bonus of 0.01 was tuned for.
            standardise_rewards: false,
            // EPyMARL leaves advantages raw; with raw SMAC returns (up to 20) they then dwarf
            // the entropy bonus and the policy turned deterministic within 50k steps at 30%
            // wins. Yu et al.'s MAPPO normalises them per batch, which keeps exploring.
            normalise_advantages: true,
            agent: AgentKind::Rnn,
            entropy_coef_final: None,
            entropy_anneal_steps: 0,
            frozen_policy_updates: 0,
        }
    }
}

/// The centralised critic: state -> 64 -> 64 -> 1.
#[derive(Clone, Debug)]
pub struct Critic {
    pub params: ParamSet,
    layers: [Dense; 3],
}

impl Critic {
    pub fn new(state: usize, rng: &mut KernelRng) -> Result<Self> {
        let mut params = ParamSet::new();
        let hidden = crate::train::nets::agent_net::AGENT_HIDDEN;
        let layers = [
            Dense::new(&mut params, "fc1", state, hidden, rng)?,
            Dense::new(&mut params, "fc2", hidden, hidden, rng)?,
            Dense::new(&mut params, "fc3", hidden, 1, rng)?,
        ];
        Ok(Self { params, layers })
    }

    /// `states` `[rows, state]` -> values `[rows]`.
    pub fn forward(&self, states: &Tensor) -> Result<Tensor> {
        let h = self.layers[0].forward_relu(states)?;
        let h = self.layers[1].forward_relu(&h)?;
        Ok(self.layers[2].forward(&h)?.squeeze(1)?)
    }
}

/// PPO's clipped surrogate with an entropy bonus, to be minimised:
/// `-mean(min(rho A, clip(rho, 1 - eps, 1 + eps) A) + c H)` with `rho = exp(log_pi -
/// old_log_pi)`. All inputs are `[rows]`; only `log_pi` and `entropy` carry gradients.
pub fn ppo_policy_loss(
    log_pi: &Tensor,
    old_log_pi: &Tensor,
    advantages: &Tensor,
    entropy: &Tensor,
    clip: f32,
    entropy_coef: f32,
) -> Result<Tensor> {
    let ratio = (log_pi - old_log_pi)?.exp()?;
    let unclipped = (&ratio * advantages)?;
    let clipped = (ratio.clamp(1.0 - clip, 1.0 + clip)? * advantages)?;
    let objective = (unclipped.minimum(&clipped)? + entropy.affine(f64::from(entropy_coef), 0.0)?)?;
    Ok(objective.mean_all()?.neg()?)
}

/// `x` shifted and scaled to zero mean and unit variance (population variance, plus 1e-5
/// under the root so a constant batch stays finite).
pub fn normalised(x: &Tensor) -> Result<Tensor> {
    let mean = x.mean_all()?;
    let centred = x.broadcast_sub(&mean)?;
    let std = (centred.sqr()?.mean_all()? + 1e-5)?.sqrt()?;
    Ok(centred.broadcast_div(&std)?)
}

/// `n`-step returns of one episode: rewards of up to `n` steps, then the discounted value of
/// the state reached (`values[t]` is `V(s_t)` for `t` in `0..=T`), except after a terminal
/// step.
pub fn n_step_returns(rewards: &[f32], values: &[f32], terminated: bool, gamma: f32, n: usize) -> Vec<f32> {
    let steps = rewards.len();
    (0..steps)
        .map(|t| {
            let horizon = n.min(steps - t);
            let mut g = 0.0f32;
            let mut discount = 1.0f32;
            for k in 0..horizon {
                g += discount * rewards[t + k];
                discount *= gamma;
            }
            let end = t + horizon;
            if end < steps || !terminated {
                g += discount * values[end];
            }
            g
        })
        .collect()
}

/// Samples from the actor's masked softmax (EPyMARL's `soft_policies` selector).
struct SoftmaxSampler<'a> {
    net: &'a AgentNet,
    memory: AgentMemory,
    rng: &'a mut KernelRng,
}

impl ActionChooser for SoftmaxSampler<'_> {
    fn choose(&mut self, envs: &[usize], inputs: &[f32], avail: &[u8], actions: &mut [u32]) -> Result<()> {
        let logits = self.memory.step(self.net, envs, inputs)?;
        let a = self.net.outputs();
        for (row, slot) in actions.iter_mut().enumerate() {
            let mask = &avail[row * a..(row + 1) * a];
            let z = &logits[row * a..(row + 1) * a];
            let best = z[greedy_action(z, mask)? as usize];
            let weights: Vec<f32> =
                z.iter().zip(mask).map(|(&v, &m)| if m != 0 { (v - best).exp() } else { 0.0 }).collect();
            let total: f32 = weights.iter().sum();
            let mut u = self.rng.unit_f32() * total;
            *slot = random_available(mask, self.rng);
            for (i, &w) in weights.iter().enumerate() {
                if w > 0.0 && u < w {
                    *slot = i as u32;
                    break;
                }
                u -= w;
            }
        }
        Ok(())
    }
}

/// What the last round's update measured.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct MappoReport {
    policy_loss: f32,
    critic_loss: f32,
    entropy: f32,
    /// The entropy weight the update used ([`MappoConfig::entropy_coef_at`]).
    entropy_coef: f32,
}

/// MAPPO's networks, optimisers and worlds.
pub struct MappoAlgorithm {
    pub config: MappoConfig,
    shape: EpisodeShape,
    pub actor: AgentNet,
    pub critic: Critic,
    pub target_critic: Critic,
    actor_adam: Adam,
    critic_adam: Adam,
    reward_stats: RunningStats,
    runner: EpisodeRunner,
    seed: u64,
    last: Option<MappoReport>,
}

#[derive(Serialize, Deserialize)]
struct MappoState {
    config: MappoConfig,
    actor_adam_steps: u64,
    critic_adam_steps: u64,
    reward_stats: RunningStats,
}

impl MappoAlgorithm {
    /// A fresh learner for the team `runner` plays.
    pub fn new(runner: EpisodeRunner, seed: u64, config: MappoConfig, init: &mut KernelRng) -> Result<Self> {
        let shape = runner.shape;
        let actor = AgentNet::new(config.agent, shape.agent_input(), shape.actions, init)?;
        let critic = Critic::new(shape.state, init)?;
        let target_critic = Critic::new(shape.state, init)?;
        target_critic.params.copy_from(&critic.params)?;
        let adam = AdamConfig { lr: config.lr, max_grad_norm: config.max_grad_norm, ..AdamConfig::epymarl() };
        let actor_adam = Adam::new(actor.params.named().map(|(n, v)| (format!("actor.{n}"), v)), adam);
        let critic_adam = Adam::new(critic.params.named().map(|(n, v)| (format!("critic.{n}"), v)), adam);
        Ok(Self {
            config,
            shape,
            actor,
            critic,
            target_critic,
            actor_adam,
            critic_adam,
            reward_stats: RunningStats::default(),
            runner,
            seed,
            last: None,
        })
    }

    /// `epochs` steps of actor and critic on `episodes`, the policy's entropy weighted by
    /// `entropy_coef`.
    pub fn train(&mut self, episodes: &[Episode], entropy_coef: f32) -> Result<()> {
        let c = self.config;
        if c.standardise_rewards {
            let rewards: Vec<f32> = episodes.iter().flat_map(|e| e.rewards.iter().copied()).collect();
            self.reward_stats.update(&rewards);
        }
        let stats = self.reward_stats;
        let refs: Vec<&Episode> = episodes.iter().collect();
        let batch =
            EpisodeBatch::new(&refs, &self.shape, |r| if c.standardise_rewards { stats.standardise(r) } else { r })?;
        let (m, n) = (batch.transitions, self.shape.agents);
        if m == 0 {
            return Ok(());
        }
        let rewards = batch.rewards.to_vec1::<f32>()?;
        let returns = Tensor::from_vec(self.returns(&batch, &refs, &rewards)?, m, &Device::Cpu)?;
        let (old_log_pi, _) = self.log_pi(&batch)?;
        let old_log_pi = old_log_pi.detach();
        // Transition k's advantage applies to each of its agents' rows (k * n .. k * n + n).
        let agent_of_row: Vec<u32> = (0..m * n).map(|row| (row / n) as u32).collect();
        let spread = Tensor::from_vec(agent_of_row, m * n, &Device::Cpu)?;
        let mut report = MappoReport::default();
        for _ in 0..c.epochs {
            let values = self.critic.forward(&batch.states_now)?;
            let advantages = (&returns - values.detach())?;
            let advantages = if c.normalise_advantages { normalised(&advantages)? } else { advantages };
            let advantages = advantages.index_select(&spread, 0)?;
            let critic_loss = (&returns - &values)?.sqr()?.mean_all()?;
            let actor_learns = self.critic_adam.steps >= c.frozen_policy_updates;
            anyhow::ensure!(
                critic_loss.to_scalar::<f32>()?.is_finite(),
                "non-finite critic loss at update {}",
                self.critic_adam.steps + 1
            );
            self.critic_adam.step(&critic_loss.backward()?)?;
            let (log_pi, entropy) = self.log_pi(&batch)?;
            let policy_loss = ppo_policy_loss(&log_pi, &old_log_pi, &advantages, &entropy, c.clip, entropy_coef)?;
            anyhow::ensure!(
                policy_loss.to_scalar::<f32>()?.is_finite(),
                "non-finite policy loss at update {}",
                self.actor_adam.steps + 1
            );
            if actor_learns {
                self.actor_adam.step(&policy_loss.backward()?)?;
            }
            report = MappoReport {
                policy_loss: policy_loss.to_scalar()?,
                critic_loss: critic_loss.to_scalar()?,
                entropy: entropy.mean_all()?.to_scalar()?,
                entropy_coef,
            };
        }
        self.target_critic.params.soft_update_from(&self.critic.params, c.target_tau)?;
        self.last = Some(report);
        Ok(())
    }

    /// Log-probability of each taken action (`[M * agents]`) and the policy's entropy there.
    fn log_pi(&self, batch: &EpisodeBatch) -> Result<(Tensor, Tensor)> {
        let logits = self.actor.forward_batch(batch)?.index_select(&batch.now_rows, 0)?;
        let penalty = batch.avail_penalty.index_select(&batch.now_rows, 0)?;
        let log_probs = candle_nn::ops::log_softmax(&(logits + penalty)?, D::Minus1)?;
        // Unavailable actions have probability exactly 0 (exp of -1e9), so they add 0 * finite.
        let entropy = (log_probs.exp()? * &log_probs)?.sum(D::Minus1)?.neg()?;
        let taken = log_probs.gather(&batch.actions, 1)?.squeeze(1)?;
        Ok((taken, entropy))
    }

    /// The `n`-step targets of every transition, from the target critic.
    fn returns(&self, batch: &EpisodeBatch, episodes: &[&Episode], rewards: &[f32]) -> Result<Vec<f32>> {
        let v_now = self.target_critic.forward(&batch.states_now)?.to_vec1::<f32>()?;
        let v_next = self.target_critic.forward(&batch.states_next)?.to_vec1::<f32>()?;
        let mut out = Vec::with_capacity(batch.transitions);
        let mut start = 0;
        for e in episodes {
            let end = start + e.len;
            // V(s_0..s_{T-1}) then V(s_T), the state after the last step.
            let mut values = v_now[start..end].to_vec();
            values.push(v_next[end - 1]);
            out.extend(n_step_returns(
                &rewards[start..end],
                &values,
                e.terminated(),
                self.config.gamma,
                self.config.n_step,
            ));
            start = end;
        }
        Ok(out)
    }
}

impl Algorithm for MappoAlgorithm {
    fn round(&mut self, counters: &Counters, rng: &mut KernelRng, hook: &mut dyn CollectHook) -> Result<RoundReport> {
        let worlds = self.runner.parallel_worlds() as u64;
        let seeds: Vec<u64> = (0..worlds).map(|i| train_episode_seed(self.seed, counters.episodes + i)).collect();
        hook.before_round(&mut self.runner)?;
        let episodes = {
            let memory = AgentMemory::new(&self.actor, self.shape.agents);
            let mut chooser = SoftmaxSampler { net: &self.actor, memory, rng };
            self.runner.run_observed(&seeds, &mut chooser, hook.step_observer())?
        };
        hook.collected(&episodes, &mut self.runner)?;
        let episodes: Vec<Episode> = episodes.into_iter().filter(|e| e.len > 0).collect();
        self.train(&episodes, self.config.entropy_coef_at(counters.env_steps))?;
        Ok(RoundReport {
            steps: episodes.iter().map(|e| e.len as u64).sum(),
            episodes: episodes.len() as u64,
            updates: self.config.epochs as u64,
            victim_wins: Episode::victim_wins(&episodes),
        })
    }

    fn policy_blob(&self) -> Result<Vec<u8>> {
        self.actor.to_blob()
    }

    fn warm_start(&mut self, blob: &[u8]) -> Result<()> {
        self.actor.load_blob(blob)
    }

    fn export(&self, into: &mut HashMap<String, Tensor>) -> Result<()> {
        self.actor.params.export("actor.", into);
        self.critic.params.export("critic.", into);
        self.target_critic.params.export("target_critic.", into);
        self.actor_adam.export("actor_adam.", into)?;
        self.critic_adam.export("critic_adam.", into)
    }

    fn import(&mut self, tensors: &HashMap<String, Tensor>) -> Result<()> {
        self.actor.params.import("actor.", tensors)?;
        self.critic.params.import("critic.", tensors)?;
        self.target_critic.params.import("target_critic.", tensors)?;
        self.actor_adam.import("actor_adam.", tensors)?;
        self.critic_adam.import("critic_adam.", tensors)
    }

    fn state(&self) -> Result<serde_json::Value> {
        Ok(serde_json::to_value(MappoState {
            config: self.config,
            actor_adam_steps: self.actor_adam.steps,
            critic_adam_steps: self.critic_adam.steps,
            reward_stats: self.reward_stats,
        })?)
    }

    fn restore_state(&mut self, value: serde_json::Value) -> Result<()> {
        let state: MappoState = serde_json::from_value(value)?;
        anyhow::ensure!(
            state.config == self.config,
            "checkpoint was trained with other hyperparameters: {:?} (asked for {:?})",
            state.config,
            self.config
        );
        self.actor_adam.steps = state.actor_adam_steps;
        self.critic_adam.steps = state.critic_adam_steps;
        self.reward_stats = state.reward_stats;
        Ok(())
    }

    fn take_runner_times(&mut self) -> crate::train::experience::runner::RunnerTimes {
        self.runner.take_times()
    }

    fn diagnostics(&self) -> String {
        match self.last {
            Some(r) => {
                format!(
                    "policy loss {:.4}  critic loss {:.4}  entropy {:.3}  entropy coef {:.4}",
                    r.policy_loss, r.critic_loss, r.entropy, r.entropy_coef
                )
            }
            None => String::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn n_step_returns_bootstrap_through_truncation_only() {
        let rewards = [1.0, 0.0, 2.0];
        let values = [10.0, 20.0, 30.0, 40.0];
        // n = 2, gamma 0.5: t0 = 1 + 0 + 0.25 * 30; t1 = 0 + 1 + 0.25 * 40 (truncated) ; t2 = 2 + 0.5 * 40.
        let truncated = n_step_returns(&rewards, &values, false, 0.5, 2);
        assert_eq!(truncated, vec![8.5, 11.0, 22.0]);
        let terminal = n_step_returns(&rewards, &values, true, 0.5, 2);
        assert_eq!(terminal, vec![8.5, 1.0, 2.0]);
    }

    #[test]
    fn a_config_saved_before_advantage_normalisation_reads_as_raw_advantages() {
        let mut old = serde_json::to_value(MappoConfig::default()).unwrap();
        old.as_object_mut().unwrap().remove("normalise_advantages");
        let read: MappoConfig = serde_json::from_value(old).unwrap();
        assert!(!read.normalise_advantages);
        assert_eq!(read, MappoConfig { normalise_advantages: false, ..MappoConfig::default() });
    }

    #[test]
    fn the_entropy_weight_falls_linearly_then_stays() {
        let constant = MappoConfig { entropy_coef: 0.05, ..MappoConfig::default() };
        assert_eq!((constant.entropy_coef_at(0), constant.entropy_coef_at(u64::MAX)), (0.05, 0.05));
        let annealed = MappoConfig { entropy_coef_final: Some(0.01), entropy_anneal_steps: 1_000_000, ..constant };
        assert_eq!(annealed.entropy_coef_at(0), 0.05);
        // A quarter of the way: 0.05 - 0.04 / 4.
        assert!((annealed.entropy_coef_at(250_000) - 0.04).abs() < 1e-7);
        assert_eq!((annealed.entropy_coef_at(1_000_000), annealed.entropy_coef_at(5_000_000)), (0.01, 0.01));
        // A checkpoint from before the schedule keeps its constant weight.
        let mut old = serde_json::to_value(constant).unwrap();
        old.as_object_mut().unwrap().retain(|k, _| !k.starts_with("entropy_") || k == "entropy_coef");
        assert_eq!(serde_json::from_value::<MappoConfig>(old).unwrap(), constant);
    }

    #[test]
    fn normalised_advantages_have_zero_mean_and_unit_variance() {
        // [1, 2, 3, 6]: mean 3, population variance (4 + 1 + 0 + 9) / 4 = 3.5.
        let x = Tensor::new(&[1.0f32, 2.0, 3.0, 6.0], &Device::Cpu).unwrap();
        let got = normalised(&x).unwrap().to_vec1::<f32>().unwrap();
        let sd = (3.5f32 + 1e-5).sqrt();
        for (g, v) in got.iter().zip([1.0f32, 2.0, 3.0, 6.0]) {
            assert!((g - (v - 3.0) / sd).abs() < 1e-6, "{got:?}");
        }
        let constant = Tensor::new(&[4.0f32, 4.0], &Device::Cpu).unwrap();
        assert_eq!(normalised(&constant).unwrap().to_vec1::<f32>().unwrap(), vec![0.0, 0.0]);
    }
}
