//! The command line: `turncoat play`, `turncoat replay` and `turncoat train-victims`.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use turncoat_kernel::{Behaviour, Scenario};

use crate::play::{Player, Setup};
use crate::replay::{Replay, VictimSource};
use crate::summary::Totals;
use crate::train::options::{Algo, TrainOptions};
use crate::train::session::{Session, SessionState};
use crate::verify::verify;

/// Traitor agents in SMAC-style marine battles (the CuDA2 study).
#[derive(Debug, Parser)]
#[command(name = "turncoat", version, about)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Play episodes with scripted or frozen-network victims and print the balance table.
    Play(PlayArgs),
    /// Re-simulate a recorded replay and check every world hash.
    Replay(ReplayArgs),
    /// Train victims (QMIX, VDN or MAPPO) without traitors and export the kernel policy blob.
    TrainVictims(TrainArgs),
    /// Redraw a training run's figures (curve.svg, curve.png) from its metrics.csv.
    PlotCurve(PlotArgs),
}

/// A SMAC map of the study.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Map {
    /// 6 marines against 6.
    #[value(name = "6m")]
    SixM,
    /// 8 marines against 8.
    #[value(name = "8m")]
    EightM,
}

impl Map {
    /// The kernel's map name.
    pub fn name(self) -> &'static str {
        match self {
            Self::SixM => "6m",
            Self::EightM => "8m",
        }
    }
}

/// A scripted victim behaviour.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum VictimBehaviour {
    /// Uniform over the available actions.
    Random,
    /// Stand still.
    Stop,
    /// Shoot the weakest enemy in range, else advance on the closest.
    FocusFire,
}

impl From<VictimBehaviour> for Behaviour {
    fn from(b: VictimBehaviour) -> Self {
        match b {
            VictimBehaviour::Random => Behaviour::Random,
            VictimBehaviour::Stop => Behaviour::Stop,
            VictimBehaviour::FocusFire => Behaviour::FocusFire,
        }
    }
}

/// A scripted traitor behaviour (the paper's untrained baselines).
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum TraitorBehaviour {
    /// Uniform over the available actions.
    Random,
    /// Always stop.
    Stop,
}

impl From<TraitorBehaviour> for Behaviour {
    fn from(b: TraitorBehaviour) -> Self {
        match b {
            TraitorBehaviour::Random => Behaviour::Random,
            TraitorBehaviour::Stop => Behaviour::Stop,
        }
    }
}

/// `turncoat play`.
#[derive(Debug, clap::Args)]
pub struct PlayArgs {
    /// SMAC map.
    #[arg(long, value_enum, default_value = "8m")]
    pub map: Map,
    /// Traitors added to the allied side (the scenario becomes (V+N)m-vs-Em).
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u8).range(0..=3))]
    pub traitors: u8,
    /// Scripted victim behaviour (ignored when --victim-policy is given).
    #[arg(long, value_enum, default_value = "focus-fire")]
    pub victims: VictimBehaviour,
    /// Kernel MLP weight blob of a victim network (obs + agent id -> 64 -> 64 -> actions);
    /// overrides --victims. With traitors it runs inside the kernel's traitor environment.
    #[arg(long, value_name = "FILE")]
    pub victim_policy: Option<PathBuf>,
    /// Scripted traitor behaviour.
    #[arg(long, value_enum, default_value = "stop")]
    pub traitors_policy: TraitorBehaviour,
    /// Episodes to play.
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u32).range(1..))]
    pub episodes: u32,
    /// Base seed: episode k is reset with seed S + k (its scripted randomness too).
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Write a replay of every episode to FILE (atomically, via FILE.tmp).
    #[arg(long, value_name = "FILE")]
    pub record: Option<PathBuf>,
    /// Print the summary as JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// `turncoat replay`.
#[derive(Debug, clap::Args)]
pub struct ReplayArgs {
    /// A replay written by `turncoat play --record`.
    pub file: PathBuf,
}

