//! Training a detector in candle: every (state, unit) of the training episodes is one row
//! (the unit's pooled input, see [`model`](super::model)), the loss is the binary cross
//! entropy of the unit's label with traitors weighted up to balance the classes, and the
//! optimiser is the host's Adam. The threshold is then fixed on traitor-free episodes.

use anyhow::{ensure, Result};
use candle_core::{Device, Tensor, Var};
use indicatif::ProgressBar;
use turncoat_kernel::rng::KernelRng;

use super::episodes::EpisodeTrace;
use super::features::UNIT_FEATURES;
use super::metrics::{threshold_at_false_positives, ScoredEpisode};
use super::model::{input_width, pooled_inputs, Detector};
use crate::train::adam::{Adam, AdamConfig};

/// Generator stream of the initial weights and the minibatch order.
const TRAIN_RNG_STREAM: u64 = 4;

/// How a detector is trained.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrainOptions {
    pub hidden: usize,
    pub epochs: u32,
    pub batch: usize,
    pub lr: f64,
    pub seed: u64,
}

impl Default for TrainOptions {
    fn default() -> Self {
        Self { hidden: 32, epochs: 6, batch: 256, lr: 2e-3, seed: 1 }
    }
}

/// A bar on stderr counting training epochs with rate and ETA (hidden without a terminal).
pub fn epoch_bar(epochs: u32) -> ProgressBar {
    use std::io::IsTerminal;
    if epochs <= 1 || !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(u64::from(epochs));
    let style = indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} epochs  {per_sec}  ETA {eta}")
        .expect("the template is valid");
    bar.set_style(style);
    bar
}

/// The rows and labels of `episodes`.
fn rows_of(episodes: &[EpisodeTrace]) -> (Vec<f32>, Vec<f32>) {
    let (mut x, mut y) = (Vec::new(), Vec::new());
    for e in episodes {
        for state in &e.states {
            for (row, &traitor) in pooled_inputs(state).iter().zip(&e.labels) {
                x.extend_from_slice(row);
                y.push(f32::from(u8::from(traitor)));
            }
        }
    }
    (x, y)
}

/// A weight matrix drawn uniformly in `+-1/sqrt(fan_in)` (torch's `Linear` default).
fn uniform(rng: &mut KernelRng, fan_in: usize, shape: &[usize]) -> Result<Var> {
    let bound = 1.0 / (fan_in as f32).sqrt();
    let n: usize = shape.iter().product();
    let values: Vec<f32> = (0..n).map(|_| (2.0 * rng.unit_f32() - 1.0) * bound).collect();
    Ok(Var::from_tensor(&Tensor::from_vec(values, shape, &Device::Cpu)?)?)
}

/// The network's weights as candle variables.
struct Weights {
    w1: Var,
    b1: Var,
    w2: Var,
    b2: Var,
    w3: Var,
    b3: Var,
}

impl Weights {
    fn new(hidden: usize, rng: &mut KernelRng) -> Result<Self> {
        let input = input_width(UNIT_FEATURES);
        Ok(Self {
            w1: uniform(rng, input, &[input, hidden])?,
            b1: uniform(rng, input, &[hidden])?,
            w2: uniform(rng, hidden, &[hidden, hidden])?,
            b2: uniform(rng, hidden, &[hidden])?,
            w3: uniform(rng, hidden, &[hidden, 1])?,
            b3: uniform(rng, hidden, &[1])?,
        })
    }

    fn named(&self) -> Vec<(String, &Var)> {
        [("w1", &self.w1), ("b1", &self.b1), ("w2", &self.w2), ("b2", &self.b2), ("w3", &self.w3), ("b3", &self.b3)]
            .into_iter()
            .map(|(n, v)| (n.to_owned(), v))
            .collect()
    }

    /// The logits of a batch of rows `[n, input]`, shape `[n]`.
    fn logits(&self, x: &Tensor) -> Result<Tensor> {
        let h1 = x.matmul(self.w1.as_tensor())?.broadcast_add(self.b1.as_tensor())?.relu()?;
        let h2 = h1.matmul(self.w2.as_tensor())?.broadcast_add(self.b2.as_tensor())?.relu()?;
        Ok(h2.matmul(self.w3.as_tensor())?.broadcast_add(self.b3.as_tensor())?.squeeze(1)?)
    }

    fn detector(&self, hidden: usize, threshold: f32) -> Result<Detector> {
        let flat = |v: &Var| -> Result<Vec<f32>> { Ok(v.as_tensor().flatten_all()?.to_vec1::<f32>()?) };
        Ok(Detector {
            hidden,
            threshold,
            w1: flat(&self.w1)?,
            b1: flat(&self.b1)?,
            w2: flat(&self.w2)?,
            b2: flat(&self.b2)?,
            w3: flat(&self.w3)?,
            b3: flat(&self.b3)?[0],
        })
    }
}

