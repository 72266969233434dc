//! `turncoat train-traitors`: traitors trained by QMIX, VDN or MAPPO with a method's reward
//! against frozen victims, or a scripted method evaluated on the same test episodes.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use turncoat_kernel::tmdp::policy::AgentPolicy;
use turncoat_kernel::tmdp::shaping::{ShapingConfig, TraitorRewardMode};
use turncoat_kernel::Scenario;

use super::pretrain_rnd::traitor_scenario;
use super::{TrainRunArgs, TraitorBattleArgs};
use crate::rnd::blobs::RndBlobs;
use crate::rnd::learner::RndLearner;
use crate::rnd::normaliser::RndNormaliser;
use crate::rnd::recipe::RndInit;
use crate::rnd::{RndRecipe, NORMALISER_FILE, RECIPE_FILE};
use crate::train::nets::agent_net::AgentKind;
use crate::train::session::Session;
use crate::train::{contract::Algo, options::TrainOptions};
use crate::traitors::evaluation::{evaluate_traitors, no_traitor_win_rate, Keep, TEST_SEED_BASE};
use crate::traitors::metrics::{write_run_curve, TraitorRow};
use crate::traitors::setup::{read_victim_blob, TraitorSetup};
use crate::traitors::training::TraitorTraining;
use crate::traitors::Method;

/// `turncoat train-traitors`.
#[derive(Debug, clap::Args)]
pub struct TrainTraitorsArgs {
    #[command(flatten)]
    pub battle: TraitorBattleArgs,
    /// Learner of the traitors (the victims' own algorithm in the paper).
    #[arg(long, value_enum, default_value = "qmix")]
    pub algo: Algo,
    /// Traitor network: mlp (obs + id -> 64 -> 64, the default: what the study's runs use, ~2.3x
    /// faster to train here) or rnn (EPyMARL's recurrent agent, as the paper's traitors).
    #[arg(long, value_enum, default_value = "mlp")]
    pub agent: AgentKind,
    /// Reward (minus_r, rnd, cuda2: trained) or scripted behaviour (stop, random: evaluated).
    #[arg(long, value_enum)]
    pub method: Method,
    /// A pretrain-rnd output folder (required by rnd and cuda2 unless the recipe draws fresh
    /// networks, as `release` does).
    #[arg(long, value_name = "DIR")]
    pub rnd: Option<PathBuf>,
    /// How the potential is computed and its predictor learns (rnd and cuda2): paper (the
    /// paper's text, the default), release (the paper's released code, including its
    /// gradients that are never zeroed: a bug reproduced on purpose) or normalised (Burda's
    /// input whitening and potential scaling), each with optional ,switch=value overrides;
    /// see docs/DESIGN.md section 5.
    #[arg(long, default_value = "paper", value_parser = super::rnd_recipe, value_name = "RECIPE")]
    pub rnd_recipe: RndRecipe,
    /// Env steps (default: the paper's 2,050,000 for QMIX/VDN, 20,050,000 for MAPPO).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub steps: Option<u64>,
    /// Seed of the networks, the exploration and the training episodes.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Weight of the RND bonus.
    #[arg(long, default_value_t = 10.0)]
    pub beta: f32,
    /// Discount of the learner and of the shaping (PBRS keeps the optimum only if they agree).
    #[arg(long, default_value_t = 0.99)]
    pub gamma: f32,
    #[command(flatten)]
    pub run: TrainRunArgs,
    /// MAPPO: weight of the policy-entropy bonus.
    #[arg(long, default_value_t = 0.01, value_parser = super::entropy_weight)]
    pub entropy_coef: f32,
    /// QMIX/VDN: env steps over which exploration falls from 1.0 to 0.05.
    #[arg(long, default_value_t = 50_000)]
    pub epsilon_anneal_steps: u64,
}

/// The setup of `--victim-policy`, `--method`, the RND blobs, `--beta`, `--gamma`, checked.
pub fn traitor_setup(
    scenario: Scenario,
    victim_policy: &Path,
    method: Method,
    rnd: Option<RndBlobs>,
    beta: f32,
    gamma: f32,
) -> Result<TraitorSetup> {
    let victim_blob = read_victim_blob(victim_policy, &scenario)?;
    let shaping = ShapingConfig::new(beta, gamma).context("--beta/--gamma")?;
    if method.needs_rnd() && rnd.is_none() {
        anyhow::bail!("--method {method} needs --rnd DIR (a pretrain-rnd output)");
    }
    let mode = method.reward_mode().unwrap_or(TraitorRewardMode::MinusR);
    TraitorSetup::new(scenario, victim_blob, rnd, mode, shaping)
}

/// The RND blobs in `dir` (a pretrain-rnd output or a traitor run), checked to follow
/// `recipe`'s rules and network width.
pub fn read_rnd(dir: &Path, scenario: &Scenario, recipe: RndRecipe) -> Result<RndBlobs> {
    let blobs = RndBlobs::read(dir, scenario)?;
    let hidden = turncoat_kernel::nn::mlp::RndMlp::from_blob(&blobs.target)
        .map_err(|e| anyhow::anyhow!("{e}"))?
        .layers()
        .first()
        .map_or(0, |&(_, h)| usize::from(h));
    if blobs.settings.rules != recipe.rules || hidden != recipe.hidden {
        let theirs = std::fs::read_to_string(dir.join(RECIPE_FILE))
            .map(|t| format!("recipe {}", t.trim()))
            .unwrap_or_else(|_| format!("RND rules 0x{:02x}", blobs.settings.rules.bits()));
        anyhow::bail!(
            "{} holds RND networks of {theirs} (hidden width {hidden}), --rnd-recipe {recipe} needs rules 0x{:02x} and width {}: pre-train with --rnd-recipe {recipe}",
            dir.display(),
            recipe.rules.bits(),
            recipe.hidden
        );
    }
    Ok(blobs)
}