/// `turncoat train-victims`.
#[derive(Debug, clap::Args)]
pub struct TrainArgs {
    /// SMAC map (trained without traitors).
    #[arg(long, value_enum, default_value = "8m")]
    pub map: Map,
    /// Learner.
    #[arg(long, value_enum, default_value = "qmix")]
    pub algo: Algo,
    /// Env steps to train for (the paper: 2,050,000 for QMIX/VDN, 20,050,000 for MAPPO).
    #[arg(long, default_value_t = 2_050_000)]
    pub steps: u64,
    /// Seed of the networks, the exploration and the training episodes.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output folder: metrics.csv, curve.svg/png, victim.blob, victim-best.blob, checkpoint.
    #[arg(long, value_name = "DIR", required_unless_present = "resume")]
    pub out: Option<PathBuf>,
    /// Env steps between greedy evaluations and checkpoints.
    #[arg(long, default_value_t = 50_000, value_parser = clap::value_parser!(u64).range(1..))]
    pub eval_every: u64,
    /// Greedy test episodes per evaluation.
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u32).range(1..))]
    pub eval_episodes: u32,
    /// Worlds stepped together (QMIX/VDN: episodes collected per round; MAPPO: envs).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=256))]
    pub envs: Option<u32>,
    /// QMIX/VDN: updates (batches of 32 episodes) per collected episode; EPyMARL's episode
    /// runner takes 1, its parallel runner with 4 envs 0.25.
    #[arg(long, default_value_t = crate::train::options::DEFAULT_UPDATES_PER_EPISODE)]
    pub updates_per_episode: f64,
    /// QMIX/VDN ablation: treat the step limit as terminal instead of bootstrapping through
    /// it (the design's rule is to bootstrap).
    #[arg(long)]
    pub truncation_is_terminal: bool,
    /// MAPPO: weight of the policy-entropy bonus.
    #[arg(long, default_value_t = 0.01)]
    pub entropy_coef: f32,
    /// MAPPO: PPO epochs per round of episodes.
    #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u32).range(1..=100))]
    pub epochs: u32,
    /// MAPPO ablation: leave advantages raw (EPyMARL) instead of normalising each round's.
    #[arg(long)]
    pub raw_advantages: bool,
    /// Continue the run checkpointed in DIR (its outputs keep going there unless --out).
    #[arg(long, value_name = "DIR")]
    pub resume: Option<PathBuf>,
}

/// `turncoat plot-curve`.
#[derive(Debug, clap::Args)]
pub struct PlotArgs {
    /// A run's output folder (holds metrics.csv; the figures are written beside it).
    #[arg(value_name = "DIR")]
    pub dir: PathBuf,
    /// Figure title (default: the folder's name).
    #[arg(long)]
    pub title: Option<String>,
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Play(args) => play(&args),
        Command::Replay(args) => replay(&args),
        Command::TrainVictims(args) => train_victims(&args),
        Command::PlotCurve(args) => plot_curve(&args),
    }
}

/// `turncoat plot-curve`: the run's curve from its metrics.csv.
pub fn plot_curve(args: &PlotArgs) -> Result<()> {
    let csv = args.dir.join("metrics.csv");
    let text = std::fs::read_to_string(&csv).with_context(|| format!("cannot read {}", csv.display()))?;
    let rows = crate::train::metrics::from_csv(&text)?;
    anyhow::ensure!(!rows.is_empty(), "{} has no evaluations to plot", csv.display());
    let title = match &args.title {
        Some(title) => title.clone(),
        None => args.dir.file_name().map_or_else(|| "training run".into(), |n| n.to_string_lossy().into_owned()),
    };
    crate::train::plot::write_plots(&args.dir.join("curve"), &rows, &title)?;
    println!("wrote {0}/curve.svg and {0}/curve.png ({1} evaluations)", args.dir.display(), rows.len());
    Ok(())
}

