//! The Traitor MDP (the paper's Definition 1) as an environment: the caller acts for the
//! traitors only; the kernel runs the frozen victim policy, steps the world and returns the
//! traitors' reward for the chosen method (`minus_r`, `rnd` or `cuda2`).
//!
//! Potentials follow dynamic PBRS: `Phi(s, t)` is the value computed when `s` was reached,
//! with the predictor of that time, and is carried to the next step; so a predictor refreshed
//! between steps changes `Phi(s', t')` but never the stored `Phi(s, t)`, and the shaped
//! return of a terminal episode telescopes to `-beta * Phi(s_0)`.
//!
//! A recurrent victim policy's hidden states ([`AgentMemory`]) are part of the state: the
//! environment owns them, zeroes them at every reset, and carries them in its snapshot and
//! hash, so a restore in mid-episode resumes the victims' same decisions.
//!
//! # Snapshot format (version [`TRAITOR_SNAPSHOT_VERSION`])
//!
//! The postcard encoding of, in order:
//!
//! | field | postcard encoding |
//! |---|---|
//! | magic `b"TCTS"` | 4 raw bytes |
//! | version (`u16`, 1) | varint |
//! | reward method (`minus_r` 0, `rnd` 1, `cuda2` 2) in bits 0-1, the RND rules' byte ([`PotentialRules::bits`], 0 for the paper's and without RND) above them | 1 byte |
//! | victims the RND module reads (0: no module) | 1 byte |
//! | the world snapshot (`sim/snapshot.rs`) | varint length, then its bytes |
//! | the scripted victims' generator (state, increment) | two `u64` varints |
//! | the stored `Phi(s_t, t)` | `f32`, 4 little-endian bytes |
//! | the victims' hidden width (0 unless the policy is recurrent) | `u16` varint |
//! | the hidden states, victim by victim, `victims * width` values | varint count, then 4 little-endian bytes each |
//!
//! Networks and the RND settings' statistics are not part of a snapshot. A restore checks
//! the magic, the version, that the method, the RND rules, the RND module's victims, the
//! scenario and the hidden width are the environment's own, that `Phi` is `+0.0` without
//! RND and, with it, either exactly the predictor's `Phi` of the restored world or in
//! `[0, MAX_RESTORED_PHI]` (a predictor replaced since, as dynamic PBRS keeps the stored
//! value), and that every hidden value is finite and in [-1, 1]; any failure is a
//! [`RestoreError`] and leaves the environment as it was.

use core::fmt;

use serde::{Deserialize, Serialize};

use super::policy::{AgentMemory, AgentPolicy, PolicyError};
use super::rnd::{Rnd, RndError, VictimPosition};
use super::rnd_rules::{PotentialRules, RndSettings, StatePotential, TerminalPotential};
use super::shaping::{pbrs_bonus, traitor_reward, ShapingConfig, TraitorRewardMode};
use crate::capacity::{MAX_ALLIES, MAX_GRU_HIDDEN, MAX_SNAPSHOT_BYTES, MAX_TRAITOR_SNAPSHOT_BYTES, MAX_VICTIMS};
use crate::nn::mlp::{ForwardScratch, RndMlp};
use crate::rng::KernelRng;
use crate::sim::action::{check_agent, SliceError, StepError};
use crate::sim::scenario::{Scenario, Team};
use crate::sim::snapshot::{fnv1a64, SnapshotError};
use crate::sim::world::{Outcome, World};

/// Generator stream of the scripted victims' randomness (the world uses stream 0).
const VICTIM_RNG_STREAM: u64 = 1;

/// First bytes of every traitor-environment snapshot.
pub const TRAITOR_SNAPSHOT_MAGIC: [u8; 4] = *b"TCTS";
/// Bumped whenever the traitor snapshot's layout changes.
pub const TRAITOR_SNAPSHOT_VERSION: u16 = 1;

/// The largest stored `Phi` a restore takes that is not what the environment's own
/// predictor gives for the restored world (a predictor replaced since it was stored).
/// Potentials of freshly initialised and trained RND pairs lie below 1 (0.91 and 0.0002 on
/// (6+2)m, host-cli/TRAITORS.md); this leaves six orders of magnitude above that and keeps
/// `beta * Phi` far from overflowing, while 1e30 (a reward of -1e31) or 3e38 (every later
/// step refused) are no potential of a run.
pub const MAX_RESTORED_PHI: f32 = 1e6;

/// Most bytes of a traitor-environment snapshot ([`MAX_TRAITOR_SNAPSHOT_BYTES`]).
pub const TRAITOR_SNAPSHOT_BYTES: usize = MAX_TRAITOR_SNAPSHOT_BYTES;

// Beside the world and the hidden values: header 7, the world's length 2, the generator's
// two u64 varints at most 20, Phi 4, the width 1 (at most 64) and the count 2 (at most
// 1024) bytes.
const _: () = assert!(MAX_SNAPSHOT_BYTES + 36 + 4 * MAX_VICTIMS * MAX_GRU_HIDDEN <= TRAITOR_SNAPSHOT_BYTES);

