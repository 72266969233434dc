//! The arguments every training command shares (`train-victims`, `train-traitors`): where
//! the run writes, how it is evaluated, how it collects, and how it resumes.

use std::path::PathBuf;

use anyhow::{ensure, Context, Result};
use serde::de::DeserializeOwned;

use crate::train::checkpoint::{self, CHECKPOINT_JSON};
use crate::train::options::TrainOptions;
use crate::train::session::SessionState;

/// Output, evaluation, collection and resumption of a training run.
#[derive(Debug, clap::Args)]
pub struct TrainRunArgs {
    /// Output folder: metrics.csv, curve.svg/png, the policy blobs (victim.blob and
    /// victim-best.blob, or traitor.blob and traitor-best.blob), the checkpoint.
    #[arg(long, value_name = "DIR", required_unless_present = "resume")]
    pub out: Option<PathBuf>,
    /// Env steps between greedy evaluations and checkpoints.
    #[arg(long, default_value_t = 50_000, value_parser = clap::value_parser!(u64).range(1..))]
    pub eval_every: u64,
    /// Greedy test episodes per evaluation (the same fixed test seeds every time, for every
    /// run and method).
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u32).range(1..))]
    pub eval_episodes: u32,
    /// Environments stepped together (QMIX/VDN: episodes collected per round; MAPPO: envs).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=256))]
    pub envs: Option<u32>,
    /// QMIX/VDN: updates (batches of 32 episodes) per collected episode; EPyMARL's episode
    /// runner takes 1, its parallel runner with 4 envs 0.25.
    #[arg(long, default_value_t = crate::train::options::DEFAULT_UPDATES_PER_EPISODE)]
    pub updates_per_episode: f64,
    /// Continue the run checkpointed in DIR (its outputs keep going there unless --out; it
    /// must have been started with the same settings).
    #[arg(long, value_name = "DIR")]
    pub resume: Option<PathBuf>,
}

impl TrainRunArgs {
    /// The output folder: `--out`, else the `--resume` folder.
    pub fn out_dir(&self) -> Result<PathBuf> {
        ensure!(
            self.updates_per_episode.is_finite() && self.updates_per_episode > 0.0,
            "--updates-per-episode must be a number > 0"
        );
        match (&self.out, &self.resume) {
            (Some(out), _) => Ok(out.clone()),
            (None, Some(dir)) => Ok(dir.clone()),
            (None, None) => anyhow::bail!("--out DIR is required"),
        }
    }

    /// Resuming into another folder starts it from the checkpoint's files (weights, replay
    /// buffer, JSON), copied there.
    /// `R` is the run's evaluation row (what its checkpoint holds).
    pub fn copy_checkpoint<R: DeserializeOwned>(&self, out: &PathBuf) -> Result<()> {
        let Some(dir) = &self.resume else { return Ok(()) };
        if dir == out {
            return Ok(());
        }
        crate::atomic::create_folder(out)?;
        let loaded: checkpoint::Loaded<SessionState<R>> = checkpoint::load(dir)?;
        let weights = format!("weights-{}.safetensors", loaded.state.counters.env_steps);
        let replay = loaded.replay.as_ref().and_then(|p| p.file_name()).map(|n| n.to_string_lossy().into_owned());
        // The JSON last: it is the commit point (train/run/checkpoint.rs).
        for name in [Some(weights.as_str()), replay.as_deref(), Some(CHECKPOINT_JSON)].into_iter().flatten() {
            std::fs::copy(dir.join(name), out.join(name))
                .with_context(|| format!("cannot copy {name} from {}", dir.display()))?;
        }
        Ok(())
    }

    /// Writes these arguments into `opts`.
    pub fn apply(&self, opts: &mut TrainOptions) {
        opts.eval_every = self.eval_every;
        opts.eval_episodes = self.eval_episodes;
        if let Some(envs) = self.envs {
            opts.envs = envs as usize;
        }
        opts.updates_per_episode = self.updates_per_episode;
        opts.resume = self.resume.is_some();
    }
}
