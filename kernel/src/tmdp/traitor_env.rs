//! The Traitor MDP (the paper's Definition 1) as an environment: the caller acts for the
//! traitors only; the kernel runs the frozen victim policy, steps the world and returns the
//! traitors' reward for the chosen method (`minus_r`, `rnd` or `cuda2`).
//!
//! Potentials follow dynamic PBRS: `Phi(s, t)` is the value computed when `s` was reached,
//! with the predictor of that time, and is carried to the next step; so a predictor refreshed
//! between steps changes `Phi(s', t')` but never the stored `Phi(s, t)`, and the shaped
//! return of a terminal episode telescopes to `-beta * Phi(s_0)`.

use core::fmt;

use serde::{Deserialize, Serialize};

use crate::action::{check_agent, SliceError, StepError};
use crate::capacity::{MAX_ALLIES, MAX_SNAPSHOT_BYTES, MAX_VICTIMS};
use crate::mlp::ForwardScratch;
use crate::rnd::{Rnd, RndError, VictimPosition};
use crate::rng::KernelRng;
use crate::scenario::{Scenario, Team};
use crate::shaping::{pbrs_bonus, traitor_reward, ShapingConfig, TraitorRewardMode};
use crate::snapshot::{fnv1a64, SnapshotError};
use crate::victim_policy::{PolicyError, VictimPolicy};
use crate::world::{Outcome, World};

/// Generator stream of the scripted victims' randomness (the world uses stream 0).
const VICTIM_RNG_STREAM: u64 = 1;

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
    Snapshot(SnapshotError),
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
            Self::Snapshot(e) => write!(f, "{e}"),
        }
    }
}

impl core::error::Error for TraitorEnvError {}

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

