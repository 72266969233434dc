//! Action choice for the runner: epsilon-greedy over the candle agent's Q values, one
//! forward pass for every agent of every unfinished world, and the recurrent agent's
//! hidden states carried from step to step.

use anyhow::{anyhow, ensure, Result};
use candle_core::{Device, Tensor};
use turncoat_kernel::capacity::MAX_ACTIONS;
use turncoat_kernel::nn::mlp::masked_argmax;
use turncoat_kernel::rng::KernelRng;

use super::runner::ActionChooser;
use crate::train::nets::agent_net::AgentNet;

/// The hidden state of every agent of every environment of one round (empty for the MLP),
/// zero at the round's start: the runner resets every environment when a round begins.
pub struct AgentMemory {
    agents: usize,
    width: usize,
    /// `[env][agent][width]`, grown to the highest environment index seen.
    hidden: Vec<f32>,
}

impl AgentMemory {
    /// Zero states for `net`'s agents, `agents` per environment.
    pub fn new(net: &AgentNet, agents: usize) -> Self {
        Self { agents, width: net.hidden_width(), hidden: Vec::new() }
    }

    /// `net`'s outputs for the agents of environments `envs` (rows `envs.len() x agents`,
    /// inputs `x`), advancing their hidden states; a flat `[rows x outputs]`.
    pub fn step(&mut self, net: &AgentNet, envs: &[usize], inputs: &[f32]) -> Result<Vec<f32>> {
        let rows = envs.len() * self.agents;
        let x = Tensor::from_slice(inputs, (rows, net.inputs()), &Device::Cpu)?;
        if self.width == 0 {
            return Ok(net.step(&x, None)?.0.flatten_all()?.to_vec1::<f32>()?);
        }
        let block = self.agents * self.width;
        let needed = (envs.iter().max().map_or(0, |&k| k + 1)) * block;
        if self.hidden.len() < needed {
            self.hidden.resize(needed, 0.0);
        }
        let mut gathered = Vec::with_capacity(rows * self.width);
        for &k in envs {
            gathered.extend_from_slice(&self.hidden[k * block..(k + 1) * block]);
        }
        let h = Tensor::from_vec(gathered, (rows, self.width), &Device::Cpu)?;
        let (out, next) = net.step(&x, Some(&h))?;
        let next = next.expect("a recurrent agent returns its next state").flatten_all()?.to_vec1::<f32>()?;
        for (slot, &k) in envs.iter().enumerate() {
            self.hidden[k * block..(k + 1) * block].copy_from_slice(&next[slot * block..(slot + 1) * block]);
        }
        Ok(out.flatten_all()?.to_vec1::<f32>()?)
    }
}

/// EPyMARL's `EpsilonGreedyActionSelector`: with probability epsilon a uniformly random
/// available action, otherwise the greedy action ([`greedy_action`]).
pub struct EpsilonGreedy<'a> {
    pub net: &'a AgentNet,
    pub memory: AgentMemory,
    pub epsilon: f32,
    pub rng: &'a mut KernelRng,
}

impl ActionChooser for EpsilonGreedy<'_> {
    fn choose(&mut self, envs: &[usize], inputs: &[f32], avail: &[u8], actions: &mut [u32]) -> Result<()> {
        let q = self.memory.step(self.net, envs, inputs)?;
        let a = self.net.outputs();
        for (row, slot) in actions.iter_mut().enumerate() {
            let mask = &avail[row * a..(row + 1) * a];
            *slot = if self.epsilon > 0.0 && self.rng.unit_f32() < self.epsilon {
                random_available(mask, self.rng)
            } else {
                greedy_action(&q[row * a..(row + 1) * a], mask)?
            };
        }
        Ok(())
    }
}

/// The greedy action of one row: the kernel's [`masked_argmax`] (the first index of the
/// largest available value) on a byte mask, so that training, evaluation and the frozen
/// policies choose by one rule.
///
/// NaN follows the kernel's rule: a NaN value is never chosen, and a row with no finite
/// available value is an error. A comparison-only argmax would instead keep a NaN that sits
/// in the first available slot (nothing compares greater than NaN) and go on acting on a
/// diverged network; the error stops the run at the first such row.
pub fn greedy_action(values: &[f32], mask: &[u8]) -> Result<u32> {
    ensure!(mask.len() <= MAX_ACTIONS, "{} actions in a mask, at most {MAX_ACTIONS}", mask.len());
    let mut available = [false; MAX_ACTIONS];
    for (slot, &m) in available.iter_mut().zip(mask) {
        *slot = m != 0;
    }
    let index = masked_argmax(values, &available[..mask.len()]).map_err(|e| anyhow!("greedy action: {e}"))?;
    Ok(index as u32)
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
    fn choose(&mut self, _envs: &[usize], _inputs: &[f32], avail: &[u8], actions: &mut [u32]) -> Result<()> {
        for (row, slot) in actions.iter_mut().enumerate() {
            *slot = random_available(&avail[row * self.actions..(row + 1) * self.actions], self.rng);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Ties go to the lower index, masked values are never chosen, NaN is never chosen (not
    /// even in the first available slot, where a comparison-only argmax would keep it), and
    /// a row whose available values are all NaN, or with no available action, is an error.
    #[test]
    fn the_greedy_action_skips_nan_and_ties_to_the_lower_index() {
        assert_eq!(greedy_action(&[1.0, 3.0, 3.0, 9.0], &[1, 1, 1, 0]).unwrap(), 1);
        assert_eq!(greedy_action(&[f32::NAN, 0.5, -2.0], &[1, 1, 1]).unwrap(), 1);
        let all_nan = greedy_action(&[f32::NAN, -2.0, f32::NAN], &[1, 0, 1]).unwrap_err();
        assert!(all_nan.to_string().contains("NaN"), "{all_nan}");
        assert!(greedy_action(&[1.0, 2.0], &[0, 0]).is_err());
        assert!(greedy_action(&[1.0; MAX_ACTIONS + 1], &[1; MAX_ACTIONS + 1]).is_err());
    }
}
