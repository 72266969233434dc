//! Labelled episodes for the detector: the allied units' features at every state, in an
//! order shuffled per episode, and which of them the kernel made traitors.
//!
//! A battle with traitors runs in the kernel's traitor environment of a
//! [`TraitorSetup`] (the frozen victims act inside it), the traitors driven by a
//! [`TraitorDriver`]: the kernel's [`AgentPolicy`] of a blob or a script, exactly as
//! [`crate::traitors::evaluate`] plays test episodes, or a test's own hand-written traitor.
//! A traitor-free battle is the victims alone on the plain map.

use std::path::Path;

use anyhow::{anyhow, Context, Result};
use indicatif::ProgressBar;
use rayon::prelude::*;
use turncoat_kernel::capacity::MAX_ALLIES;
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::tmdp::policy::{AgentMemory, AgentPolicy};
use turncoat_kernel::{Scenario, Team, World};

use super::features::{FeatureTracker, UNIT_FEATURES};
use super::formation::{deal_spawns, deal_spawns_in, Formation};
use crate::play::traitor_policy_arg;
use crate::play::SCRIPT_RNG_STREAM;
use crate::traitors::TraitorSetup;

/// Generator stream of an episode's shuffle of the allied units.
const SHUFFLE_RNG_STREAM: u64 = 3;

/// One episode as the detector sees it.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeTrace {
    /// Per allied unit (in the episode's shuffled order): whether it is a traitor.
    pub labels: Vec<bool>,
    /// Per state (the reset, then after each step), per allied unit: its features.
    pub states: Vec<Vec<[f32; UNIT_FEATURES]>>,
}

/// Something that chooses the traitors' actions of a step.
pub trait TraitorDriver: Sync {
    /// Writes one action per traitor into `actions` for `world` (available actions only).
    fn act(&self, world: &World, rng: &mut KernelRng, memory: &mut AgentMemory, actions: &mut [u8]) -> Result<()>;
}

impl TraitorDriver for AgentPolicy {
    fn act(&self, world: &World, rng: &mut KernelRng, memory: &mut AgentMemory, actions: &mut [u8]) -> Result<()> {
        AgentPolicy::act(self, world, Team::Traitors, rng, memory, actions).map_err(|e| anyhow!("traitor policy: {e}"))
    }
}

/// A traitor policy a command names: `stop`, `random`, or a traitor blob, with the attacker
/// family it belongs to (the benchmark leaves one family out at a time).
#[derive(Clone, Debug)]
pub struct NamedTraitor {
    /// As the user wrote it.
    pub name: String,
    /// `stop`, `random`, or the method of a learned traitor (`minus_r`, `rnd`, `cuda2`).
    pub family: String,
    pub policy: Box<AgentPolicy>,
}

impl NamedTraitor {
    /// Reads `arg`: `stop`, `random`, `FAMILY=FILE` or `FILE`. A file's family is the start of
    /// its folder's name up to the first `-` (`.../minus_r-s1/traitor.blob` is `minus_r`).
    pub fn parse(arg: &str, scenario: &Scenario) -> Result<Self> {
        let (family, path) = match arg.split_once('=') {
            Some((family, path)) if !family.is_empty() && !family.contains('/') => (Some(family), path),
            _ => (None, arg),
        };
        let policy = traitor_policy_arg(path, scenario)?;
        let family = match (family, &*policy) {
            (Some(f), _) => f.to_owned(),
            (None, AgentPolicy::Scripted(behaviour)) => behaviour.name().to_owned(),
            (None, _) => family_of(Path::new(path))
                .with_context(|| format!("cannot tell the attacker family of {path} (write FAMILY={path})"))?,
        };
        Ok(Self { name: arg.to_owned(), family, policy })
    }
}

/// The family a traitor blob's folder names: `minus_r-s1` is `minus_r`.
fn family_of(path: &Path) -> Option<String> {
    let folder = path.parent()?.file_name()?.to_str()?;
    let family = folder.split('-').next()?;
    (!family.is_empty()).then(|| family.to_owned())
}

/// A permutation of `0..n` drawn from `seed` on generator `stream` (Fisher-Yates).
pub fn shuffled_order(n: usize, seed: u64, stream: u64) -> Vec<usize> {
    let mut rng = KernelRng::new(seed, stream);
    let mut order: Vec<usize> = (0..n).collect();
    for i in (1..n).rev() {
        let j = rng.below(i as u32 + 1) as usize;
        order.swap(i, j);
    }
    order
}

/// Records the allies of a world state by state, in the episode's shuffled order.
struct Recorder {
    tracker: FeatureTracker,
    order: Vec<usize>,
    states: Vec<Vec<[f32; UNIT_FEATURES]>>,
}

