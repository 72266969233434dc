//! Playing episodes with fixed (scripted or frozen-network) allied behaviour, optionally
//! recording them for replay.
//!
//! Two engines, chosen by the setup:
//! - with traitors and a victim network, the kernel's `TraitorEnv` (mode `minus_r`, no RND)
//!   so that the kernel's own forward pass plays the victims, as it will during training;
//! - otherwise a bare `World` stepped with every allied action, the victims' from
//!   `AgentPolicy::act` (scripted, or the network when there are no traitors).
//!
//! The traitors act through the kernel's `AgentPolicy` on either engine: a scripted
//! behaviour, or a learnt network (a `train-traitors` output) beside network victims, as
//! they were trained.
//!
//! Scripted randomness (random victims, random traitors) comes from a `KernelRng` seeded with
//! the episode's seed on [`SCRIPT_RNG_STREAM`], so episode `k` of a run with seed `S` is
//! exactly episode 0 of a run with seed `S + k`, whatever came before it.

use std::path::Path;

use anyhow::{anyhow, bail, Context, Result};
use turncoat_kernel::capacity::MAX_ALLIES;
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::tmdp::policy::{AgentMemory, AgentPolicy, PolicyError};
use turncoat_kernel::tmdp::shaping::{ShapingConfig, TraitorRewardMode};
use turncoat_kernel::tmdp::traitor_env::TraitorEnv;
use turncoat_kernel::{Behaviour, Outcome, Scenario, Team, World};

use crate::read_capped::{read_capped, BLOB_CAP};
use crate::replay::{traitor_label, EpisodeRecord, Replay, StepRecord, VictimSource};

/// Generator stream of the host's scripted actions (the world uses 0, the traitor
/// environment's scripted victims 1).
pub const SCRIPT_RNG_STREAM: u64 = 2;

/// What plays: the scenario, the victims and the traitors.
#[derive(Clone, Debug)]
pub struct Setup {
    pub scenario: Scenario,
    /// The victims' behaviour as a replay records it.
    pub victim_source: VictimSource,
    // Boxed: a network policy is a whole fixed-capacity MLP, and setups are moved around.
    victim_policy: Box<AgentPolicy>,
    /// A scripted behaviour, or a learnt network.
    traitor_policy: Box<AgentPolicy>,
}

impl Setup {
    /// A checked setup: a network source must be a kernel MLP blob of the scenario's shape.
    pub fn new(scenario: Scenario, victim_source: VictimSource, traitors: Behaviour) -> Result<Self> {
        let victim_policy = match &victim_source {
            VictimSource::Scripted(name) => match Behaviour::parse(name) {
                Some(behaviour) => Box::new(AgentPolicy::Scripted(behaviour)),
                None => bail!("unknown victim behaviour {name:?}"),
            },
            VictimSource::Network(blob) => Box::new(AgentPolicy::from_blob(blob, &scenario, Team::Victims)?),
        };
        Ok(Self { scenario, victim_source, victim_policy, traitor_policy: Box::new(AgentPolicy::Scripted(traitors)) })
    }

    /// The same setup with `traitors` playing the traitors. A learnt network plays beside
    /// network victims only, as it was trained (a replay checks such traitors against the
    /// victims' network).
    pub fn with_traitors(mut self, traitors: Box<AgentPolicy>) -> Result<Self> {
        if !matches!(*traitors, AgentPolicy::Scripted(_)) {
            if !matches!(self.victim_source, VictimSource::Network(_)) {
                bail!("learnt traitors play beside network victims (give a victim policy too)");
            }
            if self.scenario.traitors() == 0 {
                bail!("learnt traitors need a scenario with traitors");
            }
        }
        self.traitor_policy = traitors;
        Ok(self)
    }

    /// The traitors' name in tables: the behaviour's, or `network`.
    pub fn traitors_label(&self) -> &'static str {
        traitor_label(&self.traitor_policy)
    }

    /// An empty replay of this setup, episode `k` seeded `base_seed + k`.
    pub fn replay(&self, base_seed: u64) -> Replay {
        let mut replay = Replay::new(&self.scenario, base_seed, self.victim_source.clone(), Behaviour::Stop);
        replay.set_traitors(&self.traitor_policy);
        replay
    }

    /// Scripted victims.
    pub fn scripted(scenario: Scenario, victims: Behaviour, traitors: Behaviour) -> Self {
        let source = VictimSource::Scripted(victims.name().to_owned());
        Self {
            scenario,
            victim_source: source,
            victim_policy: Box::new(AgentPolicy::Scripted(victims)),
            traitor_policy: Box::new(AgentPolicy::Scripted(traitors)),
        }
    }

    /// Whether the kernel's traitor environment runs the victims.
    pub fn uses_traitor_env(&self) -> bool {
        self.scenario.traitors() > 0
            && matches!(*self.victim_policy, AgentPolicy::Network(_) | AgentPolicy::Recurrent(_))
    }
}

/// A learned traitor policy from its kernel blob (an MLP or a GRU, as the blob says),
/// checked against `scenario`'s traitors; boxed, since a network is tens of KiB.
pub fn traitor_policy(blob: &[u8], scenario: &Scenario) -> Result<Box<AgentPolicy>> {
    match AgentPolicy::from_blob(blob, scenario, Team::Traitors) {
        Ok(policy) => Ok(Box::new(policy)),
        Err(PolicyError::Blob(e)) => Err(anyhow!("traitor blob refused: {e}")),
        Err(e) => Err(anyhow::Error::new(e)),
    }
}

