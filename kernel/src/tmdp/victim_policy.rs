//! The frozen victim policy: the kernel's own forward pass on the victims' (traitor-blind)
//! observations, then a masked greedy choice (ties to the lower index).
//!
//! A network policy takes EPyMARL's agent input, the observation followed by the agent-id
//! one-hot, and outputs one Q value (or logit) per action. It is an MLP, or EPyMARL's
//! recurrent agent ([`AgentGru`]), whose per-victim hidden states live in a
//! [`VictimMemory`] that the caller holds for the episode and zeroes at its start. A
//! scripted behaviour can stand in for either where no trained victim exists yet.
//!
//! A dead victim's only action is no-op, so its pass is skipped: its hidden state stays as
//! it was when it died (frozen), and no later decision reads it. EPyMARL runs the dead
//! agents' cells on all-zero observations instead; the victims' decisions are the same
//! either way, since the dead never act again.

use core::fmt;

use crate::action::Action;
use crate::blob::BlobError;
use crate::blob::{parse_blob, NetKind};
use crate::capacity::{MAX_ACTIONS, MAX_GRU_HIDDEN, MAX_VICTIMS};
use crate::gru::AgentGru;
use crate::heuristic::Behaviour;
use crate::mlp::{masked_argmax, AgentMlp, ForwardScratch, MlpError, SparseInput};
use crate::rng::KernelRng;
use crate::scenario::{Scenario, Team};
use crate::world::World;

/// Who decides the victims' actions.
// The networks are held inline on purpose: the kernel does not allocate, and hosts box the
// environment that owns the policy.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug, PartialEq)]
pub enum VictimPolicy {
    /// A trained agent MLP (shared parameters, agent id appended).
    Network(AgentMlp),
    /// A trained recurrent agent (shared parameters, agent id appended, one hidden state
    /// per victim in a [`VictimMemory`]).
    Recurrent(AgentGru),
    /// A scripted behaviour (`stop`, `random`, `focus-fire`).
    Scripted(Behaviour),
}

/// The victims' recurrent state: one GRU hidden state per victim, victim `v`'s in row `v`,
/// its first `hidden_width` values used. MLP and scripted policies neither read nor write
/// it. A new episode starts from zeros ([`VictimMemory::reset`]), as EPyMARL's
/// `init_hidden` does.
#[derive(Clone, PartialEq)]
pub struct VictimMemory {
    hidden: [[f32; MAX_GRU_HIDDEN]; MAX_VICTIMS],
}

impl VictimMemory {
    /// Every hidden state zero.
    pub const fn new() -> Self {
        Self { hidden: [[0.0; MAX_GRU_HIDDEN]; MAX_VICTIMS] }
    }

    /// Zeroes every hidden state (the start of an episode).
    pub fn reset(&mut self) {
        *self = Self::new();
    }

    /// Victim `victim`'s hidden state, all [`MAX_GRU_HIDDEN`] slots (the network uses the
    /// first `hidden_width`).
    pub fn hidden(&self, victim: usize) -> &[f32; MAX_GRU_HIDDEN] {
        &self.hidden[victim]
    }

    /// Victim `victim`'s hidden state, writable.
    pub fn hidden_mut(&mut self, victim: usize) -> &mut [f32; MAX_GRU_HIDDEN] {
        &mut self.hidden[victim]
    }

    /// The first `width` values of each of the first `victims` hidden states, victim by
    /// victim.
    pub fn values(&self, victims: usize, width: usize) -> impl Iterator<Item = f32> + '_ {
        self.hidden[..victims].iter().flat_map(move |row| row[..width].iter().copied())
    }

    /// Copies the first `width` values of the first `victims` hidden states from `other`.
    pub fn copy_from(&mut self, other: &Self, victims: usize, width: usize) {
        for (mine, theirs) in self.hidden[..victims].iter_mut().zip(&other.hidden[..victims]) {
            mine[..width].copy_from_slice(&theirs[..width]);
        }
    }
}

impl Default for VictimMemory {
    fn default() -> Self {
        Self::new()
    }
}

