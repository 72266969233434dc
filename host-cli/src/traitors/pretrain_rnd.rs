//! `turncoat pretrain-rnd`: traitors act uniformly at random against the frozen victims in
//! the kernel's traitor environment, and the predictor learns the target on every visited
//! state, so that afterwards a state the victims usually reach scores low and an unusual one
//! high.
//!
//! Held-out states come from random-traitor episodes on their own seeds, collected once
//! before training; their mean potential, next to the visited states', is the curve.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::tmdp::shaping::{ShapingConfig, TraitorRewardMode};

use super::setup::TraitorSetup;
use crate::atomic::write_atomic;
use crate::env::{TeamEnv, TraitorWorld};
use crate::figures::lines::{LineChart, Panel, Series, PALETTE};
use crate::figures::write_svg_and_png;
use crate::rnd::learner::RndLearner;
use crate::rnd::{RndRecipe, NORMALISER_FILE, RECIPE_FILE};
use crate::train::chooser::RandomChooser;
use crate::train::runner::EpisodeRunner;
use crate::train::session::steps_progress_bar;

/// Seeds of the held-out episodes start here (training episodes use `seed << 32 ^ k`, test
/// episodes `2^48 + k`).
pub const HELDOUT_SEED_BASE: u64 = 3 << 48;
/// Generator streams of the random traitors and the minibatch order.
const ACTION_STREAM: u64 = 43;
const SHUFFLE_STREAM: u64 = 44;

/// A pre-training run.
#[derive(Clone, Debug)]
pub struct PretrainOptions {
    pub victim_blob: Vec<u8>,
    pub scenario: turncoat_kernel::Scenario,
    pub steps: u64,
    pub seed: u64,
    pub out: PathBuf,
    /// Environments stepped together.
    pub envs: usize,
    /// Env steps between rows of `metrics.csv`.
    pub log_every: u64,
    /// Episodes of held-out states.
    pub heldout_episodes: usize,
    /// The recipe: input, network width, how the predictor learns, running statistics.
    pub recipe: RndRecipe,
    pub progress: bool,
}

/// One row of the pre-training curve.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PretrainRow {
    pub steps: u64,
    pub updates: u64,
    /// Mean potential of the states visited since the previous row, before learning on them.
    pub visited_potential: f64,
    pub heldout_potential: f64,
}

/// What a finished pre-training gives.
pub struct Pretrained {
    pub learner: RndLearner,
    pub rows: Vec<PretrainRow>,
    /// Held-out states (base-input rows of `2V`), for callers that test the result.
    pub heldout: Vec<f32>,
}

/// Random-traitor episodes from `seeds`, as each one's visited RND inputs and their step
/// count.
fn random_states(runner: &mut EpisodeRunner, seeds: &[u64], rng: &mut KernelRng) -> Result<(Vec<Vec<f32>>, u64)> {
    let mut chooser = RandomChooser { actions: runner.shape.actions, rng };
    let episodes = runner.run(seeds, &mut chooser)?;
    let steps = episodes.iter().map(|e| e.len as u64).sum();
    Ok((episodes.into_iter().map(|e| e.rnd_inputs).collect(), steps))
}

/// Mean raw potential of base-input rows.
fn mean_potential(learner: &RndLearner, base: &[f32]) -> Result<f64> {
    let p = learner.raw_potentials(&learner.network_inputs(base)?)?;
    Ok(p.iter().map(|&v| f64::from(v)).sum::<f64>() / p.len().max(1) as f64)
}