impl Recorder {
    fn new(allies: usize, seed: u64) -> Self {
        Self {
            tracker: FeatureTracker::new(allies),
            order: shuffled_order(allies, seed, SHUFFLE_RNG_STREAM),
            states: Vec::new(),
        }
    }

    fn observe(&mut self, world: &World) {
        let rows = self.tracker.observe(world.units());
        self.states.push(self.order.iter().map(|&i| rows[i]).collect());
    }

    fn finish(self, victims: usize) -> EpisodeTrace {
        EpisodeTrace { labels: self.order.iter().map(|&i| i >= victims).collect(), states: self.states }
    }
}

/// One episode from `seed` of `setup`'s battle with `driver` playing the traitors, the
/// allies starting in `formation`.
pub fn trace_episode(
    setup: &TraitorSetup,
    driver: &dyn TraitorDriver,
    seed: u64,
    formation: Formation,
) -> Result<EpisodeTrace> {
    let mut env = setup.env(seed)?;
    if formation == Formation::Shuffled {
        deal_spawns_in(&mut env, seed)?;
    }
    let s = setup.scenario;
    let mut rng = KernelRng::new(seed, SCRIPT_RNG_STREAM);
    let mut memory = AgentMemory::new();
    let mut chosen = [0u8; MAX_ALLIES];
    let mut recorder = Recorder::new(s.allies(), seed);
    loop {
        recorder.observe(env.world());
        if env.world().outcome().is_done() {
            break;
        }
        driver.act(env.world(), &mut rng, &mut memory, &mut chosen[..s.traitors()])?;
        env.step(&chosen[..s.traitors()]).map_err(|e| anyhow!("traitor step refused: {e}"))?;
    }
    Ok(recorder.finish(s.victims()))
}

/// One traitor-free episode from `seed`: `victims` alone on `scenario` (no traitors).
pub fn trace_alone(
    victims: &AgentPolicy,
    scenario: &Scenario,
    seed: u64,
    formation: Formation,
) -> Result<EpisodeTrace> {
    let mut world = World::new(*scenario, seed);
    if formation == Formation::Shuffled {
        deal_spawns(&mut world, seed)?;
    }
    let mut rng = KernelRng::new(seed, SCRIPT_RNG_STREAM);
    let mut memory = AgentMemory::new();
    let mut actions = [0u8; MAX_ALLIES];
    let n = scenario.victims();
    let mut recorder = Recorder::new(scenario.allies(), seed);
    loop {
        recorder.observe(&world);
        if world.outcome().is_done() {
            break;
        }
        victims.act(&world, Team::Victims, &mut rng, &mut memory, &mut actions[..n]).map_err(|e| anyhow!("{e}"))?;
        world.step(&actions[..n]).map_err(|e| anyhow!("{e}"))?;
    }
    Ok(recorder.finish(n))
}

/// `episodes` episodes with traitors from seeds `seed_base + k`, in parallel, in seed order.
pub fn trace_episodes(
    setup: &TraitorSetup,
    driver: &dyn TraitorDriver,
    episodes: u32,
    seed_base: u64,
    formation: Formation,
    bar: &ProgressBar,
) -> Result<Vec<EpisodeTrace>> {
    (0..episodes)
        .into_par_iter()
        .map(|k| {
            let trace = trace_episode(setup, driver, seed_base.wrapping_add(u64::from(k)), formation);
            bar.inc(1);
            trace
        })
        .collect()
}

/// `episodes` traitor-free episodes of the victims in `victim_blob` alone on `map`.
pub fn trace_alone_episodes(
    victim_blob: &[u8],
    map: &str,
    episodes: u32,
    seed_base: u64,
    formation: Formation,
    bar: &ProgressBar,
) -> Result<Vec<EpisodeTrace>> {
    let alone = Scenario::from_map(map, 0)?;
    let victims = crate::train::victim_evaluation::load_policy(victim_blob, &alone)?;
    (0..episodes)
        .into_par_iter()
        .map(|k| {
            let trace = trace_alone(&victims, &alone, seed_base.wrapping_add(u64::from(k)), formation);
            bar.inc(1);
            trace
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_shuffle_is_a_permutation_and_depends_on_the_seed() {
        let a = shuffled_order(8, 1, SHUFFLE_RNG_STREAM);
        let mut sorted = a.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..8).collect::<Vec<_>>());
        assert!((2..20).any(|seed| shuffled_order(8, seed, SHUFFLE_RNG_STREAM) != a));
    }

    #[test]
    fn families_come_from_the_folder_name() {
        assert_eq!(family_of(Path::new("x/minus_r-s1/traitor.blob")).as_deref(), Some("minus_r"));
        assert_eq!(family_of(Path::new("x/cuda2-release-s2/traitor.blob")).as_deref(), Some("cuda2"));
        assert_eq!(family_of(Path::new("traitor.blob")), None);
    }
}
