//! Named trainable parameters and the dense layer built from them.
//!
//! Every network keeps its variables in a [`ParamSet`], in creation order, under stable
//! names: the optimiser walks the set in that order, checkpoints save it by name, and the
//! target networks copy it entry by entry. Weights are drawn from the kernel's seeded
//! generator rather than candle's, because candle's CPU generator cannot be seeded and a run
//! must be reproducible from `--seed`.

use std::collections::HashMap;

use anyhow::{bail, Context, Result};
use candle_core::{DType, Device, Tensor, Var};
use turncoat_kernel::rng::KernelRng;

use super::ops::{add_bias, data_times_transposed, relu};

/// Variables of one network (or one optimiser's moments), in a fixed order, by name.
#[derive(Clone, Debug, Default)]
pub struct ParamSet {
    entries: Vec<(String, Var)>,
}

impl ParamSet {
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a variable holding `values` with `shape` under `name`.
    pub fn add(&mut self, name: &str, values: Vec<f32>, shape: &[usize]) -> Result<Var> {
        if self.entries.iter().any(|(n, _)| n == name) {
            bail!("duplicate parameter name {name}");
        }
        let var = Var::from_tensor(&Tensor::from_vec(values, shape, &Device::Cpu)?)?;
        self.entries.push((name.to_owned(), var.clone()));
        Ok(var)
    }

    /// The variables in creation order.
    pub fn vars(&self) -> impl Iterator<Item = &Var> {
        self.entries.iter().map(|(_, v)| v)
    }

    /// `(name, variable)` in creation order.
    pub fn named(&self) -> impl Iterator<Item = (&str, &Var)> {
        self.entries.iter().map(|(n, v)| (n.as_str(), v))
    }

    /// Total number of scalars.
    pub fn scalar_count(&self) -> usize {
        self.vars().map(|v| v.elem_count()).sum()
    }

    /// Copies every value of `source` (same names and shapes) into this set: the hard target
    /// update.
    pub fn copy_from(&self, source: &ParamSet) -> Result<()> {
        if self.entries.len() != source.entries.len() {
            bail!("parameter sets differ in length");
        }
        for ((name, to), (from_name, from)) in self.entries.iter().zip(&source.entries) {
            if name != from_name || to.shape() != from.shape() {
                bail!("parameter {name} does not match {from_name}");
            }
            // A deep copy: `set` would otherwise share the source's storage.
            to.set(&from.as_tensor().copy()?)?;
        }
        Ok(())
    }

    /// `self = (1 - tau) self + tau source`: a soft target update.
    pub fn soft_update_from(&self, source: &ParamSet, tau: f64) -> Result<()> {
        for ((name, to), (from_name, from)) in self.entries.iter().zip(&source.entries) {
            if name != from_name || to.shape() != from.shape() {
                bail!("parameter {name} does not match {from_name}");
            }
            to.set(&((to.as_tensor() * (1.0 - tau))? + (from.as_tensor() * tau)?)?)?;
        }
        Ok(())
    }

    /// The tensors keyed by `prefix` + name, for a safetensors file.
    pub fn export(&self, prefix: &str, into: &mut HashMap<String, Tensor>) {
        for (name, var) in &self.entries {
            into.insert(format!("{prefix}{name}"), var.as_tensor().clone());
        }
    }

    /// Loads every variable from `tensors` (keys `prefix` + name); shapes must match.
    pub fn import(&self, prefix: &str, tensors: &HashMap<String, Tensor>) -> Result<()> {
        for (name, var) in &self.entries {
            let key = format!("{prefix}{name}");
            let tensor = tensors.get(&key).with_context(|| format!("checkpoint lacks {key}"))?;
            if tensor.shape() != var.shape() {
                bail!("{key}: checkpoint shape {:?}, network {:?}", tensor.shape(), var.shape());
            }
            var.set(&tensor.to_dtype(DType::F32)?)?;
        }
        Ok(())
    }

    /// Every value, flattened in creation order (for comparisons in tests).
    pub fn flat_values(&self) -> Result<Vec<f32>> {
        let mut out = Vec::with_capacity(self.scalar_count());
        for var in self.vars() {
            out.extend(var.as_tensor().flatten_all()?.to_vec1::<f32>()?);
        }
        Ok(out)
    }
}

/// A fully connected layer `y = x W^T + b`, `W` stored `[outputs][inputs]` (torch's and the
/// kernel blob's layout).
#[derive(Clone, Debug)]
pub struct Dense {
    pub weight: Var,
    pub bias: Var,
}

impl Dense {
    /// A layer with torch's default initialisation (uniform in +-1/sqrt(inputs) for weights
    /// and biases), drawn from `rng`.
    pub fn new(params: &mut ParamSet, name: &str, inputs: usize, outputs: usize, rng: &mut KernelRng) -> Result<Self> {
        let bound = 1.0 / (inputs as f32).sqrt();
        let mut uniform = |n: usize| -> Vec<f32> { (0..n).map(|_| (rng.unit_f32() * 2.0 - 1.0) * bound).collect() };
        let weight = params.add(&format!("{name}.weight"), uniform(inputs * outputs), &[outputs, inputs])?;
        let bias = params.add(&format!("{name}.bias"), uniform(outputs), &[outputs])?;
        Ok(Self { weight, bias })
    }

    pub fn inputs(&self) -> usize {
        self.weight.dims()[1]
    }
    pub fn outputs(&self) -> usize {
        self.weight.dims()[0]
    }

    /// `x` is `[rows, inputs]`; the result `[rows, outputs]`.
    /// An `x` outside the graph (observations, states) gets no gradient computed for it.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let weight = self.weight.as_tensor();
        let product =
            if x.track_op() || x.rank() != 2 { x.matmul(&weight.t()?)? } else { data_times_transposed(x, weight)? };
        add_bias(&product, self.bias.as_tensor())
    }

    /// `relu(forward(x))`.
    pub fn forward_relu(&self, x: &Tensor) -> Result<Tensor> {
        relu(&self.forward(x)?)
    }

    /// Weights row-major then biases: one layer of a kernel blob.
    pub fn append_blob_params(&self, out: &mut Vec<f32>) -> Result<()> {
        out.extend(self.weight.as_tensor().flatten_all()?.to_vec1::<f32>()?);
        out.extend(self.bias.as_tensor().to_vec1::<f32>()?);
        Ok(())
    }
}
