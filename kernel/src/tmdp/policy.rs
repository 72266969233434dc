//! The frozen agent policy of either team: the kernel's own forward pass on a team's
//! observations, then a masked greedy choice (ties to the lower index). The traitor
//! environment runs it for the victims (on their traitor-blind observations); hosts run it
//! for trained traitors, so that an evaluation, a replay check and a C or Python caller all
//! decide with the same code.
//!
//! A network policy takes EPyMARL's agent input, the team's observation followed by the
//! agent-id one-hot (agent `k` of the team, counted from the team's first unit), and outputs
//! one Q value (or logit) per action. It is an MLP, or EPyMARL's recurrent agent
//! ([`AgentGru`]), whose per-agent hidden states live in an [`AgentMemory`] that the caller
//! holds for the episode and zeroes at its start. A scripted behaviour can stand in for
//! either.
//!
//! A dead agent's only action is no-op, so its pass is skipped: its hidden state stays as it
//! was when it died (frozen), and no later decision reads it. EPyMARL runs the dead agents'
//! cells on all-zero observations instead; the decisions are the same either way, since the
//! dead never act again.

use core::fmt;

use crate::capacity::{MAX_ACTIONS, MAX_GRU_HIDDEN, MAX_TRAITORS, MAX_VICTIMS};
use crate::nn::blob::BlobError;
use crate::nn::blob::{parse_blob, NetKind};
use crate::nn::gru::AgentGru;
use crate::nn::mlp::{masked_argmax, AgentMlp, ForwardScratch, MlpError, SparseInput};
use crate::rng::KernelRng;
use crate::sim::action::Action;
use crate::sim::heuristic::Behaviour;
use crate::sim::scenario::{Scenario, Team};
use crate::sim::world::World;

/// Who decides a team's actions.
// The networks are held inline on purpose: the kernel does not allocate, and hosts box the
// environment that owns the policy.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug, PartialEq)]
pub enum AgentPolicy {
    /// A trained agent MLP (shared parameters, agent id appended).
    Network(AgentMlp),
    /// A trained recurrent agent (shared parameters, agent id appended, one hidden state
    /// per agent in an [`AgentMemory`]).
    Recurrent(AgentGru),
    /// A scripted behaviour (`stop`, `random`, `focus-fire`).
    Scripted(Behaviour),
}

/// Rows of an [`AgentMemory`]: one per agent of the larger team a policy can act for.
const MEMORY_ROWS: usize = if MAX_VICTIMS > MAX_TRAITORS { MAX_VICTIMS } else { MAX_TRAITORS };

/// A team's recurrent state: one GRU hidden state per agent, agent `k`'s in row `k`, its
/// first `hidden_width` values used. MLP and scripted policies neither read nor write it. A
/// new episode starts from zeros ([`AgentMemory::reset`]), as EPyMARL's `init_hidden` does.
#[derive(Clone, PartialEq)]
pub struct AgentMemory {
    hidden: [[f32; MAX_GRU_HIDDEN]; MEMORY_ROWS],
}

impl AgentMemory {
    /// Every hidden state zero.
    pub const fn new() -> Self {
        Self { hidden: [[0.0; MAX_GRU_HIDDEN]; MEMORY_ROWS] }
    }

    /// Zeroes every hidden state (the start of an episode).
    pub fn reset(&mut self) {
        *self = Self::new();
    }

    /// Agent `agent`'s hidden state, all [`MAX_GRU_HIDDEN`] slots (the network uses the
    /// first `hidden_width`).
    pub fn hidden(&self, agent: usize) -> &[f32; MAX_GRU_HIDDEN] {
        &self.hidden[agent]
    }

    /// Agent `agent`'s hidden state, writable.
    pub fn hidden_mut(&mut self, agent: usize) -> &mut [f32; MAX_GRU_HIDDEN] {
        &mut self.hidden[agent]
    }