/// The traitors' environment: world, frozen victim policy and RND potential.
#[derive(Clone, Debug)]
pub struct TraitorEnv {
    dynamics: Dynamics,
    victim_policy: VictimPolicy,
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
        victim_policy: VictimPolicy,
        rnd: Option<Rnd>,
        mode: TraitorRewardMode,
        shaping: ShapingConfig,
    ) -> Result<Self, TraitorEnvError> {
        if scenario.traitors() == 0 {
            return Err(TraitorEnvError::NoTraitors);
        }
        victim_policy.check(&scenario).map_err(TraitorEnvError::Policy)?;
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
            victim_policy,
            rnd,
            mode,
            shaping,
            scratch: ForwardScratch::new(),
        };
        env.reset(seed)?;
        Ok(env)
    }

    /// Starts a new episode from `seed`.
    pub fn reset(&mut self, seed: u64) -> Result<(), TraitorEnvError> {
        self.dynamics.world.reset(seed);
        self.dynamics.victim_rng = KernelRng::new(seed, VICTIM_RNG_STREAM);
        self.dynamics.phi = self.potential()?;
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
        self.victim_policy
            .act_with_scratch(&mut self.scratch, world, &mut victim_rng, &mut actions[..s.victims()])
            .map_err(TraitorEnvError::Policy)?;
        actions[s.victims()..s.allies()].copy_from_slice(traitor_actions);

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
        let phi = self.dynamics.phi;
        let terminal = report.outcome.is_terminal();
        self.dynamics.phi = phi_next;
        Ok(TraitorStep {
            traitor_reward: traitor_reward(self.mode, report.victim_reward, phi, phi_next, terminal, self.shaping),
            victim_reward: report.victim_reward,
            phi,
            phi_next,
            shaping: pbrs_bonus(phi, phi_next, terminal, self.shaping.gamma),
            outcome: report.outcome,
            victims_killed: report.victims_killed,
            traitors_killed: report.traitors_killed,
            enemies_killed: report.enemies_killed,
        })
    }

    /// Replaces the RND predictor (the host keeps training it). `Phi(s, t)` of the current
    /// state is kept, as dynamic PBRS requires.
    pub fn replace_predictor(&mut self, blob: &[u8]) -> Result<(), TraitorEnvError> {
        let rnd = self.rnd.as_mut().ok_or(TraitorEnvError::MissingRnd)?;
        rnd.replace_predictor(blob).map_err(TraitorEnvError::Rnd)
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
    pub fn victim_policy(&self) -> &VictimPolicy {
        &self.victim_policy
    }
    /// `Phi(s_t, t)` of the current state.
    pub fn phi(&self) -> f32 {
        self.dynamics.phi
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

    /// Snapshot of the dynamic state (world, scripted-victim generator, current potential).
    pub fn snapshot(&self, out: &mut [u8]) -> Result<usize, SnapshotError> {
        let mut world = [0u8; MAX_SNAPSHOT_BYTES];
        let len = self.dynamics.world.snapshot(&mut world)?;
        let tail = (&self.dynamics.victim_rng, self.dynamics.phi.to_bits());
        let head = postcard::to_slice(&&world[..len], out).map_err(|_| SnapshotError::BufferTooSmall)?.len();
        let rest = postcard::to_slice(&tail, &mut out[head..]).map_err(|_| SnapshotError::BufferTooSmall)?.len();
        Ok(head + rest)
    }

    /// FNV-1a of the snapshot.
    pub fn hash(&self) -> u64 {
        let mut buf = [0u8; TRAITOR_SNAPSHOT_BYTES];
        let len = self.snapshot(&mut buf).unwrap_or(0);
        fnv1a64(&buf[..len])
    }

    /// Restores a snapshot taken from an environment of the same scenario; on error the
    /// environment is unchanged.
    pub fn restore(&mut self, bytes: &[u8]) -> Result<(), TraitorEnvError> {
        let bad = |e| TraitorEnvError::Snapshot(e);
        let (world_bytes, rest) =
            postcard::take_from_bytes::<&[u8]>(bytes).map_err(|_| bad(SnapshotError::Malformed))?;
        let world = World::from_snapshot(world_bytes).map_err(bad)?;
        let ((victim_rng, phi_bits), rest) =
            postcard::take_from_bytes::<(KernelRng, u32)>(rest).map_err(|_| bad(SnapshotError::Malformed))?;
        if !rest.is_empty() {
            return Err(bad(SnapshotError::TrailingBytes));
        }
        let phi = f32::from_bits(phi_bits);
        if world.scenario() != self.scenario() || !phi.is_finite() {
            return Err(bad(SnapshotError::Inconsistent));
        }
        self.dynamics = Dynamics { world, victim_rng, phi };
        Ok(())
    }
}

/// Most bytes of a traitor-environment snapshot.
pub const TRAITOR_SNAPSHOT_BYTES: usize = MAX_SNAPSHOT_BYTES + 32;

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
    use crate::heuristic::Behaviour;

    /// A fresh `Scenario::new(2, 1, 2)` traitor env from seed 7 (scripted focus-fire victims,
    /// `minus_r`, no RND module).
    fn small_env() -> TraitorEnv {
        let scenario = Scenario::new(2, 1, 2).unwrap();
        let policy = VictimPolicy::Scripted(Behaviour::FocusFire);
        TraitorEnv::new(scenario, 7, policy, None, TraitorRewardMode::MinusR, ShapingConfig::default()).unwrap()
    }

    /// The traitor-env snapshot of [`small_env`], byte for byte.
    ///
    /// Written by this kernel's own encoder (the commit that added this test) and checked by
    /// hand against docs/DESIGN.md section 9: the world snapshot as a postcard byte string
    /// (its length 81 as a varint, then the 81 bytes that `sim/snapshot.rs` pins for the same
    /// world), the scripted victims' generator (state, then increment 3: stream 1), and the
    /// stored `Phi` bits as a `u32` varint (0: no RND module). This format has no magic or
    /// version of its own; a change to any of these bytes is a change of the format.
    #[test]
    fn a_small_traitor_env_snapshot_has_the_pinned_bytes() {
        #[rustfmt::skip]
        const PINNED: [u8; 93] = [
            81,                                                     // world snapshot length
            b'T', b'C', b'W', b'S', 2, 2, 1, 2, 5,                  // world: header, scenario, units
            186, 228, 73, 162, 204, 121, 90, 0, 0, 0, 0,
            212, 198, 72, 202, 147, 129, 1, 90, 0, 0, 0, 0,
            228, 166, 73, 242, 144, 133, 1, 90, 0, 0, 0, 0,
            208, 220, 183, 1, 164, 234, 124, 90, 0, 0, 0, 0,
            168, 214, 182, 1, 216, 188, 131, 1, 90, 0, 0, 0, 0,
            247, 136, 242, 142, 252, 172, 152, 171, 82, 1, 0, 0,    // world: generator, steps, outcome
            197, 239, 219, 238, 207, 184, 226, 153, 115, 3,         // victims' generator, increment 3
            0,                                                      // Phi bits
        ];
        let env = small_env();
        let mut buf = [0u8; TRAITOR_SNAPSHOT_BYTES];
        let len = env.snapshot(&mut buf).unwrap();
        assert_eq!(&buf[..len], &PINNED[..]);
        let mut world = [0u8; MAX_SNAPSHOT_BYTES];
        let world_len = env.world().snapshot(&mut world).unwrap();
        assert_eq!((usize::from(PINNED[0]), &PINNED[1..82]), (world_len, &world[..world_len]));
        assert_eq!(fnv1a64(&PINNED), 0xae72_2839_469f_8b1c);
        assert_eq!(env.hash(), 0xae72_2839_469f_8b1c);
        let mut back = small_env();
        back.dynamics.phi = 1.0;
        back.restore(&PINNED).unwrap();
        assert_eq!(back.dynamics, env.dynamics);
    }

    /// A stored `Phi` of 0.5 is its bits 0x3f00_0000 as a varint, the snapshot's last 5 bytes.
    #[test]
    fn the_stored_potential_is_its_bits_as_a_varint() {
        let mut env = small_env();
        env.dynamics.phi = 0.5;
        let mut buf = [0u8; TRAITOR_SNAPSHOT_BYTES];
        let len = env.snapshot(&mut buf).unwrap();
        assert_eq!(len, 93 - 1 + 5);
        assert_eq!(&buf[len - 5..len], &[0x80, 0x80, 0x80, 0xf8, 0x03]);
        let mut back = small_env();
        back.restore(&buf[..len]).unwrap();
        assert_eq!(back.phi(), 0.5);
    }
}