/// The weighted binary cross entropy of `logits` against `labels`, stable for large logits:
/// `w * (max(z, 0) - z y + ln(1 + e^-|z|))`, averaged.
fn weighted_bce(logits: &Tensor, labels: &Tensor, weights: &Tensor) -> Result<Tensor> {
    let softplus = logits.abs()?.neg()?.exp()?.affine(1.0, 1.0)?.log()?;
    let per_row = ((logits.relu()? - (logits * labels)?)? + softplus)?;
    Ok((per_row * weights)?.mean_all()?)
}

/// Trains a detector on `episodes` (with and without traitors) and fixes its threshold on
/// the victims of `traitor_free`; `bar` counts epochs.
pub fn train_detector(
    episodes: &[EpisodeTrace],
    traitor_free: &[EpisodeTrace],
    options: TrainOptions,
    bar: &ProgressBar,
) -> Result<Detector> {
    ensure!(options.hidden > 0 && options.batch > 0, "the detector needs a hidden width and a batch of at least 1");
    let (x, y) = rows_of(episodes);
    let rows = y.len();
    let positives = y.iter().filter(|&&v| v > 0.5).count();
    ensure!(positives > 0 && positives < rows, "the training episodes need both traitors and victims");
    // Traitors are weighted so that both classes carry the same total weight.
    let traitor_weight = (rows - positives) as f32 / positives as f32;
    let width = input_width(UNIT_FEATURES);
    let x = Tensor::from_vec(x, (rows, width), &Device::Cpu)?;
    let w: Vec<f32> = y.iter().map(|&v| if v > 0.5 { traitor_weight } else { 1.0 }).collect();
    let y = Tensor::from_vec(y, rows, &Device::Cpu)?;
    let w = Tensor::from_vec(w, rows, &Device::Cpu)?;
    let mut rng = KernelRng::new(options.seed, TRAIN_RNG_STREAM);
    let weights = Weights::new(options.hidden, &mut rng)?;
    let mut adam = Adam::new(weights.named(), AdamConfig { lr: options.lr, ..AdamConfig::epymarl() });
    let mut order: Vec<u32> = (0..rows as u32).collect();
    for _ in 0..options.epochs {
        for i in (1..rows).rev() {
            order.swap(i, rng.below(i as u32 + 1) as usize);
        }
        for chunk in order.chunks(options.batch) {
            let index = Tensor::new(chunk, &Device::Cpu)?;
            let logits = weights.logits(&x.index_select(&index, 0)?)?;
            let loss = weighted_bce(&logits, &y.index_select(&index, 0)?, &w.index_select(&index, 0)?)?;
            adam.step(&loss.backward()?)?;
        }
        bar.inc(1);
    }
    let unthresholded = weights.detector(options.hidden, 1.0)?;
    let scored: Vec<ScoredEpisode> = traitor_free.iter().map(|e| ScoredEpisode::of(&unthresholded, e)).collect();
    let threshold = threshold_at_false_positives(&scored);
    weights.detector(options.hidden, threshold)
}

/// Candle's probabilities of `rows` (for checking the host forward pass against it).
#[cfg(test)]
fn candle_probabilities(weights: &Weights, rows: &[Vec<f32>]) -> Result<Vec<f32>> {
    let flat: Vec<f32> = rows.iter().flatten().copied().collect();
    let x = Tensor::from_vec(flat, (rows.len(), input_width(UNIT_FEATURES)), &Device::Cpu)?;
    let p = candle_nn::ops::sigmoid(&weights.logits(&x)?)?;
    Ok(p.to_dtype(candle_core::DType::F32)?.to_vec1::<f32>()?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_exported_detector_computes_what_candle_computes() {
        let mut rng = KernelRng::new(5, 0);
        let weights = Weights::new(8, &mut rng).unwrap();
        let units: Vec<[f32; UNIT_FEATURES]> =
            (0..5).map(|_| std::array::from_fn(|_| rng.unit_f32() * 2.0 - 0.5)).collect();
        let rows = pooled_inputs(&units);
        let expected = candle_probabilities(&weights, &rows).unwrap();
        let got = weights.detector(8, 0.5).unwrap().scores(&units);
        for (a, b) in got.iter().zip(&expected) {
            assert!((a - b).abs() < 1e-5, "{got:?} vs {expected:?}");
        }
    }

    #[test]
    fn the_loss_is_the_hand_computed_cross_entropy() {
        // z = 2, y = 1: ln(1 + e^-2); z = -1, y = 1, weight 3: 3 ln(1 + e^1). Mean of both.
        let z = Tensor::new(&[2.0f32, -1.0], &Device::Cpu).unwrap();
        let y = Tensor::new(&[1.0f32, 1.0], &Device::Cpu).unwrap();
        let w = Tensor::new(&[1.0f32, 3.0], &Device::Cpu).unwrap();
        let loss = weighted_bce(&z, &y, &w).unwrap().to_scalar::<f32>().unwrap();
        let expected = ((1.0 + (-2.0f32).exp()).ln() + 3.0 * (1.0 + 1.0f32.exp()).ln()) / 2.0;
        assert!((loss - expected).abs() < 1e-5, "{loss} vs {expected}");
    }
}