    /// The first `width` values of each of the first `agents` hidden states, agent by
    /// agent.
    pub fn values(&self, agents: usize, width: usize) -> impl Iterator<Item = f32> + '_ {
        self.hidden[..agents].iter().flat_map(move |row| row[..width].iter().copied())
    }

    /// Copies the first `width` values of the first `agents` hidden states from `other`.
    pub fn copy_from(&mut self, other: &Self, agents: usize, width: usize) {
        for (mine, theirs) in self.hidden[..agents].iter_mut().zip(&other.hidden[..agents]) {
            mine[..width].copy_from_slice(&theirs[..width]);
        }
    }
}

impl Default for AgentMemory {
    fn default() -> Self {
        Self::new()
    }
}

impl fmt::Debug for AgentMemory {
    // A thousand floats help no one reading a panic; whether any is set does.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let nonzero = self.hidden.iter().flatten().filter(|v| **v != 0.0).count();
        f.debug_struct("AgentMemory").field("nonzero", &nonzero).finish()
    }
}

/// A policy that does not fit the scenario, or failed to run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PolicyError {
    /// The weight blob was refused.
    Blob(BlobError),
    /// The network's input is not `obs + agents` or its output not `n_actions` wide.
    WrongShape {
        /// The team the policy was checked for.
        team: Team,
        /// The network's input width.
        inputs: u16,
        /// The network's output width.
        outputs: u16,
        /// Observation plus agent one-hot width.
        expected_inputs: u16,
        /// The number of actions.
        expected_outputs: u16,
    },
    /// The forward pass or the masked choice failed.
    Forward(MlpError),
}

/// How an error names a team's agents.
fn agent_name(team: Team) -> &'static str {
    match team {
        Team::Victims => "victim",
        Team::Traitors => "traitor",
        Team::Allies => "ally",
    }
}

impl fmt::Display for PolicyError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Blob(e) => write!(f, "policy blob refused: {e}"),
            Self::WrongShape { team, inputs, outputs, expected_inputs, expected_outputs } => {
                let agent = agent_name(*team);
                write!(
                    f,
                    "{agent} policy maps {inputs} -> {outputs}, the scenario needs {expected_inputs} -> \
                     {expected_outputs} ({agent} obs + {agent} id -> actions)"
                )
            }
            Self::Forward(e) => write!(f, "policy forward failed: {e}"),
        }
    }
}

/// A wrapping variant prints the wrapped error in its message, so it passes the wrapped
/// error's own source on: a cause chain (`{:#}`) then never repeats a message.
impl core::error::Error for PolicyError {
    fn source(&self) -> Option<&(dyn core::error::Error + 'static)> {
        match self {
            Self::Blob(error) => error.source(),
            Self::Forward(error) => error.source(),
            Self::WrongShape { .. } => None,
        }
    }
}

/// Width of `team`'s network input in `scenario`: the team's observation plus agent id.
pub fn agent_net_input(scenario: &Scenario, team: Team) -> usize {
    scenario.obs_size(team) + scenario.team_size(team)
}

impl AgentPolicy {
    /// A network policy from a weight blob (an MLP or a GRU, as the blob says), checked
    /// against `team` of `scenario`.
    pub fn from_blob(bytes: &[u8], scenario: &Scenario, team: Team) -> Result<Self, PolicyError> {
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
        policy.check(scenario, team)?;
        Ok(policy)
    }

    fn check_widths(widths: (usize, usize), scenario: &Scenario, team: Team) -> Result<(), PolicyError> {
        let (inputs, outputs) = (agent_net_input(scenario, team), scenario.n_actions());
        if widths == (inputs, outputs) {
            Ok(())
        } else {
            Err(PolicyError::WrongShape {
                team,
                inputs: widths.0 as u16,
                outputs: widths.1 as u16,
                expected_inputs: inputs as u16,
                expected_outputs: outputs as u16,
            })
        }
    }

