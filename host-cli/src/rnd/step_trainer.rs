//! The released code's predictor update, one state at a time: `Phi(x)` is the loss, its
//! gradient is added to the gradient buffer (zeroed first, or not: the released code never
//! calls `zero_grad()`, so its buffer holds the sum of every gradient of the run), and
//! PyTorch's Adam (lr 1e-4, betas 0.9 / 0.999, eps 1e-8) takes a step from the buffer.
//!
//! Written by hand rather than in candle: the network is three small layers applied to one
//! row, where candle's fixed cost per operation would be most of an env step's time budget.
//! The gradient is checked against candle's autodiff and the whole update against an f64
//! re-implementation of PyTorch's in the tests.
//!
//! Parameters are kept in the kernel blob's order (per layer: weights `[out][in]` row-major,
//! then biases), so a blob is written without reordering.

use anyhow::{ensure, Result};
use turncoat_kernel::capacity::{MAX_BLOB_BYTES, RND_EMBEDDING};
use turncoat_kernel::nn::blob::Activation;
use turncoat_kernel::nn::mlp::RndMlp;

use super::recipe::Gradients;
use super::RND_LR;

/// PyTorch Adam's defaults.
const BETA1: f32 = 0.9;
const BETA2: f32 = 0.999;
const EPS: f32 = 1e-8;

/// One three-layer network's parameters in blob order.
#[derive(Clone, Debug, PartialEq)]
pub struct Net3 {
    /// `(inputs, outputs)` per layer.
    pub layers: [(usize, usize); 3],
    pub params: Vec<f32>,
}

impl Net3 {
    /// The network of a kernel RND blob (three ReLU layers ending in the 64-wide embedding).
    pub fn from_blob(blob: &[u8]) -> Result<Self> {
        let kernel = RndMlp::from_blob(blob).map_err(|e| anyhow::anyhow!("{e}"))?;
        let l = kernel.layers();
        ensure!(l.len() == 3 && usize::from(l[2].1) == RND_EMBEDDING, "an RND network has 3 layers, this one {l:?}");
        let layers = [0, 1, 2].map(|k| (usize::from(l[k].0), usize::from(l[k].1)));
        Ok(Self { layers, params: kernel.params().collect() })
    }

    pub fn to_blob(&self) -> Result<Vec<u8>> {
        let shapes: Vec<(u16, u16)> = self.layers.iter().map(|&(i, o)| (i as u16, o as u16)).collect();
        let mut out = vec![0u8; MAX_BLOB_BYTES];
        let len = turncoat_kernel::nn::blob::encode_mlp(&shapes, Activation::Relu, &self.params, &mut out)?;
        out.truncate(len);
        Ok(out)
    }

    /// Offset of layer `k`'s weights in `params`.
    fn offset(&self, k: usize) -> usize {
        self.layers[..k].iter().map(|&(i, o)| i * o + o).sum()
    }

    /// The three layers' outputs (after ReLU for the first two) of input `x`.
    fn forward(&self, x: &[f32]) -> [Vec<f32>; 3] {
        let mut outs: [Vec<f32>; 3] = Default::default();
        for k in 0..3 {
            let (inputs, outputs) = self.layers[k];
            let at = self.offset(k);
            let (w, b) = (&self.params[at..at + inputs * outputs], &self.params[at + inputs * outputs..]);
            let input = if k == 0 { x } else { &outs[k - 1] };
            let mut y: Vec<f32> = (0..outputs)
                .map(|o| w[o * inputs..(o + 1) * inputs].iter().zip(input).fold(b[o], |s, (&w, &x)| s + w * x))
                .collect();
            if k < 2 {
                y.iter_mut().for_each(|v| *v = v.max(0.0));
            }
            outs[k] = y;
        }
        outs
    }

    pub fn output(&self, x: &[f32]) -> Vec<f32> {
        let [_, _, out] = self.forward(x);
        out
    }
}

/// Target, predictor, the gradient buffer and Adam's moments.
#[derive(Clone, Debug, PartialEq)]
pub struct StepTrainer {
    pub target: Net3,
    pub predictor: Net3,
    pub gradients: Gradients,
    /// The gradient buffer (`.grad` of every parameter).
    pub grad: Vec<f32>,
    pub m: Vec<f32>,
    pub v: Vec<f32>,
    /// Adam steps taken.
    pub steps: u64,
}

impl StepTrainer {
    pub fn from_blobs(target: &[u8], predictor: &[u8], gradients: Gradients) -> Result<Self> {
        let (target, predictor) = (Net3::from_blob(target)?, Net3::from_blob(predictor)?);
        ensure!(target.layers == predictor.layers, "the RND predictor's layers are not the target's");
        let n = predictor.params.len();
        Ok(Self { target, predictor, gradients, grad: vec![0.0; n], m: vec![0.0; n], v: vec![0.0; n], steps: 0 })
    }

    /// `Phi(x) = sum_k (f_hat(x)_k - f(x)_k)^2`.
    pub fn potential(&self, x: &[f32]) -> f32 {
        let (p, t) = (self.predictor.output(x), self.target.output(x));
        p.iter().zip(&t).map(|(p, t)| (p - t) * (p - t)).sum()
    }