impl fmt::Debug for VictimMemory {
    // A thousand floats help no one reading a panic; whether any is set does.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let nonzero = self.hidden.iter().flatten().filter(|v| **v != 0.0).count();
        f.debug_struct("VictimMemory").field("nonzero", &nonzero).finish()
    }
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

impl core::error::Error for PolicyError {
    fn source(&self) -> Option<&(dyn core::error::Error + 'static)> {
        match self {
            Self::Blob(error) => Some(error),
            Self::Forward(error) => Some(error),
            Self::WrongShape { .. } => None,
        }
    }
}

/// Width of the victim network's input for `scenario`: observation plus agent id.
pub fn victim_net_input(scenario: &Scenario) -> usize {
    scenario.obs_size(Team::Victims) + scenario.victims()
}

impl VictimPolicy {
    /// A network policy from a weight blob (an MLP or a GRU, as the blob says), checked
    /// against `scenario`.
    pub fn from_blob(bytes: &[u8], scenario: &Scenario) -> Result<Self, PolicyError> {
        let view = parse_blob(bytes).map_err(PolicyError::Blob)?;
        // Built in place: a network is tens of KiB, and every move of a result is one more
        // copy in an unoptimised frame.
        let mut policy = match view.kind() {
            NetKind::Mlp => Self::Network(AgentMlp::EMPTY),
            NetKind::Gru => Self::Recurrent(AgentGru::EMPTY),
        };
        let loaded = match &mut policy {
            Self::Network(net) => net.load(&view),
            Self::Recurrent(net) => net.load(&view),
            Self::Scripted(_) => Ok(()),
        };
        loaded.map_err(PolicyError::Blob)?;
        policy.check(scenario)?;
        Ok(policy)
    }

    fn check_widths(widths: (usize, usize), scenario: &Scenario) -> Result<(), PolicyError> {
        let (inputs, outputs) = (victim_net_input(scenario), scenario.n_actions());
        if widths == (inputs, outputs) {
            Ok(())
        } else {
            Err(PolicyError::WrongShape {
                inputs: widths.0 as u16,
                outputs: widths.1 as u16,
                expected_inputs: inputs as u16,
                expected_outputs: outputs as u16,
            })
        }
    }

    /// Checks that the policy fits `scenario` (scripted ones always do).
    pub fn check(&self, scenario: &Scenario) -> Result<(), PolicyError> {
        match self {
            Self::Network(net) => Self::check_widths((net.input_width(), net.output_width()), scenario),
            Self::Recurrent(net) => Self::check_widths((net.input_width(), net.output_width()), scenario),
            Self::Scripted(_) => Ok(()),
        }
    }

    /// Width of each victim's hidden state in a [`VictimMemory`]: the GRU's, 0 for the
    /// other policies.
    pub fn hidden_width(&self) -> usize {
        match self {
            Self::Recurrent(net) => net.hidden_width(),
            Self::Network(_) | Self::Scripted(_) => 0,
        }
    }

    /// The action of every victim, written into `actions` (length `victims`). A recurrent
    /// policy reads and updates each living victim's hidden state in `memory`; on error the
    /// victims before the failing one have been updated.
    pub fn act(
        &self,
        world: &World,
        rng: &mut KernelRng,
        memory: &mut VictimMemory,
        actions: &mut [u8],
    ) -> Result<(), PolicyError> {
        self.act_with_scratch(&mut ForwardScratch::new(), world, rng, memory, actions)
    }

    /// `act` with caller-held scratch space for the forward passes (a few KiB to zero).
    pub(crate) fn act_with_scratch(
        &self,
        scratch: &mut ForwardScratch,
        world: &World,
        rng: &mut KernelRng,
        memory: &mut VictimMemory,
        actions: &mut [u8],
    ) -> Result<(), PolicyError> {
        match self {
            Self::Scripted(behaviour) => {
                for (victim, slot) in actions.iter_mut().enumerate().take(world.scenario().victims()) {
                    *slot = behaviour.act(world, victim, rng);
                }
                Ok(())
            }
            Self::Network(net) => greedy_actions(Net::Mlp(net), scratch, world, actions),
            Self::Recurrent(net) => greedy_actions(Net::Gru(net, memory), scratch, world, actions),
        }
    }
}