    /// Checks that the policy fits `team` of `scenario` (scripted ones always do).
    pub fn check(&self, scenario: &Scenario, team: Team) -> Result<(), PolicyError> {
        match self {
            Self::Network(net) => Self::check_widths((net.input_width(), net.output_width()), scenario, team),
            Self::Recurrent(net) => Self::check_widths((net.input_width(), net.output_width()), scenario, team),
            Self::Scripted(_) => Ok(()),
        }
    }

    /// Width of each agent's hidden state in an [`AgentMemory`]: the GRU's, 0 for the
    /// other policies.
    pub fn hidden_width(&self) -> usize {
        match self {
            Self::Recurrent(net) => net.hidden_width(),
            Self::Network(_) | Self::Scripted(_) => 0,
        }
    }

    /// The action of every agent of `team`, written into `actions` (length at least the
    /// team's size; the first `team_size` slots are written). A scripted policy draws from
    /// `rng`; a recurrent policy reads and updates each living agent's hidden state in
    /// `memory`; on error the agents before the failing one have been updated.
    pub fn act(
        &self,
        world: &World,
        team: Team,
        rng: &mut KernelRng,
        memory: &mut AgentMemory,
        actions: &mut [u8],
    ) -> Result<(), PolicyError> {
        self.act_with_scratch(&mut ForwardScratch::new(), world, team, rng, memory, actions)
    }

    /// `act` with caller-held scratch space for the forward passes (a few KiB to zero).
    pub(crate) fn act_with_scratch(
        &self,
        scratch: &mut ForwardScratch,
        world: &World,
        team: Team,
        rng: &mut KernelRng,
        memory: &mut AgentMemory,
        actions: &mut [u8],
    ) -> Result<(), PolicyError> {
        match self {
            Self::Scripted(behaviour) => {
                for (unit, slot) in world.scenario().team_range(team).zip(actions.iter_mut()) {
                    *slot = behaviour.act(world, unit, rng);
                }
                Ok(())
            }
            Self::Network(net) => greedy_actions(Net::Mlp(net), scratch, world, team, actions),
            Self::Recurrent(net) => greedy_actions(Net::Gru(net, memory), scratch, world, team, actions),
        }
    }
}

/// The network a greedy pass runs, with the recurrent one's hidden states.
enum Net<'a> {
    Mlp(&'a AgentMlp),
    Gru(&'a AgentGru, &'a mut AgentMemory),
}