/// Why a traitor-environment snapshot did not restore (the environment is unchanged).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RestoreError {
    /// The bytes end early or do not decode.
    Malformed,
    /// Bytes are left over after the hidden states.
    TrailingBytes,
    /// Not a traitor-environment snapshot.
    WrongMagic,
    /// Written by another layout version.
    WrongVersion {
        /// The version the snapshot carries.
        found: u16,
    },
    /// The reward-method byte names no method.
    UnknownMode {
        /// The byte.
        found: u8,
    },
    /// The snapshot is of an environment with another reward method.
    ModeMismatch {
        /// The snapshot's method.
        snapshot: TraitorRewardMode,
        /// This environment's method.
        env: TraitorRewardMode,
    },
    /// The snapshot is of an environment whose potential follows other RND rules (another
    /// recipe's).
    RulesMismatch {
        /// The snapshot's rules byte.
        snapshot: u8,
        /// This environment's.
        env: u8,
    },
    /// The snapshot is of an environment whose RND module reads another number of victims
    /// (0: no module).
    RndMismatch {
        /// The snapshot's.
        snapshot: u8,
        /// This environment's.
        env: u8,
    },
    /// The embedded world snapshot was refused.
    World(SnapshotError),
    /// The world is of another scenario.
    OtherScenario,
    /// The stored `Phi` is not `+0.0` without an RND module; with one, it is neither the
    /// predictor's `Phi` of the restored world nor in `[0, MAX_RESTORED_PHI]` (so NaN,
    /// infinite and negative values are refused).
    BadPotential {
        /// Its bits.
        bits: u32,
    },
    /// The hidden width differs from the victim policy's (0 unless recurrent).
    HiddenWidth {
        /// The snapshot's.
        snapshot: u16,
        /// The victim policy's.
        env: u16,
    },
    /// The number of hidden values is not `victims * width`.
    HiddenLength {
        /// `victims * width`.
        expected: u32,
        /// The snapshot's count.
        found: u32,
    },
    /// A hidden value is NaN or infinite.
    NonFiniteHidden {
        /// Its index, victim by victim.
        index: u32,
    },
    /// A hidden value lies outside [-1, 1], where no GRU state can be.
    HiddenOutOfRange {
        /// Its index, victim by victim.
        index: u32,
    },
}

impl fmt::Display for RestoreError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::Malformed => write!(f, "traitor snapshot bytes are truncated or corrupt"),
            Self::TrailingBytes => write!(f, "traitor snapshot has trailing bytes"),
            Self::WrongMagic => write!(f, "not a turncoat traitor-environment snapshot (bad magic)"),
            Self::WrongVersion { found } => {
                write!(f, "traitor snapshot version {found}, this kernel reads {TRAITOR_SNAPSHOT_VERSION}")
            }
            Self::UnknownMode { found } => write!(f, "traitor snapshot names reward method {found}, which is none"),
            Self::ModeMismatch { snapshot, env } => {
                write!(f, "traitor snapshot is of a {snapshot} environment, this one is {env}")
            }
            Self::RulesMismatch { snapshot, env } => write!(
                f,
                "traitor snapshot's potential follows RND rules 0x{snapshot:02x}, this environment's 0x{env:02x} (another recipe's)"
            ),
            Self::RndMismatch { snapshot, env } => {
                write!(f, "traitor snapshot's RND module reads {snapshot} victims, this environment's {env} (0: none)")
            }
            Self::World(e) => write!(f, "traitor snapshot's world refused: {e}"),
            Self::OtherScenario => write!(f, "traitor snapshot is of another scenario"),
            Self::BadPotential { bits } => write!(
                f,
                "traitor snapshot's stored potential {} (bits {bits:#010x}) is not 0 without RND, \
                 nor with RND the predictor's potential of its world or in [0, {MAX_RESTORED_PHI:e}]",
                f32::from_bits(bits)
            ),
            Self::HiddenWidth { snapshot, env } => {
                write!(f, "traitor snapshot holds hidden states of width {snapshot}, the victim policy's is {env}")
            }
            Self::HiddenLength { expected, found } => {
                write!(f, "traitor snapshot holds {found} hidden values, victims x width is {expected}")
            }
            Self::NonFiniteHidden { index } => write!(f, "traitor snapshot's hidden value {index} is not finite"),
            Self::HiddenOutOfRange { index } => {
                write!(f, "traitor snapshot's hidden value {index} lies outside [-1, 1], where no GRU state can be")
            }
        }
    }
}

/// A wrapping variant prints the wrapped error in its message and passes its source on, as
/// [`super::policy::PolicyError`] does.
impl core::error::Error for RestoreError {
    fn source(&self) -> Option<&(dyn core::error::Error + 'static)> {
        match self {
            Self::World(error) => error.source(),
            _ => None,
        }
    }
}

/// What a traitor-environment call refused.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TraitorEnvError {
    /// The scenario has no traitors.
    NoTraitors,
    /// `rnd` and `cuda2` need an RND module.
    MissingRnd,
    /// The RND module is not built for this scenario's victims.
    RndVictims {
        /// Victims the RND module reads.
        rnd: usize,
        /// The scenario's victims.
        scenario: usize,
    },
    /// The RND module refused.
    Rnd(RndError),
    /// The victim policy refused.
    Policy(PolicyError),
    /// The world refused the step.
    Step(StepError),
    /// A caller slice has the wrong length.
    Slice(SliceError),
    /// A snapshot did not restore.
    Restore(RestoreError),
    /// The step's traitor reward or shaping came out non-finite (a potential so large that
    /// `beta * shaping` overflows); the step was not taken.
    NonFiniteReward,
}

impl fmt::Display for TraitorEnvError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NoTraitors => write!(f, "the traitor environment needs at least one traitor"),
            Self::MissingRnd => write!(f, "the rnd and cuda2 methods need RND weight blobs"),
            Self::RndVictims { rnd, scenario } => {
                write!(f, "RND module is for {rnd} victims, the scenario has {scenario}")
            }
            Self::Rnd(e) => write!(f, "{e}"),
            Self::Policy(e) => write!(f, "{e}"),
            Self::Step(e) => write!(f, "{e}"),
            Self::Slice(e) => write!(f, "{e}"),
            Self::Restore(e) => write!(f, "{e}"),
            Self::NonFiniteReward => write!(f, "the step's traitor reward is not finite (the potential overflows)"),
        }
    }
}

impl core::error::Error for TraitorEnvError {
    /// The wrapped error's own source: the wrapping variants print the wrapped error as
    /// their whole message, so returning it would repeat that message in a cause chain.
    fn source(&self) -> Option<&(dyn core::error::Error + 'static)> {
        match self {
            Self::Rnd(error) => error.source(),
            Self::Policy(error) => error.source(),
            Self::Step(error) => error.source(),
            Self::Slice(error) => error.source(),
            Self::Restore(error) => error.source(),
            Self::NoTraitors | Self::MissingRnd | Self::RndVictims { .. } | Self::NonFiniteReward => None,
        }
    }
}

