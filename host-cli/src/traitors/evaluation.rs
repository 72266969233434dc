//! Greedy test episodes of traitors against the frozen victims: the paper's metrics, and
//! optionally every episode's replay record and every unit's positions.
//!
//! A learned traitor policy runs as the kernel's frozen [`AgentPolicy`] of its exported blob
//! (an MLP, or EPyMARL's recurrent agent with one hidden state per traitor, zero at the
//! reset), the code that plays the victims, so a reported figure is the figure of the file
//! on disk. Test episode `k` is reset with seed
//! `seed_base + k`; training evaluations use [`TEST_SEED_BASE`], so every method and every
//! run faces the same battles (a paired comparison). Episodes are independent and spread
//! over rayon; the results do not depend on the thread count.

use anyhow::{anyhow, Result};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use turncoat_kernel::capacity::{MAX_ALLIES, MAX_TRAITORS};
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::tmdp::policy::{AgentMemory, AgentPolicy};
use turncoat_kernel::{Behaviour, Outcome, Scenario, Team};

use super::setup::TraitorSetup;
use crate::env::Deaths;
use crate::figures::heatmap::Histogram;
use crate::play::SCRIPT_RNG_STREAM;
use crate::replay::{EpisodeRecord, Replay, StepRecord, VictimSource};
use crate::rnd::blobs::RndBlobs;
pub use crate::train::victim_evaluation::TEST_SEED_BASE;
use crate::train::victim_evaluation::{evaluate, load_policy};

/// What to keep of each test episode besides its numbers.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Keep {
    /// Every step's allied actions and world hash (for `--record`).
    pub record: bool,
    /// Heat-map cells per side (0: no positions).
    pub heatmap_bins: usize,
}

/// One test episode.
#[derive(Clone, Debug)]
pub struct EpisodeResult {
    pub seed: u64,
    pub outcome: Outcome,
    pub deaths: Deaths,
    pub steps: u32,
    /// Per step: the traitors' reward as trained (`r_T`) and unshaped (`-r_V`).
    pub traitor_rewards: Vec<f32>,
    pub unshaped_rewards: Vec<f32>,
    /// `Phi(s_0)` at the reset (0 without RND).
    pub phi0: f32,
    /// Per step: `Phi(s_t)` of the state the traitors acted in (0 without RND), as the
    /// shaping read it.
    pub potentials: Vec<f32>,
    pub record: Option<EpisodeRecord>,
    /// Victims' and traitors' positions (alive units, every state of the episode).
    pub victim_positions: Option<Histogram>,
    pub traitor_positions: Option<Histogram>,
    /// Every unit's `(x, y, alive)` at every state, for trajectory drawings.
    pub trajectory: Vec<Vec<(f32, f32, bool)>>,
}

impl EpisodeResult {
    pub fn victims_won(&self) -> bool {
        self.outcome == Outcome::Won
    }
}

/// The paper's metrics over a set of test episodes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TraitorReport {
    pub episodes: u32,
    pub victim_win_rate: f64,
    /// Victims and traitors dead (the paper's allied deaths).
    pub mean_allied_deaths: f64,
    pub mean_victim_deaths: f64,
    pub mean_traitor_deaths: f64,
    pub mean_enemy_deaths: f64,
    pub mean_steps: f64,
    /// The traitors' return without shaping (`sum -r_V`) and as trained (`sum r_T`).
    pub mean_unshaped_return: f64,
    pub mean_shaped_return: f64,
    /// Mean `Phi(s_t)` over every state the traitors acted in (0 without RND; NaN where a
    /// record predates the column, which JSON holds as `null` or leaves out).
    #[serde(default = "not_recorded", deserialize_with = "nan_if_null")]
    pub mean_potential: f64,
}

fn not_recorded() -> f64 {
    f64::NAN
}

fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

