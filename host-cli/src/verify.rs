//! The replay check: re-simulate every recorded episode from its seed and its recorded
//! actions and compare the world hash after the reset and after every step; and bind the
//! header to the episodes: episode `k` must have been played from `base_seed + k`, a replay
//! holds at least one episode, and a network victim source must be a blob the kernel loads.
//!
//! The recorded allied actions go straight into `World::step`, so a hash mismatch can only
//! come from the kernel (or the file). When the victims were a network, its blob (embedded
//! in the replay) is run again on every step's world, its hidden states carried as in the
//! recording, and each living victim's recorded action must be the network's own greedy
//! choice: the frozen policy's decisions are checked too, not only the physics. Scripted
//! traitors (beside scripted victims or a victim network; the header names their behaviour)
//! and scripted victims are played again as `turncoat play` and `turncoat evaluate` play
//! them, from the episode's script generator, and every scripted action must be the one
//! recorded: a header that relabels the victims or the traitors is caught. Traitors that
//! learnt (labelled `network`) are checked as the victims are when the replay embeds their
//! network (format version 2, what `turncoat evaluate` writes): it runs again on every step
//! through the kernel's frozen policy, its hidden states carried, and each living traitor's
//! recorded action must be its greedy choice. A version 1 replay of learnt traitors embeds
//! no network, and binds them by the hashes only. Any other label is refused.

use std::fmt;

use turncoat_kernel::capacity::MAX_ALLIES;
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::tmdp::policy::{AgentMemory, AgentPolicy};
use turncoat_kernel::{Behaviour, Scenario, ScenarioError, StepError, Team, World};

use crate::play::SCRIPT_RNG_STREAM;
use crate::replay::{Replay, VictimSource};

/// What a successful check covered.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Verified {
    pub episodes: usize,
    pub steps: u64,
    /// Allied actions re-derived from the header: the living victims' from the embedded
    /// network, or every ally's from the scripted behaviours.
    pub decisions: u64,
    /// Who the decisions were re-derived from.
    pub decided_by: DecidedBy,
    /// Beside a victim network, the living traitors' actions re-derived from the behaviour
    /// the header names or from the embedded traitor network (0 when learnt traitors came
    /// without their network).
    pub traitor_decisions: u64,
    /// Whether the traitors' decisions came from an embedded traitor network.
    pub traitor_network: bool,
}

/// What re-derived the recorded allied actions.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DecidedBy {
    /// The embedded victim network (the traitors by their behaviour, their embedded network or,
    /// in a version 1 replay of learnt traitors, the hashes only).
    VictimNetwork,
    /// The scripted victim and traitor behaviours the header names.
    Scripts,
}

impl fmt::Display for Verified {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} episodes, {} steps: every world hash matches, episode k was played from seed base + k",
            self.episodes, self.steps
        )?;
        match self.decided_by {
            DecidedBy::VictimNetwork if self.traitor_network => write!(
                f,
                ", the embedded victim network takes all {} recorded victim actions and the embedded \
                 traitor network all {} traitor actions",
                self.decisions, self.traitor_decisions
            ),
            DecidedBy::VictimNetwork if self.traitor_decisions > 0 => write!(
                f,
                ", the embedded victim network takes all {} recorded victim actions and the named scripted \
                 traitors all {} traitor actions",
                self.decisions, self.traitor_decisions
            ),
            DecidedBy::VictimNetwork => write!(
                f,
                ", and the embedded victim network takes all {} recorded victim actions (the traitors' are \
                 bound by the hashes)",
                self.decisions
            ),
            DecidedBy::Scripts => {
                write!(f, ", and the named scripted behaviours take all {} recorded allied actions", self.decisions)
            }
        }
    }
}

