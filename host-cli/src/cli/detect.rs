//! `turncoat detect`: train a traitor detector, evaluate one, or run the
//! leave-one-method-out benchmark (see `docs/DEFENCE.md`).

use std::path::{Path, PathBuf};

use anyhow::{ensure, Context, Result};
use clap::Subcommand;

use super::pretrain_rnd::traitor_scenario;
use super::train_traitors::traitor_setup;
use crate::atomic::write_atomic;
use crate::detect::benchmark::{
    alone_traces, benchmark, traces_of, BenchmarkOptions, ALONE_CALIBRATION_OFFSET, ALONE_TRAIN_OFFSET,
};
use crate::detect::episodes::NamedTraitor;
use crate::detect::formation::Formation;
use crate::detect::metrics::{DetectionReport, ScoredEpisode};
use crate::detect::model::{blob_path, DetectorModel};
use crate::detect::train::{epoch_bar, train_detector, TrainOptions};
use crate::detect::Detector;
use crate::study::owner::RUN_LOCK;
use crate::study::plan::DONE_MARKER;
use crate::train::run::checkpoint::CHECKPOINT_JSON;
use crate::traitors::evaluation::TEST_SEED_BASE;
use crate::traitors::{Method, TraitorSetup};

/// `turncoat detect`.
#[derive(Debug, clap::Args)]
pub struct DetectArgs {
    #[command(subcommand)]
    pub command: DetectCommand,
}

/// The detector's subcommands.
#[derive(Debug, Subcommand)]
pub enum DetectCommand {
    /// Train a detector on episodes with the given traitors (and traitor-free ones) and fix
    /// its threshold at 5% false positives on traitor-free episodes.
    Train(DetectTrainArgs),
    /// Score a detector on test episodes: per-unit ROC AUC by step, detection delay.
    Evaluate(DetectEvaluateArgs),
    /// Leave-one-method-out: per attacker family, train without it and test on it.
    Benchmark(DetectBenchmarkArgs),
}

/// The battle the detector watches.
#[derive(Debug, clap::Args)]
pub struct DetectBattleArgs {
    /// The frozen victims: a kernel blob or a shipped victim's name.
    #[arg(long, value_name = "FILE|NAME", default_value = "qmix-6m")]
    pub victim_policy: PathBuf,
    /// SMAC map.
    #[arg(long, value_parser = super::map_names(), default_value = "6m")]
    pub map: String,
    /// Traitors added to the allied team.
    #[arg(long, default_value_t = 2)]
    pub traitors: u8,
}

impl DetectBattleArgs {
    fn setup(&self) -> Result<TraitorSetup> {
        let scenario = traitor_scenario(&self.map, self.traitors)?;
        traitor_setup(scenario, &self.victim_policy, Method::MINUS_R, None, 10.0, 0.99)
    }
}

/// The detector's network and training.
#[derive(Debug, clap::Args)]
pub struct DetectorTrainingArgs {
    /// The network: `mean` (two ReLU layers on each state, the features' running mean as
    /// memory) or `gru` (EPyMARL's recurrent agent, one hidden state per unit).
    #[arg(long, value_enum, default_value = "mean")]
    pub model: DetectorModel,
    /// Width of the mean model's two hidden layers [default: 32] (the gru's is 64).
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..=1024))]
    pub hidden: Option<u16>,
    /// Passes over the training episodes [default: mean 6, gru 8].
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    pub epochs: Option<u32>,
    /// Adam's learning rate.
    #[arg(long, default_value_t = 2e-3)]
    pub lr: f64,
    /// Traitor-free episodes of the victims alone: as many to train on, as many again to
    /// fix the threshold on.
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u32).range(1..))]
    pub alone_episodes: u32,
}

impl DetectorTrainingArgs {
    fn options(&self, seed: u64) -> Result<TrainOptions> {
        ensure!(self.lr.is_finite() && self.lr > 0.0, "--lr must be a finite number > 0");
        let defaults = TrainOptions::of(self.model);
        if let Some(h) = self.hidden {
            ensure!(
                self.model == DetectorModel::Mean || usize::from(h) == defaults.hidden,
                "--hidden sets the mean model's width; the gru model is EPyMARL's agent of width {}",
                defaults.hidden
            );
        }
        Ok(TrainOptions {
            hidden: self.hidden.map_or(defaults.hidden, usize::from),
            epochs: self.epochs.unwrap_or(defaults.epochs),
            lr: self.lr,
            seed,
            ..defaults
        })
    }
}

