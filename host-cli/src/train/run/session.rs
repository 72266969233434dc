//! A training session: the loop around any learner, of either team, that counts steps,
//! evaluates, writes the curve, the plots, the policy blobs and the checkpoint, and resumes.
//!
//! What differs between the teams (how a policy is evaluated, what "best" means, which extra
//! state the checkpoint holds) is the [`Trainee`]: [`VictimTraining`] here, [`TraitorTraining`](crate::traitors::training::TraitorTraining)
//! in [`crate::traitors`]. Files in the output folder, with `<team>` = `victim` or `traitor`:
//! - `metrics.csv`, `curve.svg`, `curve.png`: the greedy test curve so far;
//! - `<team>.blob`: the latest policy as a kernel weight blob; `<team>-best.blob`: the one
//!   with the best test score so far;
//! - `checkpoint.json` + `weights-<steps>.safetensors`: everything a resume needs.
//!
//! A resume restores networks, targets, Adam's moments, counters, reward statistics, the
//! generator, the trainee's state and, for QMIX/VDN, the replay buffer: a run killed and
//! resumed ends with the bits of the uninterrupted run (on a machine of the same CPU model:
//! [`crate::machine`]; a resume elsewhere warns). The buffer is the bulk of a
//! checkpoint (up to hundreds of MB; EPyMARL does not save it), so a checkpoint is written
//! at an evaluation only once the time since the last one is [`CHECKPOINT_TIME_RATIO`]
//! times what the last one took, and always at the end: checkpoints cost at most 1/50 of
//! the wall time, and a kill loses the work since the last one. When a checkpoint is
//! written changes nothing the run computes.

use std::collections::HashMap;
use std::io::IsTerminal;
use std::time::Instant;

use std::path::Path;

use anyhow::{bail, Result};
use candle_core::Tensor;
use indicatif::{ProgressBar, ProgressStyle};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use turncoat_kernel::rng::KernelRng;

use super::checkpoint;
use super::metrics::{write_csv, MetricsRow};
use super::options::TrainOptions;
use super::plot::write_plots;
use super::victim_evaluation::{evaluate, load_policy};
use crate::atomic::write_atomic;
use crate::env::TeamEnv;
use crate::train::experience::episode::Episode;
use crate::train::experience::runner::{EpisodeRunner, StepObserver};
use crate::train::learners::contract::{build_algorithm, Algo, Algorithm, CollectHook, Counters};

/// Generator stream of exploration and replay sampling.
const TRAIN_STREAM: u64 = 32;

/// How many times the last checkpoint's writing time must pass before the next one.
pub const CHECKPOINT_TIME_RATIO: f64 = 50.0;

/// Training episodes since the last evaluation and how many the victims won: the
/// exploring (QMIX/VDN) or sampling (MAPPO) policy's win rate, beside the greedy test's.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TrainingWins {
    pub episodes: u64,
    pub victim_wins: u64,
}

impl TrainingWins {
    /// The victims' win rate over the window, `None` before any episode.
    pub fn rate(&self) -> Option<f64> {
        (self.episodes > 0).then(|| self.victim_wins as f64 / self.episodes as f64)
    }

    fn describe(&self) -> String {
        self.rate().map_or_else(|| "train win -".to_string(), |r| format!("train win {r:.2}"))
    }
}

/// Where a session's wall time went.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Timings {
    /// Choosing actions in candle during collection.
    pub choose: f64,
    /// Kernel environment steps during collection (victims' forward passes inside).
    pub env_steps: f64,
    /// The trainee's hook (the traitors' online RND updates).
    pub hook: f64,
    /// Learner updates (and the rest of a round).
    pub learn: f64,
    /// Greedy test evaluations and writing the outputs.
    pub evaluate: f64,
}

impl Timings {
    pub fn total(&self) -> f64 {
        self.choose + self.env_steps + self.hook + self.learn + self.evaluate
    }

