//! `turncoat train-victims`: QMIX, VDN or MAPPO victims without traitors.

use anyhow::{Context, Result};
use turncoat_kernel::Scenario;

use super::TrainArgs;
use crate::train::options::TrainOptions;
use crate::train::session::{Session, SessionState};

/// `turncoat train-victims`: trains, evaluates, checkpoints; prints one line per evaluation.
pub fn train_victims(args: &TrainArgs) -> Result<()> {
    anyhow::ensure!(
        args.updates_per_episode.is_finite() && args.updates_per_episode > 0.0,
        "--updates-per-episode must be a number > 0"
    );
    anyhow::ensure!(
        args.entropy_coef.is_finite() && args.entropy_coef >= 0.0,
        "--entropy-coef must be a finite number >= 0"
    );
    let scenario = Scenario::from_map(args.map.name(), 0).map_err(anyhow::Error::msg)?;
    let out = match (&args.out, &args.resume) {
        (Some(out), _) => out.clone(),
        (None, Some(dir)) => dir.clone(),
        (None, None) => anyhow::bail!("--out DIR is required"),
    };
    if let Some(dir) = &args.resume {
        if dir != &out {
            // Resuming into another folder starts it from the checkpoint's two files.
            std::fs::create_dir_all(&out)?;
            let (state, _): (SessionState, _) = crate::train::checkpoint::load(dir)?;
            let weights = format!("weights-{}.safetensors", state.counters.env_steps);
            for name in [crate::train::checkpoint::CHECKPOINT_JSON, weights.as_str()] {
                std::fs::copy(dir.join(name), out.join(name))
                    .with_context(|| format!("cannot copy {name} from {}", dir.display()))?;
            }
        }
    }
    let mut opts = TrainOptions::new(scenario, args.algo, args.steps, args.seed, out.clone());
    opts.eval_every = args.eval_every;
    opts.eval_episodes = args.eval_episodes;
    if let Some(envs) = args.envs {
        opts.envs = envs as usize;
    }
    opts.updates_per_episode = args.updates_per_episode;
    opts.q_config.bootstrap_truncation = !args.truncation_is_terminal;
    opts.mappo_config.entropy_coef = args.entropy_coef;
    opts.mappo_config.epochs = args.epochs as usize;
    opts.mappo_config.normalise_advantages = !args.raw_advantages;
    opts.resume = args.resume.is_some();
    opts.progress = true;
    opts.log = true;
    let mut session = Session::new(opts).context("cannot start the training run")?;
    let summary = session.run()?;
    println!(
        "done: {} {}, {} env steps, {} episodes, {} updates, best test win rate {:.2}, {:.0} env steps/s this session, outputs in {}",
        args.algo.name(),
        scenario,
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
