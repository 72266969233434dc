//! A training session: the loop around any victim learner that counts steps, evaluates,
//! writes the curve, the plots, the policy blobs and the checkpoint, and resumes.
//!
//! Files in the output folder:
//! - `metrics.csv`, `curve.svg`, `curve.png`: the greedy test curve so far;
//! - `victim.blob`: the latest policy as a kernel weight blob; `victim-best.blob`: the one
//!   with the best test win rate so far;
//! - `checkpoint.json` + `weights-<steps>.safetensors`: everything a resume needs.
//!
//! A QMIX/VDN resume restores networks, targets, Adam's moments, counters, reward statistics
//! and the generator, but not the replay buffer (hundreds of MB on `8m`; EPyMARL does not
//! save it either): the resumed run refills it before its next update, so it continues the
//! run without reproducing the uninterrupted one bit for bit.

use std::collections::HashMap;
use std::io::IsTerminal;
use std::time::Instant;

use anyhow::{bail, Result};
use candle_core::Tensor;
use indicatif::{ProgressBar, ProgressStyle};
use serde::{Deserialize, Serialize};
use turncoat_kernel::rng::KernelRng;

use super::atomic::write_atomic;
use super::checkpoint;
use super::evaluate::{evaluate, load_policy};
use super::metrics::{write_csv, MetricsRow};
use super::options::{Algo, TrainOptions};
use super::plot::write_plots;
use super::q_algorithm::QAlgorithm;
use super::q_learner::ValueMixer;

/// Generator stream of network initialisation.
const INIT_STREAM: u64 = 31;
/// Generator stream of exploration and replay sampling.
const TRAIN_STREAM: u64 = 32;

/// Seed of training episode `index` of a run with seed `seed` (test seeds start at 2^48).
pub fn train_episode_seed(seed: u64, index: u64) -> u64 {
    (seed << 32) ^ index
}

/// Progress of a run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Counters {
    pub env_steps: u64,
    pub episodes: u64,
    pub updates: u64,
    /// The evaluation after which `env_steps` reaches this comes next.
    pub next_eval: u64,
    /// Wall-clock seconds of all sessions of the run.
    pub wall_seconds: f64,
}

/// What one round of collection and learning added.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RoundReport {
    pub steps: u64,
    pub episodes: u64,
    pub updates: u64,
}

/// A victim learner as the session drives it.
pub trait Algorithm {
    /// Collects one round of experience and learns from it.
    fn round(&mut self, counters: &Counters, rng: &mut KernelRng) -> Result<RoundReport>;
    /// The current greedy policy as a kernel blob.
    fn victim_blob(&self) -> Result<Vec<u8>>;
    /// Every network and optimiser tensor, by name.
    fn export(&self, into: &mut HashMap<String, Tensor>) -> Result<()>;
    fn import(&mut self, tensors: &HashMap<String, Tensor>) -> Result<()>;
    /// The learner's scalar state (optimiser step, statistics) for the checkpoint JSON.
    fn state(&self) -> Result<serde_json::Value>;
    fn restore_state(&mut self, state: serde_json::Value) -> Result<()>;
    /// A short line about the learner's health (loss, gradient norm, exploration).
    fn diagnostics(&self) -> String;
}

/// The checkpoint JSON's state.
#[derive(Serialize, Deserialize)]
pub struct SessionState {
    pub algo: Algo,
    pub scenario: String,
    pub seed: u64,
    pub counters: Counters,
    pub rng: KernelRng,
    pub metrics: Vec<MetricsRow>,
    pub best_win_rate: f64,
    pub algorithm: serde_json::Value,
}

/// What a finished session reports.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainSummary {
    pub metrics: Vec<MetricsRow>,
    pub counters: Counters,
    pub best_win_rate: f64,
    /// Env steps per wall-clock second of this session (evaluations included).
    pub steps_per_second: f64,
}

/// The learner `opts` asks for, with fresh networks.
pub fn build_algorithm(opts: &TrainOptions) -> Result<Box<dyn Algorithm>> {
    let mut init = KernelRng::new(opts.seed, INIT_STREAM);
    Ok(match opts.algo {
        Algo::Qmix => Box::new(QAlgorithm::new(ValueMixer::Qmix, opts, opts.q_config, &mut init)?),
        Algo::Vdn => Box::new(QAlgorithm::new(ValueMixer::Vdn, opts, opts.q_config, &mut init)?),
        Algo::Mappo => Box::new(super::mappo::MappoAlgorithm::new(opts, opts.mappo_config, &mut init)?),
    })
}

/// A training run (or the rest of one, with `opts.resume`).
pub struct Session {
    pub opts: TrainOptions,
    pub algorithm: Box<dyn Algorithm>,
    pub counters: Counters,
    pub rng: KernelRng,
    pub metrics: Vec<MetricsRow>,
    pub best_win_rate: f64,
    /// The bar while `run` draws one (log lines are printed above it).
    bar: ProgressBar,
}

impl Session {
    /// A fresh run, or the checkpointed one in `opts.out` when `opts.resume`.
    pub fn new(opts: TrainOptions) -> Result<Self> {
        let mut session = Self {
            algorithm: build_algorithm(&opts)?,
            counters: Counters::default(),
            rng: KernelRng::new(opts.seed, TRAIN_STREAM),
            metrics: Vec::new(),
            best_win_rate: f64::NEG_INFINITY,
            bar: ProgressBar::hidden(),
            opts,
        };
        if session.opts.resume {
            session.restore()?;
        }
        Ok(session)
    }