    /// `collection 40% (kernel 25%, action choice 15%), learner 45%, RND 5%, evaluation 10%`.
    pub fn describe(&self) -> String {
        let t = self.total().max(1e-9);
        let pct = |x: f64| 100.0 * x / t;
        format!(
            "collection {:.0}% (kernel env steps {:.0}%, action choice {:.0}%), learner updates {:.0}%, RND updates {:.0}%, evaluation {:.0}% of {:.0} s",
            pct(self.choose + self.env_steps),
            pct(self.env_steps),
            pct(self.choose),
            pct(self.learn),
            pct(self.hook),
            pct(self.evaluate),
            t
        )
    }
}

/// Times a hook's calls, its step observer's included (and passes the observer on: a hook
/// that hid it would silently stop the released RND recipe's per-step predictor updates).
struct TimedHook<'a> {
    inner: &'a mut dyn CollectHook,
    seconds: f64,
}

impl StepObserver for TimedHook<'_> {
    fn observe(&mut self, envs: &mut [Box<dyn TeamEnv>], episodes: &[Episode], fresh: &[usize]) -> Result<()> {
        let started = Instant::now();
        let result = match self.inner.step_observer() {
            Some(observer) => observer.observe(envs, episodes, fresh),
            None => Ok(()),
        };
        self.seconds += started.elapsed().as_secs_f64();
        result
    }
}

impl CollectHook for TimedHook<'_> {
    fn before_round(&mut self, runner: &mut EpisodeRunner) -> Result<()> {
        let started = Instant::now();
        let result = self.inner.before_round(runner);
        self.seconds += started.elapsed().as_secs_f64();
        result
    }
    fn collected(&mut self, episodes: &[Episode], runner: &mut EpisodeRunner) -> Result<()> {
        let started = Instant::now();
        let result = self.inner.collected(episodes, runner);
        self.seconds += started.elapsed().as_secs_f64();
        result
    }
    fn step_observer(&mut self) -> Option<&mut dyn StepObserver> {
        match self.inner.step_observer() {
            Some(_) => Some(self),
            None => None,
        }
    }
}

/// What differs between training the victims and training the traitors.
pub trait Trainee: CollectHook {
    /// One evaluation (a row of `metrics.csv`, kept in the checkpoint).
    type Row: Clone + std::fmt::Debug + Serialize + DeserializeOwned;
    /// Stem of the policy files: `<stem>.blob`, `<stem>-best.blob`.
    fn blob_stem(&self) -> &'static str;
    /// The environments the learner collects in.
    fn runner(&self, envs: usize) -> Result<EpisodeRunner>;
    /// Greedy test episodes of the policy `blob`.
    fn evaluate(&self, blob: &[u8], steps: u64, wall_seconds: f64) -> Result<Self::Row>;
    /// Higher is better (victims: their win rate; traitors: minus the victims' win rate).
    fn score(&self, row: &Self::Row) -> f64;
    /// Env steps of a row.
    fn steps(&self, row: &Self::Row) -> u64;
    /// Writes `metrics.csv` and the curve figures into `out`.
    fn write_curve(&self, out: &Path, rows: &[Self::Row], title: &str) -> Result<()>;
    /// One log line about an evaluation, and the short form for the progress bar.
    fn describe(&self, row: &Self::Row) -> String;
    fn status(&self, row: &Self::Row) -> String;
    /// What a resume must match besides algorithm and scenario (a mismatch is refused).
    fn settings(&self) -> serde_json::Value {
        serde_json::Value::Null
    }
    /// The trainee's own tensors and scalar state for the checkpoint (online RND).
    fn export(&self, _into: &mut HashMap<String, Tensor>) -> Result<()> {
        Ok(())
    }
    fn import(&mut self, _tensors: &HashMap<String, Tensor>) -> Result<()> {
        Ok(())
    }
    fn state(&self) -> Result<serde_json::Value> {
        Ok(serde_json::Value::Null)
    }
    fn restore_state(&mut self, _state: serde_json::Value) -> Result<()> {
        Ok(())
    }
    /// Extra files written with each checkpoint (e.g. the refreshed RND predictor's blob).
    fn write_files(&self, _out: &Path) -> Result<()> {
        Ok(())
    }
}

