//! The seam between the learners and the kernel: a team environment, one team's view of a
//! battle (its observations, state, masks and reward), so that QMIX, VDN and MAPPO are
//! written once and train either team.
//!
//! - [`VictimWorld`]: the victims in a kernel `World`, without traitors (`train-victims`) or
//!   beside traitors that act by frozen policies drawn from a [`TraitorPool`] (`harden-victims`);
//! - [`TraitorWorld`]: the traitors in the kernel's `TraitorEnv`, whose frozen victim network,
//!   RND potential and shaping run inside the kernel (`train-traitors`, `pretrain-rnd`).

mod pool;
mod traitors;
mod victims;

use anyhow::{bail, Result};
use turncoat_kernel::nn::mlp::RndMlp;
use turncoat_kernel::{Outcome, Scenario, Team};

pub use pool::{PoolMember, TraitorPool};
pub use traitors::TraitorWorld;
pub use victims::{deaths_of, VictimWorld};

/// Sizes of one team of a scenario: the agents the learner acts for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TeamShape {
    pub agents: usize,
    pub obs: usize,
    pub state: usize,
    pub actions: usize,
}

impl TeamShape {
    /// The victims' team of `scenario`.
    pub fn victims(scenario: &Scenario) -> Self {
        Self {
            agents: scenario.victims(),
            obs: scenario.obs_size(Team::Victims),
            state: scenario.state_size(Team::Victims),
            actions: scenario.n_actions(),
        }
    }

    /// The traitors' team of `scenario`.
    pub fn traitors(scenario: &Scenario) -> Self {
        Self {
            agents: scenario.traitors(),
            obs: scenario.obs_size(Team::Traitors),
            state: scenario.state_size(Team::Traitors),
            actions: scenario.n_actions(),
        }
    }

    /// Width of the agent network's input: observation plus agent-id one-hot.
    pub fn agent_input(&self) -> usize {
        self.obs + self.agents
    }
}

/// What one step gave the team that acted.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TeamStep {
    /// The reward the learner trains on (victims: SMAC's; traitors: the method's `r_T`).
    pub reward: f32,
    /// The reward without shaping (victims: the same; traitors: `-r_V`).
    pub unshaped: f32,
    pub outcome: Outcome,
}

/// Units dead at the end of an episode, by team.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Deaths {
    pub victims: u32,
    pub traitors: u32,
    pub enemies: u32,
}

impl Deaths {
    /// Victims and traitors: the paper's allied deaths.
    pub fn allied(&self) -> u32 {
        self.victims + self.traitors
    }
}

/// One team of a battle, as a learner sees it. Every call that fails leaves the environment
/// as it was (the kernel checks before it moves).
pub trait TeamEnv: Send {
    fn shape(&self) -> TeamShape;
    /// Starts a new episode from `seed`.
    fn reset(&mut self, seed: u64) -> Result<()>;
    /// Steps with one action per agent of this team.
    fn step(&mut self, actions: &[u32]) -> Result<TeamStep>;
    /// Every agent's observation, concatenated (`agents x obs`).
    fn observations(&self, out: &mut [f32]) -> Result<()>;
    /// The team's global state (`state`).
    fn state(&self, out: &mut [f32]) -> Result<()>;
    /// Every agent's availability mask, concatenated (`agents x actions`).
    fn avail_masks(&self, out: &mut [bool]) -> Result<()>;
    /// Units dead so far.
    fn deaths(&self) -> Deaths;
    /// Width of the RND input of a state (0: this environment has none).
    fn rnd_input_width(&self) -> usize {
        0
    }
    /// Appends the RND input of the current state (before whitening: the victims' xy / 32,
    /// or their map coordinates under the released code's rules) to `out`.
    fn push_rnd_input(&self, _out: &mut Vec<f32>) -> Result<()> {
        Ok(())
    }
    /// Replaces the kernel's RND predictor (dynamic PBRS: the stored potential is kept).
    fn replace_predictor(&mut self, _blob: &[u8]) -> Result<()> {
        bail!("this environment has no RND predictor")
    }
    /// The kernel's RND predictor (none without an RND module).
    fn predictor(&self) -> Option<&RndMlp> {
        None
    }
    /// Replaces the kernel's RND predictor by a copy of another environment's.
    fn set_predictor(&mut self, _predictor: &RndMlp) -> Result<()> {
        bail!("this environment has no RND predictor")
    }
    /// Replaces the kernel's RND statistics and scale (the same rules only).
    fn replace_rnd_settings(&mut self, _settings: &turncoat_kernel::tmdp::rnd_rules::RndSettings) -> Result<()> {
        bail!("this environment has no RND module")
    }
}

/// Loads predictor `blob` into every environment: parsed and checked once, in the first,
/// then copied into the others (a per-step recipe refreshes it after every step).
pub fn replace_predictor_in(envs: &mut [Box<dyn TeamEnv>], blob: &[u8]) -> Result<()> {
    let Some((first, rest)) = envs.split_first_mut() else { return Ok(()) };
    first.replace_predictor(blob)?;
    let predictor = first.predictor().ok_or_else(|| anyhow::anyhow!("the RND predictor did not load"))?;
    rest.iter_mut().try_for_each(|env| env.set_predictor(predictor))
}