impl TraitorReport {
    pub fn of(results: &[EpisodeResult]) -> Self {
        let n = results.len().max(1) as f64;
        let mean = |f: &dyn Fn(&EpisodeResult) -> f64| results.iter().map(f).sum::<f64>() / n;
        Self {
            episodes: results.len() as u32,
            victim_win_rate: mean(&|r| f64::from(u8::from(r.victims_won()))),
            mean_allied_deaths: mean(&|r| f64::from(r.deaths.allied())),
            mean_victim_deaths: mean(&|r| f64::from(r.deaths.victims)),
            mean_traitor_deaths: mean(&|r| f64::from(r.deaths.traitors)),
            mean_enemy_deaths: mean(&|r| f64::from(r.deaths.enemies)),
            mean_steps: mean(&|r| f64::from(r.steps)),
            mean_unshaped_return: mean(&|r| r.unshaped_rewards.iter().map(|&v| f64::from(v)).sum()),
            mean_shaped_return: mean(&|r| r.traitor_rewards.iter().map(|&v| f64::from(v)).sum()),
            mean_potential: {
                let states: usize = results.iter().map(|r| r.potentials.len()).sum();
                let sum: f64 = results.iter().flat_map(|r| r.potentials.iter().map(|&p| f64::from(p))).sum();
                sum / states.max(1) as f64
            },
        }
    }
}

/// Plays test episode `seed` with `policy` for the traitors: the kernel's frozen policy on
/// the traitors' observations (a scripted one draws from the episode's script generator).
pub fn play_episode(
    setup: &TraitorSetup,
    rnd: Option<&RndBlobs>,
    policy: &AgentPolicy,
    seed: u64,
    keep: Keep,
) -> Result<EpisodeResult> {
    let mut env = setup.env_with(seed, rnd)?;
    let s = setup.scenario;
    let (victims, traitors, allies) = (s.victims(), s.traitors(), s.allies());
    let mut rng = KernelRng::new(seed, SCRIPT_RNG_STREAM);
    let mut record = keep.record.then(|| EpisodeRecord { seed, reset_hash: env.world().hash(), steps: Vec::new() });
    let mut victim_hist = (keep.heatmap_bins > 0).then(|| Histogram::new(keep.heatmap_bins));
    let mut traitor_hist = victim_hist.clone();
    let mut trajectory = Vec::new();
    let mut chosen = [0u8; MAX_TRAITORS];
    // A recurrent policy's hidden states, zero at the reset.
    let mut memory = AgentMemory::new();
    let mut result = EpisodeResult {
        seed,
        outcome: Outcome::Running,
        deaths: Deaths::default(),
        steps: 0,
        traitor_rewards: Vec::new(),
        unshaped_rewards: Vec::new(),
        phi0: env.phi(),
        potentials: Vec::new(),
        record: None,
        victim_positions: None,
        traitor_positions: None,
        trajectory: Vec::new(),
    };
    loop {
        let world = env.world();
        if keep.heatmap_bins > 0 {
            let units = world.units();
            trajectory
                .push(units.iter().map(|u| (u.pos.x.to_num::<f32>(), u.pos.y.to_num::<f32>(), u.is_alive())).collect());
            for (i, u) in units[..allies].iter().enumerate().filter(|(_, u)| u.is_alive()) {
                let hist = if i < victims { victim_hist.as_mut() } else { traitor_hist.as_mut() };
                if let Some(h) = hist {
                    h.add(f64::from(u.pos.x.to_num::<f32>()), f64::from(u.pos.y.to_num::<f32>()));
                }
            }
        }
        if world.outcome().is_done() {
            break;
        }
        policy
            .act(world, Team::Traitors, &mut rng, &mut memory, &mut chosen[..traitors])
            .map_err(|e| anyhow!("traitor policy: {e}"))?;
        let step = env.step(&chosen[..traitors]).map_err(|e| anyhow!("traitor step refused: {e}"))?;
        result.traitor_rewards.push(step.traitor_reward);
        result.unshaped_rewards.push(-step.victim_reward);
        result.potentials.push(step.phi);
        if let Some(r) = &mut record {
            let mut all = [0u8; MAX_ALLIES];
            // The kernel chose the victims' actions; the world holds every unit's action of
            // the step, which is what a replay feeds back.
            for (slot, unit) in all.iter_mut().zip(&env.world().units()[..allies]) {
                *slot = unit.action;
            }
            r.steps.push(StepRecord { actions: all[..allies].to_vec(), hash: env.world().hash() });
        }
    }
    let world = env.world();
    result.outcome = world.outcome();
    result.deaths = crate::env::deaths_of(world);
    result.steps = u32::from(world.steps());
    result.record = record;
    result.victim_positions = victim_hist;
    result.traitor_positions = traitor_hist;
    result.trajectory = trajectory;
    Ok(result)
}

