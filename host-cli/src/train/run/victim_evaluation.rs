//! Greedy test episodes through the kernel's own victim forward pass.
//!
//! Evaluation runs the exported blob exactly as `turncoat play --victim-policy` and the
//! traitor environment will, so a reported win rate is the win rate of the file on disk.
//! Test episodes use their own fixed seeds, so evaluations at different times (and of
//! different runs) face the same battles. Episodes are independent and spread over rayon.

use anyhow::{anyhow, Result};
use rayon::prelude::*;
use turncoat_kernel::capacity::MAX_ALLIES;
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::tmdp::policy::{AgentMemory, AgentPolicy};
use turncoat_kernel::{Outcome, Scenario, Team, World};

/// Seed of test episode `k` is this plus `k` (far from the training seeds).
pub const TEST_SEED_BASE: u64 = 1 << 48;

/// What a set of test episodes came to.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EvalReport {
    pub episodes: u32,
    pub win_rate: f64,
    pub mean_return: f64,
    pub mean_allied_deaths: f64,
    pub mean_steps: f64,
}

/// Loads a victim blob for `scenario`, on the heap.
pub fn load_policy(blob: &[u8], scenario: &Scenario) -> Result<Box<AgentPolicy>> {
    match AgentPolicy::from_blob(blob, scenario, Team::Victims) {
        Ok(policy) => Ok(Box::new(policy)),
        Err(e) => Err(anyhow!("victim blob refused: {e}")),
    }
}

/// Plays `episodes` greedy test episodes of `policy` on `scenario` (victims only).
pub fn evaluate(policy: &AgentPolicy, scenario: &Scenario, episodes: u32) -> Result<EvalReport> {
    let results: Vec<(Outcome, f32, u32, u16)> = (0..episodes)
        .into_par_iter()
        .map(|k| play_greedy(policy, scenario, TEST_SEED_BASE + u64::from(k)))
        .collect::<Result<_>>()?;
    let n = f64::from(episodes.max(1));
    Ok(EvalReport {
        episodes,
        win_rate: results.iter().filter(|r| r.0 == Outcome::Won).count() as f64 / n,
        mean_return: results.iter().map(|r| f64::from(r.1)).sum::<f64>() / n,
        mean_allied_deaths: results.iter().map(|r| f64::from(r.2)).sum::<f64>() / n,
        mean_steps: results.iter().map(|r| f64::from(r.3)).sum::<f64>() / n,
    })
}

/// One episode from `seed`: outcome, return, victims dead, steps.
fn play_greedy(policy: &AgentPolicy, scenario: &Scenario, seed: u64) -> Result<(Outcome, f32, u32, u16)> {
    let mut world = World::new(*scenario, seed);
    // Network policies draw nothing; a scripted one (for baselines) gets its own stream.
    let mut rng = KernelRng::new(seed, crate::play::SCRIPT_RNG_STREAM);
    // A recurrent policy's hidden states, zero at the episode's start.
    let mut memory = AgentMemory::new();
    let mut actions = [0u8; MAX_ALLIES];
    let victims = scenario.victims();
    let mut total = 0.0f32;
    while !world.outcome().is_done() {
        policy
            .act(&world, Team::Victims, &mut rng, &mut memory, &mut actions[..victims])
            .map_err(|e| anyhow!("{e}"))?;
        total += world.step(&actions[..victims]).map_err(|e| anyhow!("{e}"))?.victim_reward;
    }
    let deaths = (victims as i32 - world.tally().victims_alive) as u32;
    Ok((world.outcome(), total, deaths, world.steps()))
}