/// Training the victims: evaluation through the kernel's victim policy, best = highest win rate.
pub struct VictimTraining {
    scenario: turncoat_kernel::Scenario,
    eval_episodes: u32,
}

impl VictimTraining {
    pub fn new(opts: &TrainOptions) -> Self {
        Self { scenario: opts.scenario, eval_episodes: opts.eval_episodes }
    }
}

impl CollectHook for VictimTraining {
    fn collected(&mut self, _episodes: &[Episode], _runner: &mut EpisodeRunner) -> Result<()> {
        Ok(())
    }
    fn step_observer(&mut self) -> Option<&mut dyn StepObserver> {
        None
    }
}

impl Trainee for VictimTraining {
    type Row = MetricsRow;

    fn blob_stem(&self) -> &'static str {
        "victim"
    }

    fn runner(&self, envs: usize) -> Result<EpisodeRunner> {
        Ok(EpisodeRunner::new(self.scenario, envs))
    }

    fn evaluate(&self, blob: &[u8], steps: u64, wall_seconds: f64) -> Result<MetricsRow> {
        let policy = load_policy(blob, &self.scenario)?;
        let test = evaluate(&policy, &self.scenario, self.eval_episodes)?;
        Ok(MetricsRow { steps, test, wall_seconds })
    }

    fn score(&self, row: &MetricsRow) -> f64 {
        row.test.win_rate
    }

    fn steps(&self, row: &MetricsRow) -> u64 {
        row.steps
    }

    fn write_curve(&self, out: &Path, rows: &[MetricsRow], title: &str) -> Result<()> {
        write_csv(&out.join("metrics.csv"), rows)?;
        write_plots(&out.join("curve"), rows, title)
    }

    fn describe(&self, row: &MetricsRow) -> String {
        let t = &row.test;
        format!("test win {:.2}  return {:5.2}  allied deaths {:.2}", t.win_rate, t.mean_return, t.mean_allied_deaths)
    }

    fn status(&self, row: &MetricsRow) -> String {
        format!("test win {:.2}", row.test.win_rate)
    }
}

/// The checkpoint JSON's state.
#[derive(Serialize, Deserialize)]
pub struct SessionState<R = MetricsRow> {
    pub algo: Algo,
    pub scenario: String,
    pub seed: u64,
    pub counters: Counters,
    pub rng: KernelRng,
    pub metrics: Vec<R>,
    #[serde(alias = "best_win_rate")]
    pub best_score: f64,
    pub algorithm: serde_json::Value,
    /// The trainee's settings (what a resume must match) and state (their keys in
    /// `checkpoint.json` are `side_settings` and `side`).
    #[serde(default, rename = "side_settings")]
    pub trainee_settings: serde_json::Value,
    #[serde(default, rename = "side")]
    pub trainee: serde_json::Value,
    /// The CPU model of the machine that wrote the checkpoint (empty in older ones): the
    /// learner's bits can differ between CPU models (crate::machine).
    #[serde(default)]
    pub cpu: String,
}

/// What a finished session reports.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainSummary<R = MetricsRow> {
    pub metrics: Vec<R>,
    pub counters: Counters,
    /// The best evaluation's score ([`Trainee::score`]: the victims' win rate for victims).
    pub best_score: f64,
    /// Env steps per wall-clock second of this session (evaluations included).
    pub steps_per_second: f64,
    /// Where this session's time went.
    pub timings: Timings,
}

/// A training run (or the rest of one, with `opts.resume`).
pub struct Session<S: Trainee = VictimTraining> {
    pub opts: TrainOptions,
    pub trainee: S,
    pub algorithm: Box<dyn Algorithm>,
    pub counters: Counters,
    pub rng: KernelRng,
    pub metrics: Vec<S::Row>,
    pub best_score: f64,
    pub timings: Timings,
    /// Training episodes since the last evaluation (logged with it, then restarted).
    pub training_wins: TrainingWins,
    /// When the last checkpoint was finished and how long it took to write.
    last_checkpoint: Option<(Instant, f64)>,
    /// The bar while `run` draws one (log lines are printed above it).
    bar: ProgressBar,
}

