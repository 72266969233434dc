//! The predictor's learner under a recipe: minibatches over a round's states (candle, the
//! paper's) or one state at a time (the released code's), and the running statistics of the
//! `normalised` recipe; what pre-training and traitor training share.

use std::collections::HashMap;

use anyhow::{ensure, Result};
use candle_core::{Device, Tensor};
use serde::{Deserialize, Serialize};
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::tmdp::rnd_rules::{RndInput, RndSettings};

use super::normaliser::RndNormaliser;
use super::recipe::{PredictorUpdates, RndRecipe};
use super::step_trainer::StepTrainer;
use super::{RndTrainer, NORMALISER_FILE};
use crate::rnd::blobs::RndBlobs;

/// How the predictor learns.
pub enum PredictorLearner {
    Rounds(RndTrainer),
    PerStep(StepTrainer),
}

/// An RND module that learns: the networks, the recipe, the statistics.
pub struct RndLearner {
    pub recipe: RndRecipe,
    pub learner: PredictorLearner,
    /// Running input and potential statistics (recipes that use them).
    pub normaliser: Option<RndNormaliser>,
    victims: usize,
}

/// What of a learner is not a tensor, for a checkpoint's JSON.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct LearnerState {
    pub adam_steps: u64,
    #[serde(default)]
    pub normaliser: Option<RndNormaliser>,
}

impl RndLearner {
    /// Fresh networks for `victims` victims drawn from `seed` (torch's default
    /// initialisation), identity statistics.
    pub fn fresh(recipe: RndRecipe, victims: usize, seed: u64) -> Result<Self> {
        let trainer = RndTrainer::new(victims, recipe.hidden, seed)?;
        let learner = match recipe.updates {
            PredictorUpdates::Rounds => PredictorLearner::Rounds(trainer),
            PredictorUpdates::PerStep => PredictorLearner::PerStep(StepTrainer::from_blobs(
                &trainer.target_blob()?,
                &trainer.predictor_blob()?,
                recipe.gradients,
            )?),
        };
        let normaliser = recipe.rules.uses_statistics().then(|| RndNormaliser::new(2 * victims));
        Ok(Self { recipe, learner, normaliser, victims })
    }

    /// The learner of a pre-training's blobs and statistics (a fresh optimiser state; the
    /// statistics go on from the pre-training's, which recipes that use them must give).
    pub fn from_blobs(
        recipe: RndRecipe,
        blobs: &RndBlobs,
        normaliser: Option<RndNormaliser>,
        victims: usize,
    ) -> Result<Self> {
        ensure!(
            blobs.settings.rules == recipe.rules,
            "the RND blobs follow rules 0x{:02x}, recipe {recipe} needs 0x{:02x}",
            blobs.settings.rules.bits(),
            recipe.rules.bits()
        );
        let learner = match recipe.updates {
            PredictorUpdates::Rounds => {
                PredictorLearner::Rounds(RndTrainer::from_blobs(&blobs.target, &blobs.predictor, victims)?)
            }
            PredictorUpdates::PerStep => {
                PredictorLearner::PerStep(StepTrainer::from_blobs(&blobs.target, &blobs.predictor, recipe.gradients)?)
            }
        };
        let normaliser = match (recipe.rules.uses_statistics(), normaliser) {
            (true, Some(n)) => {
                ensure!(n.width() == 2 * victims, "RND statistics of {} values, {} expected", n.width(), 2 * victims);
                Some(n)
            }
            (true, None) => {
                anyhow::bail!("recipe {recipe} needs the pre-training's running statistics ({NORMALISER_FILE})")
            }
            (false, _) => None,
        };
        Ok(Self { recipe, learner, normaliser, victims })
    }

    pub fn victims(&self) -> usize {
        self.victims
    }

    /// The kernel settings of the current statistics.
    pub fn settings(&self) -> Result<RndSettings> {
        match &self.normaliser {
            Some(n) => n.settings(self.recipe.rules),
            None => Ok(RndSettings::identity(self.recipe.rules, 2 * self.victims)),
        }
    }

    /// The network input of recorded base inputs (whitened when the recipe says so).
    pub fn network_inputs(&self, base: &[f32]) -> Result<Vec<f32>> {
        let mut inputs = base.to_vec();
        if self.recipe.rules.input == RndInput::Whitened {
            self.settings()?.whiten(&mut inputs);
        }
        Ok(inputs)
    }

    /// Raw potentials (no scale) of network-input rows.
    pub fn raw_potentials(&self, inputs: &[f32]) -> Result<Vec<f32>> {
        match &self.learner {
            PredictorLearner::Rounds(t) => t.potentials(inputs),
            PredictorLearner::PerStep(t) => {
                let width = 2 * self.victims;
                ensure!(inputs.len().is_multiple_of(width), "RND inputs are not rows of {width}");
                Ok(inputs.chunks_exact(width).map(|x| t.potential(x)).collect())
            }
        }
    }