/// The first disagreement between a replay and the kernel. Episodes are numbered from 0
/// (episode `k` of a run); steps from 1 (step `n` is the `n`-th env step, step 0 the reset).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum VerifyError {
    /// The replay's scenario is not one the kernel supports.
    Scenario(ScenarioError),
    /// The world hash after step `step` (0: after the reset) is not the recorded one.
    HashMismatch { episode: usize, seed: u64, step: usize, expected: u64, found: u64 },
    /// The kernel refused the recorded actions of step `step`.
    StepRefused { episode: usize, seed: u64, step: usize, error: StepError },
    /// The recorded steps ran out while the episode was still running.
    Unfinished { episode: usize, seed: u64, steps: usize },
    /// The replay holds no episode.
    NoEpisodes,
    /// Episode `episode` was not played from `base_seed + episode`.
    SeedMismatch { episode: usize, expected: u64, found: u64 },
    /// The embedded victim network does not load for the replay's scenario.
    VictimNetwork(String),
    /// The header's decider (victim network or scripts), run on the recorded world, chose
    /// another action than the recorded one for allied unit `agent` at step `step`.
    Decision { episode: usize, step: usize, agent: usize, recorded: u8, decided: u8, by: DecidedBy },
    /// The victim network failed on the recorded world.
    VictimForward { episode: usize, step: usize, error: String },
    /// The embedded traitor network does not load for the replay's traitors, or comes
    /// with traitors that are not labelled `network`.
    TraitorNetwork(String),
    /// The embedded traitor network, run on the recorded world, chose another action than
    /// the recorded one for allied unit `agent` at step `step`.
    TraitorDecision { episode: usize, step: usize, agent: usize, recorded: u8, decided: u8 },
    /// The traitor network failed on the recorded world.
    TraitorForward { episode: usize, step: usize, error: String },
    /// Traitors that are neither a scripted behaviour nor (beside a victim network) a learnt
    /// `network`: not a recording `turncoat` makes.
    UnscriptedTraitors(String),
    /// Scripted victims whose name is no scripted behaviour (decoding a replay refuses it;
    /// a replay built in memory may still carry one).
    UnscriptedVictims(String),
}

impl fmt::Display for VerifyError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Scenario(e) => write!(f, "replay scenario: {e}"),
            Self::HashMismatch { episode, seed, step, expected, found } => write!(
                f,
                "episode {episode} (seed {seed}), step {step}: expected world hash \
                 {expected:#018x}, found {found:#018x}"
            ),
            Self::StepRefused { episode, seed, step, error } => write!(
                f,
                "episode {episode} (seed {seed}), step {step}: the kernel refused the recorded \
                 actions: {error}"
            ),
            Self::Unfinished { episode, seed, steps } => write!(
                f,
                "episode {episode} (seed {seed}): the recording ends after {steps} steps but the \
                 episode is still running"
            ),
            Self::NoEpisodes => write!(f, "the replay holds no episode"),
            Self::SeedMismatch { episode, expected, found } => write!(
                f,
                "episode {episode} was played from seed {found}, but the header's base seed makes it {expected}"
            ),
            Self::VictimNetwork(e) => write!(f, "the embedded victim network does not load: {e}"),
            Self::Decision { episode, step, agent, recorded, decided, by } => {
                let who = match by {
                    DecidedBy::VictimNetwork => "the embedded victim network",
                    DecidedBy::Scripts => "the header's scripted behaviours",
                };
                write!(
                    f,
                    "episode {episode}, step {step}: allied unit {agent} took action {recorded}, but {who} \
                     choose {decided}"
                )
            }
            Self::UnscriptedVictims(name) => write!(f, "scripted victims {name:?}, which is no scripted behaviour"),
            Self::UnscriptedTraitors(name) => {
                write!(f, "traitors {name:?}, which is no scripted behaviour (nor, beside a victim network, `network`)")
            }
            Self::VictimForward { episode, step, error } => {
                write!(f, "episode {episode}, step {step}: the embedded victim network failed: {error}")
            }
            Self::TraitorNetwork(e) => write!(f, "the embedded traitor network: {e}"),
            Self::TraitorDecision { episode, step, agent, recorded, decided } => write!(
                f,
                "episode {episode}, step {step}: allied unit {agent} took action {recorded}, but the embedded \
                 traitor network chooses {decided}"
            ),
            Self::TraitorForward { episode, step, error } => {
                write!(f, "episode {episode}, step {step}: the embedded traitor network failed: {error}")
            }
        }
    }
}

impl std::error::Error for VerifyError {}

/// Who re-derives the traitors' actions beside a victim network.
enum Traitors {
    /// The scripted behaviour the header names.
    Scripted(Behaviour),
    /// The embedded traitor network.
    Network(Box<AgentPolicy>),
    /// Learnt traitors without their network (version 1): the hashes only.
    Unchecked,
}

/// Who re-derives a replay's allied actions.
enum Decider {
    /// The victim network, and the traitors' behaviour or network.
    Network {
        policy: Box<AgentPolicy>,
        traitors: Traitors,
    },
    Scripts {
        victims: Behaviour,
        traitors: Behaviour,
    },
}

/// The label `turncoat evaluate` records for traitors that learnt.
const LEARNT_TRAITORS: &str = "network";

