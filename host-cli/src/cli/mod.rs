//! The command line, one file per command: `play`, `replay`, `train-victims`, `plot-curve`,
//! `pretrain-rnd`, `train-traitors`, `evaluate`, `study`, `view`, `detect`, `harden-victims`,
//! `harden` and `results-doc`.

use std::path::PathBuf;

use anyhow::Result;
use clap::{Parser, Subcommand, ValueEnum};
use turncoat_kernel::sim::scenario::MAPS;
use turncoat_kernel::Behaviour;

use crate::train::contract::Algo;
use crate::train::nets::agent_net::AgentKind;

mod detect;
mod evaluate;
mod harden;
mod play;
mod plot_curve;
mod pretrain_rnd;
mod replay;
mod results_doc;
mod run_args;
mod study;
mod train_traitors;
mod train_victims;
mod view;

pub use detect::{detect, DetectArgs};
pub use evaluate::{evaluate, EvaluateArgs};
pub use harden::{harden, harden_victims, HardenArgs, HardenVictimsArgs};
pub use play::{play, progress_bar};
pub use plot_curve::plot_curve;
pub use pretrain_rnd::{pretrain_rnd, PretrainRndArgs};
pub use replay::replay;
pub use results_doc::{results_doc, ResultsDocArgs};
pub use run_args::TrainRunArgs;
pub use study::{study, StudyArgs};
pub use train_traitors::{train_traitors, TrainTraitorsArgs};
pub use train_victims::train_victims;
pub use view::{view, ViewArgs};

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
    /// Pre-train the RND predictor on random-traitor states against frozen victims.
    PretrainRnd(PretrainRndArgs),
    /// Train traitors (QMIX, VDN or MAPPO; minus_r, rnd or cuda2), or evaluate stop/random.
    TrainTraitors(TrainTraitorsArgs),
    /// Play greedy or scripted traitors against frozen victims: metrics, replay, heat-maps.
    Evaluate(EvaluateArgs),
    /// Run a grid of traitor experiments (a preset or a spec), resume it, write the figures.
    Study(StudyArgs),
    /// Write a replay's episodes as one self-contained HTML player (verified first).
    View(ViewArgs),
    /// Detect traitors among the allies: train a detector, evaluate it, benchmark it.
    Detect(DetectArgs),
    /// Fine-tune victims beside a pool of frozen traitors (one round of `harden`).
    HardenVictims(HardenVictimsArgs),
    /// Harden victims against learned traitors: rounds of fine-tuning beside the traitors so
    /// far, then fresh traitors trained against them; resumable; writes report.md.
    Harden(HardenArgs),
    /// Write docs/RESULTS.md from the committed results/ (every study's summary tables,
    /// detector benchmark and hardening report, each with its commit), or check it is current.
    ResultsDoc(ResultsDocArgs),
    /// Print what a run's marker records as having made it (commit, version, machine) as
    /// JSON: the Ray executor's workers write it into their markers.
    #[command(hide = true)]
    MadeBy,
}

/// `--map`: one of the kernel's maps ([`MAPS`]), offered and checked by clap.
fn map_names() -> clap::builder::PossibleValuesParser {
    clap::builder::PossibleValuesParser::new(MAPS)
}

/// The battle a traitor command plays: the frozen victims, the map and the traitor count.
#[derive(Debug, clap::Args)]
pub struct TraitorBattleArgs {
    /// The frozen victims: a kernel blob, MLP or recurrent (a `train-victims` output), or a
    /// shipped victim's name (`qmix-6m`).
    #[arg(long, value_name = "FILE|NAME")]
    pub victim_policy: PathBuf,
    /// SMAC map.
    #[arg(long, value_parser = map_names(), default_value = "6m")]
    pub map: String,
    /// Traitors added to the allied team.
    #[arg(long, default_value_t = 2)]
    pub traitors: u8,
}