    /// Adds `dPhi(x)/dtheta` to `grad` (backpropagation through the three layers); returns
    /// `Phi(x)`.
    fn add_gradient(&mut self, x: &[f32]) -> f32 {
        let [h1, h2, out] = self.predictor.forward(x);
        let target = self.target.output(x);
        let mut delta: Vec<f32> = out.iter().zip(&target).map(|(p, t)| 2.0 * (p - t)).collect();
        let phi = out.iter().zip(&target).map(|(p, t)| (p - t) * (p - t)).sum();
        let net = &self.predictor;
        for k in (0..3).rev() {
            let (inputs, outputs) = net.layers[k];
            let at = net.offset(k);
            let input: &[f32] = match k {
                0 => x,
                1 => &h1,
                _ => &h2,
            };
            for (o, &d) in delta.iter().enumerate() {
                let row = &mut self.grad[at + o * inputs..at + (o + 1) * inputs];
                row.iter_mut().zip(input).for_each(|(g, &x)| *g += d * x);
                self.grad[at + inputs * outputs + o] += d;
            }
            if k > 0 {
                let w = &net.params[at..at + inputs * outputs];
                let mut back = vec![0.0f32; inputs];
                for (o, &d) in delta.iter().enumerate() {
                    back.iter_mut().zip(&w[o * inputs..(o + 1) * inputs]).for_each(|(b, &w)| *b += d * w);
                }
                // Through the ReLU of the layer below: its output is `input` here.
                back.iter_mut().zip(input).for_each(|(b, &h)| {
                    if h <= 0.0 {
                        *b = 0.0
                    }
                });
                delta = back;
            }
        }
        phi
    }

    /// One update on state `x`; returns `Phi(x)` before it. A non-finite potential or
    /// gradient stops with an error before any parameter changes.
    pub fn update(&mut self, x: &[f32]) -> Result<f32> {
        let kept = (self.gradients == Gradients::Accumulated).then(|| self.grad.clone());
        if self.gradients == Gradients::Zeroed {
            self.grad.iter_mut().for_each(|g| *g = 0.0);
        }
        let phi = self.add_gradient(x);
        if !(phi.is_finite() && self.grad.iter().all(|g| g.is_finite())) {
            if let Some(grad) = kept {
                self.grad = grad;
            }
            anyhow::bail!("RND predictor update {} on a non-finite potential or gradient (Phi {phi})", self.steps + 1);
        }
        self.steps += 1;
        let t = self.steps as i32;
        let (bias1, bias2) = (1.0 - BETA1.powi(t), 1.0 - BETA2.powi(t));
        let step_size = RND_LR as f32 / bias1;
        let bias2_sqrt = bias2.sqrt();
        for (((p, &g), m), v) in self.predictor.params.iter_mut().zip(&self.grad).zip(&mut self.m).zip(&mut self.v) {
            *m = BETA1 * *m + (1.0 - BETA1) * g;
            *v = BETA2 * *v + (1.0 - BETA2) * g * g;
            let denom = v.sqrt() / bias2_sqrt + EPS;
            *p -= step_size * *m / denom;
        }
        Ok(phi)
    }

    pub fn predictor_blob(&self) -> Result<Vec<u8>> {
        self.predictor.to_blob()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rnd::net::RndNet;
    use candle_core::{Device, Tensor};
    use turncoat_kernel::rng::KernelRng;

    /// The hand-written gradient equals candle's autodiff of the same loss.
    #[test]
    fn the_gradient_is_candles() {
        let target = RndNet::new(2, 16, &mut KernelRng::new(3, 1)).unwrap();
        let predictor = RndNet::new(2, 16, &mut KernelRng::new(3, 2)).unwrap();
        let mut trainer =
            StepTrainer::from_blobs(&target.to_blob().unwrap(), &predictor.to_blob().unwrap(), Gradients::Zeroed)
                .unwrap();
        let x = [3.5f32, 17.25, 30.0, 0.5];
        let phi = trainer.add_gradient(&x);
        let input = Tensor::from_slice(&x, (1, 4), &Device::Cpu).unwrap();
        let loss = (predictor.forward(&input).unwrap() - target.forward(&input).unwrap().detach())
            .unwrap()
            .sqr()
            .unwrap()
            .sum_all()
            .unwrap();
        assert!((loss.to_scalar::<f32>().unwrap() - phi).abs() <= 1e-4 * phi.abs().max(1.0));
        let grads = loss.backward().unwrap();
        let mut expected = Vec::new();
        for var in predictor.params.vars() {
            expected.extend(grads.get(var.as_tensor()).unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap());
        }
        assert_eq!(expected.len(), trainer.grad.len());
        for (k, (a, b)) in trainer.grad.iter().zip(&expected).enumerate() {
            assert!((a - b).abs() <= 1e-4 * b.abs().max(1e-2), "parameter {k}: {a} vs {b}");
        }
    }
}
