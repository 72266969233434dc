//! `turncoat pretrain-rnd`: the RND module the `rnd` and `cuda2` traitors start from.

use std::path::PathBuf;

use anyhow::{ensure, Context, Result};
use turncoat_kernel::Scenario;

use super::TraitorBattleArgs;
use crate::traitors::pretrain_rnd::{pretrain, PretrainOptions};
use crate::traitors::setup::read_victim_blob;

/// `turncoat pretrain-rnd`.
#[derive(Debug, clap::Args)]
pub struct PretrainRndArgs {
    #[command(flatten)]
    pub battle: TraitorBattleArgs,
    /// Env steps of random traitors to learn from.
    #[arg(long, default_value_t = 200_000, value_parser = clap::value_parser!(u64).range(1..))]
    pub steps: u64,
    /// Seed of the networks, the random traitors and the training episodes.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output folder: rnd-target.blob, rnd-predictor.blob, metrics.csv, curve.svg/png.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Environments stepped together.
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u32).range(1..=256))]
    pub envs: u32,
    /// Env steps between rows of metrics.csv.
    #[arg(long, default_value_t = 10_000, value_parser = clap::value_parser!(u64).range(1..))]
    pub log_every: u64,
    /// Episodes of held-out random-traitor states (their own seeds).
    #[arg(long, default_value_t = 32, value_parser = clap::value_parser!(u32).range(1..))]
    pub heldout_episodes: u32,
    /// The RND recipe (paper, release, normalised, with ,switch=value overrides): its input,
    /// network width, predictor updates and, for normalised, the running statistics the
    /// traitor runs start from. See train-traitors --help.
    #[arg(long, default_value = "paper", value_parser = super::rnd_recipe, value_name = "RECIPE")]
    pub rnd_recipe: crate::rnd::RndRecipe,
}

/// Builds the scenario of `--map` and `--traitors`, refusing 0 traitors.
pub fn traitor_scenario(map: &str, traitors: u8) -> Result<Scenario> {
    ensure!(traitors > 0, "--traitors must be at least 1 (the traitor environment needs traitors)");
    Scenario::from_map(map, usize::from(traitors)).context("--traitors")
}

pub fn pretrain_rnd(args: &PretrainRndArgs) -> Result<()> {
    let scenario = traitor_scenario(&args.battle.map, args.battle.traitors)?;
    let victim_blob = read_victim_blob(&args.battle.victim_policy, &scenario)?;
    let opts = PretrainOptions {
        victim_blob,
        scenario,
        steps: args.steps,
        seed: args.seed,
        out: args.out.clone(),
        envs: args.envs as usize,
        log_every: args.log_every,
        heldout_episodes: args.heldout_episodes as usize,
        recipe: args.rnd_recipe,
        progress: true,
    };
    pretrain(&opts)?;
    println!("outputs in {}", args.out.display());
    Ok(())
}