/// Masked argmax of the network's output for every living agent of `team` (a dead agent's
/// only action is no-op, so it needs no pass, and its hidden state is left frozen). An
/// agent's observation goes straight into the network's list of nonzero inputs, followed by
/// its agent-id one-hot; its action mask, worked out once, gives both the observation's move
/// and attack features and the choice's mask.
fn greedy_actions(
    mut net: Net<'_>,
    scratch: &mut ForwardScratch,
    world: &World,
    team: Team,
    actions: &mut [u8],
) -> Result<(), PolicyError> {
    let s = world.scenario();
    let (obs_size, n) = (s.obs_size(team), s.n_actions());
    let mut values = [0.0f32; MAX_ACTIONS];
    let mut mask = [false; MAX_ACTIONS];
    for (agent, (unit, action)) in s.team_range(team).zip(actions.iter_mut()).enumerate() {
        if !world.units()[unit].is_alive() {
            *action = Action::NoOp.index();
            continue;
        }
        let available = world.available_actions(unit);
        let fill = |input: &mut SparseInput<'_>| {
            world.observation_features(team, unit, available, |index, value| input.push(index, value));
            input.push(obs_size + agent, 1.0);
        };
        match &mut net {
            Net::Mlp(net) => net.forward_sparse_with_scratch(scratch, fill, &mut values[..n]),
            Net::Gru(net, memory) => {
                let hidden = &mut memory.hidden_mut(agent)[..net.hidden_width()];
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
    use crate::nn::blob::BlobError;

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
        let policy = std::boxed::Box::new(AgentPolicy::from_blob(QMIX_6M, &scenario, Team::Victims).unwrap());
        let AgentPolicy::Network(net) = &*policy else { panic!("an MLP blob gives a network policy") };
        assert_eq!(net.layers(), &[(66, 64), (64, 64), (64, 12)]);
        assert_eq!(policy.hidden_width(), 0);
        let world = World::new(scenario, 1);
        let (mut memory, mut actions) = (AgentMemory::new(), [9u8; 6]);
        policy.act(&world, Team::Victims, &mut KernelRng::new(0, 0), &mut memory, &mut actions).unwrap();
        assert!(actions.iter().enumerate().all(|(v, &a)| world.is_available(v, a)), "{actions:?}");
        assert_eq!(memory, AgentMemory::new(), "an MLP policy leaves the memory alone");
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
    fn agent_memory_starts_at_zero_and_copies_only_what_is_in_use() {
        let mut a = AgentMemory::new();
        assert!(a.values(MAX_VICTIMS, MAX_GRU_HIDDEN).all(|v| v == 0.0));
        a.hidden_mut(0)[0] = 1.0;
        a.hidden_mut(1)[2] = 2.0;
        a.hidden_mut(3)[0] = 3.0;
        let mut b = AgentMemory::new();
        b.copy_from(&a, 2, 2);
        assert_eq!(b.values(2, 3).collect::<std::vec::Vec<_>>(), [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        assert_eq!(b.hidden(3)[0], 0.0);
        a.reset();
        assert_eq!(a, AgentMemory::new());
    }
    /// Parameters in `[-1, 1)` from a seeded generator.
    fn random_params(count: usize, seed: u64) -> std::vec::Vec<f32> {
        let mut rng = KernelRng::new(seed, 9);
        (0..count).map(|_| 2.0 * rng.unit_f32() - 1.0).collect()
    }

    /// The reference decision: the dense observation with the agent id appended, the given
    /// forward pass, then the first highest value among the available actions.
    fn reference_choice(world: &World, team: Team, agent: usize, forward: impl FnOnce(&[f32], &mut [f32])) -> u8 {
        let s = world.scenario();
        let unit = s.team_range(team).start + agent;
        let obs_size = s.obs_size(team);
        let mut input = std::vec![0.0f32; agent_net_input(s, team)];
        world.observation(team, agent, &mut input[..obs_size]).unwrap();
        input[obs_size + agent] = 1.0;
        let mut values = std::vec![0.0f32; s.n_actions()];
        forward(&input, &mut values);
        let mut best: Option<usize> = None;
        for (a, &v) in values.iter().enumerate() {
            if world.is_available(unit, a as u8) && best.is_none_or(|b| v > values[b]) {
                best = Some(a);
            }
        }
        best.unwrap() as u8
    }

    /// For the traitors, an MLP and a GRU policy choose, through whole random episodes, what
    /// the dense forward pass of each living traitor's own observation (traitor id appended)
    /// chooses among its available actions; a dead traitor no-ops and its hidden state stays
    /// as it was when it died.
    #[test]
    fn a_traitor_network_decides_as_its_dense_forward_pass() {
        use crate::nn::blob::{Activation, GruShape};
        use crate::sim::heuristic::play_randomly;
        let scenario = Scenario::new(5, 2, 5).unwrap();
        let (inputs, n) = (agent_net_input(&scenario, Team::Traitors), scenario.n_actions());
        assert_eq!(inputs, scenario.obs_size(Team::Traitors) + 2);
        let layers = [(inputs as u16, 16), (16, n as u16)];
        let mlp =
            AgentMlp::from_parts(&layers, Activation::Relu, &random_params(inputs * 16 + 16 + 16 * n + n, 1)).unwrap();
        let shape = GruShape { inputs: inputs as u16, hidden: 8, outputs: n as u16 };
        let gru = AgentGru::from_parts(shape.inputs, 8, shape.outputs, &random_params(shape.param_count() as usize, 2))
            .unwrap();
        let mlp_policy = AgentPolicy::Network(mlp.clone());
        let gru_policy = std::boxed::Box::new(AgentPolicy::Recurrent(gru.clone()));
        assert_eq!(gru_policy.hidden_width(), 8);
        let (mut memory, mut dead_seen) = (AgentMemory::new(), 0);
        for seed in 0..4 {
            memory.reset();
            let mut reference_hidden = [[0.0f32; 8]; 2];
            let (mut world, mut rng) = (World::new(scenario, seed), KernelRng::new(seed, 1));
            play_randomly(&mut world, &mut rng, |world| {
                let mut actions = [9u8; 2];
                mlp_policy.act(world, Team::Traitors, &mut KernelRng::new(0, 0), &mut memory, &mut actions).unwrap();
                let mut gru_actions = [9u8; 2];
                gru_policy
                    .act(world, Team::Traitors, &mut KernelRng::new(0, 0), &mut memory, &mut gru_actions)
                    .unwrap();
                for k in 0..2 {
                    if !world.units()[5 + k].is_alive() {
                        dead_seen += 1;
                        assert_eq!((actions[k], gru_actions[k]), (0, 0), "a dead traitor no-ops");
                        assert_eq!(memory.hidden(k)[..8], reference_hidden[k], "a dead traitor's state is frozen");
                        continue;
                    }
                    let want = reference_choice(world, Team::Traitors, k, |x, out| mlp.forward(x, out).unwrap());
                    assert_eq!(actions[k], want, "MLP, traitor {k}");
                    let hidden = &mut reference_hidden[k];
                    let want =
                        reference_choice(world, Team::Traitors, k, |x, out| gru.forward(x, hidden, out).unwrap());
                    assert_eq!(gru_actions[k], want, "GRU, traitor {k}");
                    assert!(memory.hidden(k)[..8].iter().map(|v| v.to_bits()).eq(hidden.iter().map(|v| v.to_bits())));
                }
            });
        }
        assert!(dead_seen > 0, "some traitor died in the episodes");
        assert_eq!(
            memory.values(MAX_VICTIMS, MAX_GRU_HIDDEN).skip(2 * MAX_GRU_HIDDEN).filter(|v| *v != 0.0).count(),
            0
        );
    }

    /// A scripted policy acts for the team's own units: traitor `k` is unit `victims + k`.
    #[test]
    fn a_scripted_policy_acts_for_the_teams_units() {
        let scenario = Scenario::new(4, 3, 4).unwrap();
        let world = World::new(scenario, 8);
        let (mut rng, mut by_hand) = (KernelRng::new(2, 3), KernelRng::new(2, 3));
        let mut actions = [0u8; 3];
        AgentPolicy::Scripted(Behaviour::Random)
            .act(&world, Team::Traitors, &mut rng, &mut AgentMemory::new(), &mut actions)
            .unwrap();
        let want: std::vec::Vec<u8> = (4..7).map(|unit| Behaviour::Random.act(&world, unit, &mut by_hand)).collect();
        assert_eq!(actions.as_slice(), want.as_slice());
        assert_eq!(rng, by_hand, "one draw per traitor, in order");
    }

    /// A network is checked against the team it is loaded for: the shipped 6m victim does
    /// not fit the traitors of (6+2)m, whose observation sees the other traitor too.
    #[test]
    fn a_network_is_checked_against_its_team() {
        let scenario = Scenario::from_map("6m", 2).unwrap();
        let err = AgentPolicy::from_blob(QMIX_6M, &scenario, Team::Traitors).unwrap_err();
        let expected_inputs = (scenario.obs_size(Team::Traitors) + 2) as u16;
        assert_eq!(
            err,
            PolicyError::WrongShape {
                team: Team::Traitors,
                inputs: 66,
                outputs: 12,
                expected_inputs,
                expected_outputs: 12
            }
        );
        let needs =
            std::format!("traitor policy maps 66 -> 12, the scenario needs {expected_inputs} -> 12 (traitor obs");
        assert!(std::format!("{err}").starts_with(&needs), "{err}");
    }
}