impl Decider {
    fn of(replay: &Replay, scenario: &Scenario) -> Result<Self, VerifyError> {
        match &replay.victim_source {
            VictimSource::Network(blob) => {
                let policy = AgentPolicy::from_blob(blob, scenario, Team::Victims)
                    .map_err(|e| VerifyError::VictimNetwork(e.to_string()))?;
                let label = &replay.traitor_behaviour;
                let traitors = match (Behaviour::parse(label), &replay.traitor_network) {
                    (Some(behaviour), None) => Traitors::Scripted(behaviour),
                    (Some(_), Some(_)) => {
                        return Err(VerifyError::TraitorNetwork(format!("embedded beside scripted traitors {label:?}")))
                    }
                    (None, None) if label == LEARNT_TRAITORS => Traitors::Unchecked,
                    (None, Some(blob)) if label == LEARNT_TRAITORS => Traitors::Network(Box::new(
                        AgentPolicy::from_blob(blob, scenario, Team::Traitors)
                            .map_err(|e| VerifyError::TraitorNetwork(e.to_string()))?,
                    )),
                    (None, _) => return Err(VerifyError::UnscriptedTraitors(label.clone())),
                };
                Ok(Self::Network { policy: Box::new(policy), traitors })
            }
            VictimSource::Scripted(name) => {
                if replay.traitor_network.is_some() {
                    return Err(VerifyError::TraitorNetwork("embedded beside scripted victims".into()));
                }
                // Decoding checked the victims' name; the traitors' is free text for learnt ones.
                let victims = Behaviour::parse(name).ok_or_else(|| VerifyError::UnscriptedVictims(name.clone()))?;
                let traitors = Behaviour::parse(&replay.traitor_behaviour)
                    .ok_or_else(|| VerifyError::UnscriptedTraitors(replay.traitor_behaviour.clone()))?;
                Ok(Self::Scripts { victims, traitors })
            }
        }
    }

    fn by(&self) -> DecidedBy {
        match self {
            Self::Network { .. } => DecidedBy::VictimNetwork,
            Self::Scripts { .. } => DecidedBy::Scripts,
        }
    }
}

/// Re-simulates every episode; stops at the first disagreement.
pub fn verify(replay: &Replay) -> Result<Verified, VerifyError> {
    let scenario = replay.scenario().map_err(VerifyError::Scenario)?;
    if replay.episodes.is_empty() {
        return Err(VerifyError::NoEpisodes);
    }
    let decider = Decider::of(replay, &scenario)?;
    let (mut steps, mut decisions, mut traitor_decisions) = (0, 0, 0);
    let traitor_network = matches!(decider, Decider::Network { traitors: Traitors::Network(_), .. });
    for (episode, record) in replay.episodes.iter().enumerate() {
        let seed = record.seed;
        let expected = replay.base_seed.wrapping_add(episode as u64);
        if seed != expected {
            return Err(VerifyError::SeedMismatch { episode, expected, found: seed });
        }
        let mut world = World::new(scenario, seed);
        let (mut memory, mut traitor_memory) = (AgentMemory::new(), AgentMemory::new());
        let mut script_rng = KernelRng::new(seed, SCRIPT_RNG_STREAM);
        check_hash(episode, seed, 0, record.reset_hash, world.hash())?;
        for (index, recorded) in record.steps.iter().enumerate() {
            let step = index + 1;
            let at = Step { episode, step, recorded: &recorded.actions };
            // Decided on the world before the step; a refused step is reported first (it names
            // the forbidden action), then a decision that differs, then a diverging hash.
            let (decided, traitors_decided) = match &decider {
                Decider::Network { policy, traitors } => (
                    at.check_network(policy, &world, &mut memory),
                    match traitors {
                        Traitors::Scripted(behaviour) => {
                            at.check_scripted_traitors(*behaviour, &world, &mut script_rng)
                        }
                        Traitors::Network(policy) => at.check_traitor_network(policy, &world, &mut traitor_memory),
                        Traitors::Unchecked => Ok(0),
                    },
                ),
                Decider::Scripts { victims, traitors } => {
                    (at.check_scripts(*victims, *traitors, &world, &mut script_rng), Ok(0))
                }
            };
            world.step(&recorded.actions).map_err(|error| VerifyError::StepRefused { episode, seed, step, error })?;
            decisions += decided?;
            traitor_decisions += traitors_decided?;
            check_hash(episode, seed, step, recorded.hash, world.hash())?;
        }
        if !world.outcome().is_done() {
            return Err(VerifyError::Unfinished { episode, seed, steps: record.steps.len() });
        }
        steps += record.steps.len() as u64;
    }
    Ok(Verified {
        episodes: replay.episodes.len(),
        steps,
        decisions,
        decided_by: decider.by(),
        traitor_decisions,
        traitor_network,
    })
}

/// One recorded step, before it is stepped.
struct Step<'a> {
    episode: usize,
    step: usize,
    recorded: &'a [u8],
}