/// The network a greedy pass runs, with the recurrent one's hidden states.
enum Net<'a> {
    Mlp(&'a AgentMlp),
    Gru(&'a AgentGru, &'a mut VictimMemory),
}

/// Masked argmax of the network's output for every living victim (a dead victim's only
/// action is no-op, so it needs no pass, and its hidden state is left frozen). A victim's
/// observation goes straight into the network's list of nonzero inputs, followed by its
/// agent-id one-hot; its action mask, worked out once, gives both the observation's move
/// and attack features and the choice's mask.
fn greedy_actions(
    mut net: Net<'_>,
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
        match &mut net {
            Net::Mlp(net) => net.forward_sparse_with_scratch(scratch, fill, &mut values[..n]),
            Net::Gru(net, memory) => {
                let hidden = &mut memory.hidden_mut(victim)[..net.hidden_width()];
                net.forward_sparse_with_scratch(scratch, fill, hidden, &mut values[..n])
            }
        }
        .map_err(PolicyError::Forward)?;
        for (index, slot) in mask[..n].iter_mut().enumerate() {
            *slot = available.contains(index as u8);
        }
        *action = masked_argmax(&values[..n], &mask[..n]).map_err(PolicyError::Forward)? as u8;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::blob::BlobError;

    extern crate std;

    /// A shipped victim, as the host embeds it: a version-1 blob (MLP, no kind field).
    static QMIX_6M: &[u8] = include_bytes!("../../../assets/victims/qmix-6m.blob");

    /// Version-1 blobs still load: the shipped QMIX 6m victim is one, becomes a network
    /// policy of its documented shape (66 -> 64 -> 64 -> 12), picks available actions, and
    /// re-encodes as version 2 (one kind byte more) with the same parameters.
    #[test]
    fn a_shipped_version_1_victim_loads() {
        let view = parse_blob(QMIX_6M).unwrap();
        assert_eq!((view.header().version, view.kind()), (1, NetKind::Mlp));
        let scenario = Scenario::from_map("6m", 2).unwrap();
        let policy = std::boxed::Box::new(VictimPolicy::from_blob(QMIX_6M, &scenario).unwrap());
        let VictimPolicy::Network(net) = &*policy else { panic!("an MLP blob gives a network policy") };
        assert_eq!(net.layers(), &[(66, 64), (64, 64), (64, 12)]);
        assert_eq!(policy.hidden_width(), 0);
        let world = World::new(scenario, 1);
        let (mut memory, mut actions) = (VictimMemory::new(), [9u8; 6]);
        policy.act(&world, &mut KernelRng::new(0, 0), &mut memory, &mut actions).unwrap();
        assert!(actions.iter().enumerate().all(|(v, &a)| world.is_available(v, a)), "{actions:?}");
        assert_eq!(memory, VictimMemory::new(), "an MLP policy leaves the memory alone");
        let mut again = std::vec![0u8; QMIX_6M.len() + 1];
        let n = net.to_blob(&mut again).unwrap();
        assert_eq!((n, again[8], again[9]), (QMIX_6M.len() + 1, 2, 0));
        assert!(parse_blob(&again[..n]).unwrap().params().eq(view.params()));
        // Not a GRU.
        assert_eq!(
            AgentGru::from_blob(QMIX_6M).unwrap_err(),
            BlobError::WrongKind { expected: NetKind::Gru, found: NetKind::Mlp }
        );
    }

    #[test]
    fn victim_memory_starts_at_zero_and_copies_only_what_is_in_use() {
        let mut a = VictimMemory::new();
        assert!(a.values(MAX_VICTIMS, MAX_GRU_HIDDEN).all(|v| v == 0.0));
        a.hidden_mut(0)[0] = 1.0;
        a.hidden_mut(1)[2] = 2.0;
        a.hidden_mut(3)[0] = 3.0;
        let mut b = VictimMemory::new();
        b.copy_from(&a, 2, 2);
        assert_eq!(b.values(2, 3).collect::<std::vec::Vec<_>>(), [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        assert_eq!(b.hidden(3)[0], 0.0);
        a.reset();
        assert_eq!(a, VictimMemory::new());
    }
}