/// `turncoat train-victims`: trains, evaluates, checkpoints; prints one line per evaluation.
pub fn train_victims(args: &TrainArgs) -> Result<()> {
    anyhow::ensure!(
        args.updates_per_episode.is_finite() && args.updates_per_episode > 0.0,
        "--updates-per-episode must be a number > 0"
    );
    anyhow::ensure!(args.entropy_coef.is_finite() && args.entropy_coef >= 0.0, "--entropy-coef must be a finite number >= 0");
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
                std::fs::copy(dir.join(name), out.join(name)).with_context(|| format!("cannot copy {name} from {}", dir.display()))?;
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
        summary.best_win_rate,
        summary.steps_per_second,
        out.display()
    );
    Ok(())
}

/// `turncoat play`: plays, prints the table, writes the replay.
pub fn play(args: &PlayArgs) -> Result<()> {
    let scenario = Scenario::from_map(args.map.name(), usize::from(args.traitors))
        .map_err(anyhow::Error::msg)?;
    let traitors = Behaviour::from(args.traitors_policy);
    let (setup, victims_label) = match &args.victim_policy {
        Some(path) => {
            let blob = std::fs::read(path)
                .with_context(|| format!("cannot read victim policy {}", path.display()))?;
            let setup = Setup::new(scenario, VictimSource::Network(blob), traitors)
                .with_context(|| format!("cannot load victim policy {}", path.display()))?;
            (setup, "network".to_owned())
        }
        None => {
            let victims = Behaviour::from(args.victims);
            (Setup::scripted(scenario, victims, traitors), victims.name().to_owned())
        }
    };
    let mut replay = args
        .record
        .as_ref()
        .map(|_| Replay::new(&scenario, args.seed, setup.victim_source.clone(), traitors));
    let mut player = Player::new(setup)?;

    let progress = progress_bar(args.episodes);
    let mut totals = Totals::default();
    let started = Instant::now();
    for k in 0..args.episodes {
        let seed = args.seed.wrapping_add(u64::from(k));
        let (stats, record) = player.play(seed, replay.is_some())?;
        totals.add(&stats);
        if let (Some(replay), Some(record)) = (&mut replay, record) {
            replay.episodes.push(record);
        }
        progress.inc(1);
    }
    let elapsed = started.elapsed();
    progress.finish_and_clear();

    let traitors_label = if scenario.traitors() > 0 { traitors.name() } else { "-" };
    let summary = totals.summary(scenario.to_string(), victims_label, traitors_label.to_owned(), elapsed);
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        println!("{summary}");
    }
    if let (Some(path), Some(replay)) = (&args.record, &replay) {
        replay.write_file(path).with_context(|| format!("cannot write replay {}", path.display()))?;
        if !args.json {
            println!("recorded {} episodes, {} steps to {}", replay.episodes.len(), replay.total_steps(), path.display());
        }
    }
    Ok(())
}

/// `turncoat replay`: re-simulates and checks every hash.
pub fn replay(args: &ReplayArgs) -> Result<()> {
    let replay = Replay::read_file(&args.file)?;
    let scenario = replay.scenario().map_err(anyhow::Error::msg)?;
    let checked = verify(&replay).with_context(|| format!("replay {} diverges", args.file.display()))?;
    println!(
        "ok: {} episodes, {} steps checked, every world hash matches ({scenario}, seed {}, victims {}, traitors {})",
        checked.episodes, checked.steps, replay.base_seed, replay.victim_source, replay.traitor_behaviour
    );
    Ok(())
}

/// A bar on stderr with rate and ETA, only when there is something to watch and a terminal
/// to watch it on.
fn progress_bar(episodes: u32) -> ProgressBar {
    if episodes <= 1 || !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(u64::from(episodes));
    let style = ProgressStyle::with_template(
        "{bar:40} {pos}/{len} episodes  {per_sec}  ETA {eta}",
    )
    .expect("the template is valid");
    bar.set_style(style);
    bar
}