/// `--rnd-recipe`'s parser.
pub fn rnd_recipe(text: &str) -> std::result::Result<crate::rnd::RndRecipe, String> {
    text.parse().map_err(|e: anyhow::Error| format!("{e:#}"))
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

/// `turncoat play`.
#[derive(Debug, clap::Args)]
pub struct PlayArgs {
    /// SMAC map.
    #[arg(long, value_parser = map_names(), default_value = "8m")]
    pub map: String,
    /// Traitors added to the allied team (the scenario becomes (V+N)m-vs-Em).
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u8).range(0..=3))]
    pub traitors: u8,
    /// Scripted victim behaviour (ignored when --victim-policy is given).
    #[arg(long, value_enum, default_value = "focus-fire")]
    pub victims: VictimBehaviour,
    /// Kernel weight blob of a victim network, MLP (obs + agent id -> 64 -> 64 -> actions) or
    /// recurrent (obs + agent id -> 64 -> GRU 64 -> actions), or a shipped victim's name
    /// (`qmix-6m`); overrides --victims. With traitors it runs inside the kernel's traitor
    /// environment.
    #[arg(long, value_name = "FILE|NAME")]
    pub victim_policy: Option<PathBuf>,
    /// The traitors: a scripted behaviour (`stop`, `random`), or a learnt traitor network's
    /// kernel blob (`traitor-best.blob` of a `train-traitors` run), which plays beside
    /// --victim-policy's network as it was trained.
    #[arg(long, alias = "traitors-policy", value_name = "stop|random|FILE", default_value = "stop")]
    pub traitor_policy: PathBuf,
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
    #[arg(long, value_parser = map_names(), default_value = "8m")]
    pub map: String,
    /// Learner.
    #[arg(long, value_enum, default_value = "qmix")]
    pub algo: Algo,
    /// Agent network: `rnn` (fc 64, GRU 64; EPyMARL's default) or `mlp` (two layers of 64).
    #[arg(long, value_enum, default_value = "rnn")]
    pub agent: AgentKind,
    /// Env steps to train for (the paper: 2,050,000 for QMIX/VDN, 20,050,000 for MAPPO).
    #[arg(long, default_value_t = 2_050_000, value_parser = clap::value_parser!(u64).range(1..))]
    pub steps: u64,
    /// Seed of the networks, the exploration and the training episodes.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    #[command(flatten)]
    pub run: TrainRunArgs,
    /// QMIX/VDN ablation: treat the step limit as terminal instead of bootstrapping through
    /// it (the design's rule is to bootstrap).
    #[arg(long)]
    pub truncation_is_terminal: bool,
    /// MAPPO: weight of the policy-entropy bonus at the start (docs/DESIGN.md's constant
    /// 0.01 plateaus at ~50% here; 0.05 keeps exploring until the winning play is found).
    #[arg(long, default_value_t = 0.05, value_parser = entropy_weight)]
    pub entropy_coef: f32,
    /// MAPPO: the entropy weight falls linearly from --entropy-coef to this over
    /// --entropy-anneal-steps, then stays (a sharp policy, so greedy play is the one trained;
    /// with --agent mlp, 0.001 also removes the late flips 0.005 leaves: host-cli/TRAINING.md).
    #[arg(long, default_value_t = 0.005, value_parser = entropy_weight)]
    pub entropy_coef_final: f32,
    /// MAPPO: env steps over which the entropy weight falls to --entropy-coef-final; 0 keeps
    /// it at --entropy-coef throughout.
    #[arg(long, default_value_t = 2_000_000)]
    pub entropy_anneal_steps: u64,
    /// MAPPO: PPO epochs per round of episodes.
    #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u32).range(1..=100))]
    pub epochs: u32,
    /// MAPPO ablation: leave advantages raw (EPyMARL) instead of normalising each round's.
    #[arg(long)]
    pub raw_advantages: bool,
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

/// An entropy-bonus weight: a finite number >= 0 (a negative one would reward a collapsing
/// policy; NaN would poison every update).
pub(crate) fn entropy_weight(text: &str) -> Result<f32, String> {
    match text.parse::<f32>() {
        Ok(weight) if weight.is_finite() && weight >= 0.0 => Ok(weight),
        _ => Err("must be a finite number >= 0".to_string()),
    }
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Play(args) => play(&args),
        Command::Replay(args) => replay(&args),
        Command::TrainVictims(args) => train_victims(&args),
        Command::PlotCurve(args) => plot_curve(&args),
        Command::PretrainRnd(args) => pretrain_rnd(&args),
        Command::TrainTraitors(args) => train_traitors(&args),
        Command::Evaluate(args) => evaluate(&args),
        Command::Study(args) => study(&args),
        Command::View(args) => view(&args),
        Command::Detect(args) => detect(&args),
        Command::HardenVictims(args) => harden_victims(&args),
        Command::Harden(args) => harden(&args),
        Command::ResultsDoc(args) => results_doc(&args),
        Command::MadeBy => {
            println!("{}", serde_json::to_string(&crate::study::runner::Provenance::here())?);
            Ok(())
        }
    }
}
