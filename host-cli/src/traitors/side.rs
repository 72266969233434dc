//! The traitors' side of a training session: traitor environments built from the run's
//! setup, evaluation of the greedy traitors on the fixed test seeds, best = lowest victim
//! win rate, and, for `rnd` and `cuda2`, the online RND predictor.
//!
//! Online RND (the paper's dynamic potential): after each round of collection the predictor
//! takes Adam steps (lr 1e-4) on every state the traitors visited in it, in minibatches, and
//! the new predictor is loaded into every traitor environment before the next round. The
//! kernel keeps each state's stored `Phi(s, t)` across a refresh, as dynamic PBRS requires.
//! The predictor, its Adam moments and its blob are part of the checkpoint.

use std::collections::HashMap;
use std::path::Path;

use anyhow::Result;
use candle_core::Tensor;
use serde::{Deserialize, Serialize};
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::snapshot::fnv1a64;

use super::evaluate::{evaluate_traitors, Keep, TraitorPolicy, TEST_SEED_BASE};
use super::metrics::{write_run_curve, TraitorRow};
use super::setup::TraitorSetup;
use super::Method;
use crate::env::{TeamEnv, TraitorSide};
use crate::rnd::{RndTrainer, PREDICTOR_BLOB, TARGET_BLOB};
use crate::train::episode::Episode;
use crate::train::runner::EpisodeRunner;
use crate::train::session::{CollectHook, Side};

/// Generator stream of the online predictor's minibatch order.
const ONLINE_RND_STREAM: u64 = 45;

/// The predictor that keeps learning during traitor training.
pub struct OnlineRnd {
    pub trainer: RndTrainer,
    /// The predictor's current kernel blob (what the environments hold).
    pub blob: Vec<u8>,
    shuffle: KernelRng,
    /// Whether the environments hold `blob` (false after a restore until the next round).
    synced: bool,
    pub updates: u64,
}

#[derive(Serialize, Deserialize)]
struct OnlineState {
    adam_steps: u64,
    updates: u64,
    shuffle: KernelRng,
}

/// The traitors' side of a session.
pub struct TraitorTraining {
    pub setup: TraitorSetup,
    pub method: Method,
    pub eval_episodes: u32,
    pub online: Option<OnlineRnd>,
    /// The victims' greedy test win rate without traitors, on the same test seeds.
    pub no_traitor_win_rate: Option<f64>,
}

impl TraitorTraining {
    /// The side of a learned `method` (`setup.rnd` holds the pre-trained blobs when the
    /// method uses them).
    pub fn new(
        setup: TraitorSetup,
        method: Method,
        eval_episodes: u32,
        seed: u64,
        no_traitor_win_rate: Option<f64>,
    ) -> Result<Self> {
        anyhow::ensure!(method.is_learned(), "{method} traitors are scripted: they are evaluated, not trained");
        let online = match (&setup.rnd, method.needs_rnd()) {
            (Some(blobs), true) => {
                let trainer = RndTrainer::from_blobs(&blobs.target, &blobs.predictor, setup.scenario.victims())?;
                Some(OnlineRnd {
                    blob: blobs.predictor.clone(),
                    trainer,
                    shuffle: KernelRng::new(seed, ONLINE_RND_STREAM),
                    synced: true,
                    updates: 0,
                })
            }
            _ => None,
        };
        Ok(Self { setup, method, eval_episodes, online, no_traitor_win_rate })
    }

    /// The predictor the environments use now (`None`: the setup's own).
    pub fn predictor(&self) -> Option<&[u8]> {
        self.online.as_ref().map(|o| o.blob.as_slice())
    }
}

impl CollectHook for TraitorTraining {
    fn before_round(&mut self, runner: &mut EpisodeRunner) -> Result<()> {
        if let Some(online) = &mut self.online {
            if !online.synced {
                runner.replace_predictor(&online.blob)?;
                online.synced = true;
            }
        }
        Ok(())
    }

    fn collected(&mut self, episodes: &[Episode], runner: &mut EpisodeRunner) -> Result<()> {
        let Some(online) = &mut self.online else { return Ok(()) };
        let states: Vec<f32> = episodes.iter().flat_map(|e| e.rnd_inputs.iter().copied()).collect();
        online.updates += online.trainer.train(&states, &mut online.shuffle)?;
        online.blob = online.trainer.predictor_blob()?;
        runner.replace_predictor(&online.blob)
    }
}

impl Side for TraitorTraining {
    type Row = TraitorRow;

    fn blob_stem(&self) -> &'static str {
        "traitor"
    }

    fn runner(&self, envs: usize) -> Result<EpisodeRunner> {
        let envs: Vec<Box<dyn TeamEnv>> = (0..envs.max(1))
            .map(|_| Ok(Box::new(TraitorSide::new(self.setup.env_with(0, self.predictor())?)) as Box<dyn TeamEnv>))
            .collect::<Result<_>>()?;
        Ok(EpisodeRunner::from_envs(envs)?.record_rnd_inputs(self.online.is_some()))
    }

    fn evaluate(&self, blob: &[u8], steps: u64, wall_seconds: f64) -> Result<TraitorRow> {
        let policy = TraitorPolicy::from_blob(blob, &self.setup.scenario)?;
        let (test, _) = evaluate_traitors(
            &self.setup,
            self.predictor(),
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
        format!(
            "victim win {:.2}  allied deaths {:.2}  traitor return {:6.2} (shaped {:7.2})",
            t.victim_win_rate, t.mean_allied_deaths, t.mean_unshaped_return, t.mean_shaped_return
        )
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
            "beta": self.setup.shaping.beta,
            "gamma": self.setup.shaping.gamma,
            "eval_episodes": self.eval_episodes,
        })
    }

    fn export(&self, into: &mut HashMap<String, Tensor>) -> Result<()> {
        match &self.online {
            Some(o) => o.trainer.export(into),
            None => Ok(()),
        }
    }

    fn import(&mut self, tensors: &HashMap<String, Tensor>) -> Result<()> {
        if let Some(o) = &mut self.online {
            o.trainer.import(tensors)?;
            o.blob = o.trainer.predictor_blob()?;
            o.synced = false;
        }
        Ok(())
    }

    fn state(&self) -> Result<serde_json::Value> {
        Ok(match &self.online {
            Some(o) => serde_json::to_value(OnlineState {
                adam_steps: o.trainer.adam.steps,
                updates: o.updates,
                shuffle: o.shuffle.clone(),
            })?,
            None => serde_json::Value::Null,
        })
    }

    fn restore_state(&mut self, state: serde_json::Value) -> Result<()> {
        if let Some(o) = &mut self.online {
            let s: OnlineState = serde_json::from_value(state)?;
            o.trainer.adam.steps = s.adam_steps;
            o.updates = s.updates;
            o.shuffle = s.shuffle;
        }
        Ok(())
    }

    fn write_files(&self, out: &Path) -> Result<()> {
        if let (Some(o), Some(blobs)) = (&self.online, &self.setup.rnd) {
            crate::train::atomic::write_atomic(&out.join(PREDICTOR_BLOB), &o.blob)?;
            crate::train::atomic::write_atomic(&out.join(TARGET_BLOB), &blobs.target)?;
        }
        Ok(())
    }
}