/// `turncoat detect train`.
#[derive(Debug, clap::Args)]
pub struct DetectTrainArgs {
    #[command(flatten)]
    pub battle: DetectBattleArgs,
    /// A traitor policy to train against: `stop`, `random`, a traitor blob, or FAMILY=FILE
    /// (repeatable).
    #[arg(long, value_name = "stop|random|FILE|FAMILY=FILE", required = true)]
    pub traitor_policy: Vec<String>,
    /// Training episodes per traitor policy.
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u32).range(1..))]
    pub episodes: u32,
    /// Where the allies start in the training episodes: `shuffled` deals the spawn points out
    /// at random, so the traitors' back-row slot (the unit index) cannot be learned.
    #[arg(long, value_enum, default_value = "shuffled")]
    pub formation: Formation,
    /// Base seed of the training episodes and of the detector's weights.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    #[command(flatten)]
    pub training: DetectorTrainingArgs,
    /// Where the detector goes: a `.blob` file, or a folder that gets `detector.blob`.
    #[arg(long, value_name = "D")]
    pub out: PathBuf,
}

/// `turncoat detect evaluate`.
#[derive(Debug, clap::Args)]
pub struct DetectEvaluateArgs {
    /// A detector: a `detect train` output folder or its blob.
    #[arg(value_name = "D")]
    pub detector: PathBuf,
    #[command(flatten)]
    pub battle: DetectBattleArgs,
    /// The traitors of the test episodes (repeatable; each gets `--episodes` episodes).
    #[arg(long, value_name = "stop|random|FILE|FAMILY=FILE", required = true)]
    pub traitor_policy: Vec<String>,
    /// Test episodes per traitor policy.
    #[arg(long, default_value_t = 200, value_parser = clap::value_parser!(u32).range(1..))]
    pub episodes: u32,
    /// Where the allies start: `kernel` (the attackers as trained, traitors in the back row)
    /// or `shuffled` (spawn points dealt at random).
    #[arg(long, value_enum, default_value = "kernel")]
    pub formation: Formation,
    /// Base seed: episode k is reset with seed S + k (default: the traitor runs' test seeds).
    #[arg(long, default_value_t = TEST_SEED_BASE)]
    pub seed: u64,
    /// Print the report as JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// `turncoat detect benchmark`.
#[derive(Debug, clap::Args)]
pub struct DetectBenchmarkArgs {
    #[command(flatten)]
    pub battle: DetectBattleArgs,
    /// Learned traitors: every `*/traitor.blob` below this folder, their family the folder
    /// name up to its first `-` (`minus_r-s1`); `stop` and `random` are always added.
    #[arg(long, value_name = "DIR", default_value = "results/rnd-recipes/traitors/6m-2/qmix")]
    pub traitors_dir: PathBuf,
    /// Extra traitor policies (`FAMILY=FILE` or a blob in a family-named folder).
    #[arg(long, value_name = "FILE|FAMILY=FILE")]
    pub traitor_policy: Vec<String>,
    /// Training episodes per family (split over its policies).
    #[arg(long, default_value_t = 150, value_parser = clap::value_parser!(u32).range(1..))]
    pub episodes: u32,
    /// Test episodes per policy, in each formation.
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u32).range(1..))]
    pub test_episodes: u32,
    /// Base seed of the training episodes and the detectors' weights.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    #[command(flatten)]
    pub training: DetectorTrainingArgs,
    /// Folder of the table (benchmark.md, .csv, .json), figure and detectors.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

/// Runs a `detect` subcommand.
pub fn detect(args: &DetectArgs) -> Result<()> {
    match &args.command {
        DetectCommand::Train(a) => detect_train(a),
        DetectCommand::Evaluate(a) => detect_evaluate(a),
        DetectCommand::Benchmark(a) => detect_benchmark(a),
    }
}

fn parse_traitors(args: &[String], setup: &TraitorSetup) -> Result<Vec<NamedTraitor>> {
    args.iter().map(|a| NamedTraitor::parse(a, &setup.scenario)).collect()
}