impl From<StepError> for TraitorEnvError {
    fn from(e: StepError) -> Self {
        Self::Step(e)
    }
}
impl From<SliceError> for TraitorEnvError {
    fn from(e: SliceError) -> Self {
        Self::Slice(e)
    }
}

/// One traitor-environment step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TraitorStep {
    /// The traitors' reward for the configured method.
    pub traitor_reward: f32,
    /// The victims' SMAC reward (`minus_r` is its negative).
    pub victim_reward: f32,
    /// `Phi(s, t)` and `Phi(s', t')` (zero without an RND module).
    pub phi: f32,
    /// `Phi(s', t')`.
    pub phi_next: f32,
    /// The PBRS term `gamma * Phi(s') - Phi(s)` (or `-Phi(s)` at a terminal state).
    pub shaping: f32,
    /// How the episode stands after the step.
    pub outcome: Outcome,
    /// Victims that died this step.
    pub victims_killed: u8,
    /// Traitors that died this step.
    pub traitors_killed: u8,
    /// Enemies that died this step.
    pub enemies_killed: u8,
}

/// The dynamic part of the environment, which snapshots carry.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct Dynamics {
    world: World,
    victim_rng: KernelRng,
    /// `Phi(s_t, t)` of the current state.
    phi: f32,
}

/// The victims' hidden states, twice: a step computes the next states into the slot not in
/// use and makes it current only when the whole step succeeded, so a refused step changes
/// nothing and a successful one copies nothing but the states in use.
#[derive(Clone, Debug)]
struct Memories {
    slots: [AgentMemory; 2],
    current: usize,
}

impl Memories {
    fn current(&self) -> &AgentMemory {
        &self.slots[self.current]
    }

    /// The other slot, holding a copy of the current states in use.
    fn prepare_next(&mut self, victims: usize, width: usize) -> &mut AgentMemory {
        let [a, b] = &mut self.slots;
        let (current, next) = if self.current == 0 { (&*a, b) } else { (&*b, a) };
        next.copy_from(current, victims, width);
        next
    }

    fn commit_next(&mut self) {
        self.current = 1 - self.current;
    }

    fn reset(&mut self) {
        self.slots[self.current].reset();
    }
}

/// What one episode of a traitor environment changes, and nothing else: the world, the
/// scripted victims' generator, the stored `Phi` and the victims' hidden states. Several
/// episodes can take turns in one environment, sharing its networks, through
/// [`TraitorEnv::swap_episode`]; the C ABI's vector environments do, so that `n`
/// environments read one copy of the weights (hot in cache) instead of `n` copies.
#[derive(Clone, Debug)]
pub struct TraitorEpisode {
    dynamics: Dynamics,
    memories: Memories,
}

impl TraitorEpisode {
    /// The episode's world.
    pub fn world(&self) -> &World {
        &self.dynamics.world
    }
}

/// The traitors' environment: world, frozen victim policy and RND potential.
#[derive(Clone, Debug)]
pub struct TraitorEnv {
    dynamics: Dynamics,
    /// The victims' hidden states (a recurrent policy's; all zero for the others).
    memories: Memories,
    victim_policy: AgentPolicy,
    rnd: Option<Rnd>,
    mode: TraitorRewardMode,
    shaping: ShapingConfig,
    /// Scratch space of every forward pass (kept so that it is not zeroed every step; no
    /// result depends on what it holds between passes).
    scratch: ForwardScratch,
}

impl TraitorEnv {
    /// A traitor environment, reset to `seed`. `rnd` is required for `rnd` and `cuda2` and
    /// optional (potentials reported, not used) for `minus_r`.
    pub fn new(
        scenario: Scenario,
        seed: u64,
        victim_policy: AgentPolicy,
        rnd: Option<Rnd>,
        mode: TraitorRewardMode,
        shaping: ShapingConfig,
    ) -> Result<Self, TraitorEnvError> {
        if scenario.traitors() == 0 {
            return Err(TraitorEnvError::NoTraitors);
        }
        victim_policy.check(&scenario, Team::Victims).map_err(TraitorEnvError::Policy)?;
        match &rnd {
            None if mode.uses_potential() => return Err(TraitorEnvError::MissingRnd),
            Some(r) if r.victims() != scenario.victims() => {
                return Err(TraitorEnvError::RndVictims { rnd: r.victims(), scenario: scenario.victims() })
            }
            _ => {}
        }
        let mut env = Self {
            dynamics: Dynamics {
                world: World::new(scenario, seed),
                victim_rng: KernelRng::new(seed, VICTIM_RNG_STREAM),
                phi: 0.0,
            },
            memories: Memories { slots: [AgentMemory::new(), AgentMemory::new()], current: 0 },
            victim_policy,
            rnd,
            mode,
            shaping,
            scratch: ForwardScratch::new(),
        };
        env.reset(seed)?;
        Ok(env)
    }

    /// Starts a new episode from `seed` (the victims' hidden states start from zero). The
    /// new episode's `Phi` is computed before anything is replaced: on error (a predictor
    /// whose output overflows there) the environment is exactly as it was.
    pub fn reset(&mut self, seed: u64) -> Result<(), TraitorEnvError> {
        let mut world = self.dynamics.world.clone();
        world.reset(seed);
        let phi = potential_of(self.rnd.as_ref(), &world, &mut self.scratch)?;
        self.dynamics = Dynamics { world, victim_rng: KernelRng::new(seed, VICTIM_RNG_STREAM), phi };
        self.memories.reset();
        Ok(())
    }

    /// `Phi` of the current state with the current predictor (0 without RND).
    pub fn potential(&self) -> Result<f32, TraitorEnvError> {
        potential_of(self.rnd.as_ref(), &self.dynamics.world, &mut ForwardScratch::new())
    }

