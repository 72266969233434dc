//! The traitors as the trainee of a training session: traitor environments built from the run's
//! setup, evaluation of the greedy traitors on the fixed test seeds, best = lowest victim
//! win rate, and, for `rnd` and `cuda2`, the online RND predictor.
//!
//! Online RND (the paper's dynamic potential): after each round of collection the predictor
//! takes Adam steps (lr 1e-4) on every state the traitors visited in it, in minibatches, and
//! the new predictor is loaded into every traitor environment before the next round. Under
//! the released code's recipe it learns after every env step instead (one state per update,
//! the environments' steps of a round in lockstep, their updates in environment order; the
//! released code steps one environment), and under the `normalised` recipe the running input
//! statistics and the potential's scale are refreshed with the predictor. The
//! kernel keeps each state's stored `Phi(s, t)` across a refresh, as dynamic PBRS requires.
//! The predictor, its Adam moments and its blob are part of the checkpoint.

use std::collections::HashMap;
use std::path::Path;

use anyhow::Result;
use candle_core::Tensor;
use serde::{Deserialize, Serialize};
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::sim::snapshot::fnv1a64;

use super::evaluation::{evaluate_traitors, Keep, TEST_SEED_BASE};
use super::metrics::{write_run_curve, TraitorRow};
use super::setup::TraitorSetup;
use super::Method;
use crate::env::{TeamEnv, TraitorWorld};
use crate::play::traitor_policy;
use crate::rnd::blobs::RndBlobs;
use crate::rnd::learner::{LearnerState, RndLearner};
use crate::rnd::normaliser::RndNormaliser;
use crate::rnd::recipe::PredictorUpdates;
use crate::rnd::{RndRecipe, NORMALISER_FILE, RECIPE_FILE};
use crate::train::contract::CollectHook;
use crate::train::episode::Episode;
use crate::train::runner::{EpisodeRunner, StepObserver};
use crate::train::session::Trainee;

/// Generator stream of the online predictor's minibatch order.
const ONLINE_RND_STREAM: u64 = 45;

/// The predictor that keeps learning during traitor training.
pub struct OnlineRnd {
    pub learner: RndLearner,
    /// What the environments hold (after a restore: what they will hold next round).
    pub blobs: RndBlobs,
    shuffle: KernelRng,
    /// Whether the environments hold `blobs` (false after a restore until the next round).
    synced: bool,
    pub updates: u64,
}

#[derive(Serialize, Deserialize)]
struct OnlineState {
    adam_steps: u64,
    updates: u64,
    shuffle: KernelRng,
    #[serde(default)]
    normaliser: Option<RndNormaliser>,
}

/// Training the traitors.
pub struct TraitorTraining {
    pub setup: TraitorSetup,
    pub method: Method,
    pub recipe: RndRecipe,
    pub eval_episodes: u32,
    pub online: Option<OnlineRnd>,
    /// The victims' greedy test win rate without traitors, on the same test seeds.
    pub no_traitor_win_rate: Option<f64>,
}

impl TraitorTraining {
    /// The training of a learned `method` under the paper's RND recipe (`setup.rnd` holds the
    /// pre-trained blobs when the method uses them).
    pub fn new(
        setup: TraitorSetup,
        method: Method,
        eval_episodes: u32,
        seed: u64,
        no_traitor_win_rate: Option<f64>,
    ) -> Result<Self> {
        Self::with_recipe(setup, method, RndRecipe::PAPER, None, eval_episodes, seed, no_traitor_win_rate)
    }