    fn restore(&mut self) -> Result<()> {
        let (state, tensors): (SessionState, _) = checkpoint::load(&self.opts.out)?;
        if state.algo != self.opts.algo || state.scenario != self.opts.scenario.to_string() {
            bail!(
                "checkpoint is {} on {}, asked for {} on {}",
                state.algo.name(),
                state.scenario,
                self.opts.algo.name(),
                self.opts.scenario
            );
        }
        self.algorithm.import(&tensors)?;
        self.algorithm.restore_state(state.algorithm)?;
        self.counters = state.counters;
        self.rng = state.rng;
        self.metrics = state.metrics;
        self.best_win_rate = state.best_win_rate;
        self.opts.seed = state.seed;
        Ok(())
    }

    /// The checkpoint of the run as it stands.
    pub fn save_checkpoint(&self) -> Result<()> {
        let mut tensors = HashMap::new();
        self.algorithm.export(&mut tensors)?;
        let state = SessionState {
            algo: self.opts.algo,
            scenario: self.opts.scenario.to_string(),
            seed: self.opts.seed,
            counters: self.counters,
            rng: self.rng.clone(),
            metrics: self.metrics.clone(),
            best_win_rate: self.best_win_rate,
            algorithm: self.algorithm.state()?,
        };
        checkpoint::save(&self.opts.out, self.counters.env_steps, &state, &tensors)
    }

    /// Trains until `opts.steps` env steps.
    pub fn run(&mut self) -> Result<TrainSummary> {
        std::fs::create_dir_all(&self.opts.out)?;
        let started = Instant::now();
        let wall_before = self.counters.wall_seconds;
        let steps_before = self.counters.env_steps;
        self.bar = self.progress_bar();
        let bar = self.bar.clone();
        if self.metrics.is_empty() {
            self.evaluate_and_save(wall_before)?;
            self.counters.next_eval = self.opts.eval_every;
        }
        bar.set_position(self.counters.env_steps);
        while self.counters.env_steps < self.opts.steps {
            let round = self.algorithm.round(&self.counters, &mut self.rng)?;
            self.counters.env_steps += round.steps;
            self.counters.episodes += round.episodes;
            self.counters.updates += round.updates;
            bar.set_position(self.counters.env_steps.min(self.opts.steps));
            if self.counters.env_steps >= self.counters.next_eval {
                self.evaluate_and_save(wall_before + started.elapsed().as_secs_f64())?;
                while self.counters.next_eval <= self.counters.env_steps {
                    self.counters.next_eval += self.opts.eval_every.max(1);
                }
                self.save_checkpoint()?;
                if let Some(last) = self.metrics.last() {
                    bar.set_message(format!("test win {:.2}", last.test.win_rate));
                }
            }
        }
        if self.metrics.last().is_none_or(|r| r.steps != self.counters.env_steps) {
            self.evaluate_and_save(wall_before + started.elapsed().as_secs_f64())?;
        }
        self.counters.wall_seconds = wall_before + started.elapsed().as_secs_f64();
        self.save_checkpoint()?;
        bar.finish_and_clear();
        let elapsed = started.elapsed().as_secs_f64();
        Ok(TrainSummary {
            metrics: self.metrics.clone(),
            counters: self.counters,
            best_win_rate: self.best_win_rate,
            steps_per_second: (self.counters.env_steps - steps_before) as f64 / elapsed.max(1e-9),
        })
    }

    /// Greedy test episodes of the current policy; writes the blobs, the curve and plots.
    fn evaluate_and_save(&mut self, wall_seconds: f64) -> Result<()> {
        let blob = self.algorithm.victim_blob()?;
        let policy = load_policy(&blob, &self.opts.scenario)?;
        let test = evaluate(&policy, &self.opts.scenario, self.opts.eval_episodes)?;
        self.counters.wall_seconds = wall_seconds;
        let row = MetricsRow { steps: self.counters.env_steps, test, wall_seconds };
        self.metrics.push(row);
        let out = &self.opts.out;
        write_atomic(&out.join("victim.blob"), &blob)?;
        if test.win_rate > self.best_win_rate {
            self.best_win_rate = test.win_rate;
            write_atomic(&out.join("victim-best.blob"), &blob)?;
        }
        write_csv(&out.join("metrics.csv"), &self.metrics)?;
        let title = format!("{} {}", self.opts.algo.name(), self.opts.scenario);
        write_plots(&out.join("curve"), &self.metrics, &title)?;
        if self.opts.log {
            let rate = if wall_seconds > 0.0 { self.counters.env_steps as f64 / wall_seconds } else { 0.0 };
            let line = format!(
                "steps {:>9}  test win {:.2}  return {:5.2}  allied deaths {:.2}  episodes {}  updates {}  wall {:.0} s ({:.0} steps/s)  {}",
                row.steps,
                test.win_rate,
                test.mean_return,
                test.mean_allied_deaths,
                self.counters.episodes,
                self.counters.updates,
                wall_seconds,
                rate,
                self.algorithm.diagnostics()
            );
            // Above the bar on a terminal; a plain line otherwise.
            self.bar.suspend(|| println!("{line}"));
        }
        Ok(())
    }

    fn progress_bar(&self) -> ProgressBar {
        if !self.opts.progress || !std::io::stderr().is_terminal() {
            return ProgressBar::hidden();
        }
        let bar = ProgressBar::new(self.opts.steps);
        let style = ProgressStyle::with_template("{bar:30} {pos}/{len} steps  {per_sec}  ETA {eta}  {msg}")
            .expect("the template is valid");
        bar.set_style(style);
        bar
    }
}