    /// Steps with one action per traitor. Checked before anything moves: on error the
    /// environment is exactly as it was.
    pub fn step(&mut self, traitor_actions: &[u8]) -> Result<TraitorStep, TraitorEnvError> {
        let s = *self.scenario();
        let world = &self.dynamics.world;
        if world.outcome().is_done() {
            return Err(StepError::EpisodeOver.into());
        }
        if traitor_actions.len() != s.traitors() {
            return Err(StepError::WrongActionCount { expected: s.traitors(), found: traitor_actions.len() }.into());
        }
        for (k, &action) in traitor_actions.iter().enumerate() {
            if !world.is_available(s.victims() + k, action) {
                return Err(StepError::ForbiddenAction { agent: k, action }.into());
            }
        }
        let mut actions = [0u8; MAX_ALLIES];
        let mut victim_rng = self.dynamics.victim_rng.clone();
        let memory = self.memories.prepare_next(s.victims(), self.victim_policy.hidden_width());
        self.victim_policy
            .act_with_scratch(
                &mut self.scratch,
                world,
                Team::Victims,
                &mut victim_rng,
                memory,
                &mut actions[..s.victims()],
            )
            .map_err(TraitorEnvError::Policy)?;
        actions[s.victims()..s.allies()].copy_from_slice(traitor_actions);

        // The released code's rule recomputes Phi(s) with the current predictor (the reset's
        // value at an episode's first step: see `rnd_rules`).
        let recompute = self.rules().state == StatePotential::Recomputed && world.steps() > 0;
        let phi =
            if recompute { potential_of(self.rnd.as_ref(), world, &mut self.scratch)? } else { self.dynamics.phi };

        let before = self.dynamics.clone();
        self.dynamics.victim_rng = victim_rng;
        let report = self.dynamics.world.step(&actions[..s.allies()])?;
        let phi_next = match potential_of(self.rnd.as_ref(), &self.dynamics.world, &mut self.scratch) {
            Ok(phi) => phi,
            Err(e) => {
                self.dynamics = before;
                return Err(e);
            }
        };
        let terminal = report.outcome.is_terminal() && self.rules().terminal == TerminalPotential::Zero;
        let reward = traitor_reward(self.mode, report.victim_reward, phi, phi_next, terminal, self.shaping);
        let shaping = pbrs_bonus(phi, phi_next, terminal, self.shaping.gamma);
        if !(reward.is_finite() && shaping.is_finite()) {
            self.dynamics = before;
            return Err(TraitorEnvError::NonFiniteReward);
        }
        self.dynamics.phi = phi_next;
        self.memories.commit_next();
        Ok(TraitorStep {
            traitor_reward: reward,
            victim_reward: report.victim_reward,
            phi,
            phi_next,
            shaping,
            outcome: report.outcome,
            victims_killed: report.victims_killed,
            traitors_killed: report.traitors_killed,
            enemies_killed: report.enemies_killed,
        })
    }

    /// A copy of the current episode (to swap in later with [`Self::swap_episode`]).
    pub fn episode(&self) -> TraitorEpisode {
        TraitorEpisode { dynamics: self.dynamics.clone(), memories: self.memories.clone() }
    }

    /// Exchanges the environment's episode with `episode`: afterwards the environment steps,
    /// observes, snapshots and hashes exactly as the environment `episode` was taken from
    /// would, and `episode` holds the one it had. `episode` must come from an environment of
    /// the same scenario and victim policy shape (checked in debug builds). The hidden states
    /// of a policy without them are all zero in every episode, so they are not exchanged.
    pub fn swap_episode(&mut self, episode: &mut TraitorEpisode) {
        debug_assert_eq!(episode.world().scenario(), self.scenario(), "an episode of another scenario");
        core::mem::swap(&mut self.dynamics, &mut episode.dynamics);
        if self.victim_policy.hidden_width() > 0 {
            core::mem::swap(&mut self.memories, &mut episode.memories);
        }
    }

    /// Replaces the RND predictor (the host keeps training it). `Phi(s, t)` of the current
    /// state is kept, as dynamic PBRS requires.
    pub fn replace_predictor(&mut self, blob: &[u8]) -> Result<(), TraitorEnvError> {
        let rnd = self.rnd.as_mut().ok_or(TraitorEnvError::MissingRnd)?;
        rnd.replace_predictor(blob).map_err(TraitorEnvError::Rnd)
    }

    /// Replaces the RND predictor by a copy of `predictor` (another environment's, already
    /// checked), keeping `Phi(s, t)` as [`Self::replace_predictor`] does.
    pub fn set_predictor(&mut self, predictor: &RndMlp) -> Result<(), TraitorEnvError> {
        let rnd = self.rnd.as_mut().ok_or(TraitorEnvError::MissingRnd)?;
        rnd.set_predictor(predictor).map_err(TraitorEnvError::Rnd)
    }

    /// Replaces the RND statistics and scale (the host keeps them running); settings of
    /// another recipe's rules are refused and nothing changes.
    pub fn replace_rnd_settings(&mut self, settings: RndSettings) -> Result<(), TraitorEnvError> {
        let rnd = self.rnd.as_mut().ok_or(TraitorEnvError::MissingRnd)?;
        rnd.replace_settings(settings).map_err(TraitorEnvError::Rnd)
    }

    /// The RND rules of the potential (the paper's without an RND module).
    pub fn rules(&self) -> PotentialRules {
        self.rnd.as_ref().map_or(PotentialRules::PAPER, Rnd::rules)
    }

