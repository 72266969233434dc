//! `turncoat harden-victims` (one round's fine-tuning of the victims beside a pool of
//! traitors) and `turncoat harden` (rounds of it, each followed by fresh traitors trained
//! against the hardened victims, run and resumed by the study runner, then the report).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use turncoat_kernel::nn::blob::{parse_blob, NetKind};
use turncoat_kernel::Scenario;

use super::run_args::TrainRunArgs;
use super::TraitorBattleArgs;
use crate::env::TraitorPool;
use crate::harden::plan::{HardenPlan, HardenSpec};
use crate::harden::report::report;
use crate::harden::training::{HardeningRow, HardeningTraining};
use crate::train::contract::Algo;
use crate::train::nets::agent_net::AgentKind;
use crate::train::options::TrainOptions;
use crate::train::session::Session;
use crate::traitors::Method;

/// `turncoat harden-victims`.
#[derive(Debug, clap::Args)]
pub struct HardenVictimsArgs {
    /// `--victim-policy` is the policy the victims start from.
    #[command(flatten)]
    pub battle: TraitorBattleArgs,
    /// A traitor policy of the pool: stop, random or a traitor blob (repeat the flag; each
    /// training episode draws one member uniformly from its seed).
    #[arg(long, value_name = "stop|random|FILE", required = true)]
    pub beside: Vec<String>,
    /// The victims' learner (the one that trained --victim-policy; its mixer or critic
    /// starts fresh, a blob holds only the agent network).
    #[arg(long, value_enum, default_value = "qmix")]
    pub algo: Algo,
    /// Env steps of fine-tuning.
    #[arg(long, default_value_t = 500_000, value_parser = clap::value_parser!(u64).range(1..))]
    pub steps: u64,
    /// Seed of the new networks (mixer, critic), the exploration and the training episodes.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    #[command(flatten)]
    pub run: TrainRunArgs,
    /// QMIX/VDN: exploration at the start, falling linearly to 0.05 over
    /// --epsilon-anneal-steps (default 0.05: the trained policy's own level, so fine-tuning
    /// starts from what the victims do rather than from random play).
    #[arg(long, default_value_t = 0.05)]
    pub epsilon_start: f32,
    #[arg(long, default_value_t = 50_000)]
    pub epsilon_anneal_steps: u64,
    /// Updates at the start in which only the fresh mixer (QMIX) or critic (MAPPO) learns
    /// and the loaded policy stays as it is (VDN has neither: it starts learning at once).
    #[arg(long, default_value_t = 200)]
    pub frozen_policy_updates: u64,
    /// Adam's learning rate (a tenth of training's 5e-4 by default: the policy is to be
    /// adjusted, not relearnt).
    #[arg(long, default_value_t = 5e-5)]
    pub lr: f64,
    /// MAPPO: weight of the policy-entropy bonus (default: the victims' final weight).
    #[arg(long, default_value_t = 0.005, value_parser = super::entropy_weight)]
    pub entropy_coef: f32,
}

/// The agent network a victim blob holds.
fn agent_kind_of(blob: &[u8]) -> Result<AgentKind> {
    let view = parse_blob(blob).map_err(|e| anyhow::anyhow!("victim policy: {e}"))?;
    Ok(match view.kind() {
        NetKind::Mlp => AgentKind::Mlp,
        NetKind::Gru => AgentKind::Rnn,
    })
}