    /// Learns from a round's episodes, each a run of base-input rows in visiting order:
    /// the statistics first (potentials with the networks as they were, then the inputs),
    /// then the predictor (minibatches, or one update per state in order). Returns the
    /// predictor's updates.
    pub fn learn_round(&mut self, episodes: &[&[f32]], shuffle: &mut KernelRng) -> Result<u64> {
        if self.normaliser.is_some() {
            let raw: Vec<Vec<f32>> = episodes
                .iter()
                .map(|rows| self.network_inputs(rows).and_then(|x| self.raw_potentials(&x)))
                .collect::<Result<_>>()?;
            let Some(n) = self.normaliser.as_mut() else { unreachable!("checked above") };
            for potentials in &raw {
                n.fold_episode_potentials(potentials);
            }
            for rows in episodes {
                n.fold_inputs(rows)?;
            }
        }
        let all: Vec<f32> = episodes.iter().flat_map(|rows| rows.iter().copied()).collect();
        let inputs = self.network_inputs(&all)?;
        match &mut self.learner {
            PredictorLearner::Rounds(t) => t.train(&inputs, shuffle),
            PredictorLearner::PerStep(t) => {
                for x in inputs.chunks_exact(2 * self.victims) {
                    t.update(x)?;
                }
                Ok((inputs.len() / (2 * self.victims)) as u64)
            }
        }
    }

    /// One update on one base-input state (the per-step recipe).
    pub fn learn_state(&mut self, base: &[f32]) -> Result<()> {
        let x = self.network_inputs(base)?;
        match &mut self.learner {
            PredictorLearner::PerStep(t) => t.update(&x).map(|_| ()),
            PredictorLearner::Rounds(_) => anyhow::bail!("recipe {} learns in rounds, not per step", self.recipe),
        }
    }

    pub fn target_blob(&self) -> Result<Vec<u8>> {
        match &self.learner {
            PredictorLearner::Rounds(t) => t.target_blob(),
            PredictorLearner::PerStep(t) => t.target.to_blob(),
        }
    }

    pub fn predictor_blob(&self) -> Result<Vec<u8>> {
        match &self.learner {
            PredictorLearner::Rounds(t) => t.predictor_blob(),
            PredictorLearner::PerStep(t) => t.predictor_blob(),
        }
    }

    /// The three blobs the kernel needs now.
    pub fn blobs(&self) -> Result<RndBlobs> {
        Ok(RndBlobs { target: self.target_blob()?, predictor: self.predictor_blob()?, settings: self.settings()? })
    }

    pub fn export(&self, into: &mut HashMap<String, Tensor>) -> Result<()> {
        match &self.learner {
            PredictorLearner::Rounds(t) => t.export(into),
            PredictorLearner::PerStep(t) => {
                for (name, values) in [
                    ("target", &t.target.params),
                    ("predictor", &t.predictor.params),
                    ("grad", &t.grad),
                    ("m", &t.m),
                    ("v", &t.v),
                ] {
                    into.insert(format!("rnd_step.{name}"), Tensor::from_slice(values, values.len(), &Device::Cpu)?);
                }
                Ok(())
            }
        }
    }

    pub fn import(&mut self, tensors: &HashMap<String, Tensor>) -> Result<()> {
        match &mut self.learner {
            PredictorLearner::Rounds(t) => t.import(tensors),
            PredictorLearner::PerStep(t) => {
                for (name, values) in [
                    ("target", &mut t.target.params),
                    ("predictor", &mut t.predictor.params),
                    ("grad", &mut t.grad),
                    ("m", &mut t.m),
                    ("v", &mut t.v),
                ] {
                    let key = format!("rnd_step.{name}");
                    let tensor = tensors.get(&key).ok_or_else(|| anyhow::anyhow!("checkpoint has no {key}"))?;
                    let read = tensor.to_vec1::<f32>()?;
                    ensure!(
                        read.len() == values.len(),
                        "checkpoint's {key} has {} values, {} expected",
                        read.len(),
                        values.len()
                    );
                    *values = read;
                }
                Ok(())
            }
        }
    }

    pub fn state(&self) -> LearnerState {
        let adam_steps = match &self.learner {
            PredictorLearner::Rounds(t) => t.adam.steps,
            PredictorLearner::PerStep(t) => t.steps,
        };
        LearnerState { adam_steps, normaliser: self.normaliser.clone() }
    }

    pub fn restore_state(&mut self, state: LearnerState) {
        match &mut self.learner {
            PredictorLearner::Rounds(t) => t.adam.steps = state.adam_steps,
            PredictorLearner::PerStep(t) => t.steps = state.adam_steps,
        }
        if self.normaliser.is_some() {
            self.normaliser = state.normaliser;
        }
    }
}