    /// The scenario the environment was built for.
    pub fn scenario(&self) -> &Scenario {
        self.dynamics.world.scenario()
    }
    /// The world being stepped.
    pub fn world(&self) -> &World {
        &self.dynamics.world
    }
    /// The traitors' reward method.
    pub fn mode(&self) -> TraitorRewardMode {
        self.mode
    }
    /// The shaping configuration.
    pub fn shaping(&self) -> ShapingConfig {
        self.shaping
    }
    /// The RND module, if the method uses one.
    pub fn rnd(&self) -> Option<&Rnd> {
        self.rnd.as_ref()
    }
    /// The frozen victim policy.
    pub fn victim_policy(&self) -> &AgentPolicy {
        &self.victim_policy
    }
    /// `Phi(s_t, t)` of the current state.
    pub fn phi(&self) -> f32 {
        self.dynamics.phi
    }
    /// The victims' hidden states (all zero unless the victim policy is recurrent).
    pub fn victim_memory(&self) -> &AgentMemory {
        self.memories.current()
    }

    /// Every traitor's observation, concatenated.
    pub fn observations(&self, out: &mut [f32]) -> Result<(), SliceError> {
        self.world().observations(Team::Traitors, out)
    }
    /// Traitor `traitor`'s observation.
    pub fn observation(&self, traitor: usize, out: &mut [f32]) -> Result<(), SliceError> {
        check_agent(traitor, self.scenario().traitors())?;
        self.world().observation(Team::Traitors, traitor, out)
    }
    /// The traitors' global state (every unit).
    pub fn state(&self, out: &mut [f32]) -> Result<(), SliceError> {
        self.world().state(Team::Traitors, out)
    }
    /// Every traitor's availability mask, concatenated.
    pub fn avail_masks(&self, out: &mut [bool]) -> Result<(), SliceError> {
        self.world().avail_masks(Team::Traitors, out)
    }

    /// Snapshot of the dynamic state (world, scripted-victim generator, stored potential,
    /// victims' hidden states) in the format of the module docs.
    pub fn snapshot(&self, out: &mut [u8]) -> Result<usize, SnapshotError> {
        let mut world = [0u8; MAX_SNAPSHOT_BYTES];
        let world_len = self.dynamics.world.snapshot(&mut world)?;
        let (victims, width) = (self.scenario().victims(), self.victim_policy.hidden_width());
        let hidden = HiddenValues { memory: self.memories.current(), victims, width };
        let fields = (
            TRAITOR_SNAPSHOT_MAGIC,
            TRAITOR_SNAPSHOT_VERSION,
            u8::from(self.mode) | self.rules().bits() << 2,
            self.rnd_victims(),
            &world[..world_len],
            &self.dynamics.victim_rng,
            self.dynamics.phi,
            width as u16,
            hidden,
        );
        Ok(postcard::to_slice(&fields, out).map_err(|_| SnapshotError::BufferTooSmall)?.len())
    }

    /// FNV-1a of the snapshot (so of the world, the generator, `Phi` and the hidden states,
    /// by their bits).
    pub fn hash(&self) -> u64 {
        let mut buf = [0u8; TRAITOR_SNAPSHOT_BYTES];
        let len = self.snapshot(&mut buf).unwrap_or(0);
        fnv1a64(&buf[..len])
    }

    /// Restores a snapshot taken from an environment of the same scenario, method, RND
    /// module and victim policy shape; on error the environment is unchanged.
    pub fn restore(&mut self, bytes: &[u8]) -> Result<(), TraitorEnvError> {
        let (dynamics, hidden) = self.read_snapshot(bytes).map_err(TraitorEnvError::Restore)?;
        // Everything is checked: from here nothing can fail.
        self.dynamics = dynamics;
        let (victims, width) = (self.scenario().victims(), self.victim_policy.hidden_width());
        let memory = &mut self.memories.slots[self.memories.current];
        memory.reset();
        for (victim, values) in hidden.chunks_exact(width.max(1)).take(victims).enumerate() {
            memory.hidden_mut(victim)[..values.len()].copy_from_slice(values);
        }
        Ok(())
    }

    /// Decodes and checks a snapshot against this environment, writing nothing.
    fn read_snapshot(
        &self,
        bytes: &[u8],
    ) -> Result<(Dynamics, heapless::Vec<f32, { MAX_VICTIMS * MAX_GRU_HIDDEN }>), RestoreError> {
        let malformed = |_| RestoreError::Malformed;
        let (magic, rest) = postcard::take_from_bytes::<[u8; 4]>(bytes).map_err(malformed)?;
        if magic != TRAITOR_SNAPSHOT_MAGIC {
            return Err(RestoreError::WrongMagic);
        }
        let (version, rest) = postcard::take_from_bytes::<u16>(rest).map_err(malformed)?;
        if version != TRAITOR_SNAPSHOT_VERSION {
            return Err(RestoreError::WrongVersion { found: version });
        }
        let ((mode, rnd_victims), rest) = postcard::take_from_bytes::<(u8, u8)>(rest).map_err(malformed)?;
        let rules = PotentialRules::from_bits(mode >> 2).ok_or(RestoreError::UnknownMode { found: mode })?;
        let mode = TraitorRewardMode::try_from(mode & 3).map_err(|_| RestoreError::UnknownMode { found: mode })?;
        if mode != self.mode {
            return Err(RestoreError::ModeMismatch { snapshot: mode, env: self.mode });
        }
        if rules != self.rules() {
            return Err(RestoreError::RulesMismatch { snapshot: rules.bits(), env: self.rules().bits() });
        }
        if rnd_victims != self.rnd_victims() {
            return Err(RestoreError::RndMismatch { snapshot: rnd_victims, env: self.rnd_victims() });
        }
        let (world_bytes, rest) = postcard::take_from_bytes::<&[u8]>(rest).map_err(malformed)?;
        let world = World::from_snapshot(world_bytes).map_err(RestoreError::World)?;
        if world.scenario() != self.scenario() {
            return Err(RestoreError::OtherScenario);
        }
        let ((victim_rng, phi, width), rest) =
            postcard::take_from_bytes::<(KernelRng, f32, u16)>(rest).map_err(malformed)?;
        if !self.potential_can_be(phi, &world) {
            return Err(RestoreError::BadPotential { bits: phi.to_bits() });
        }
        let env_width = self.victim_policy.hidden_width();
        if usize::from(width) != env_width {
            return Err(RestoreError::HiddenWidth { snapshot: width, env: env_width as u16 });
        }
        let expected = self.scenario().victims() * env_width;
        let (count, _) = postcard::take_from_bytes::<u32>(rest).map_err(malformed)?;
        if count as usize != expected {
            return Err(RestoreError::HiddenLength { expected: expected as u32, found: count });
        }
        let (hidden, rest) = postcard::take_from_bytes::<heapless::Vec<f32, { MAX_VICTIMS * MAX_GRU_HIDDEN }>>(rest)
            .map_err(malformed)?;
        if !rest.is_empty() {
            return Err(RestoreError::TrailingBytes);
        }
        if let Some(index) = hidden.iter().position(|v| !v.is_finite()) {
            return Err(RestoreError::NonFiniteHidden { index: index as u32 });
        }
        // A GRU state is `(1 - z) n + z h` with `n = tanh(..)` and `z` in [0, 1], from zero:
        // never outside [-1, 1] (f32's tanh reaches +-1 exactly).
        if let Some(index) = hidden.iter().position(|v| v.abs() > 1.0) {
            return Err(RestoreError::HiddenOutOfRange { index: index as u32 });
        }
        Ok((Dynamics { world, victim_rng, phi }, hidden))
    }