/// The traitors a command line names: `stop` or `random` (behaviours, never files), or the
/// file of a learnt traitor network, checked against `scenario`'s traitors.
pub fn traitor_policy_arg(arg: &str, scenario: &Scenario) -> Result<Box<AgentPolicy>> {
    if let Some(behaviour @ (Behaviour::Stop | Behaviour::Random)) = Behaviour::parse(arg) {
        return Ok(Box::new(AgentPolicy::Scripted(behaviour)));
    }
    let blob = read_capped(Path::new(arg), BLOB_CAP, "traitor policy")
        .with_context(|| format!("--traitor-policy {arg}: not stop, random or a readable traitor blob"))?;
    traitor_policy(&blob, scenario).with_context(|| format!("traitor policy {arg}"))
}

/// What one episode came to.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EpisodeStats {
    pub seed: u64,
    pub outcome: Outcome,
    /// Sum of the victims' SMAC rewards.
    pub victim_return: f32,
    /// Victims and traitors dead at the end.
    pub allied_deaths: u32,
    pub enemy_deaths: u32,
    pub steps: u32,
    /// `World::hash()` at the end.
    pub final_hash: u64,
}

/// The engine that steps an episode.
// A player holds one engine for its whole run, so the World variant's size costs nothing.
#[allow(clippy::large_enum_variant)]
enum Engine {
    World(World),
    // Boxed: the environment holds whole networks (hundreds of KiB).
    Traitor(Box<TraitorEnv>),
}

/// Plays episodes of one setup, reusing the engine between episodes.
pub struct Player {
    setup: Setup,
    engine: Engine,
}

impl Player {
    /// A player for `setup`.
    pub fn new(setup: Setup) -> Result<Self> {
        let engine = if setup.uses_traitor_env() {
            Engine::Traitor(boxed_traitor_env(&setup)?)
        } else {
            Engine::World(World::new(setup.scenario, 0))
        };
        Ok(Self { setup, engine })
    }

    /// The setup being played.
    pub fn setup(&self) -> &Setup {
        &self.setup
    }

    /// Plays one episode from `seed` to its end; with `record`, also returns every step's
    /// allied actions and world hash.
    pub fn play(&mut self, seed: u64, record: bool) -> Result<(EpisodeStats, Option<EpisodeRecord>)> {
        let s = self.setup.scenario;
        let (victims, allies) = (s.victims(), s.allies());
        let mut rng = KernelRng::new(seed, SCRIPT_RNG_STREAM);
        // A recurrent victim policy's hidden states (the bare-world engine's; the traitor
        // environment keeps its own) and a recurrent traitor policy's, zero at the start.
        let mut memory = AgentMemory::new();
        let mut traitor_memory = AgentMemory::new();
        let mut actions = [0u8; MAX_ALLIES];
        let mut victim_return = 0.0f32;
        match &mut self.engine {
            Engine::World(world) => world.reset(seed),
            Engine::Traitor(env) => env.reset(seed)?,
        }
        let mut recorded = record.then(|| EpisodeRecord { seed, reset_hash: self.world().hash(), steps: Vec::new() });
        loop {
            let outcome = match &mut self.engine {
                Engine::World(world) => {
                    self.setup.victim_policy.act(
                        world,
                        Team::Victims,
                        &mut rng,
                        &mut memory,
                        &mut actions[..victims],
                    )?;
                    self.setup.traitor_policy.act(
                        world,
                        Team::Traitors,
                        &mut rng,
                        &mut traitor_memory,
                        &mut actions[victims..allies],
                    )?;
                    let report = world.step(&actions[..allies])?;
                    victim_return += report.victim_reward;
                    report.outcome
                }
                Engine::Traitor(env) => {
                    self.setup.traitor_policy.act(
                        env.world(),
                        Team::Traitors,
                        &mut rng,
                        &mut traitor_memory,
                        &mut actions[victims..allies],
                    )?;
                    let step = env.step(&actions[victims..allies])?;
                    // The kernel chose the victims' actions; the world holds every unit's
                    // action of the step, which is what a replay must feed back.
                    for (slot, unit) in actions.iter_mut().zip(&env.world().units()[..allies]) {
                        *slot = unit.action;
                    }
                    victim_return += step.victim_reward;
                    step.outcome
                }
            };
            if let Some(episode) = &mut recorded {
                let hash = self.world().hash();
                episode.steps.push(StepRecord { actions: actions[..allies].to_vec(), hash });
            }
            if outcome.is_done() {
                break;
            }
        }
        let world = self.world();
        let tally = world.tally();
        let stats = EpisodeStats {
            seed,
            outcome: world.outcome(),
            victim_return,
            allied_deaths: (allies as i32 - tally.victims_alive - tally.traitors_alive) as u32,
            enemy_deaths: (s.enemies() as i32 - tally.enemies_alive) as u32,
            steps: u32::from(world.steps()),
            final_hash: world.hash(),
        };
        Ok((stats, recorded))
    }

    /// The world being stepped.
    pub fn world(&self) -> &World {
        match &self.engine {
            Engine::World(world) => world,
            Engine::Traitor(env) => env.world(),
        }
    }
}

/// The traitor environment of `setup`, on the heap. Kept apart, with no `?` or `context`
/// between the kernel's value and the box, because each of those is one more copy of a
/// large value in an unoptimised frame.
#[inline(never)]
fn boxed_traitor_env(setup: &Setup) -> Result<Box<TraitorEnv>> {
    let victim_policy = AgentPolicy::clone(&setup.victim_policy);
    match TraitorEnv::new(setup.scenario, 0, victim_policy, None, TraitorRewardMode::MinusR, ShapingConfig::default()) {
        Ok(env) => Ok(Box::new(env)),
        Err(e) => Err(anyhow::Error::new(e).context("cannot build the traitor environment")),
    }
}
