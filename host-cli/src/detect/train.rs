//! Training a detector in candle: every (state, unit) of the training episodes is one row
//! (the unit's pooled input, see [`model`](super::model)), the loss is the binary cross
//! entropy of the unit's label with traitors weighted up to balance the classes, and the
//! optimiser is the host's Adam. The `mean` model's minibatches are rows drawn from every
//! episode; the `gru` model's are whole units' episodes, unrolled through time together.
//! The threshold is then fixed on traitor-free episodes.

use anyhow::{ensure, Result};
use candle_core::{Device, Tensor, Var};
use indicatif::ProgressBar;
use turncoat_kernel::rng::KernelRng;

use super::episodes::EpisodeTrace;
use super::features::UNIT_FEATURES;
use super::metrics::{threshold_at_false_positives, ScoredEpisode};
use super::model::{input_width, pooled_inputs, Detector, DetectorModel, DetectorNet, MeanNet};
use crate::train::adam::{Adam, AdamConfig};
use crate::train::nets::agent_net::{AgentKind, AgentNet, AGENT_HIDDEN};
use crate::train::nets::ops::{add_bias, relu};

/// Generator stream of the initial weights and the minibatch order.
const TRAIN_RNG_STREAM: u64 = 4;

/// How a detector is trained.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrainOptions {
    pub model: DetectorModel,
    /// The `mean` model's layer width (the `gru` model's is EPyMARL's [`AGENT_HIDDEN`]).
    pub hidden: usize,
    pub epochs: u32,
    /// Rows per minibatch (`mean`), or units' episodes (`gru`).
    pub batch: usize,
    pub lr: f64,
    pub seed: u64,
}

impl TrainOptions {
    /// The defaults of `model`: the `mean` model's 6 epochs of 256-row batches see each row
    /// six times in about 6,000 updates; the `gru` model's 16-unit batches give about 2,000
    /// updates in 8 epochs of the same episodes.
    pub fn of(model: DetectorModel) -> Self {
        match model {
            DetectorModel::Mean => Self { model, hidden: 32, epochs: 6, batch: 256, lr: 2e-3, seed: 1 },
            DetectorModel::Gru => Self { model, hidden: AGENT_HIDDEN, epochs: 8, batch: 16, lr: 2e-3, seed: 1 },
        }
    }
}

impl Default for TrainOptions {
    fn default() -> Self {
        Self::of(DetectorModel::Mean)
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
        let h1 = relu(&add_bias(&x.matmul(self.w1.as_tensor())?, self.b1.as_tensor())?)?;
        let h2 = relu(&add_bias(&h1.matmul(self.w2.as_tensor())?, self.b2.as_tensor())?)?;
        Ok(add_bias(&h2.matmul(self.w3.as_tensor())?, self.b3.as_tensor())?.squeeze(1)?)
    }