pub fn harden_victims(args: &HardenVictimsArgs) -> Result<()> {
    anyhow::ensure!(
        (0.0..=1.0).contains(&args.epsilon_start),
        "--epsilon-start must be in [0, 1], got {}",
        args.epsilon_start
    );
    let scenario = super::pretrain_rnd::traitor_scenario(&args.battle.map, args.battle.traitors)?;
    let start = crate::traitors::setup::read_victim_blob(&args.battle.victim_policy, &scenario)?;
    let pool = TraitorPool::parse(&args.beside, &scenario)?;
    let out = args.run.out_dir()?;
    args.run.copy_checkpoint::<HardeningRow>(&out)?;
    let mut opts = TrainOptions::new(scenario, args.algo, args.steps, args.seed, out.clone());
    args.run.apply(&mut opts);
    opts.set_agent(agent_kind_of(&start)?);
    opts.q_config.epsilon_start = args.epsilon_start;
    opts.q_config.epsilon_anneal_steps = args.epsilon_anneal_steps;
    opts.mappo_config.entropy_coef = args.entropy_coef;
    let frozen = if args.algo == Algo::Vdn { 0 } else { args.frozen_policy_updates };
    opts.q_config.frozen_policy_updates = frozen;
    anyhow::ensure!(args.lr.is_finite() && args.lr > 0.0, "--lr must be a number > 0");
    opts.q_config.lr = args.lr;
    opts.mappo_config.lr = args.lr;
    opts.mappo_config.frozen_policy_updates = frozen;
    opts.progress = true;
    opts.log = true;
    let resume = opts.resume;
    let trainee = HardeningTraining::new(scenario, pool, args.run.eval_episodes, start.clone())?;
    let mut session = Session::with_trainee(opts, trainee).context("cannot start the hardening run")?;
    if !resume {
        session.algorithm.warm_start(&start).context("cannot start from --victim-policy")?;
    }
    let summary = session.run()?;
    let first = summary.metrics.first().cloned();
    let last = summary.metrics.last().cloned();
    let (Some(first), Some(last)) = (first, last) else { anyhow::bail!("the run made no evaluation") };
    println!(
        "done: {} victims hardened on {scenario} beside {} traitor policies, {} env steps; win alone {:.2} -> {:.2}, beside the pool {:.2} -> {:.2}; best min(alone, beside) {:.2}; {:.0} env steps/s this session; outputs in {}",
        args.algo.name(),
        args.beside.len(),
        summary.counters.env_steps,
        first.alone.win_rate,
        last.alone.win_rate,
        first.beside_mean(),
        last.beside_mean(),
        summary.best_score,
        summary.steps_per_second,
        out.display()
    );
    println!("time: {}", summary.timings.describe());
    Ok(())
}

/// `turncoat harden`.
#[derive(Debug, clap::Args)]
pub struct HardenArgs {
    /// The original victims: a kernel blob or a shipped victim's name.
    #[arg(long, value_name = "FILE|NAME", required_unless_present = "resume")]
    pub victim_policy: Option<PathBuf>,
    /// SMAC map.
    #[arg(long, value_parser = super::map_names(), default_value = "6m")]
    pub map: String,
    /// Traitors added to the allied team.
    #[arg(long, default_value_t = 2)]
    pub traitors: u8,
    /// The victims' learner, and the traitors' (the same, as in the paper).
    #[arg(long, value_enum, default_value = "qmix")]
    pub algo: Algo,
    /// Rounds of hardening (each: victims fine-tuned, then fresh traitors against them).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=20))]
    pub rounds: u32,
    /// Seeds, comma-separated: one independent hardening per seed.
    #[arg(long, value_delimiter = ',', default_value = "1")]
    pub seeds: Vec<u64>,
    /// The methods of each round's fresh traitors, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "minus_r,cuda2")]
    pub methods: Vec<Method>,
    /// Env steps of each round's victim fine-tuning.
    #[arg(long, default_value_t = 500_000, value_parser = clap::value_parser!(u64).range(1..))]
    pub victim_steps: u64,
    /// Env steps of each traitor run (default: the paper's budget of --algo).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub traitor_steps: Option<u64>,
    /// Env steps of each RND pre-training (cuda2, rnd).
    #[arg(long, default_value_t = 200_000, value_parser = clap::value_parser!(u64).range(1..))]
    pub rnd_steps: u64,
    /// Env steps between evaluations and checkpoints of every run.
    #[arg(long, default_value_t = 50_000, value_parser = clap::value_parser!(u64).range(1..))]
    pub eval_every: u64,
    /// Test episodes per evaluation, and per figure of the report.
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u32).range(1..))]
    pub eval_episodes: u32,
    /// QMIX/VDN: the victims' exploration at the start of each fine-tuning.
    #[arg(long, default_value_t = 0.05)]
    pub epsilon_start: f32,
    /// Output folder (harden.json, one folder per seed and round, report.md).
    #[arg(long, value_name = "DIR", required_unless_present = "resume", conflicts_with = "resume")]
    pub out: Option<PathBuf>,
    /// Continue the hardening in DIR (its harden.json holds the settings; finished runs
    /// are kept, a killed one resumes from its checkpoint).
    #[arg(long, value_name = "DIR")]
    pub resume: Option<PathBuf>,
    /// Runs in parallel (separate processes).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=64))]
    pub jobs: u32,
    /// Write the plan (harden.json) and stop.
    #[arg(long)]
    pub plan_only: bool,
    /// Write the report from the finished runs without running anything.
    #[arg(long, requires = "resume")]
    pub report_only: bool,
}

