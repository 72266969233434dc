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

use super::ops::add_bias;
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

    /// The three gates' parameters apart (views of the cell's rows r, z, n), taken once per
    /// unroll: every product and sum of a step then runs on contiguous `[rows, H]` tensors.
    /// (Slicing a `[rows, 3H]` product by columns instead makes every elementwise op of the
    /// step walk a strided layout, which candle does one index at a time: it was half of a
    /// recurrent QMIX update.)
    pub fn gates(&self) -> Result<GruGates> {
        let hidden = self.hidden();
        let rows = |var: &Var, k: usize| var.as_tensor().narrow(0, k * hidden, hidden);
        let gate = |k: usize| -> Result<Gate> {
            Ok(Gate {
                weight_ih_t: rows(&self.weight_ih, k)?.t()?,
                bias_ih: rows(&self.bias_ih, k)?,
                weight_hh_t: rows(&self.weight_hh, k)?.t()?,
                bias_hh: rows(&self.bias_hh, k)?,
            })
        };
        Ok(GruGates { r: gate(0)?, z: gate(1)?, n: gate(2)? })
    }

    /// Weights then biases in PyTorch's state-dict order (the kernel blob's).
    pub fn append_blob_params(&self, out: &mut Vec<f32>) -> Result<()> {
        for var in [&self.weight_ih, &self.weight_hh, &self.bias_ih, &self.bias_hh] {
            out.extend(var.as_tensor().flatten_all()?.to_vec1::<f32>()?);
        }
        Ok(())
    }
}

/// One gate's input and hidden products, transposed for `x W^T`.
#[derive(Clone, Debug)]
struct Gate {
    weight_ih_t: Tensor,
    bias_ih: Tensor,
    weight_hh_t: Tensor,
    bias_hh: Tensor,
}

impl Gate {
    fn input(&self, x: &Tensor) -> Result<Tensor> {
        add_bias(&x.matmul(&self.weight_ih_t)?, &self.bias_ih)
    }
    fn hidden(&self, h: &Tensor) -> Result<Tensor> {
        add_bias(&h.matmul(&self.weight_hh_t)?, &self.bias_hh)
    }
}

/// The input half of every gate, `x W_i^T + b_i`, each `[rows, H]`.
#[derive(Clone, Debug)]
pub struct GateInputs {
    r: Tensor,
    z: Tensor,
    n: Tensor,
}

/// A GRU cell's parameters split by gate (see [`GruCell::gates`]).
#[derive(Clone, Debug)]
pub struct GruGates {
    r: Gate,
    z: Gate,
    n: Gate,
}

impl GruGates {
    /// The input half of every gate for `x` (`[rows, inputs]`).
    pub fn inputs(&self, x: &Tensor) -> Result<GateInputs> {
        Ok(GateInputs { r: self.r.input(x)?, z: self.z.input(x)?, n: self.n.input(x)? })
    }

    /// One step from the input gates `gi` and the hidden state `h` (`[rows, H]`): the new
    /// hidden state.
    pub fn step(&self, gi: &GateInputs, h: &Tensor) -> Result<Tensor> {
        let r = sigmoid(&(&gi.r + self.r.hidden(h)?)?)?;
        let z = sigmoid(&(&gi.z + self.z.hidden(h)?)?)?;
        let n = (&gi.n + (r * self.n.hidden(h)?)?)?.tanh()?;
        // (1 - z) n + z h = n + z (h - n).
        Ok((&n + (z * (h - &n)?)?)?)
    }
}

/// `1 / (1 + exp(-x))` as one op whose backward is `s (1 - s)` (finite where `exp(-x)`
/// overflows, unlike the same formula from elementary ops).
fn sigmoid(x: &Tensor) -> Result<Tensor> {
    Ok(candle_nn::ops::sigmoid(x)?)
}
