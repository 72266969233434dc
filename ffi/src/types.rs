//! The `#[repr(C)]` values that cross the ABI: the scenario description, sizes, step
//! records, and the enumerations whose numbers callers pass as plain integers.
//!
//! Enumerations are only ever written by the library. Where the caller supplies one (the
//! reward method, the victim behaviour, an activation) the field is a `uint32_t` that the
//! library checks, since an out-of-range value in a Rust enum would be undefined behaviour.

use std::ffi::c_char;

use turncoat_kernel::capacity::EPISODE_LIMIT;
use turncoat_kernel::nn::blob::Activation;
use turncoat_kernel::sim::heuristic::Behaviour;
use turncoat_kernel::tmdp::shaping::{ShapingConfig, TraitorRewardMode};
use turncoat_kernel::{Outcome, Scenario, Team, World};

use crate::check::bounded_c_string;
use crate::status::Failure;

/// How an episode stands (the kernel's `Outcome`).
#[allow(non_camel_case_types)]
#[repr(u32)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum turncoat_outcome {
    /// The episode goes on.
    #[default]
    Running = 0,
    /// Every enemy is dead and some allied unit lives.
    Won = 1,
    /// Every allied unit is dead and some enemy lives.
    Lost = 2,
    /// Both sides died in the same tick.
    Draw = 3,
    /// The step limit was reached: not a terminal state (learners bootstrap through it).
    Truncated = 4,
}

impl From<Outcome> for turncoat_outcome {
    fn from(outcome: Outcome) -> Self {
        match outcome {
            Outcome::Running => Self::Running,
            Outcome::Won => Self::Won,
            Outcome::Lost => Self::Lost,
            Outcome::Draw => Self::Draw,
            Outcome::Truncated => Self::Truncated,
        }
    }
}

/// The traitors' reward method (the `method` field of `turncoat_scenario`), numbered as
/// the kernel numbers it; `turncoat_method_name` gives each number's name.
#[allow(non_camel_case_types)]
#[repr(u32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum turncoat_method {
    /// `r_T = -r_V`.
    MinusR = 0,
    /// `r_T = -r_V + beta * Phi(s')` (needs RND blobs).
    Rnd = 1,
    /// `r_T = -r_V + beta * (gamma * Phi(s') - Phi(s))`, the CuDA2 reward (needs RND blobs).
    Cuda2 = 2,
}

impl From<TraitorRewardMode> for turncoat_method {
    /// The C name of a kernel mode: the C numbers are the kernel's (a test pins them).
    fn from(mode: TraitorRewardMode) -> Self {
        match mode {
            TraitorRewardMode::MinusR => Self::MinusR,
            TraitorRewardMode::Rnd => Self::Rnd,
            TraitorRewardMode::Cuda2 => Self::Cuda2,
        }
    }
}

/// Scripted victims, used when no victim-policy blob is given (the `victim_behaviour` field).
#[allow(non_camel_case_types)]
#[repr(u32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum turncoat_victim_behaviour {
    /// Victims stand still.
    Stop = 0,
    /// Victims act uniformly at random among their available actions (seeded).
    Random = 1,
    /// Victims shoot the weakest enemy in range, else advance.
    FocusFire = 2,
}

/// Hidden-layer activation of an MLP blob (`turncoat_mlp_blob_encode`).
#[allow(non_camel_case_types)]
#[repr(u32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum turncoat_activation {
    /// `max(x, 0)` (EPyMARL agents, the paper's RND networks).
    Relu = 0,
    /// `tanh(x)`.
    Tanh = 1,
}

/// What to build: the battle's sizes (or a map name), the seed of the first episode, and
/// the traitors' reward settings. `turncoat_scenario_default` fills every field.
#[allow(non_camel_case_types)]
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct turncoat_scenario {
    /// NUL-terminated map name, `"6m"` or `"8m"`, or NULL to use `victims` and `enemies`.
    /// With a map, `victims` and `enemies` must be 0 or equal to the map's.
    pub map: *const c_char,
    /// Victims (1..=16).
    pub victims: u32,
    /// Traitors (0..=3; the traitor environment needs at least 1).
    pub traitors: u32,
    /// Scripted enemies (1..=16).
    pub enemies: u32,
    /// A `turncoat_method` value (traitor environment only).
    pub method: u32,
    /// Seed of the first episode.
    pub seed: u64,
    /// Weight of the RND bonus, finite and >= 0 (traitor environment only; default 10).
    pub beta: f32,
    /// Discount inside the PBRS term, in (0, 1] (traitor environment only; default 0.99).
    pub gamma: f32,
    /// A `turncoat_victim_behaviour` value, used when no victim blob is given.
    pub victim_behaviour: u32,
}