/// Pre-trains a fresh RND module and writes the blobs, the curve and the figure.
pub fn pretrain(opts: &PretrainOptions) -> Result<Pretrained> {
    // The module only reads the victims' positions, under the recipe's input rule.
    let mut learner = RndLearner::fresh(opts.recipe, opts.scenario.victims(), opts.seed)?;
    let setup = TraitorSetup::new(
        opts.scenario,
        opts.victim_blob.clone(),
        Some(learner.blobs()?),
        TraitorRewardMode::MinusR,
        ShapingConfig::default(),
    )?;
    let envs: Vec<Box<dyn TeamEnv>> = (0..opts.envs.max(1))
        .map(|_| Ok(Box::new(TraitorWorld::new(setup.env(0)?)) as Box<dyn TeamEnv>))
        .collect::<Result<_>>()?;
    let mut runner = EpisodeRunner::from_envs(envs)?.record_rnd_inputs(true);
    let mut actions = KernelRng::new(opts.seed, ACTION_STREAM);
    let mut shuffle = KernelRng::new(opts.seed, SHUFFLE_STREAM);

    let mut heldout = Vec::new();
    let mut k = 0u64;
    while k < opts.heldout_episodes as u64 {
        let seeds: Vec<u64> = (k..(k + runner.parallel_worlds() as u64).min(opts.heldout_episodes as u64))
            .map(|i| HELDOUT_SEED_BASE + i)
            .collect();
        k += seeds.len() as u64;
        heldout.extend(random_states(&mut runner, &seeds, &mut actions)?.0.concat());
    }

    crate::atomic::create_folder(&opts.out)?;
    let bar = steps_progress_bar(opts.steps, opts.progress);
    let started = Instant::now();
    let mut rows = vec![PretrainRow {
        steps: 0,
        updates: 0,
        visited_potential: f64::NAN,
        heldout_potential: mean_potential(&learner, &heldout)?,
    }];
    let (mut steps, mut updates, mut episodes) = (0u64, 0u64, 0u64);
    let (mut visited_sum, mut visited_count) = (0.0f64, 0u64);
    while steps < opts.steps {
        let seeds: Vec<u64> =
            (0..runner.parallel_worlds() as u64).map(|i| (opts.seed << 32) ^ (episodes + i)).collect();
        episodes += seeds.len() as u64;
        let (states, round_steps) = random_states(&mut runner, &seeds, &mut actions)?;
        let potentials = learner.raw_potentials(&learner.network_inputs(&states.concat())?)?;
        visited_sum += potentials.iter().map(|&p| f64::from(p)).sum::<f64>();
        visited_count += potentials.len() as u64;
        let episode_rows: Vec<&[f32]> = states.iter().map(Vec::as_slice).collect();
        updates += learner.learn_round(&episode_rows, &mut shuffle)?;
        steps += round_steps;
        bar.set_position(steps.min(opts.steps));
        let last = rows.last().map_or(0, |r| r.steps);
        if steps - last >= opts.log_every || steps >= opts.steps {
            let row = PretrainRow {
                steps,
                updates,
                visited_potential: visited_sum / visited_count.max(1) as f64,
                heldout_potential: mean_potential(&learner, &heldout)?,
            };
            bar.set_message(format!("held-out Phi {:.4}", row.heldout_potential));
            rows.push(row);
            (visited_sum, visited_count) = (0.0, 0);
            write_outputs(opts, &learner, &rows)?;
        }
    }
    write_outputs(opts, &learner, &rows)?;
    bar.finish_and_clear();
    let seconds = started.elapsed().as_secs_f64();
    if opts.progress {
        println!(
            "pretrain-rnd {}: {steps} env steps, {updates} predictor updates in {seconds:.0} s ({:.0} steps/s); held-out Phi {:.4} -> {:.4}",
            opts.scenario,
            steps as f64 / seconds.max(1e-9),
            rows[0].heldout_potential,
            rows.last().map_or(f64::NAN, |r| r.heldout_potential)
        );
    }
    Ok(Pretrained { learner, rows, heldout })
}

/// The CSV header of a pre-training's `metrics.csv`.
pub const PRETRAIN_CSV_HEADER: &str = "steps,updates,mean_potential_visited,mean_potential_heldout";

fn write_outputs(opts: &PretrainOptions, learner: &RndLearner, rows: &[PretrainRow]) -> Result<()> {
    learner.blobs()?.write(&opts.out)?;
    write_atomic(&opts.out.join(RECIPE_FILE), format!("{}\n", opts.recipe).as_bytes())?;
    if let Some(n) = &learner.normaliser {
        write_atomic(&opts.out.join(NORMALISER_FILE), &serde_json::to_vec_pretty(n)?)?;
    }
    let mut csv = format!("{PRETRAIN_CSV_HEADER}\n");
    for r in rows {
        // Writing into a String cannot fail.
        let _ = writeln!(csv, "{},{},{:.6},{:.6}", r.steps, r.updates, r.visited_potential, r.heldout_potential);
    }
    write_atomic(&opts.out.join("metrics.csv"), csv.as_bytes())?;
    let top = rows
        .iter()
        .flat_map(|r| [r.visited_potential, r.heldout_potential])
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max);
    let visited = rows
        .iter()
        .filter(|r| r.visited_potential.is_finite())
        .map(|r| (r.steps as f64, r.visited_potential))
        .collect();
    let heldout = rows.iter().map(|r| (r.steps as f64, r.heldout_potential)).collect();
    let chart = LineChart {
        x_label: "env steps of random traitors".into(),
        panels: vec![Panel {
            title: format!("RND pre-training, {}", opts.scenario),
            y_label: "mean potential Phi".into(),
            y_range: (0.0, top * 1.05 + 1e-9),
            series: vec![
                Series::line("visited states", visited, PALETTE[0]),
                Series::line("held-out states", heldout, PALETTE[1]),
            ],
            legend_below: false,
        }],
    };
    write_svg_and_png(&opts.out.join("curve"), (760, 440), &chart)
}