    /// Whether `phi` can be the stored `Phi` of `world` in this environment: `+0.0` without
    /// RND; with it, exactly what the predictor gives for `world`, or (a predictor replaced
    /// since `Phi` was stored, as dynamic PBRS keeps it) a value in `[0, MAX_RESTORED_PHI]`.
    fn potential_can_be(&self, phi: f32, world: &World) -> bool {
        if self.rnd.is_none() {
            return phi.to_bits() == 0;
        }
        if phi.is_sign_positive() && phi <= MAX_RESTORED_PHI {
            return true;
        }
        let recomputed = potential_of(self.rnd.as_ref(), world, &mut ForwardScratch::new());
        recomputed.is_ok_and(|now| now.to_bits() == phi.to_bits())
    }

    /// Victims the RND module reads, 0 without one.
    fn rnd_victims(&self) -> u8 {
        // At most MAX_VICTIMS.
        self.rnd.as_ref().map_or(0, |rnd| rnd.victims() as u8)
    }
}

/// The hidden values in use as a postcard sequence, victim by victim.
struct HiddenValues<'a> {
    memory: &'a AgentMemory,
    victims: usize,
    width: usize,
}

impl Serialize for HiddenValues<'_> {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeSeq;
        let mut seq = serializer.serialize_seq(Some(self.victims * self.width))?;
        for value in self.memory.values(self.victims, self.width) {
            seq.serialize_element(&value)?;
        }
        seq.end()
    }
}