    fn net(&self, hidden: usize) -> Result<MeanNet> {
        let flat = |v: &Var| -> Result<Vec<f32>> { Ok(v.as_tensor().flatten_all()?.to_vec1::<f32>()?) };
        Ok(MeanNet {
            hidden,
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
    let rows: usize = episodes.iter().map(|e| e.states.len() * e.labels.len()).sum();
    let positives: usize = episodes.iter().map(|e| e.states.len() * e.labels.iter().filter(|&&t| t).count()).sum();
    ensure!(positives > 0 && positives < rows, "the training episodes need both traitors and victims");
    // Traitors are weighted so that both classes carry the same total weight.
    let traitor_weight = (rows - positives) as f32 / positives as f32;
    let mut rng = KernelRng::new(options.seed, TRAIN_RNG_STREAM);
    let net = match options.model {
        DetectorModel::Mean => DetectorNet::Mean(train_mean(episodes, traitor_weight, options, &mut rng, bar)?),
        DetectorModel::Gru => DetectorNet::Gru(train_gru(episodes, traitor_weight, options, &mut rng, bar)?),
    };
    let mut detector = Detector { threshold: 1.0, net };
    let scored: Vec<ScoredEpisode> = traitor_free.iter().map(|e| ScoredEpisode::of(&detector, e)).collect();
    detector.threshold = threshold_at_false_positives(&scored);
    Ok(detector)
}

/// Shuffles `order` in place (Fisher-Yates, from the training stream).
fn shuffle(order: &mut [u32], rng: &mut KernelRng) {
    for i in (1..order.len()).rev() {
        order.swap(i, rng.below(i as u32 + 1) as usize);
    }
}

fn train_mean(
    episodes: &[EpisodeTrace],
    traitor_weight: f32,
    options: TrainOptions,
    rng: &mut KernelRng,
    bar: &ProgressBar,
) -> Result<MeanNet> {
    let (x, y) = rows_of(episodes);
    let rows = y.len();
    let width = input_width(UNIT_FEATURES);
    let x = Tensor::from_vec(x, (rows, width), &Device::Cpu)?;
    let w: Vec<f32> = y.iter().map(|&v| if v > 0.5 { traitor_weight } else { 1.0 }).collect();
    let y = Tensor::from_vec(y, rows, &Device::Cpu)?;
    let w = Tensor::from_vec(w, rows, &Device::Cpu)?;
    let weights = Weights::new(options.hidden, rng)?;
    let mut adam = Adam::new(weights.named(), AdamConfig { lr: options.lr, ..AdamConfig::epymarl() });
    let mut order: Vec<u32> = (0..rows as u32).collect();
    for _ in 0..options.epochs {
        shuffle(&mut order, rng);
        for chunk in order.chunks(options.batch) {
            let index = Tensor::new(chunk, &Device::Cpu)?;
            let logits = weights.logits(&x.index_select(&index, 0)?)?;
            let loss = weighted_bce(&logits, &y.index_select(&index, 0)?, &w.index_select(&index, 0)?)?;
            adam.step(&loss.backward()?)?;
        }
        bar.inc(1);
    }
    weights.net(options.hidden)
}

/// One unit's episode: its pooled input rows, state by state, and its label.
struct UnitSequence {
    rows: Vec<Vec<f32>>,
    traitor: bool,
}

fn sequences_of(episodes: &[EpisodeTrace]) -> Vec<UnitSequence> {
    let mut out = Vec::new();
    for e in episodes {
        let pooled: Vec<Vec<Vec<f32>>> = e.states.iter().map(|s| pooled_inputs(s)).collect();
        for (u, &traitor) in e.labels.iter().enumerate() {
            out.push(UnitSequence { rows: pooled.iter().map(|state| state[u].clone()).collect(), traitor });
        }
    }
    out
}

/// A minibatch of units' episodes laid out time-major, longest first (see
/// [`AgentNet::unroll`]): the inputs, the rows per step, and each row's label and weight.
fn time_major(batch: &mut [&UnitSequence], traitor_weight: f32) -> Result<(Tensor, Vec<usize>, Tensor, Tensor)> {
    // A stable sort keeps the shuffled order among sequences of one length.
    batch.sort_by_key(|s| std::cmp::Reverse(s.rows.len()));
    let longest = batch[0].rows.len();
    let (mut x, mut y, mut w, mut step_rows) = (Vec::new(), Vec::new(), Vec::new(), Vec::with_capacity(longest));
    for t in 0..longest {
        let running: Vec<&&UnitSequence> = batch.iter().filter(|s| s.rows.len() > t).collect();
        step_rows.push(running.len());
        for s in running {
            x.extend_from_slice(&s.rows[t]);
            y.push(f32::from(u8::from(s.traitor)));
            w.push(if s.traitor { traitor_weight } else { 1.0 });
        }
    }
    let rows = y.len();
    Ok((
        Tensor::from_vec(x, (rows, input_width(UNIT_FEATURES)), &Device::Cpu)?,
        step_rows,
        Tensor::from_vec(y, rows, &Device::Cpu)?,
        Tensor::from_vec(w, rows, &Device::Cpu)?,
    ))
}

fn train_gru(
    episodes: &[EpisodeTrace],
    traitor_weight: f32,
    options: TrainOptions,
    rng: &mut KernelRng,
    bar: &ProgressBar,
) -> Result<Box<turncoat_kernel::nn::gru::AgentGru>> {
    ensure!(
        options.hidden == AGENT_HIDDEN,
        "the gru detector is EPyMARL's recurrent agent, of width {AGENT_HIDDEN}; --hidden sets the mean model's"
    );
    let sequences = sequences_of(episodes);
    let net = AgentNet::new(AgentKind::Rnn, input_width(UNIT_FEATURES), 1, rng)?;
    let named = net.params.named().map(|(n, v)| (n.to_owned(), v));
    let mut adam = Adam::new(named, AdamConfig { lr: options.lr, ..AdamConfig::epymarl() });
    let mut order: Vec<u32> = (0..sequences.len() as u32).collect();
    for _ in 0..options.epochs {
        shuffle(&mut order, rng);
        for chunk in order.chunks(options.batch) {
            let mut batch: Vec<&UnitSequence> = chunk.iter().map(|&k| &sequences[k as usize]).collect();
            let (x, step_rows, y, w) = time_major(&mut batch, traitor_weight)?;
            let logits = net.unroll(&x, &step_rows)?.squeeze(1)?;
            adam.step(&weighted_bce(&logits, &y, &w)?.backward()?)?;
        }
        bar.inc(1);
    }
    let blob = net.to_blob()?;
    let gru = turncoat_kernel::nn::gru::AgentGru::from_blob(&blob).map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(Box::new(gru))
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
        let net = weights.net(8).unwrap();
        let got: Vec<f32> = rows.iter().map(|row| net.probability(row)).collect();
        for (a, b) in got.iter().zip(&expected) {
            assert!((a - b).abs() < 1e-5, "{got:?} vs {expected:?}");
        }
    }

    #[test]
    fn the_exported_gru_detector_computes_what_candles_unroll_computes() {
        // Three units' episodes of 4, 2 and 3 states, unrolled time-major by candle, against
        // the kernel's GRU run on each unit's rows through the detector's blob.
        let mut rng = KernelRng::new(6, 0);
        let net = AgentNet::new(AgentKind::Rnn, input_width(UNIT_FEATURES), 1, &mut rng).unwrap();
        let sequences: Vec<UnitSequence> = [4usize, 2, 3]
            .iter()
            .enumerate()
            .map(|(k, &len)| UnitSequence {
                rows: (0..len)
                    .map(|_| (0..input_width(UNIT_FEATURES)).map(|_| rng.unit_f32() * 2.0 - 0.5).collect())
                    .collect(),
                traitor: k == 1,
            })
            .collect();
        let mut batch: Vec<&UnitSequence> = sequences.iter().collect();
        let (x, step_rows, y, _) = time_major(&mut batch, 2.0).unwrap();
        assert_eq!(step_rows, [3, 3, 2, 1]);
        // Longest first: rows of step 0 are the units of lengths 4, 3, 2.
        assert_eq!(y.to_vec1::<f32>().unwrap()[..3], [0.0, 0.0, 1.0]);
        let p = candle_nn::ops::sigmoid(&net.unroll(&x, &step_rows).unwrap()).unwrap();
        let p: Vec<f32> = p.flatten_all().unwrap().to_vec1().unwrap();
        let gru = turncoat_kernel::nn::gru::AgentGru::from_blob(&net.to_blob().unwrap()).unwrap();
        let mut at = 0;
        let mut expected = vec![Vec::new(); 3];
        for &rows in &step_rows {
            for (b, e) in expected.iter_mut().enumerate().take(rows) {
                e.push(p[at + b]);
            }
            at += rows;
        }
        for (s, e) in batch.iter().zip(&expected) {
            let mut h = vec![0.0f32; gru.hidden_width()];
            let mut out = [0.0f32];
            for (row, want) in s.rows.iter().zip(e) {
                gru.forward(row, &mut h, &mut out).unwrap();
                let got = 1.0 / (1.0 + (-out[0]).exp());
                assert!((got - want).abs() < 1e-5, "{got} vs {want}");
            }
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
