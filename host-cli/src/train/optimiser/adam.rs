//! Adam with global gradient-norm clipping, over the variables of one or more
//! [`ParamSet`](crate::train::params::ParamSet)s.
//!
//! candle-nn's `AdamW` keeps its moments private, so a checkpoint could not save them and a
//! resumed run would restart Adam from zero; this one exposes its state (moments and step
//! count) and is otherwise torch's `Adam` (no weight decay, bias-corrected moments) applied
//! after torch's `clip_grad_norm_`. The update runs on host slices: the parameters are small
//! (tens of thousands of scalars), and one pass over them beats a dozen candle ops per tensor.

use std::collections::HashMap;

use anyhow::{bail, Context, Result};
use candle_core::backprop::GradStore;
use candle_core::{Device, Tensor, Var};

/// Adam's hyperparameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdamConfig {
    pub lr: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
    /// Gradients are scaled down together when their global L2 norm exceeds this.
    pub max_grad_norm: f64,
}

impl AdamConfig {
    /// EPyMARL's QMIX/VDN/MAPPO optimiser: lr 5e-4, torch's betas and eps, clip 10.
    pub fn epymarl() -> Self {
        Self { lr: 5e-4, beta1: 0.9, beta2: 0.999, eps: 1e-8, max_grad_norm: 10.0 }
    }
}

/// One optimised variable and its moments.
#[derive(Clone, Debug)]
struct Slot {
    name: String,
    var: Var,
    first_moment: Vec<f32>,
    second_moment: Vec<f32>,
}

/// Adam over a fixed list of named variables.
#[derive(Clone, Debug)]
pub struct Adam {
    pub config: AdamConfig,
    slots: Vec<Slot>,
    /// Updates taken (Adam's `t`).
    pub steps: u64,
}

/// What one update did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UpdateReport {
    /// Global gradient norm before clipping.
    pub grad_norm: f64,
}

impl Adam {
    /// Adam over `vars` (`(name, var)`, names unique across the list).
    pub fn new<'a>(vars: impl IntoIterator<Item = (String, &'a Var)>, config: AdamConfig) -> Self {
        let slots = vars
            .into_iter()
            .map(|(name, var)| {
                let n = var.elem_count();
                Slot { name, var: var.clone(), first_moment: vec![0.0; n], second_moment: vec![0.0; n] }
            })
            .collect();
        Self { config, slots, steps: 0 }
    }

    /// Clips the gradients in `grads` to the global norm and takes one Adam step. A variable
    /// without a gradient is treated as having a zero one (its moments still decay).
    pub fn step(&mut self, grads: &GradStore) -> Result<UpdateReport> {
        let mut flat: Vec<Vec<f32>> = Vec::with_capacity(self.slots.len());
        let mut norm_sq = 0.0f64;
        for slot in &self.slots {
            let g = match grads.get(slot.var.as_tensor()) {
                Some(g) => g.flatten_all()?.to_vec1::<f32>()?,
                None => vec![0.0; slot.var.elem_count()],
            };
            norm_sq += g.iter().map(|&x| f64::from(x) * f64::from(x)).sum::<f64>();
            flat.push(g);
        }
        let grad_norm = norm_sq.sqrt();
        // A non-finite gradient would write NaN into every weight: refuse before any change.
        if !grad_norm.is_finite() {
            bail!(
                "non-finite gradient (norm {grad_norm}) at optimiser step {}: the weights are left as they were",
                self.steps + 1
            );
        }
        // torch: clip_coef = max_norm / (total_norm + 1e-6), applied only when below 1.
        let clip = (self.config.max_grad_norm / (grad_norm + 1e-6)).min(1.0) as f32;
        self.steps += 1;
        let c = self.config;
        let t = self.steps as i32;
        let bias1 = 1.0 - c.beta1.powi(t);
        let bias2 = 1.0 - c.beta2.powi(t);
        let step_size = (c.lr / bias1) as f32;
        let bias2_sqrt = bias2.sqrt() as f32;
        let (beta1, beta2, eps) = (c.beta1 as f32, c.beta2 as f32, c.eps as f32);
        for (slot, g) in self.slots.iter_mut().zip(flat) {
            let mut theta = slot.var.as_tensor().flatten_all()?.to_vec1::<f32>()?;
            for (((p, m), v), g) in theta.iter_mut().zip(&mut slot.first_moment).zip(&mut slot.second_moment).zip(g) {
                let g = g * clip;
                *m = beta1 * *m + (1.0 - beta1) * g;
                *v = beta2 * *v + (1.0 - beta2) * g * g;
                // torch's formulation: p -= lr/bias1 * m / (sqrt(v)/sqrt(bias2) + eps).
                *p -= step_size * *m / (v.sqrt() / bias2_sqrt + eps);
            }
            let shape = slot.var.shape().clone();
            slot.var.set(&Tensor::from_vec(theta, shape, &Device::Cpu)?)?;
        }
        Ok(UpdateReport { grad_norm })
    }

    /// The moments as tensors keyed `prefix` + `m.`/`v.` + name, for a checkpoint.
    pub fn export(&self, prefix: &str, into: &mut HashMap<String, Tensor>) -> Result<()> {
        for slot in &self.slots {
            let shape = slot.var.shape().clone();
            into.insert(
                format!("{prefix}m.{}", slot.name),
                Tensor::from_slice(&slot.first_moment, shape.clone(), &Device::Cpu)?,
            );
            into.insert(
                format!("{prefix}v.{}", slot.name),
                Tensor::from_slice(&slot.second_moment, shape, &Device::Cpu)?,
            );
        }
        Ok(())
    }

    /// Restores the moments written by [`Adam::export`] (the step count travels separately).
    pub fn import(&mut self, prefix: &str, tensors: &HashMap<String, Tensor>) -> Result<()> {
        for slot in &mut self.slots {
            for (kind, moment) in [("m", &mut slot.first_moment), ("v", &mut slot.second_moment)] {
                let key = format!("{prefix}{kind}.{}", slot.name);
                let t = tensors.get(&key).with_context(|| format!("checkpoint lacks {key}"))?;
                let values = t.flatten_all()?.to_vec1::<f32>()?;
                if values.len() != moment.len() {
                    bail!("{key}: {} values, expected {}", values.len(), moment.len());
                }
                *moment = values;
            }
        }
        Ok(())
    }

    /// Every moment value, flattened (for comparisons in tests).
    pub fn flat_moments(&self) -> Vec<f32> {
        self.slots.iter().flat_map(|s| s.first_moment.iter().chain(&s.second_moment).copied()).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_non_finite_gradient_is_refused_and_changes_nothing() {
        let var = Var::from_tensor(&Tensor::new(&[1.0f32, 2.0], &Device::Cpu).unwrap()).unwrap();
        let mut adam = Adam::new([("w".to_owned(), &var)], AdamConfig::epymarl());
        let poison = Tensor::new(&[f32::NAN, 1.0], &Device::Cpu).unwrap();
        let loss = (var.as_tensor() * &poison).unwrap().sum_all().unwrap();
        let err = adam.step(&loss.backward().unwrap()).unwrap_err();
        assert!(err.to_string().contains("non-finite gradient"), "{err}");
        assert_eq!(var.as_tensor().to_vec1::<f32>().unwrap(), vec![1.0, 2.0]);
        assert_eq!((adam.steps, adam.flat_moments()), (0, vec![0.0; 4]));
    }
}
