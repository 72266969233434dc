//! The frozen victim policy: the kernel's own forward pass on the victims' (traitor-blind)
//! observations, then a masked greedy choice (ties to the lower index).
//!
//! A network policy takes EPyMARL's agent input, the observation followed by the agent-id
//! one-hot, and outputs one Q value (or logit) per action. A scripted behaviour can stand in
//! for it where no trained victim exists yet.

use core::fmt;

use crate::action::Action;
use crate::blob::BlobError;
use crate::capacity::MAX_ACTIONS;
use crate::heuristic::Behaviour;
use crate::mlp::{masked_argmax, AgentMlp, ForwardScratch, MlpError, SparseInput};
use crate::rng::KernelRng;
use crate::scenario::{Scenario, Team};
use crate::world::World;

/// Who decides the victims' actions.
// The network is held inline on purpose: the kernel does not allocate, and hosts box the
// environment that owns the policy.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug, PartialEq)]
pub enum VictimPolicy {
    /// A trained agent network (shared parameters, agent id appended).
    Network(AgentMlp),
    /// A scripted behaviour (`stop`, `random`, `focus-fire`).
    Scripted(Behaviour),
}

/// A victim policy that does not fit the scenario, or failed to run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PolicyError {
    /// The weight blob was refused.
    Blob(BlobError),
    /// The network's input is not `obs + victims` or its output not `n_actions` wide.
    WrongShape {
        /// The network's input width.
        inputs: u16,
        /// The network's output width.
        outputs: u16,
        /// Observation plus victim one-hot width.
        expected_inputs: u16,
        /// The number of actions.
        expected_outputs: u16,
    },
    /// The forward pass or the masked choice failed.
    Forward(MlpError),
}

impl fmt::Display for PolicyError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Blob(e) => write!(f, "victim policy blob refused: {e}"),
            Self::WrongShape { inputs, outputs, expected_inputs, expected_outputs } => write!(
                f,
                "victim policy maps {inputs} -> {outputs}, the scenario needs \
                 {expected_inputs} -> {expected_outputs} (obs + agent id -> actions)"
            ),
            Self::Forward(e) => write!(f, "victim policy forward failed: {e}"),
        }
    }
}

impl core::error::Error for PolicyError {}

/// Width of the victim network's input for `scenario`: observation plus agent id.
pub fn victim_net_input(scenario: &Scenario) -> usize {
    scenario.obs_size(Team::Victims) + scenario.victims()
}

impl VictimPolicy {
    /// A network policy from a weight blob, checked against `scenario`.
    pub fn from_blob(bytes: &[u8], scenario: &Scenario) -> Result<Self, PolicyError> {
        let net = AgentMlp::from_blob(bytes).map_err(PolicyError::Blob)?;
        Self::check_shape(&net, scenario)?;
        Ok(Self::Network(net))
    }

    fn check_shape(net: &AgentMlp, scenario: &Scenario) -> Result<(), PolicyError> {
        let (inputs, outputs) = (victim_net_input(scenario), scenario.n_actions());
        if net.input_width() == inputs && net.output_width() == outputs {
            Ok(())
        } else {
            Err(PolicyError::WrongShape {
                inputs: net.input_width() as u16,
                outputs: net.output_width() as u16,
                expected_inputs: inputs as u16,
                expected_outputs: outputs as u16,
            })
        }
    }

    /// Checks that the policy fits `scenario` (scripted ones always do).
    pub fn check(&self, scenario: &Scenario) -> Result<(), PolicyError> {
        match self {
            Self::Network(net) => Self::check_shape(net, scenario),
            Self::Scripted(_) => Ok(()),
        }
    }

    /// The action of every victim, written into `actions` (length `victims`).
    pub fn act(&self, world: &World, rng: &mut KernelRng, actions: &mut [u8]) -> Result<(), PolicyError> {
        self.act_with_scratch(&mut ForwardScratch::new(), world, rng, actions)
    }

    /// `act` with caller-held scratch space for the forward passes (a few KiB to zero).
    pub(crate) fn act_with_scratch(
        &self,
        scratch: &mut ForwardScratch,
        world: &World,
        rng: &mut KernelRng,
        actions: &mut [u8],
    ) -> Result<(), PolicyError> {
        match self {
            Self::Scripted(behaviour) => {
                for (victim, slot) in actions.iter_mut().enumerate().take(world.scenario().victims()) {
                    *slot = behaviour.act(world, victim, rng);
                }
                Ok(())
            }
            Self::Network(net) => greedy_actions(net, scratch, world, actions),
        }
    }
}

/// Masked argmax of the network's output for every living victim (a dead victim's only
/// action is no-op, so it needs no pass). A victim's observation goes straight into the
/// network's list of nonzero inputs, followed by its agent-id one-hot; its action mask,
/// worked out once, gives both the observation's move and attack features and the choice's
/// mask.
fn greedy_actions(
    net: &AgentMlp,
    scratch: &mut ForwardScratch,
    world: &World,
    actions: &mut [u8],
) -> Result<(), PolicyError> {
    let s = world.scenario();
    let (obs_size, n) = (s.obs_size(Team::Victims), s.n_actions());
    let mut values = [0.0f32; MAX_ACTIONS];
    let mut mask = [false; MAX_ACTIONS];
    for (victim, action) in actions.iter_mut().enumerate().take(s.victims()) {
        if !world.units()[victim].is_alive() {
            *action = Action::NoOp.index();
            continue;
        }
        // Victims are the first allies: victim `victim` is unit `victim`.
        let available = world.available_actions(victim);
        let fill = |input: &mut SparseInput<'_>| {
            world.observation_features(Team::Victims, victim, available, |index, value| input.push(index, value));
            input.push(obs_size + victim, 1.0);
        };
        net.forward_sparse_with_scratch(scratch, fill, &mut values[..n]).map_err(PolicyError::Forward)?;
        for (index, slot) in mask[..n].iter_mut().enumerate() {
            *slot = available.contains(index as u8);
        }
        *action = masked_argmax(&values[..n], &mask[..n]).map_err(PolicyError::Forward)? as u8;
    }
    Ok(())
}