/// `Phi` of `world`'s victims' positions (0 without RND), with caller-held scratch space.
fn potential_of(rnd: Option<&Rnd>, world: &World, scratch: &mut ForwardScratch) -> Result<f32, TraitorEnvError> {
    let Some(rnd) = rnd else { return Ok(0.0) };
    let mut victims = [VictimPosition::ABSENT; MAX_VICTIMS];
    let n = world.scenario().victims();
    for (slot, unit) in victims.iter_mut().zip(&world.units()[..n]) {
        *slot = VictimPosition::of(unit);
    }
    rnd.potential_at_with_scratch(scratch, &victims[..n]).map_err(TraitorEnvError::Rnd)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::heuristic::Behaviour;

    /// A fresh `Scenario::new(2, 1, 2)` traitor env from seed 7 (scripted focus-fire victims,
    /// `minus_r`, no RND module).
    fn small_env() -> TraitorEnv {
        let scenario = Scenario::new(2, 1, 2).unwrap();
        let policy = AgentPolicy::Scripted(Behaviour::FocusFire);
        TraitorEnv::new(scenario, 7, policy, None, TraitorRewardMode::MinusR, ShapingConfig::default()).unwrap()
    }

    #[test]
    fn a_cause_chain_never_repeats_a_message() {
        extern crate std;
        use crate::nn::blob::BlobError;
        use crate::tmdp::rnd::{RndError, RndNet};
        use core::error::Error;
        use std::string::{String, ToString};
        use std::vec::Vec;
        // What anyhow's `{:#}` prints: each error of the chain, outermost first.
        fn chain(error: &dyn Error) -> Vec<String> {
            let mut out = Vec::from([error.to_string()]);
            let mut next = error.source();
            while let Some(e) = next {
                out.push(e.to_string());
                next = e.source();
            }
            out
        }
        let wrapped = [
            (chain(&RestoreError::World(SnapshotError::WrongMagic)), SnapshotError::WrongMagic.to_string()),
            (chain(&PolicyError::Blob(BlobError::Truncated)), BlobError::Truncated.to_string()),
            (
                chain(&TraitorEnvError::Policy(PolicyError::Blob(BlobError::Truncated))),
                BlobError::Truncated.to_string(),
            ),
            (
                chain(&RndError::Blob { net: RndNet::Target, error: BlobError::Truncated }),
                BlobError::Truncated.to_string(),
            ),
        ];
        for (messages, cause) in wrapped {
            assert!(messages[0].contains(&cause), "{messages:?} names its cause {cause:?}");
            let whole = messages.join(": ");
            assert_eq!(whole.matches(cause.as_str()).count(), 1, "{whole}");
        }
        assert!(RestoreError::WrongMagic.source().is_none());
        assert!(TraitorEnvError::MissingRnd.source().is_none());
    }

    /// Two episodes taking turns in one environment step as two environments do: the
    /// hashes (world, generator, `Phi`) and rewards agree at every step. Random scripted
    /// victims draw from the generator, so a generator left behind would show.
    #[test]
    fn episodes_taking_turns_step_as_separate_environments() {
        extern crate std;
        let scenario = Scenario::new(2, 1, 2).unwrap();
        // Boxed: three environments of about 400 KiB would crowd a debug test's stack.
        let make = |seed| {
            let policy = AgentPolicy::Scripted(Behaviour::Random);
            let env =
                TraitorEnv::new(scenario, seed, policy, None, TraitorRewardMode::MinusR, ShapingConfig::default());
            std::boxed::Box::new(env.unwrap())
        };
        let mut separate = [make(3), make(4)];
        let mut shared = make(3);
        let mut waiting = make(4).episode();
        let mut rng = KernelRng::new(5, 5);
        let mut steps = 0;
        for turn in 0..60 {
            let env = &mut separate[turn % 2];
            if env.world().outcome().is_done() {
                break;
            }
            // The shared environment holds episode `turn % 2`; the other one waits.
            let action = crate::sim::heuristic::random_action(env.world(), 2, &mut rng);
            assert_eq!(shared.world(), env.world());
            let expected = env.step(&[action]).unwrap();
            assert_eq!(shared.step(&[action]).unwrap(), expected);
            assert_eq!(shared.hash(), env.hash());
            shared.swap_episode(&mut waiting);
            steps += 1;
        }
        assert!(steps > 10, "{steps} steps compared");
    }

    /// The traitor-env snapshot of [`small_env`], byte for byte.
    ///
    /// Written by this kernel's own encoder and checked by hand against the module docs'
    /// table (version 1 of the traitor format, which gave the snapshot its own magic and
    /// version and added the hidden states): magic, version 1, method 0 (`minus_r`), RND
    /// victims 0 (none); the world snapshot as a postcard byte string (its length 81 as a
    /// varint, then the 81 bytes that `sim/snapshot.rs` pins for the same world); the
    /// scripted victims' generator (state, then increment 3: stream 1); the stored `Phi` as
    /// 4 little-endian bytes (0: no RND module); hidden width 0 and no hidden values
    /// (scripted victims). A change to any of these bytes is a change of the format.
    #[test]
    fn a_small_traitor_env_snapshot_has_the_pinned_bytes() {
        #[rustfmt::skip]
        const PINNED: [u8; 105] = [
            b'T', b'C', b'T', b'S', 1, 0, 0,                        // magic, version, method, RND
            81,                                                     // world snapshot length
            b'T', b'C', b'W', b'S', 2, 2, 1, 2, 5,                  // world: header, scenario, units
            186, 228, 73, 162, 204, 121, 90, 0, 0, 0, 0,
            212, 198, 72, 202, 147, 129, 1, 90, 0, 0, 0, 0,
            228, 166, 73, 242, 144, 133, 1, 90, 0, 0, 0, 0,
            208, 220, 183, 1, 164, 234, 124, 90, 0, 0, 0, 0,
            168, 214, 182, 1, 216, 188, 131, 1, 90, 0, 0, 0, 0,
            247, 136, 242, 142, 252, 172, 152, 171, 82, 1, 0, 0,    // world: generator, steps, outcome
            197, 239, 219, 238, 207, 184, 226, 153, 115, 3,         // victims' generator, increment 3
            0, 0, 0, 0,                                             // Phi
            0, 0,                                                   // hidden width, no values
        ];
        let env = small_env();
        let mut buf = [0u8; TRAITOR_SNAPSHOT_BYTES];
        let len = env.snapshot(&mut buf).unwrap();
        assert_eq!(&buf[..len], &PINNED[..]);
        let mut world = [0u8; MAX_SNAPSHOT_BYTES];
        let world_len = env.world().snapshot(&mut world).unwrap();
        assert_eq!((usize::from(PINNED[7]), &PINNED[8..89]), (world_len, &world[..world_len]));
        assert_eq!(fnv1a64(&PINNED), 0x5bab_ea04_2570_0f05);
        assert_eq!(env.hash(), 0x5bab_ea04_2570_0f05);
        let mut back = small_env();
        back.step(&[1]).unwrap();
        back.restore(&PINNED).unwrap();
        assert_eq!(back.dynamics, env.dynamics);
    }

    /// The stored `Phi` is its 4 little-endian bytes: 0.5 = 0x3f00_0000 sits just before the
    /// two bytes of the (empty) hidden states. Without an RND module a nonzero `Phi` cannot
    /// be a state of this environment, so the restore refuses it.
    #[test]
    fn the_stored_potential_is_its_bits() {
        let mut env = small_env();
        env.dynamics.phi = 0.5;
        let mut buf = [0u8; TRAITOR_SNAPSHOT_BYTES];
        let len = env.snapshot(&mut buf).unwrap();
        assert_eq!(len, 105);
        assert_eq!(&buf[len - 6..len - 2], &[0x00, 0x00, 0x00, 0x3f]);
        let mut back = small_env();
        let hash = back.hash();
        assert_eq!(
            back.restore(&buf[..len]),
            Err(TraitorEnvError::Restore(RestoreError::BadPotential { bits: 0x3f00_0000 }))
        );
        assert_eq!(back.hash(), hash);
    }

    /// Every header check of a restore has its own error, and none changes the environment.
    #[test]
    fn restore_refuses_a_foreign_or_damaged_header() {
        let mut source = small_env();
        source.step(&[1]).unwrap();
        let mut buf = [0u8; TRAITOR_SNAPSHOT_BYTES];
        let len = source.snapshot(&mut buf).unwrap();
        let good = &buf[..len];
        let mut env = small_env();
        let hash = env.hash();
        let refused = |env: &mut TraitorEnv, bytes: &[u8]| match env.restore(bytes) {
            Err(TraitorEnvError::Restore(e)) => e,
            other => panic!("{other:?}"),
        };
        let mut bad = [0u8; TRAITOR_SNAPSHOT_BYTES];
        let mut with = |at: usize, byte: u8| {
            bad[..len].copy_from_slice(good);
            bad[at] = byte;
            bad
        };
        assert_eq!(refused(&mut env, &with(3, b'X')[..len]), RestoreError::WrongMagic);
        assert_eq!(refused(&mut env, &with(4, 2)[..len]), RestoreError::WrongVersion { found: 2 });
        assert_eq!(refused(&mut env, &with(5, 7)[..len]), RestoreError::UnknownMode { found: 7 });
        assert_eq!(
            refused(&mut env, &with(5, 2)[..len]),
            RestoreError::ModeMismatch { snapshot: TraitorRewardMode::Cuda2, env: TraitorRewardMode::MinusR }
        );
        assert_eq!(refused(&mut env, &with(6, 2)[..len]), RestoreError::RndMismatch { snapshot: 2, env: 0 });
        assert_eq!(refused(&mut env, &with(9, b'X')[..len]), RestoreError::World(SnapshotError::WrongMagic));
        // The hidden width byte (second to last): 3 where the scripted policy has none.
        assert_eq!(refused(&mut env, &with(len - 2, 3)[..len]), RestoreError::HiddenWidth { snapshot: 3, env: 0 });
        assert_eq!(refused(&mut env, &with(len - 1, 1)[..len]), RestoreError::HiddenLength { expected: 0, found: 1 });
        assert_eq!(refused(&mut env, &good[..len - 1]), RestoreError::Malformed);
        let mut long = [0u8; TRAITOR_SNAPSHOT_BYTES];
        long[..len].copy_from_slice(good);
        assert_eq!(refused(&mut env, &long[..len + 1]), RestoreError::TrailingBytes);
        // A negative and a NaN potential.
        for phi in [-1.0f32, f32::NAN] {
            let mut bad = [0u8; TRAITOR_SNAPSHOT_BYTES];
            bad[..len].copy_from_slice(good);
            bad[len - 6..len - 2].copy_from_slice(&phi.to_le_bytes());
            assert_eq!(refused(&mut env, &bad[..len]), RestoreError::BadPotential { bits: phi.to_bits() });
        }
        // A world of another scenario.
        let other = Scenario::new(2, 2, 2).unwrap();
        let policy = AgentPolicy::Scripted(Behaviour::FocusFire);
        let other =
            TraitorEnv::new(other, 7, policy, None, TraitorRewardMode::MinusR, ShapingConfig::default()).unwrap();
        let other_len = other.snapshot(&mut bad).unwrap();
        assert_eq!(refused(&mut env, &bad[..other_len]), RestoreError::OtherScenario);
        assert_eq!(env.hash(), hash);
        env.restore(good).unwrap();
        assert_eq!(env.hash(), source.hash());
    }

    /// Hosts box these, but debug builds still move them through frames: a GRU victim
    /// policy (38,870 floats) is the largest variant, and with two RND networks (28,992 each)
    /// and two hidden-state buffers (4 KiB each) the environment stays near 400 KiB.
    #[test]
    fn the_inline_sizes_stay_reasonable() {
        use crate::capacity::{AGENT_GRU_PARAMS, RND_MLP_PARAMS};
        use core::mem::size_of;
        let policy = size_of::<AgentPolicy>();
        assert!((4 * AGENT_GRU_PARAMS..4 * AGENT_GRU_PARAMS + 256).contains(&policy), "{policy}");
        assert_eq!(size_of::<AgentMemory>(), 4 * MAX_VICTIMS * MAX_GRU_HIDDEN);
        let env = size_of::<TraitorEnv>();
        let networks = 4 * AGENT_GRU_PARAMS + 2 * 4 * RND_MLP_PARAMS + 2 * size_of::<AgentMemory>();
        assert!((networks..networks + 8 * 1024).contains(&env), "{env}");
        assert!(env < 410 * 1024, "{env}");
    }

    /// The largest snapshot (16 victims with 64-wide hidden states, 3 traitors, 16 enemies,
    /// every value 4 bytes) fits [`TRAITOR_SNAPSHOT_BYTES`].
    #[test]
    fn the_largest_snapshot_fits() {
        use crate::capacity::{AGENT_GRU_PARAMS, MAX_ENEMIES, MAX_TRAITORS};
        use crate::nn::gru::AgentGru;
        extern crate std;
        let scenario = Scenario::new(MAX_VICTIMS, MAX_TRAITORS, MAX_ENEMIES).unwrap();
        let inputs = crate::tmdp::policy::agent_net_input(&scenario, Team::Victims) as u16;
        let count =
            crate::nn::blob::GruShape { inputs, hidden: 64, outputs: scenario.n_actions() as u16 }.param_count();
        assert!(count as usize <= AGENT_GRU_PARAMS);
        let params = std::vec![0.01f32; count as usize];
        let gru = AgentGru::from_parts(inputs, 64, scenario.n_actions() as u16, &params).unwrap();
        let policy = AgentPolicy::Recurrent(gru);
        let mut env = std::boxed::Box::new(
            TraitorEnv::new(scenario, u64::MAX, policy, None, TraitorRewardMode::MinusR, ShapingConfig::default())
                .unwrap(),
        );
        env.step(&[1, 1, 1]).unwrap();
        let mut buf = [0u8; TRAITOR_SNAPSHOT_BYTES];
        let len = env.snapshot(&mut buf).unwrap();
        let mut world = [0u8; MAX_SNAPSHOT_BYTES];
        let world_len = env.world().snapshot(&mut world).unwrap();
        // Header 7, world length 2 + world, generator at most 20, Phi 4, width 1, count 2,
        // 1024 values of 4 bytes.
        assert!(len <= 7 + 2 + world_len + 20 + 4 + 1 + 2 + 4096, "{len}");
        assert!(len >= 7 + 2 + world_len + 4 + 1 + 2 + 4096, "{len}");
        assert!(env.victim_memory().values(MAX_VICTIMS, 64).all(|v| v != 0.0));
    }
}