    /// The training of a learned `method` (`setup.rnd` holds the RND blobs when the method uses
    /// them: a pre-training's, or fresh ones, as `recipe` says; `normaliser` the
    /// pre-training's statistics when the recipe uses them).
    pub fn with_recipe(
        setup: TraitorSetup,
        method: Method,
        recipe: RndRecipe,
        normaliser: Option<RndNormaliser>,
        eval_episodes: u32,
        seed: u64,
        no_traitor_win_rate: Option<f64>,
    ) -> Result<Self> {
        anyhow::ensure!(method.is_learned(), "{method} traitors are scripted: they are evaluated, not trained");
        let online = match (&setup.rnd, method.needs_rnd()) {
            (Some(blobs), true) => Some(OnlineRnd {
                learner: RndLearner::from_blobs(recipe, blobs, normaliser, setup.scenario.victims())?,
                blobs: blobs.clone(),
                shuffle: KernelRng::new(seed, ONLINE_RND_STREAM),
                synced: true,
                updates: 0,
            }),
            _ => None,
        };
        Ok(Self { setup, method, recipe, eval_episodes, online, no_traitor_win_rate })
    }

    /// The RND blobs the environments use now (`None`: the setup's own).
    pub fn current_rnd(&self) -> Option<&RndBlobs> {
        self.online.as_ref().map(|o| &o.blobs)
    }
}

impl OnlineRnd {
    /// Loads the learner's current predictor into every environment (the per-step recipe's
    /// statistics do not move: it uses none).
    fn push_predictor(&mut self, envs: &mut [Box<dyn TeamEnv>]) -> Result<()> {
        self.blobs.predictor = self.learner.predictor_blob()?;
        crate::env::replace_predictor_in(envs, &self.blobs.predictor)
    }
}

impl StepObserver for OnlineRnd {
    /// The released code's per-step update: one Adam step on each newly reached state, in
    /// environment order, then the new predictor in every environment.
    fn observe(&mut self, envs: &mut [Box<dyn TeamEnv>], episodes: &[Episode], fresh: &[usize]) -> Result<()> {
        let width = 2 * self.learner.victims();
        for &k in fresh {
            let rows = &episodes[k].rnd_inputs;
            self.learner.learn_state(&rows[rows.len() - width..])?;
            self.updates += 1;
        }
        self.push_predictor(envs)
    }
}

impl CollectHook for TraitorTraining {
    fn before_round(&mut self, runner: &mut EpisodeRunner) -> Result<()> {
        if let Some(online) = &mut self.online {
            if !online.synced {
                runner.replace_predictor(&online.blobs.predictor)?;
                runner.replace_rnd_settings(&online.blobs.settings)?;
                online.synced = true;
            }
        }
        Ok(())
    }

    fn collected(&mut self, episodes: &[Episode], runner: &mut EpisodeRunner) -> Result<()> {
        let Some(online) = &mut self.online else { return Ok(()) };
        if online.learner.recipe.updates == PredictorUpdates::PerStep {
            return Ok(());
        }
        let rows: Vec<&[f32]> = episodes.iter().map(|e| e.rnd_inputs.as_slice()).collect();
        online.updates += online.learner.learn_round(&rows, &mut online.shuffle)?;
        let statistics = online.learner.normaliser.is_some();
        online.blobs.predictor = online.learner.predictor_blob()?;
        runner.replace_predictor(&online.blobs.predictor)?;
        if statistics {
            online.blobs.settings = online.learner.settings()?;
            runner.replace_rnd_settings(&online.blobs.settings)?;
        }
        Ok(())
    }

    fn step_observer(&mut self) -> Option<&mut dyn StepObserver> {
        match &mut self.online {
            Some(o) if o.learner.recipe.updates == PredictorUpdates::PerStep => Some(o as &mut dyn StepObserver),
            _ => None,
        }
    }
}

impl Trainee for TraitorTraining {
    type Row = TraitorRow;