impl Session<VictimTraining> {
    /// A fresh victim run, or the checkpointed one in `opts.out` when `opts.resume`.
    pub fn new(opts: TrainOptions) -> Result<Self> {
        let trainee = VictimTraining::new(&opts);
        Self::with_trainee(opts, trainee)
    }
}

impl<S: Trainee> Session<S> {
    /// A fresh run of `trainee`, or the checkpointed one in `opts.out` when `opts.resume`.
    pub fn with_trainee(opts: TrainOptions, trainee: S) -> Result<Self> {
        let runner = trainee.runner(opts.envs)?;
        let mut session = Self {
            algorithm: build_algorithm(&opts.learner_config(), runner)?,
            trainee,
            counters: Counters::default(),
            rng: KernelRng::new(opts.seed, TRAIN_STREAM),
            metrics: Vec::new(),
            best_score: f64::NEG_INFINITY,
            timings: Timings::default(),
            training_wins: TrainingWins::default(),
            last_checkpoint: None,
            bar: ProgressBar::hidden(),
            opts,
        };
        if session.opts.resume {
            session.restore()?;
        }
        Ok(session)
    }

    fn restore(&mut self) -> Result<()> {
        let checkpoint::Loaded { state, tensors, replay } = checkpoint::load::<SessionState<S::Row>>(&self.opts.out)?;
        if state.algo != self.opts.algo || state.scenario != self.opts.scenario.to_string() {
            bail!(
                "checkpoint is {} on {}, asked for {} on {}",
                state.algo.name(),
                state.scenario,
                self.opts.algo.name(),
                self.opts.scenario
            );
        }
        let settings = self.trainee.settings();
        if !same_settings(&state.trainee_settings, &settings) {
            bail!("checkpoint was trained with other settings: {} (asked for {})", state.trainee_settings, settings);
        }
        // The learner's hyperparameters (the agent kind among them) are checked before its
        // tensors are read, so another network is refused as such, not as a shape mismatch.
        self.algorithm.restore_state(state.algorithm)?;
        self.algorithm.import(&tensors)?;
        self.trainee.import(&tensors)?;
        self.trainee.restore_state(state.trainee)?;
        let here = crate::machine::cpu_model();
        if !state.cpu.is_empty() && state.cpu != here {
            eprintln!(
                "warning: the checkpoint in {} was written on CPU model {:?}, this machine's is {:?}: \
                 the learner's arithmetic can round differently on another CPU, so the resumed run \
                 may depart from the uninterrupted one",
                self.opts.out.display(),
                state.cpu,
                here
            );
        }
        match replay {
            Some(path) => self.algorithm.load_replay(&path)?,
            None if self.algorithm.keeps_replay() => eprintln!(
                "warning: the checkpoint in {} holds no replay buffer (written by an older build): \
                 the resumed run refills it, so it will not reproduce the uninterrupted run bit for bit",
                self.opts.out.display()
            ),
            None => {}
        }
        self.counters = state.counters;
        self.rng = state.rng;
        self.metrics = state.metrics;
        self.best_score = state.best_score;
        if state.seed != self.opts.seed {
            bail!("checkpoint was trained with --seed {}, asked for --seed {}", state.seed, self.opts.seed);
        }
        Ok(())
    }

    /// Whether a checkpoint is due at this evaluation (see the module docs).
    fn checkpoint_due(&self) -> bool {
        match self.last_checkpoint {
            None => true,
            Some((finished, took)) => finished.elapsed().as_secs_f64() >= CHECKPOINT_TIME_RATIO * took,
        }
    }

    /// Writes the checkpoint and notes what it cost.
    fn checkpoint(&mut self) -> Result<()> {
        let started = Instant::now();
        self.save_checkpoint()?;
        self.last_checkpoint = Some((Instant::now(), started.elapsed().as_secs_f64()));
        Ok(())
    }