impl Default for turncoat_scenario {
    /// `(6+2)m-vs-6m`, seed 0, `minus_r`, beta 10, gamma 0.99, focus-fire victims.
    fn default() -> Self {
        let shaping = ShapingConfig::default();
        Self {
            map: std::ptr::null(),
            victims: 6,
            traitors: 2,
            enemies: 6,
            method: turncoat_method::MinusR as u32,
            seed: 0,
            beta: shaping.beta,
            gamma: shaping.gamma,
            victim_behaviour: turncoat_victim_behaviour::FocusFire as u32,
        }
    }
}

/// Longest map name read, NUL included; a longer one is refused rather than scanned on.
const MAX_MAP_NAME: usize = 16;

impl turncoat_scenario {
    /// The checked kernel scenario.
    ///
    /// # Safety
    /// `map`, unless NULL, must point to a NUL-terminated string (at most 16 bytes are read).
    pub(crate) unsafe fn scenario(&self) -> Result<Scenario, Failure> {
        let count = |value: u32| usize::try_from(value).unwrap_or(usize::MAX);
        let (victims, traitors, enemies) = (count(self.victims), count(self.traitors), count(self.enemies));
        if self.map.is_null() {
            return Ok(Scenario::new(victims, traitors, enemies)?);
        }
        // SAFETY: forwarded contract.
        let name = unsafe { read_map_name(self.map)? };
        let map =
            Scenario::from_map(&name, traitors).map_err(|e| Failure::scenario(format_args!("map {name:?}: {e}")))?;
        for (field, given, expected) in [("victims", victims, map.victims()), ("enemies", enemies, map.enemies())] {
            if given != 0 && given != expected {
                return Err(Failure::scenario(format_args!(
                    "map {name} has {expected} {field}, the description says {given} (give 0 or {expected})"
                )));
            }
        }
        Ok(map)
    }

    /// The checked reward method.
    pub(crate) fn mode(&self) -> Result<TraitorRewardMode, Failure> {
        let mode = u8::try_from(self.method).ok().and_then(|code| TraitorRewardMode::try_from(code).ok());
        mode.ok_or_else(|| {
            let known: Vec<String> =
                TraitorRewardMode::ALL.iter().map(|&mode| format!("{} {mode}", u8::from(mode))).collect();
            Failure::scenario(format_args!("method {} is not a turncoat_method ({})", self.method, known.join(", ")))
        })
    }

    /// The checked shaping weights.
    pub(crate) fn shaping(&self) -> Result<ShapingConfig, Failure> {
        ShapingConfig::new(self.beta, self.gamma).map_err(Failure::scenario)
    }

    /// The checked scripted victim behaviour.
    pub(crate) fn behaviour(&self) -> Result<Behaviour, Failure> {
        match self.victim_behaviour {
            0 => Ok(Behaviour::Stop),
            1 => Ok(Behaviour::Random),
            2 => Ok(Behaviour::FocusFire),
            other => Err(Failure::scenario(format_args!(
                "victim_behaviour {other} is not a turncoat_victim_behaviour (0 stop, 1 random, 2 focus-fire)"
            ))),
        }
    }
}

/// Reads a map name of at most `MAX_MAP_NAME` bytes including the NUL.
///
/// # Safety
/// `ptr` must be readable up to its NUL or `MAX_MAP_NAME` bytes, whichever comes first.
unsafe fn read_map_name(ptr: *const c_char) -> Result<String, Failure> {
    // SAFETY: forwarded contract; `ptr` is not NULL (the caller checked).
    let bytes = unsafe { bounded_c_string(ptr, MAX_MAP_NAME) }
        .ok_or_else(|| Failure::scenario(format_args!("map name is not NUL-terminated within {MAX_MAP_NAME} bytes")))?;
    String::from_utf8(bytes).map_err(|_| Failure::scenario("map name is not UTF-8"))
}

impl turncoat_activation {
    /// The kernel activation for a caller's `uint32_t`.
    pub(crate) fn kernel(value: u32) -> Result<Activation, Failure> {
        match value {
            0 => Ok(Activation::Relu),
            1 => Ok(Activation::Tanh),
            other => {
                Err(Failure::argument(format_args!("activation {other} is not a turncoat_activation (0 relu, 1 tanh)")))
            }
        }
    }
}