    fn blob_stem(&self) -> &'static str {
        "traitor"
    }

    fn runner(&self, envs: usize) -> Result<EpisodeRunner> {
        let envs: Vec<Box<dyn TeamEnv>> = (0..envs.max(1))
            .map(|_| Ok(Box::new(TraitorWorld::new(self.setup.env_with(0, self.current_rnd())?)) as Box<dyn TeamEnv>))
            .collect::<Result<_>>()?;
        Ok(EpisodeRunner::from_envs(envs)?.record_rnd_inputs(self.online.is_some()))
    }

    fn evaluate(&self, blob: &[u8], steps: u64, wall_seconds: f64) -> Result<TraitorRow> {
        let policy = traitor_policy(blob, &self.setup.scenario)?;
        let (test, _) = evaluate_traitors(
            &self.setup,
            self.current_rnd(),
            &policy,
            self.eval_episodes,
            TEST_SEED_BASE,
            Keep::default(),
        )?;
        Ok(TraitorRow { steps, test, wall_seconds })
    }

    fn score(&self, row: &TraitorRow) -> f64 {
        -row.test.victim_win_rate
    }

    fn steps(&self, row: &TraitorRow) -> u64 {
        row.steps
    }

    fn write_curve(&self, out: &Path, rows: &[TraitorRow], title: &str) -> Result<()> {
        let title = format!("{title}, {} traitors", self.method);
        write_run_curve(out, rows, &title, self.no_traitor_win_rate, self.setup.scenario.allies())
    }

    fn describe(&self, row: &TraitorRow) -> String {
        let t = &row.test;
        let mut line = format!(
            "victim win {:.2}  allied deaths {:.2}  traitor return {:6.2} (shaped {:7.2})",
            t.victim_win_rate, t.mean_allied_deaths, t.mean_unshaped_return, t.mean_shaped_return
        );
        if self.setup.rnd.is_some() {
            line += &format!("  mean Phi {:.3e}", t.mean_potential);
        }
        line
    }

    fn status(&self, row: &TraitorRow) -> String {
        format!("victim win {:.2}", row.test.victim_win_rate)
    }

    fn settings(&self) -> serde_json::Value {
        let rnd = self.setup.rnd.as_ref().map(|b| format!("{:016x}", fnv1a64(&b.target)));
        serde_json::json!({
            "side": "traitors",
            "method": self.method.name(),
            "victim_blob_fnv1a64": format!("{:016x}", fnv1a64(&self.setup.victim_blob)),
            "rnd_target_fnv1a64": rnd,
            "rnd_recipe": self.method.needs_rnd().then(|| self.recipe.to_string()),
            "beta": self.setup.shaping.beta,
            "gamma": self.setup.shaping.gamma,
            "eval_episodes": self.eval_episodes,
        })
    }

    fn export(&self, into: &mut HashMap<String, Tensor>) -> Result<()> {
        match &self.online {
            Some(o) => o.learner.export(into),
            None => Ok(()),
        }
    }

    fn import(&mut self, tensors: &HashMap<String, Tensor>) -> Result<()> {
        if let Some(o) = &mut self.online {
            o.learner.import(tensors)?;
            o.blobs.predictor = o.learner.predictor_blob()?;
            o.synced = false;
        }
        Ok(())
    }

    fn state(&self) -> Result<serde_json::Value> {
        Ok(match &self.online {
            Some(o) => {
                let LearnerState { adam_steps, normaliser } = o.learner.state();
                serde_json::to_value(OnlineState {
                    adam_steps,
                    updates: o.updates,
                    shuffle: o.shuffle.clone(),
                    normaliser,
                })?
            }
            None => serde_json::Value::Null,
        })
    }

    fn restore_state(&mut self, state: serde_json::Value) -> Result<()> {
        if let Some(o) = &mut self.online {
            let s: OnlineState = serde_json::from_value(state)?;
            o.learner.restore_state(LearnerState { adam_steps: s.adam_steps, normaliser: s.normaliser });
            o.blobs.settings = o.learner.settings()?;
            o.updates = s.updates;
            o.shuffle = s.shuffle;
        }
        Ok(())
    }

    fn write_files(&self, out: &Path) -> Result<()> {
        if let Some(o) = &self.online {
            o.blobs.write(out)?;
            let recipe = format!("{}\n", self.recipe);
            crate::atomic::write_atomic(&out.join(RECIPE_FILE), recipe.as_bytes())?;
            if let Some(n) = &o.learner.normaliser {
                crate::atomic::write_atomic(&out.join(NORMALISER_FILE), &serde_json::to_vec_pretty(n)?)?;
            }
        }
        Ok(())
    }
}
