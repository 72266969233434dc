//! A GRU cell in candle ops, PyTorch's `GRUCell` (EPyMARL's `RNNAgent` uses one):
//!
//! ```text
//! r  = sigmoid(W_ir x + b_ir + W_hr h + b_hr)
//! z  = sigmoid(W_iz x + b_iz + W_hz h + b_hz)
//! n  = tanh(W_in x + b_in + r * (W_hn h + b_hn))
//! h' = (1 - z) * n + z * h
//! ```
//!
//! The parameters are PyTorch's: `weight_ih [3H][inputs]` and `weight_hh [3H][H]` with the
//! gate rows in the order r, z, n, then `bias_ih [3H]` and `bias_hh [3H]`; the kernel's GRU
//! blob stores them in that order too, so the host copies tensors straight in.

use anyhow::Result;
use candle_core::{Tensor, Var};
use turncoat_kernel::rng::KernelRng;

use super::params::ParamSet;

/// One GRU cell's parameters.
#[derive(Clone, Debug)]
pub struct GruCell {
    pub weight_ih: Var,
    pub weight_hh: Var,
    pub bias_ih: Var,
    pub bias_hh: Var,
}

impl GruCell {
    /// PyTorch's initialisation: every weight and bias uniform in +-1/sqrt(hidden).
    pub fn new(params: &mut ParamSet, name: &str, inputs: usize, hidden: usize, rng: &mut KernelRng) -> Result<Self> {
        let bound = 1.0 / (hidden as f32).sqrt();
        let mut uniform = |n: usize| -> Vec<f32> { (0..n).map(|_| (rng.unit_f32() * 2.0 - 1.0) * bound).collect() };
        let weight_ih =
            params.add(&format!("{name}.weight_ih"), uniform(3 * hidden * inputs), &[3 * hidden, inputs])?;
        let weight_hh =
            params.add(&format!("{name}.weight_hh"), uniform(3 * hidden * hidden), &[3 * hidden, hidden])?;
        let bias_ih = params.add(&format!("{name}.bias_ih"), uniform(3 * hidden), &[3 * hidden])?;
        let bias_hh = params.add(&format!("{name}.bias_hh"), uniform(3 * hidden), &[3 * hidden])?;
        Ok(Self { weight_ih, weight_hh, bias_ih, bias_hh })
    }

    /// The hidden width `H`.
    pub fn hidden(&self) -> usize {
        self.weight_hh.dims()[1]
    }

    /// The input half of every gate, `x W_ih^T + b_ih` (`[rows, 3H]`): one product for all
    /// the rows of a batch of episodes, before the recurrence.
    pub fn input_gates(&self, x: &Tensor) -> Result<Tensor> {
        Ok(x.matmul(&self.weight_ih.as_tensor().t()?)?.broadcast_add(self.bias_ih.as_tensor())?)
    }

    /// One step from the input gates `gi` (`[rows, 3H]`, see [`GruCell::input_gates`]) and
    /// the hidden state `h` (`[rows, H]`): the new hidden state.
    pub fn step(&self, gi: &Tensor, h: &Tensor) -> Result<Tensor> {
        let hidden = self.hidden();
        let gh = h.matmul(&self.weight_hh.as_tensor().t()?)?.broadcast_add(self.bias_hh.as_tensor())?;
        let gate = |t: &Tensor, k: usize| t.narrow(1, k * hidden, hidden);
        let r = sigmoid(&(gate(gi, 0)? + gate(&gh, 0)?)?)?;
        let z = sigmoid(&(gate(gi, 1)? + gate(&gh, 1)?)?)?;
        let n = (gate(gi, 2)? + (r * gate(&gh, 2)?)?)?.tanh()?;
        // (1 - z) n + z h = n + z (h - n).
        Ok((&n + (z * (h - &n)?)?)?)
    }

    /// Weights then biases in PyTorch's state-dict order (the kernel blob's).
    pub fn append_blob_params(&self, out: &mut Vec<f32>) -> Result<()> {
        for var in [&self.weight_ih, &self.weight_hh, &self.bias_ih, &self.bias_hh] {
            out.extend(var.as_tensor().flatten_all()?.to_vec1::<f32>()?);
        }
        Ok(())
    }
}

/// `1 / (1 + exp(-x))` as one op whose backward is `s (1 - s)` (finite where `exp(-x)`
/// overflows, unlike the same formula from elementary ops).
fn sigmoid(x: &Tensor) -> Result<Tensor> {
    Ok(candle_nn::ops::sigmoid(x)?)
}