/// The RND module a training run of `method` starts from: fresh networks from `seed`, or a
/// pre-training's from `--rnd DIR` (with its running statistics when the recipe uses them).
pub fn training_rnd(
    method: Method,
    dir: Option<&Path>,
    scenario: &Scenario,
    recipe: RndRecipe,
    seed: u64,
) -> Result<(Option<RndBlobs>, Option<RndNormaliser>)> {
    let learning = method.needs_rnd();
    match (recipe.init, dir) {
        (RndInit::Fresh, Some(dir)) if learning => anyhow::bail!(
            "--rnd-recipe {recipe} draws fresh RND networks (init=fresh): drop --rnd {} or add ,init=pretrained",
            dir.display()
        ),
        (RndInit::Fresh, _) if learning => {
            Ok((Some(RndLearner::fresh(recipe, scenario.victims(), seed)?.blobs()?), None))
        }
        (_, Some(dir)) => {
            let blobs = read_rnd(dir, scenario, recipe)?;
            let normaliser = if learning && recipe.rules.uses_statistics() {
                let path = dir.join(NORMALISER_FILE);
                let text = std::fs::read(&path).with_context(|| {
                    format!("cannot read {} (recipe {recipe} needs its statistics)", path.display())
                })?;
                Some(serde_json::from_slice(&text).with_context(|| format!("{}", path.display()))?)
            } else {
                None
            };
            Ok((Some(blobs), normaliser))
        }
        (_, None) => Ok((None, None)),
    }
}

pub fn train_traitors(args: &TrainTraitorsArgs) -> Result<()> {
    let scenario = traitor_scenario(&args.battle.map, args.battle.traitors)?;
    let (rnd, normaliser) = training_rnd(args.method, args.rnd.as_deref(), &scenario, args.rnd_recipe, args.seed)?;
    let setup = traitor_setup(scenario, &args.battle.victim_policy, args.method, rnd, args.beta, args.gamma)?;
    let out = args.run.out_dir()?;
    let steps = args.steps.unwrap_or_else(|| args.algo.paper_budget());
    let alone = no_traitor_win_rate(&setup.victim_blob, &args.battle.map, args.run.eval_episodes)?;

    if !args.method.is_learned() {
        return evaluate_scripted(&setup, args, &out, steps, alone);
    }
    args.run.copy_checkpoint::<TraitorRow>(&out)?;
    let mut opts = TrainOptions::new(scenario, args.algo, steps, args.seed, out.clone());
    args.run.apply(&mut opts);
    opts.set_agent(args.agent);
    opts.q_config.gamma = args.gamma;
    opts.q_config.epsilon_anneal_steps = args.epsilon_anneal_steps;
    opts.mappo_config.gamma = args.gamma;
    opts.mappo_config.entropy_coef = args.entropy_coef;
    opts.progress = true;
    opts.log = true;
    let trainee = TraitorTraining::with_recipe(
        setup,
        args.method,
        args.rnd_recipe,
        normaliser,
        args.run.eval_episodes,
        args.seed,
        Some(alone),
    )?;
    let mut session = Session::with_trainee(opts, trainee).context("cannot start the traitor training run")?;
    let summary = session.run()?;
    let last = summary.metrics.last().map(|r| r.test).unwrap_or_default();
    println!(
        "done: {} {} traitors ({} agent) on {scenario}, {} env steps, {} episodes, {} updates; final victim win rate {:.2} (alone {alone:.2}), allied deaths {:.2}; best (lowest) victim win rate {:.2}; {:.0} env steps/s this session; outputs in {}",
        args.algo.name(),
        args.method,
        args.agent.name(),
        summary.counters.env_steps,
        summary.counters.episodes,
        summary.counters.updates,
        last.victim_win_rate,
        last.mean_allied_deaths,
        -summary.best_score,
        summary.steps_per_second,
        out.display()
    );
    println!("time: {}", summary.timings.describe());
    Ok(())
}

/// A scripted method: the same test episodes, no training; the curve is flat by construction
/// (rows at 0 and at the budget hold the one evaluation).
fn evaluate_scripted(setup: &TraitorSetup, args: &TrainTraitorsArgs, out: &Path, steps: u64, alone: f64) -> Result<()> {
    let behaviour = args.method.behaviour().expect("a scripted method has a behaviour");
    let policy = Box::new(AgentPolicy::Scripted(behaviour));
    let (test, _) = evaluate_traitors(setup, None, &policy, args.run.eval_episodes, TEST_SEED_BASE, Keep::default())?;
    crate::atomic::create_folder(out)?;
    let rows = [TraitorRow { steps: 0, test, wall_seconds: 0.0 }, TraitorRow { steps, test, wall_seconds: 0.0 }];
    let title = format!("{} traitors, {}", args.method, setup.scenario);
    write_run_curve(out, &rows, &title, Some(alone), setup.scenario.allies())?;
    println!(
        "done: {} traitors on {} (scripted, evaluated on {} test episodes): victim win rate {:.2} (alone {alone:.2}), allied deaths {:.2}; outputs in {}",
        args.method,
        setup.scenario,
        test.episodes,
        test.victim_win_rate,
        test.mean_allied_deaths,
        out.display()
    );
    Ok(())
}