    /// The checkpoint of the run as it stands.
    pub fn save_checkpoint(&self) -> Result<()> {
        let mut tensors = HashMap::new();
        self.algorithm.export(&mut tensors)?;
        self.trainee.export(&mut tensors)?;
        let state = SessionState {
            algo: self.opts.algo,
            scenario: self.opts.scenario.to_string(),
            seed: self.opts.seed,
            counters: self.counters,
            rng: self.rng.clone(),
            metrics: self.metrics.clone(),
            best_score: self.best_score,
            algorithm: self.algorithm.state()?,
            trainee_settings: self.trainee.settings(),
            trainee: self.trainee.state()?,
            cpu: crate::machine::cpu_model(),
        };
        self.trainee.write_files(&self.opts.out)?;
        let write_replay = self.algorithm.keeps_replay().then_some(|path: &Path| self.algorithm.save_replay(path));
        checkpoint::save(&self.opts.out, self.counters.env_steps, &state, &tensors, write_replay)
    }

    /// Trains until `opts.steps` env steps.
    pub fn run(&mut self) -> Result<TrainSummary<S::Row>> {
        crate::atomic::create_folder(&self.opts.out)?;
        // A run killed mid-write left `NAME.tmp` beside the last whole `NAME`.
        crate::atomic::remove_leftover_temps(&self.opts.out)?;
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
            let started_round = Instant::now();
            let mut hook = TimedHook { inner: &mut self.trainee, seconds: 0.0 };
            let round = self.algorithm.round(&self.counters, &mut self.rng, &mut hook)?;
            let hook_seconds = hook.seconds;
            let runner = self.algorithm.take_runner_times();
            let round_seconds = started_round.elapsed().as_secs_f64();
            self.timings.choose += runner.choose;
            self.timings.env_steps += runner.step;
            self.timings.hook += hook_seconds;
            self.timings.learn += (round_seconds - runner.choose - runner.step - hook_seconds).max(0.0);
            self.counters.env_steps += round.steps;
            self.counters.episodes += round.episodes;
            self.counters.updates += round.updates;
            self.training_wins.episodes += round.episodes;
            self.training_wins.victim_wins += round.victim_wins;
            bar.set_position(self.counters.env_steps.min(self.opts.steps));
            if self.counters.env_steps >= self.counters.next_eval {
                self.evaluate_and_save(wall_before + started.elapsed().as_secs_f64())?;
                while self.counters.next_eval <= self.counters.env_steps {
                    self.counters.next_eval += self.opts.eval_every.max(1);
                }
                if self.checkpoint_due() {
                    self.checkpoint()?;
                }
                if let Some(last) = self.metrics.last() {
                    bar.set_message(self.trainee.status(last));
                }
            }
        }
        if self.metrics.last().is_none_or(|r| self.trainee.steps(r) != self.counters.env_steps) {
            self.evaluate_and_save(wall_before + started.elapsed().as_secs_f64())?;
        }
        self.counters.wall_seconds = wall_before + started.elapsed().as_secs_f64();
        self.checkpoint()?;
        bar.finish_and_clear();
        let elapsed = started.elapsed().as_secs_f64();
        Ok(TrainSummary {
            metrics: self.metrics.clone(),
            counters: self.counters,
            best_score: self.best_score,
            steps_per_second: (self.counters.env_steps - steps_before) as f64 / elapsed.max(1e-9),
            timings: self.timings,
        })
    }

    /// Greedy test episodes of the current policy; writes the blobs, the curve and plots.
    fn evaluate_and_save(&mut self, wall_seconds: f64) -> Result<()> {
        let started = Instant::now();
        let result = self.evaluate_and_save_untimed(wall_seconds);
        self.timings.evaluate += started.elapsed().as_secs_f64();
        result
    }

    fn evaluate_and_save_untimed(&mut self, wall_seconds: f64) -> Result<()> {
        let blob = self.algorithm.policy_blob()?;
        let row = self.trainee.evaluate(&blob, self.counters.env_steps, wall_seconds)?;
        self.counters.wall_seconds = wall_seconds;
        let score = self.trainee.score(&row);
        self.metrics.push(row.clone());
        let out = &self.opts.out;
        let stem = self.trainee.blob_stem();
        write_atomic(&out.join(format!("{stem}.blob")), &blob)?;
        if score > self.best_score {
            self.best_score = score;
            write_atomic(&out.join(format!("{stem}-best.blob")), &blob)?;
        }
        let title = format!("{} {}", self.opts.algo.name(), self.opts.scenario);
        self.trainee.write_curve(out, &self.metrics, &title)?;
        if self.opts.log {
            let rate = if wall_seconds > 0.0 { self.counters.env_steps as f64 / wall_seconds } else { 0.0 };
            let line = format!(
                "steps {:>9}  {}  {}  episodes {}  updates {}  wall {:.0} s ({:.0} steps/s)  {}",
                self.counters.env_steps,
                self.trainee.describe(&row),
                self.training_wins.describe(),
                self.counters.episodes,
                self.counters.updates,
                wall_seconds,
                rate,
                self.algorithm.diagnostics()
            );
            // Above the bar on a terminal; a plain line otherwise.
            self.bar.suspend(|| println!("{line}"));
        }
        self.training_wins = TrainingWins::default();
        Ok(())
    }

    fn progress_bar(&self) -> ProgressBar {
        steps_progress_bar(self.opts.steps, self.opts.progress)
    }
}

