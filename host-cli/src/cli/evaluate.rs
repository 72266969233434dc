//! `turncoat evaluate`: greedy traitors (a blob) or a scripted method against the frozen
//! victims, the paper's metrics, a verifiable replay and the position heat-maps.

use std::path::PathBuf;

use anyhow::{Context, Result};

use super::pretrain_rnd::traitor_scenario;
use super::train_traitors::{read_rnd, traitor_setup};
use super::TraitorBattleArgs;
use crate::figures::heatmap::{write_heatmaps, HEATMAP_BINS};
use crate::play::traitor_policy_arg;
use crate::replay::traitor_label;
use crate::rnd::RndRecipe;
use crate::traitors::evaluation::{evaluate_traitors, position_histograms, replay_of, Keep, TEST_SEED_BASE};
use crate::traitors::Method;

/// `turncoat evaluate`.
#[derive(Debug, clap::Args)]
pub struct EvaluateArgs {
    #[command(flatten)]
    pub battle: TraitorBattleArgs,
    /// A traitor blob (a `train-traitors` output), or `stop` or `random`.
    #[arg(long, value_name = "FILE|stop|random")]
    pub traitor_policy: String,
    /// Test episodes.
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u32).range(1..))]
    pub episodes: u32,
    /// Base seed: episode k is reset with seed S + k (default: the training runs' test seeds).
    #[arg(long, default_value_t = TEST_SEED_BASE)]
    pub seed: u64,
    /// The reward whose return is reported as "shaped" (minus_r by default; rnd and cuda2
    /// need --rnd).
    #[arg(long, value_enum, default_value = "minus_r")]
    pub method: Method,
    /// A pretrain-rnd output (or a traitor run's folder, which holds its refreshed predictor).
    #[arg(long, value_name = "DIR")]
    pub rnd: Option<PathBuf>,
    /// The RND recipe the networks in --rnd follow (their rules are checked against it).
    #[arg(long, default_value = "paper", value_parser = super::rnd_recipe, value_name = "RECIPE")]
    pub rnd_recipe: RndRecipe,
    /// Write a replay of every episode to FILE (`turncoat replay FILE` verifies it).
    #[arg(long, value_name = "FILE")]
    pub record: Option<PathBuf>,
    /// Write position heat-maps (victims and traitors; PNG, SVG and CSV counts) into DIR.
    #[arg(long, value_name = "DIR")]
    pub heatmap: Option<PathBuf>,
    /// Print the metrics as JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

pub fn evaluate(args: &EvaluateArgs) -> Result<()> {
    let scenario = traitor_scenario(&args.battle.map, args.battle.traitors)?;
    let shaped = if args.method.is_learned() { args.method } else { Method::MINUS_R };
    let rnd = args.rnd.as_deref().map(|dir| read_rnd(dir, &scenario, args.rnd_recipe)).transpose()?;
    let setup = traitor_setup(scenario, &args.battle.victim_policy, shaped, rnd, 10.0, 0.99)?;
    let policy = traitor_policy_arg(&args.traitor_policy, &scenario)?;
    let keep =
        Keep { record: args.record.is_some(), heatmap_bins: if args.heatmap.is_some() { HEATMAP_BINS } else { 0 } };
    let (report, results) = evaluate_traitors(&setup, None, &policy, args.episodes, args.seed, keep)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "{scenario}, traitors {}, {} test episodes from seed {}",
            args.traitor_policy, report.episodes, args.seed
        );
        println!("| metric | value |\n|---|---|");
        for (name, value) in [
            ("victim win rate", report.victim_win_rate),
            ("allied deaths (victims + traitors)", report.mean_allied_deaths),
            ("victim deaths", report.mean_victim_deaths),
            ("traitor deaths", report.mean_traitor_deaths),
            ("enemy deaths", report.mean_enemy_deaths),
            ("episode length (steps)", report.mean_steps),
            ("traitor return, unshaped (-r_V)", report.mean_unshaped_return),
        ] {
            println!("| {name} | {value:.3} |");
        }
        println!("| traitor return, {} reward | {:.3} |", shaped, report.mean_shaped_return);
    }
    if let Some(path) = &args.record {
        let replay = replay_of(&setup, &policy, args.seed, &results);
        replay.write_file(path).with_context(|| format!("cannot write replay {}", path.display()))?;
        if !args.json {
            println!(
                "recorded {} episodes, {} steps to {}",
                replay.episodes.len(),
                replay.total_steps(),
                path.display()
            );
        }
    }
    if let Some(dir) = &args.heatmap {
        let (victims, traitors) = position_histograms(&results, HEATMAP_BINS);
        let title =
            format!("{scenario}, {} traitors: positions over {} episodes", traitor_label(&policy), results.len());
        write_heatmaps(dir, "heatmap", &title, &[("victims", &victims), ("traitors", &traitors)])?;
        if !args.json {
            println!(
                "heat-maps in {}/heatmap.png, .svg (counts in heatmap-victims.csv, heatmap-traitors.csv)",
                dir.display()
            );
        }
    }
    Ok(())
}