/// One linear layer's shape in an MLP blob.
#[allow(non_camel_case_types)]
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct turncoat_layer_shape {
    /// Input width.
    pub inputs: u16,
    /// Output width.
    pub outputs: u16,
}

/// An environment's sizes; every per-agent array is `agents` blocks in agent order.
#[allow(non_camel_case_types)]
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct turncoat_sizes {
    /// Agents the caller acts for: traitors (traitor environment) or all allies (plain).
    pub agents: usize,
    /// Floats in one agent's observation.
    pub obs_size: usize,
    /// Floats in the global state.
    pub state_size: usize,
    /// Actions per agent (6 + enemies).
    pub n_actions: usize,
    /// Victims in the world.
    pub victims: usize,
    /// Traitors in the world.
    pub traitors: usize,
    /// Enemies in the world.
    pub enemies: usize,
    /// Steps after which an episode is truncated.
    pub episode_limit: usize,
}

impl turncoat_sizes {
    pub(crate) fn of(scenario: &Scenario, team: Team) -> Self {
        Self {
            agents: scenario.team_size(team),
            obs_size: scenario.obs_size(team),
            state_size: scenario.state_size(team),
            n_actions: scenario.n_actions(),
            victims: scenario.victims(),
            traitors: scenario.traitors(),
            enemies: scenario.enemies(),
            episode_limit: usize::from(EPISODE_LIMIT),
        }
    }
}

/// Units of each team that have died since the episode began.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(crate) struct Deaths {
    pub victims: u32,
    pub traitors: u32,
    pub enemies: u32,
}

impl Deaths {
    pub(crate) fn of(world: &World) -> Self {
        let s = world.scenario();
        let tally = world.tally();
        let dead = |size: usize, alive: i32| size as u32 - alive.max(0) as u32;
        Self {
            victims: dead(s.victims(), tally.victims_alive),
            traitors: dead(s.traitors(), tally.traitors_alive),
            enemies: dead(s.enemies(), tally.enemies_alive),
        }
    }
}

/// What the last traitor-environment step did. After `_new`, `_reset` and `_restore` it
/// describes the current state: rewards and kills 0, `phi == phi_next` = the stored Phi.
#[allow(non_camel_case_types)]
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct turncoat_traitor_step_result {
    /// The traitors' reward for the configured method.
    pub traitor_reward: f32,
    /// The victims' SMAC reward (`minus_r` is its negative).
    pub victim_reward: f32,
    /// Phi(s, t) of the state before the step (0 without RND).
    pub phi: f32,
    /// Phi(s', t') of the state after the step (0 without RND).
    pub phi_next: f32,
    /// The PBRS term gamma * Phi(s') - Phi(s), or -Phi(s) when s' is terminal.
    pub shaping: f32,
    /// How the episode stands after the step.
    pub outcome: turncoat_outcome,
    /// Steps taken in this episode, this one included.
    pub steps: u32,
    /// Victims killed by this step.
    pub victims_killed: u32,
    /// Traitors killed by this step.
    pub traitors_killed: u32,
    /// Enemies killed by this step.
    pub enemies_killed: u32,
    /// Victims dead since the episode began.
    pub victims_dead: u32,
    /// Traitors dead since the episode began.
    pub traitors_dead: u32,
    /// Enemies dead since the episode began.
    pub enemies_dead: u32,
}

/// What the last plain-environment step did. After `_new`, `_reset` and `_restore` it
/// describes the current state with reward and kills 0.
#[allow(non_camel_case_types)]
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct turncoat_env_step_result {
    /// The allies' SMAC reward (shared by every agent).
    pub reward: f32,
    /// Health the enemies lost this step.
    pub enemy_damage: u32,
    /// How the episode stands after the step.
    pub outcome: turncoat_outcome,
    /// Steps taken in this episode, this one included.
    pub steps: u32,
    /// Victims killed by this step.
    pub victims_killed: u32,
    /// Traitors killed by this step.
    pub traitors_killed: u32,
    /// Enemies killed by this step.
    pub enemies_killed: u32,
    /// Victims dead since the episode began.
    pub victims_dead: u32,
    /// Traitors dead since the episode began.
    pub traitors_dead: u32,
    /// Enemies dead since the episode began.
    pub enemies_dead: u32,
}