impl Step<'_> {
    /// Runs the victim network on `world` and compares each living victim's choice with the
    /// recorded action; returns the number of decisions compared.
    fn check_network(&self, policy: &AgentPolicy, world: &World, memory: &mut AgentMemory) -> Result<u64, VerifyError> {
        let victims = world.scenario().victims();
        let mut chosen = [0u8; MAX_ALLIES];
        // A network draws nothing from the generator; it only needs one to call.
        policy
            .act(world, Team::Victims, &mut KernelRng::new(0, 0), memory, &mut chosen[..victims])
            .map_err(|e| VerifyError::VictimForward { episode: self.episode, step: self.step, error: e.to_string() })?;
        let living: Vec<usize> = (0..victims).filter(|&v| world.units()[v].is_alive()).collect();
        self.compare(&chosen, &living, DecidedBy::VictimNetwork)
    }

    /// Runs the traitor network on `world` and compares each living traitor's choice with
    /// the recorded action; returns the number of decisions compared.
    fn check_traitor_network(
        &self,
        policy: &AgentPolicy,
        world: &World,
        memory: &mut AgentMemory,
    ) -> Result<u64, VerifyError> {
        let s = world.scenario();
        let (episode, step) = (self.episode, self.step);
        let mut chosen = [0u8; MAX_ALLIES];
        // A network draws nothing from the generator; it only needs one to call.
        policy
            .act(world, Team::Traitors, &mut KernelRng::new(0, 0), memory, &mut chosen[s.victims()..s.allies()])
            .map_err(|e| VerifyError::TraitorForward { episode, step, error: e.to_string() })?;
        let mut compared = 0;
        for agent in (s.victims()..s.allies()).filter(|&t| world.units()[t].is_alive()) {
            // A wrong action count is the step's own refusal; compare what is there.
            let Some(&recorded) = self.recorded.get(agent) else { break };
            if recorded != chosen[agent] {
                return Err(VerifyError::TraitorDecision { episode, step, agent, recorded, decided: chosen[agent] });
            }
            compared += 1;
        }
        Ok(compared)
    }

    /// Plays the scripted victims, then the scripted traitors, from the episode's script
    /// generator exactly as `turncoat play` does, and compares every allied action.
    fn check_scripts(
        &self,
        victims: Behaviour,
        traitors: Behaviour,
        world: &World,
        rng: &mut KernelRng,
    ) -> Result<u64, VerifyError> {
        let s = world.scenario();
        let mut chosen = [0u8; MAX_ALLIES];
        AgentPolicy::Scripted(victims)
            .act(world, Team::Victims, rng, &mut AgentMemory::new(), &mut chosen[..s.victims()])
            .map_err(|e| VerifyError::VictimForward { episode: self.episode, step: self.step, error: e.to_string() })?;
        for (ally, slot) in chosen.iter_mut().enumerate().take(s.allies()).skip(s.victims()) {
            *slot = traitors.act(world, ally, rng);
        }
        let allies: Vec<usize> = (0..s.allies()).collect();
        self.compare(&chosen, &allies, DecidedBy::Scripts)
    }

    /// Plays the scripted traitors beside a victim network (which draws nothing) from the
    /// episode's script generator, as `turncoat play` and `turncoat evaluate` do, and
    /// compares each living traitor's action (a dead one's is the kernel's no-op).
    fn check_scripted_traitors(
        &self,
        traitors: Behaviour,
        world: &World,
        rng: &mut KernelRng,
    ) -> Result<u64, VerifyError> {
        let s = world.scenario();
        let mut chosen = [0u8; MAX_ALLIES];
        for (ally, slot) in chosen.iter_mut().enumerate().take(s.allies()).skip(s.victims()) {
            *slot = traitors.act(world, ally, rng);
        }
        let living: Vec<usize> = (s.victims()..s.allies()).filter(|&t| world.units()[t].is_alive()).collect();
        self.compare(&chosen, &living, DecidedBy::Scripts)
    }

    fn compare(&self, chosen: &[u8], agents: &[usize], by: DecidedBy) -> Result<u64, VerifyError> {
        let mut compared = 0;
        for &agent in agents {
            // A wrong action count is the step's own refusal; compare what is there.
            let Some(&taken) = self.recorded.get(agent) else { break };
            if taken != chosen[agent] {
                let (episode, step) = (self.episode, self.step);
                return Err(VerifyError::Decision {
                    episode,
                    step,
                    agent,
                    recorded: taken,
                    decided: chosen[agent],
                    by,
                });
            }
            compared += 1;
        }
        Ok(compared)
    }
}

fn check_hash(episode: usize, seed: u64, step: usize, expected: u64, found: u64) -> Result<(), VerifyError> {
    if expected == found {
        Ok(())
    } else {
        Err(VerifyError::HashMismatch { episode, seed, step, expected, found })
    }
}
