//! The predictor's training: Adam on the mean squared error between the predictor's and the
//! target's 64 outputs, over minibatches of visited states.

use std::collections::HashMap;

use anyhow::{bail, ensure, Context, Result};
use candle_core::{Device, Tensor};
use turncoat_kernel::capacity::RND_EMBEDDING;
use turncoat_kernel::nn::mlp::RndMlp;
use turncoat_kernel::rng::KernelRng;

use super::net::RndNet;
use crate::train::adam::{Adam, AdamConfig};

/// The predictor's learning rate (the paper's 1e-4).
pub const RND_LR: f64 = 1e-4;
/// Visited states per predictor update.
pub const RND_MINIBATCH: usize = 64;
/// Generator streams of the target's and the predictor's initialisation.
const TARGET_STREAM: u64 = 41;
const PREDICTOR_STREAM: u64 = 42;

/// Target, predictor and the predictor's optimiser.
pub struct RndTrainer {
    pub target: RndNet,
    pub predictor: RndNet,
    pub adam: Adam,
    victims: usize,
}

fn adam_for(predictor: &RndNet) -> Adam {
    // No gradient clipping: the paper's RND update is plain Adam.
    let config = AdamConfig { lr: RND_LR, max_grad_norm: f64::INFINITY, ..AdamConfig::epymarl() };
    Adam::new(predictor.params.named().map(|(n, v)| (format!("rnd_predictor.{n}"), v)), config)
}

impl RndTrainer {
    /// A fresh module for `victims` victims, hidden layers `hidden` wide: both networks drawn
    /// from `seed`.
    pub fn new(victims: usize, hidden: usize, seed: u64) -> Result<Self> {
        let target = RndNet::new(victims, hidden, &mut KernelRng::new(seed, TARGET_STREAM))?;
        let predictor = RndNet::new(victims, hidden, &mut KernelRng::new(seed, PREDICTOR_STREAM))?;
        let adam = adam_for(&predictor);
        Ok(Self { target, predictor, adam, victims })
    }

    /// A module from the kernel's two blobs (a `pretrain-rnd` output), with fresh Adam
    /// moments; a blob of the wrong shape is refused.
    pub fn from_blobs(target: &[u8], predictor: &[u8], victims: usize) -> Result<Self> {
        let hidden = RndMlp::from_blob(target)
            .map_err(|e| anyhow::anyhow!("RND target blob: {e}"))?
            .layers()
            .first()
            .map_or(0, |&(_, h)| usize::from(h));
        let mut module = Self::new(victims, hidden.max(1), 0)?;
        load_into(&module.target, target, victims).context("RND target blob")?;
        load_into(&module.predictor, predictor, victims).context("RND predictor blob")?;
        module.adam = adam_for(&module.predictor);
        Ok(module)
    }

    pub fn victims(&self) -> usize {
        self.victims
    }

    /// Width of the networks' hidden layers.
    pub fn hidden(&self) -> usize {
        self.target.hidden()
    }

    /// Width of one input row.
    pub fn input_width(&self) -> usize {
        2 * self.victims
    }

    fn rows(&self, inputs: &[f32]) -> Result<usize> {
        let width = self.input_width();
        ensure!(inputs.len().is_multiple_of(width), "RND inputs of {} values are not rows of {width}", inputs.len());
        Ok(inputs.len() / width)
    }

    /// `Phi` of every input row (the same sum the kernel computes, in candle's order).
    pub fn potentials(&self, inputs: &[f32]) -> Result<Vec<f32>> {
        let rows = self.rows(inputs)?;
        if rows == 0 {
            return Ok(Vec::new());
        }
        let x = Tensor::from_slice(inputs, (rows, self.input_width()), &Device::Cpu)?;
        let diff = (self.predictor.forward(&x)? - self.target.forward(&x)?)?;
        Ok(diff.sqr()?.sum(1)?.to_vec1::<f32>()?)
    }

    /// Mean potential over the input rows.
    pub fn mean_potential(&self, inputs: &[f32]) -> Result<f64> {
        let p = self.potentials(inputs)?;
        Ok(p.iter().map(|&v| f64::from(v)).sum::<f64>() / p.len().max(1) as f64)
    }

    /// One pass over the input rows in a shuffled order, an Adam step per minibatch of
    /// [`RND_MINIBATCH`] rows; returns the updates taken. A non-finite loss stops with an
    /// error before any weight changes.
    pub fn train(&mut self, inputs: &[f32], rng: &mut KernelRng) -> Result<u64> {
        let rows = self.rows(inputs)?;
        let width = self.input_width();
        let mut order: Vec<usize> = (0..rows).collect();
        for i in (1..rows).rev() {
            let j = rng.below(i as u32 + 1) as usize;
            order.swap(i, j);
        }
        let mut updates = 0;
        let mut batch = Vec::with_capacity(RND_MINIBATCH * width);
        for chunk in order.chunks(RND_MINIBATCH) {
            batch.clear();
            for &row in chunk {
                batch.extend_from_slice(&inputs[row * width..(row + 1) * width]);
            }
            let x = Tensor::from_slice(&batch, (chunk.len(), width), &Device::Cpu)?;
            let target = self.target.forward(&x)?.detach();
            let loss = (self.predictor.forward(&x)? - target)?.sqr()?.mean_all()?;
            let value = loss.to_scalar::<f32>()?;
            if !value.is_finite() {
                bail!("RND predictor loss is not finite ({value}) at update {}", self.adam.steps + 1);
            }
            self.adam.step(&loss.backward()?)?;
            updates += 1;
        }
        Ok(updates)
    }

    /// The kernel blobs of the target and the predictor.
    pub fn target_blob(&self) -> Result<Vec<u8>> {
        self.target.to_blob()
    }
    pub fn predictor_blob(&self) -> Result<Vec<u8>> {
        self.predictor.to_blob()
    }

    /// The predictor and its optimiser, for a checkpoint (the target is in its blob).
    pub fn export(&self, into: &mut HashMap<String, Tensor>) -> Result<()> {
        self.predictor.params.export("rnd_predictor.", into);
        self.target.params.export("rnd_target.", into);
        self.adam.export("rnd_adam.", into)
    }

    pub fn import(&mut self, tensors: &HashMap<String, Tensor>) -> Result<()> {
        self.predictor.params.import("rnd_predictor.", tensors)?;
        self.target.params.import("rnd_target.", tensors)?;
        self.adam.import("rnd_adam.", tensors)
    }
}

/// Writes the parameters of kernel blob `blob` into the candle network `net`.
fn load_into(net: &RndNet, blob: &[u8], victims: usize) -> Result<()> {
    let kernel = RndMlp::from_blob(blob).map_err(|e| anyhow::anyhow!("{e}"))?;
    let h = net.hidden() as u16;
    let expected = [(2 * victims as u16, h), (h, h), (h, RND_EMBEDDING as u16)];
    ensure!(
        kernel.layers() == expected,
        "layers {:?}, expected {:?} (an RND network for {victims} victims)",
        kernel.layers(),
        expected
    );
    let values: Vec<f32> = kernel.params().collect();
    let mut at = 0;
    for var in net.params.vars() {
        let n = var.elem_count();
        var.set(&Tensor::from_slice(&values[at..at + n], var.shape().clone(), &Device::Cpu)?)?;
        at += n;
    }
    ensure!(at == values.len(), "RND blob holds {} parameters, the network {at}", values.len());
    Ok(())
}
