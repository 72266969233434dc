//! Action choice for the runner: epsilon-greedy over the candle agent's Q values, one
//! forward pass for every agent of every unfinished world.

use anyhow::Result;
use candle_core::{Device, Tensor};
use turncoat_kernel::rng::KernelRng;

use super::runner::ActionChooser;
use crate::train::nets::agent_net::AgentNet;

/// EPyMARL's `EpsilonGreedyActionSelector`: with probability epsilon a uniformly random
/// available action, otherwise the masked argmax (ties to the lower index, as the kernel).
pub struct EpsilonGreedy<'a> {
    pub net: &'a AgentNet,
    pub epsilon: f32,
    pub rng: &'a mut KernelRng,
}

impl ActionChooser for EpsilonGreedy<'_> {
    fn choose(&mut self, inputs: &[f32], avail: &[u8], rows: usize, actions: &mut [u32]) -> Result<()> {
        let x = Tensor::from_slice(inputs, (rows, self.net.inputs()), &Device::Cpu)?;
        let q = self.net.forward(&x)?.flatten_all()?.to_vec1::<f32>()?;
        let a = self.net.outputs();
        for (row, slot) in actions.iter_mut().enumerate() {
            let mask = &avail[row * a..(row + 1) * a];
            *slot = if self.epsilon > 0.0 && self.rng.unit_f32() < self.epsilon {
                random_available(mask, self.rng)
            } else {
                masked_argmax(&q[row * a..(row + 1) * a], mask)
            };
        }
        Ok(())
    }
}

/// The first index of the largest available value (a dead agent's only action is no-op, so
/// some action is always available).
pub fn masked_argmax(values: &[f32], mask: &[u8]) -> u32 {
    let mut best: Option<(usize, f32)> = None;
    for (i, (&v, &m)) in values.iter().zip(mask).enumerate() {
        if m != 0 && best.is_none_or(|(_, b)| v > b) {
            best = Some((i, v));
        }
    }
    best.map_or(0, |(i, _)| i as u32)
}

/// A uniformly random available action.
pub fn random_available(mask: &[u8], rng: &mut KernelRng) -> u32 {
    let count = mask.iter().filter(|&&m| m != 0).count().max(1);
    let pick = rng.below(count as u32) as usize;
    mask.iter().enumerate().filter(|(_, &m)| m != 0).nth(pick).map_or(0, |(i, _)| i as u32)
}

/// Uniform over available actions, whatever the inputs: the untrained baseline.
pub struct RandomChooser<'a> {
    pub actions: usize,
    pub rng: &'a mut KernelRng,
}

impl ActionChooser for RandomChooser<'_> {
    fn choose(&mut self, _inputs: &[f32], avail: &[u8], _rows: usize, actions: &mut [u32]) -> Result<()> {
        for (row, slot) in actions.iter_mut().enumerate() {
            *slot = random_available(&avail[row * self.actions..(row + 1) * self.actions], self.rng);
        }
        Ok(())
    }
}