/// The victims as the runs (working in the hardening folder) name them: a shipped name as
/// it is, a file as an absolute path.
fn victims_arg(arg: &Path, scenario: &Scenario) -> Result<String> {
    crate::traitors::setup::read_victim_blob(arg, scenario)?;
    if arg.exists() {
        let path = std::fs::canonicalize(arg).with_context(|| format!("{}", arg.display()))?;
        return Ok(path.to_string_lossy().into_owned());
    }
    Ok(arg.to_string_lossy().into_owned())
}

pub fn harden(args: &HardenArgs) -> Result<()> {
    let (dir, plan) = match (&args.resume, &args.out) {
        (Some(dir), _) => (dir.clone(), HardenPlan::read(dir)?),
        (None, Some(out)) => {
            let victims = args.victim_policy.as_deref().context("--victim-policy is required")?;
            let scenario = super::pretrain_rnd::traitor_scenario(&args.map, args.traitors)?;
            let spec = HardenSpec {
                victims: victims_arg(victims, &scenario)?,
                map: args.map.clone(),
                traitors: args.traitors,
                algo: args.algo,
                rounds: args.rounds,
                seeds: args.seeds.clone(),
                methods: args.methods.clone(),
                victim_steps: args.victim_steps,
                traitor_steps: args.traitor_steps.unwrap_or_else(|| args.algo.paper_budget()),
                rnd_steps: args.rnd_steps,
                eval_every: args.eval_every,
                eval_episodes: args.eval_episodes,
                epsilon_start: args.epsilon_start,
            };
            let plan = HardenPlan::of(&spec)?;
            if let Ok(existing) = HardenPlan::read(out) {
                anyhow::ensure!(
                    existing.spec == spec,
                    "{} holds another hardening ({}): continue it with --resume, or choose another --out",
                    out.display(),
                    serde_json::to_string(&existing.spec)?
                );
            }
            plan.write(out)?;
            (out.clone(), plan)
        }
        (None, None) => anyhow::bail!("--out DIR or --resume DIR is required"),
    };
    println!(
        "hardening in {}: {} runs, {:.2}M env steps ({} round(s), seeds {:?})",
        dir.display(),
        plan.runs.len(),
        plan.total_steps() as f64 / 1e6,
        plan.spec.rounds,
        plan.spec.seeds
    );
    if args.plan_only {
        return Ok(());
    }
    if !args.report_only {
        let exe = std::env::current_exe().context("cannot find the turncoat binary")?;
        let outcomes = crate::study::runner::run_plan(&plan.runs, &dir, args.jobs as usize, &exe, true)?;
        let failed: Vec<&String> = outcomes.values().filter(|o| !o.ok).map(|o| &o.id).collect();
        anyhow::ensure!(failed.is_empty(), "{} run(s) failed: {failed:?} (their log.txt says why)", failed.len());
    }
    let report = report(&plan, &dir, plan.spec.eval_episodes)?;
    report.write(&dir, &plan.spec)?;
    let victims = crate::harden::report::publish_victims(&plan, &dir)?;
    println!("{}", report.to_markdown(&plan.spec));
    println!(
        "report.md, report.json and the hardened victims ({}) in {}",
        if victims.is_empty() { "none finished".to_owned() } else { victims.join(", ") },
        dir.display()
    );
    Ok(())
}