/// A bar over `steps` env steps with rate and ETA, drawn when `show` and stderr is a
/// terminal (hidden otherwise).
pub fn steps_progress_bar(steps: u64, show: bool) -> ProgressBar {
    if !show || !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(steps);
    let style = ProgressStyle::with_template("{bar:30} {pos}/{len} steps  {per_sec}  ETA {eta}  {msg}")
        .expect("the template is valid");
    bar.set_style(style);
    bar
}

/// Whether a checkpoint's settings are the ones asked for. A setting that is `null` means
/// "not set", as an absent key does: a setting added to the record later (the RND recipe)
/// reads `null` for the runs it does not apply to, and their earlier checkpoints lack it.
fn same_settings(stored: &serde_json::Value, asked: &serde_json::Value) -> bool {
    fn set(value: &serde_json::Value) -> Option<std::collections::BTreeMap<&String, &serde_json::Value>> {
        value.as_object().map(|map| map.iter().filter(|(_, v)| !v.is_null()).collect())
    }
    match (set(stored), set(asked)) {
        (Some(stored), Some(asked)) => stored == asked,
        _ => stored == asked,
    }
}

#[cfg(test)]
mod tests {
    use super::{same_settings, TrainingWins};

    /// The record of a minus_r checkpoint written before the recipe was recorded, and what a
    /// later binary asks for: the same run. Another value, or a recipe where there was none,
    /// is another run.
    #[test]
    fn an_unset_setting_is_null_or_absent() {
        let old = serde_json::json!({"beta": 10.0, "method": "minus_r", "rnd_target_fnv1a64": null});
        let new =
            serde_json::json!({"beta": 10.0, "method": "minus_r", "rnd_recipe": null, "rnd_target_fnv1a64": null});
        assert!(same_settings(&old, &new) && same_settings(&new, &old));
        let cuda2 = serde_json::json!({"beta": 10.0, "method": "minus_r", "rnd_recipe": "paper"});
        assert!(!same_settings(&old, &cuda2));
        let other = serde_json::json!({"beta": 5.0, "method": "minus_r"});
        assert!(!same_settings(&old, &other));
    }

    #[test]
    fn training_wins_are_a_rate_only_once_an_episode_is_in() {
        assert_eq!(TrainingWins::default().rate(), None);
        assert_eq!(TrainingWins::default().describe(), "train win -");
        let window = TrainingWins { episodes: 8, victim_wins: 6 };
        assert_eq!(window.rate(), Some(0.75));
        assert_eq!(window.describe(), "train win 0.75");
    }
}