fn detect_train(args: &DetectTrainArgs) -> Result<()> {
    let setup = args.battle.setup()?;
    let traitors = parse_traitors(&args.traitor_policy, &setup)?;
    let options = args.training.options(args.seed)?;
    let path = blob_path(&args.out);
    if let Some(dir) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let refs: Vec<&NamedTraitor> = traitors.iter().collect();
    let f = args.formation;
    let mut episodes = traces_of(&setup, &refs, args.episodes, args.seed, f, "training")?;
    let map = args.battle.map.as_str();
    let n = args.training.alone_episodes;
    episodes.extend(alone_traces(&setup, map, n, args.seed + ALONE_TRAIN_OFFSET, f, "training")?);
    let calibration = alone_traces(&setup, map, n, args.seed + ALONE_CALIBRATION_OFFSET, f, "calibration")?;
    eprintln!("training the detector on {} episodes", episodes.len());
    let bar = epoch_bar(options.epochs);
    let detector = train_detector(&episodes, &calibration, options, &bar)?;
    bar.finish_and_clear();
    write_atomic(&path, &detector.to_blob()?)?;
    println!(
        "detector ({}, hidden {}, threshold {:.4}) written to {}",
        detector.model().name(),
        detector.hidden(),
        detector.threshold,
        path.display()
    );
    Ok(())
}

fn detect_evaluate(args: &DetectEvaluateArgs) -> Result<()> {
    let detector = Detector::read(&args.detector)?;
    let setup = args.battle.setup()?;
    let traitors = parse_traitors(&args.traitor_policy, &setup)?;
    let refs: Vec<&NamedTraitor> = traitors.iter().collect();
    let episodes = traces_of(&setup, &refs, args.episodes, args.seed, args.formation, "test")?;
    let scored: Vec<ScoredEpisode> = episodes.iter().map(|e| ScoredEpisode::of(&detector, e)).collect();
    let report = DetectionReport::of(&scored, detector.threshold);
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    println!(
        "{}, traitors {}, {} test episodes from seed {}, {} formation",
        setup.scenario,
        args.traitor_policy.join(", "),
        report.episodes,
        args.seed,
        args.formation.name()
    );
    println!("| metric | value |\n|---|---|");
    for (name, value) in [
        ("per-unit ROC AUC, reset (starting positions only)", report.auc_step_0),
        ("per-unit ROC AUC, step 5", report.auc_step_5),
        ("per-unit ROC AUC, step 10", report.auc_step_10),
        ("per-unit ROC AUC, step 20", report.auc_step_20),
        ("per-unit ROC AUC, end", report.auc_end),
        ("traitors detected (above threshold at some step)", report.traitors_detected),
        ("detection delay, mean (steps, detected traitors)", report.mean_delay),
        ("detection delay, median", report.median_delay),
        ("victims flagged (false positives in these episodes)", report.victims_flagged),
        ("threshold (5% false positives, traitor-free)", f64::from(report.threshold)),
    ] {
        println!("| {name} | {value:.3} |");
    }
    Ok(())
}

/// Every `*/traitor.blob` one level below `dir`, in name order, but for runs still going or
/// stopped halfway (a `lock`, or a `checkpoint.json` without `done.json`): their blob is an
/// intermediate policy.
fn traitor_blobs(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    let entries = std::fs::read_dir(dir).with_context(|| format!("cannot read --traitors-dir {}", dir.display()))?;
    for entry in entries {
        let run = entry?.path();
        let blob = run.join("traitor.blob");
        if !blob.is_file() {
            continue;
        }
        let unfinished =
            run.join(RUN_LOCK).exists() || (run.join(CHECKPOINT_JSON).exists() && !run.join(DONE_MARKER).exists());
        if unfinished {
            eprintln!("skipping {}: the run has not finished", run.display());
        } else {
            out.push(blob);
        }
    }
    out.sort();
    Ok(out)
}

fn detect_benchmark(args: &DetectBenchmarkArgs) -> Result<()> {
    let setup = args.battle.setup()?;
    let mut names = vec!["stop".to_owned(), "random".to_owned()];
    names.extend(traitor_blobs(&args.traitors_dir)?.iter().map(|p| p.display().to_string()));
    names.extend(args.traitor_policy.iter().cloned());
    let traitors = parse_traitors(&names, &setup)?;
    let options = BenchmarkOptions {
        train_episodes: args.episodes,
        test_episodes: args.test_episodes,
        alone_episodes: args.training.alone_episodes,
        seed: args.seed,
        test_seed: TEST_SEED_BASE,
        train: args.training.options(args.seed)?,
    };
    let results = benchmark(&setup, args.battle.map.as_str(), &traitors, options, &args.out)?;
    print!("{}", std::fs::read_to_string(args.out.join("benchmark.md"))?);
    println!(
        "({} families; benchmark.md, .csv, .json, benchmark-policies.csv and auc-by-step.png in {})",
        results.len(),
        args.out.display()
    );
    Ok(())
}
