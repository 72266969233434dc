//! `turncoat train-victims`: QMIX, VDN or MAPPO victims without traitors.

use anyhow::{Context, Result};
use turncoat_kernel::Scenario;

use super::TrainArgs;
use crate::train::metrics::MetricsRow;
use crate::train::options::TrainOptions;
use crate::train::session::Session;

/// `turncoat train-victims`: trains, evaluates, checkpoints; prints one line per evaluation.
pub fn train_victims(args: &TrainArgs) -> Result<()> {
    let scenario = Scenario::from_map(&args.map, 0)?;
    let out = args.run.out_dir()?;
    args.run.copy_checkpoint::<MetricsRow>(&out)?;
    let mut opts = TrainOptions::new(scenario, args.algo, args.steps, args.seed, out.clone());
    args.run.apply(&mut opts);
    opts.set_agent(args.agent);
    opts.q_config.bootstrap_truncation = !args.truncation_is_terminal;
    opts.mappo_config.entropy_coef = args.entropy_coef;
    // A schedule of length 0 is a constant weight.
    opts.mappo_config.entropy_coef_final = (args.entropy_anneal_steps > 0).then_some(args.entropy_coef_final);
    opts.mappo_config.entropy_anneal_steps = args.entropy_anneal_steps;
    opts.mappo_config.epochs = args.epochs as usize;
    opts.mappo_config.normalise_advantages = !args.raw_advantages;
    opts.progress = true;
    opts.log = true;
    let mut session = Session::new(opts).context("cannot start the training run")?;
    let summary = session.run()?;
    println!(
        "done: {} {} ({} agent), {} env steps, {} episodes, {} updates, best test win rate {:.2}, {:.0} env steps/s this session, outputs in {}",
        args.algo.name(),
        scenario,
        args.agent.name(),
        summary.counters.env_steps,
        summary.counters.episodes,
        summary.counters.updates,
        summary.best_score,
        summary.steps_per_second,
        out.display()
    );
    println!("time: {}", summary.timings.describe());
    Ok(())
}