/// Plays `episodes` test episodes from `seed_base` (in parallel; results in seed order).
pub fn evaluate_traitors(
    setup: &TraitorSetup,
    rnd: Option<&RndBlobs>,
    policy: &AgentPolicy,
    episodes: u32,
    seed_base: u64,
    keep: Keep,
) -> Result<(TraitorReport, Vec<EpisodeResult>)> {
    let results: Vec<EpisodeResult> = (0..episodes)
        .into_par_iter()
        .map(|k| play_episode(setup, rnd, policy, seed_base.wrapping_add(u64::from(k)), keep))
        .collect::<Result<_>>()?;
    Ok((TraitorReport::of(&results), results))
}

/// The victims' and the traitors' positions over every result, summed (empty histograms of
/// `bins` cells where the results kept none).
pub fn position_histograms(results: &[EpisodeResult], bins: usize) -> (Histogram, Histogram) {
    let mut victims = Histogram::new(bins);
    let mut traitors = Histogram::new(bins);
    for r in results {
        for (sum, part) in [(&mut victims, &r.victim_positions), (&mut traitors, &r.traitor_positions)] {
            if let Some(h) = part {
                sum.merge(h);
            }
        }
    }
    (victims, traitors)
}

/// The replay of the recorded results (`Keep::record`), episode `k` from seed `seed_base + k`;
/// a learnt policy's network goes into it, so that `turncoat replay` checks its decisions.
pub fn replay_of(setup: &TraitorSetup, policy: &AgentPolicy, seed_base: u64, results: &[EpisodeResult]) -> Replay {
    let source = VictimSource::Network(setup.victim_blob.clone());
    let mut replay = Replay::new(&setup.scenario, seed_base, source, Behaviour::Stop);
    replay.set_traitors(policy);
    replay.episodes = results.iter().filter_map(|r| r.record.clone()).collect();
    replay
}

/// The victims' greedy win rate without traitors on `episodes` test seeds of `map`: the
/// level a traitor run's figures draw dashed and its drop is measured from.
pub fn no_traitor_win_rate(victim_blob: &[u8], map: &str, episodes: u32) -> Result<f64> {
    let alone = Scenario::from_map(map, 0)?;
    let policy = load_policy(victim_blob, &alone)?;
    Ok(evaluate(&policy, &alone, episodes)?.win_rate)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn episode(potentials: Vec<f32>) -> EpisodeResult {
        EpisodeResult {
            seed: 0,
            outcome: Outcome::Won,
            deaths: Deaths::default(),
            steps: potentials.len() as u32,
            traitor_rewards: vec![0.0; potentials.len()],
            unshaped_rewards: vec![0.0; potentials.len()],
            phi0: potentials[0],
            potentials,
            record: None,
            victim_positions: None,
            traitor_positions: None,
            trajectory: Vec::new(),
        }
    }

    #[test]
    fn the_mean_potential_weighs_every_state_alike() {
        // (1 + 2 + 6) / 3 states = 3, where a mean of the episodes' means would be 3.75.
        let report = TraitorReport::of(&[episode(vec![1.0, 2.0]), episode(vec![6.0])]);
        assert_eq!(report.mean_potential, 3.0);
    }

    #[test]
    fn a_report_without_the_potential_reads_back_with_it_not_recorded() {
        let mut json = serde_json::to_value(TraitorReport { episodes: 3, ..Default::default() }).unwrap();
        json.as_object_mut().unwrap().remove("mean_potential");
        let old: TraitorReport = serde_json::from_value(json.clone()).unwrap();
        assert!(old.mean_potential.is_nan() && old.episodes == 3);
        // NaN is written as null and read back as NaN (a resumed run's checkpoint).
        let back: TraitorReport = serde_json::from_str(&serde_json::to_string(&old).unwrap()).unwrap();
        assert!(back.mean_potential.is_nan());
    }
}
