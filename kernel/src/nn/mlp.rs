//! Fixed-capacity multilayer perceptrons.
//!
//! The traitor environment runs the frozen victim policy and the RND networks inside the
//! kernel, so their forward pass must be allocation-free and give the same bits on every
//! target. [`Mlp`] holds its parameters in a buffer sized at compile time; the forward pass
//! (in `nn::forward`) keeps each layer's nonzero inputs in a stack buffer of
//! [`MAX_LAYER_WIDTH`] entries and accumulates each output in input order, the bias last
//! (candle's `Linear` order).
//!
//! The masked action choice lives in [`super::select`]; it is re-exported here, where
//! callers have always found it.

use core::fmt;

use super::blob::{self, Activation, BlobError, BlobView};
use super::forward::LayerStack;
pub(crate) use super::forward::{ForwardScratch, SparseInput};
pub use super::select::{masked_argmax, masked_softmax, sample_masked};
use crate::capacity::{AGENT_MLP_PARAMS, MAX_LAYERS, MAX_LAYER_WIDTH, RND_MLP_PARAMS};

/// An MLP of at most `P` parameters, validated on construction.
#[derive(Clone, PartialEq)]
pub struct Mlp<const P: usize> {
    pub(super) layers: heapless::Vec<(u16, u16), MAX_LAYERS>,
    pub(super) activation: Activation,
    /// The parameters, per layer: the weight matrix stored `[inputs][outputs]` (the blob's
    /// transpose, so that the forward pass runs along contiguous memory), then the biases.
    pub(super) columns: heapless::Vec<f32, P>,
}

/// An agent (victim or traitor) policy network.
pub type AgentMlp = Mlp<AGENT_MLP_PARAMS>;
/// An RND target or predictor network.
pub type RndMlp = Mlp<RND_MLP_PARAMS>;

/// Why a forward pass or an action selection was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MlpError {
    /// The input slice is not the network's input width.
    InputWidth {
        /// The network's input width (times the rows of a batch).
        expected: u16,
        /// The slice length.
        found: u32,
    },
    /// The hidden-state slice is not the recurrent network's hidden width.
    HiddenWidth {
        /// The network's hidden width (times the rows of a batch).
        expected: u16,
        /// The slice length.
        found: u32,
    },
    /// The output slice is not the network's output width.
    OutputWidth {
        /// The network's output width (times the rows of a batch).
        expected: u16,
        /// The slice length.
        found: u32,
    },
    /// An input value is NaN or infinite.
    NonFiniteInput {
        /// The index of the input value.
        index: u32,
    },
    /// A hidden-state value is NaN or infinite (given, or computed by a pass whose fc1
    /// overflowed).
    NonFiniteHidden {
        /// The index of the hidden value.
        index: u32,
    },
    /// Values (or logits) and mask differ in length.
    LengthMismatch {
        /// The number of values (or logits).
        values: u32,
        /// The length of the mask.
        mask: u32,
    },
    /// The mask allows no action.
    NoActionAvailable,
    /// Every available value is NaN.
    AllNaN,
    /// An available logit is NaN or infinite.
    NonFiniteLogit {
        /// The index of the logit.
        index: u32,
    },
    /// More actions than [`MAX_LAYER_WIDTH`] (the widest network output).
    TooManyActions {
        /// The number of actions.
        found: u32,
    },
}

impl fmt::Display for MlpError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::InputWidth { expected, found } => {
                write!(f, "network takes {expected} inputs, got {found}")
            }
            Self::OutputWidth { expected, found } => {
                write!(f, "network gives {expected} outputs, buffer holds {found}")
            }
            Self::HiddenWidth { expected, found } => {
                write!(f, "network has a hidden state of {expected}, got {found}")
            }
            Self::NonFiniteInput { index } => write!(f, "network input {index} is not finite"),
            Self::NonFiniteHidden { index } => write!(f, "hidden-state value {index} is not finite"),
            Self::LengthMismatch { values, mask } => {
                write!(f, "{values} values but a mask of {mask}")
            }
            Self::NoActionAvailable => write!(f, "the mask allows no action"),
            Self::AllNaN => write!(f, "every available value is NaN"),
            Self::NonFiniteLogit { index } => write!(f, "logit {index} is not finite"),
            Self::TooManyActions { found } => {
                write!(f, "{found} actions, at most {MAX_LAYER_WIDTH} allowed")
            }
        }
    }
}

impl core::error::Error for MlpError {}

impl<const P: usize> fmt::Debug for Mlp<P> {
    // The parameters are left out: tens of thousands of floats help no one reading a panic.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Mlp")
            .field("layers", &self.layers.as_slice())
            .field("activation", &self.activation)
            .field("params", &self.columns.len())
            .finish()
    }
}

impl<const P: usize> Mlp<P> {
    /// The network described by `layers` and `params` (blob layout), after the blob's checks.
    pub fn from_parts(layers: &[(u16, u16)], activation: Activation, params: &[f32]) -> Result<Self, BlobError> {
        let needed = blob::validate_parts(layers, params)?;
        check_capacity::<P>(needed)?;
        // Filled in place, so that a large network is not copied through the stack again.
        let mut built = Ok(Self::EMPTY);
        if let Ok(mlp) = &mut built {
            mlp.activation = activation;
            mlp.layers
                .extend_from_slice(layers)
                .map_err(|()| BlobError::TooManyLayers { found: u32::try_from(layers.len()).unwrap_or(u32::MAX) })?;
            mlp.store(params.iter().copied());
        }
        built
    }

    /// The network a weight blob describes.
    pub fn from_blob(bytes: &[u8]) -> Result<Self, BlobError> {
        let view = blob::parse_blob(bytes)?;
        let mut built = Ok(Self::EMPTY);
        if let Ok(mlp) = &mut built {
            mlp.load(&view)?;
        }
        built
    }

    /// Replaces this network by a parsed blob; on error (a GRU blob, or one past the
    /// capacity) the network is left as it was.
    pub fn load(&mut self, view: &BlobView<'_>) -> Result<(), BlobError> {
        let (activation, layers) = view.mlp()?;
        let needed = u32::try_from(view.param_count()).unwrap_or(u32::MAX);
        check_capacity::<P>(needed)?;
        // From here nothing can fail: the view is checked and the capacity suffices.
        self.layers.clear();
        // A checked view has at most MAX_LAYERS layers.
        let _ = self.layers.extend_from_slice(layers);
        self.activation = activation;
        self.store(view.params());
        Ok(())
    }

    /// Becomes a copy of `other` in place (a network is too large to move through the stack
    /// as a temporary, which `clone` would make).
    pub fn copy_from(&mut self, other: &Self) {
        self.layers.clone_from(&other.layers);
        self.activation = other.activation;
        self.columns.clear();
        // Both hold at most P values.
        let _ = self.columns.extend_from_slice(&other.columns);
    }

    /// Stores `values`, given in blob order, as columns. The layers are set and the count is
    /// checked against them and the capacity.
    fn store(&mut self, mut values: impl Iterator<Item = f32>) {
        self.columns.clear();
        let layers = self.layers.clone();
        let count = layer_spans(&layers).map(|(_, n_in, n_out)| (n_in + 1) * n_out).sum();
        // Checked by the callers: `count <= P`.
        let resized = self.columns.resize(count, 0.0);
        debug_assert!(resized.is_ok(), "{count} parameters past the capacity {P}");
        for (at, n_in, n_out) in layer_spans(&layers) {
            for o in 0..n_out {
                for i in 0..n_in {
                    self.columns[at + i * n_out + o] = blob::canonical_zero(values.next().unwrap_or(0.0));
                }
            }
            for o in 0..n_out {
                self.columns[at + n_in * n_out + o] = blob::canonical_zero(values.next().unwrap_or(0.0));
            }
        }
    }

    /// Writes this network's blob into `out`; returns its length.
    pub fn to_blob(&self, out: &mut [u8]) -> Result<usize, BlobError> {
        blob::encode_values(blob::mlp_shape(self.activation, &self.layers)?, self.columns.len(), self.params(), out)
    }

    /// Width of the input.
    pub fn input_width(&self) -> usize {
        self.layers.first().map_or(0, |&(inputs, _)| usize::from(inputs))
    }

    /// Width of the output.
    pub fn output_width(&self) -> usize {
        self.layers.last().map_or(0, |&(_, outputs)| usize::from(outputs))
    }

    /// `(inputs, outputs)` of each layer.
    pub fn layers(&self) -> &[(u16, u16)] {
        &self.layers
    }

    /// The hidden-layer activation.
    pub fn activation(&self) -> Activation {
        self.activation
    }

    /// All parameters in blob order (per layer: weights `[outputs][inputs]`, then biases).
    pub fn params(&self) -> impl Iterator<Item = f32> + Clone + '_ {
        let columns = &self.columns;
        layer_spans(&self.layers).flat_map(move |(at, n_in, n_out)| {
            let weights = (0..n_in * n_out).map(move |k| columns[at + (k % n_in) * n_out + k / n_in]);
            weights.chain((0..n_out).map(move |o| columns[at + n_in * n_out + o]))
        })
    }

    /// Runs the network on `input`, writing `output`; hidden layers use the activation, the
    /// last layer none.
    pub fn forward(&self, input: &[f32], output: &mut [f32]) -> Result<(), MlpError> {
        self.forward_with_scratch(&mut ForwardScratch::new(), input, output)
    }

    /// `forward` with caller-held scratch space, for callers that run many passes: the
    /// scratch is a few KiB that would otherwise be zeroed again for every pass.
    pub(crate) fn forward_with_scratch(
        &self,
        scratch: &mut ForwardScratch,
        input: &[f32],
        output: &mut [f32],
    ) -> Result<(), MlpError> {
        self.check_batch(input, output, 1)?;
        self.run_rows(scratch, input, output);
        Ok(())
    }

    /// Runs the network on `rows` inputs laid end to end in `inputs`, writing the `rows`
    /// outputs end to end into `outputs`. Each row's result is bit-identical to `forward`
    /// (rows run one after the other through the same code; one set of scratch buffers
    /// serves them all).
    pub fn forward_batch(&self, inputs: &[f32], outputs: &mut [f32], rows: usize) -> Result<(), MlpError> {
        self.check_batch(inputs, outputs, rows)?;
        self.run_rows(&mut ForwardScratch::new(), inputs, outputs);
        Ok(())
    }

    fn check_batch(&self, inputs: &[f32], outputs: &[f32], rows: usize) -> Result<(), MlpError> {
        let (n_in, n_out) = (self.input_width(), self.output_width());
        if inputs.len() != n_in * rows {
            return Err(MlpError::InputWidth { expected: n_in as u16, found: len_u32(inputs) });
        }
        if outputs.len() != n_out * rows {
            return Err(MlpError::OutputWidth { expected: n_out as u16, found: len_u32(outputs) });
        }
        if let Some(index) = inputs.iter().position(|x| !x.is_finite()) {
            return Err(MlpError::NonFiniteInput { index: index as u32 });
        }
        Ok(())
    }

    /// The layers as the forward pass reads them.
    fn stack(&self) -> LayerStack<'_> {
        LayerStack { layers: &self.layers, activation: self.activation, columns: &self.columns }
    }

    /// The forward pass of checked rows, one row at a time.
    fn run_rows(&self, scratch: &mut ForwardScratch, inputs: &[f32], outputs: &mut [f32]) {
        let (n_in, n_out) = (self.input_width(), self.output_width());
        if self.layers.is_empty() {
            return; // Only `EMPTY`, whose checks let nothing but empty slices through.
        }
        let stack = self.stack();
        for (input, output) in inputs.chunks_exact(n_in).zip(outputs.chunks_exact_mut(n_out)) {
            scratch.current.gather(input, stack.stride(0));
            stack.run(scratch, output);
        }
    }

    /// The forward pass of one row whose nonzero inputs `fill` gives, as
    /// `input.push(index, value)` in increasing index order below the input width (zero
    /// values may be pushed: they are left out as `forward` leaves them out). The values
    /// must be finite, as `forward` checks. Bit-identical to `forward` on the dense row.
    pub(crate) fn forward_sparse_with_scratch(
        &self,
        scratch: &mut ForwardScratch,
        fill: impl FnOnce(&mut SparseInput<'_>),
        output: &mut [f32],
    ) -> Result<(), MlpError> {
        if output.len() != self.output_width() {
            return Err(MlpError::OutputWidth { expected: self.output_width() as u16, found: len_u32(output) });
        }
        if self.layers.is_empty() {
            return Ok(()); // Only `EMPTY`, whose output width is 0.
        }
        let stack = self.stack();
        scratch.current.clear();
        fill(&mut SparseInput { row: &mut scratch.current, stride: stack.stride(0), width: self.input_width() });
        debug_assert!(scratch.current.values().iter().all(|x| x.is_finite()));
        stack.run(scratch, output);
        Ok(())
    }

    /// A network with no layers, only to be filled by `load` (forward on it gives errors).
    pub(crate) const EMPTY: Self =
        Self { layers: heapless::Vec::new(), activation: Activation::Relu, columns: heapless::Vec::new() };
}

/// `(offset, inputs, outputs)` of each layer's parameters in the column layout.
fn layer_spans(layers: &[(u16, u16)]) -> impl Iterator<Item = (usize, usize, usize)> + Clone + '_ {
    layers.iter().scan(0, |at, &(inputs, outputs)| {
        let (n_in, n_out) = (usize::from(inputs), usize::from(outputs));
        let span = (*at, n_in, n_out);
        *at += (n_in + 1) * n_out;
        Some(span)
    })
}

fn capacity<const P: usize>() -> u32 {
    u32::try_from(P).unwrap_or(u32::MAX)
}

fn check_capacity<const P: usize>(needed: u32) -> Result<(), BlobError> {
    if needed as usize > P {
        return Err(BlobError::CapacityExceeded { needed, capacity: capacity::<P>() });
    }
    Ok(())
}

pub(super) fn len_u32<T>(slice: &[T]) -> u32 {
    u32::try_from(slice.len()).unwrap_or(u32::MAX)
}

#[cfg(test)]
mod tests {
    use super::*;

    extern crate std;

    type Small = Mlp<64>;

    /// 2 -> 2 -> 1, ReLU. W1 = [[1, -1], [2, 1]], b1 = [0.5, -1]; W2 = [[3, -2]], b2 = [1].
    const TWO_TWO_ONE: [f32; 9] = [1.0, -1.0, 2.0, 1.0, 0.5, -1.0, 3.0, -2.0, 1.0];

    #[test]
    fn hand_worked_two_two_one() {
        let net = Small::from_parts(&[(2, 2), (2, 1)], Activation::Relu, &TWO_TWO_ONE).unwrap();
        // x = [1, 2]: h0 = 1 - 2 + 0.5 = -0.5 -> ReLU 0; h1 = 2 + 2 - 1 = 3.
        // y = 3 * 0 - 2 * 3 + 1 = -5.
        let mut y = [0.0f32; 1];
        net.forward(&[1.0, 2.0], &mut y).unwrap();
        assert_eq!(y, [-5.0]);
        // x = [3, 0]: h0 = 3.5, h1 = 5; y = 10.5 - 10 + 1 = 1.5.
        net.forward(&[3.0, 0.0], &mut y).unwrap();
        assert_eq!(y, [1.5]);
    }

    #[test]
    fn weights_are_row_major_and_the_last_layer_is_linear() {
        // W = [[1, 2], [3, 4], [5, 6]], b = [0.5, 0.25, -100], x = [1, 10]:
        // [1 + 20 + 0.5, 3 + 40 + 0.25, 5 + 60 - 100] = [21.5, 43.25, -35] (exact in f32);
        // a ReLU on the output layer would have made the last 0.
        let params = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 0.5, 0.25, -100.0];
        let net = Small::from_parts(&[(2, 3)], Activation::Relu, &params).unwrap();
        let mut y = [0.0f32; 3];
        net.forward(&[1.0, 10.0], &mut y).unwrap();
        assert_eq!(y, [21.5, 43.25, -35.0]);
    }

    #[test]
    fn tanh_hidden_layer() {
        // 1 -> 1 -> 1, w1 = 1, b1 = 0, w2 = 2, b2 = 0, x = 0.5: y = 2 tanh(0.5).
        // tanh(0.5) = (e - 1) / (e + 1) = 1.718281828 / 3.718281828 = 0.462117157.
        let net = Small::from_parts(&[(1, 1), (1, 1)], Activation::Tanh, &[1.0, 0.0, 2.0, 0.0]).unwrap();
        let mut y = [0.0f32; 1];
        net.forward(&[0.5], &mut y).unwrap();
        assert!((y[0] - 0.924_234_3).abs() < 1e-6, "{}", y[0]);
    }

    #[test]
    fn blob_round_trip_keeps_the_network() {
        let net = Small::from_parts(&[(2, 2), (2, 1)], Activation::Relu, &TWO_TWO_ONE).unwrap();
        let mut bytes = [0u8; 128];
        let n = net.to_blob(&mut bytes).unwrap();
        // Header 8 + version 1 + kind 1 + activation 1 + layer count 1 + 2 * 2 = 16, count 1,
        // nine floats 36.
        assert_eq!(n, 53);
        let back = Small::from_blob(&bytes[..n]).unwrap();
        assert_eq!(back.layers(), &[(2, 2), (2, 1)]);
        assert!(back.params().eq(TWO_TWO_ONE.iter().copied()));
        assert_eq!((back.input_width(), back.output_width()), (2, 1));
        // Nine parameters do not fit a capacity of eight, from a blob or from parts.
        let too_many = BlobError::CapacityExceeded { needed: 9, capacity: 8 };
        assert_eq!(Mlp::<8>::from_blob(&bytes[..n]).unwrap_err(), too_many);
        let parts = Mlp::<8>::from_parts(&[(2, 2), (2, 1)], Activation::Relu, &TWO_TWO_ONE);
        assert_eq!(parts.unwrap_err(), too_many);
    }

    #[test]
    fn from_parts_runs_the_blob_checks() {
        assert_eq!(Small::from_parts(&[], Activation::Relu, &[]).unwrap_err(), BlobError::NoLayers);
        assert_eq!(
            Small::from_parts(&[(1, 1); 5], Activation::Relu, &[0.0; 10]).unwrap_err(),
            BlobError::TooManyLayers { found: 5 }
        );
        assert_eq!(
            Small::from_parts(&[(2, 2), (3, 1)], Activation::Relu, &[0.0; 10]).unwrap_err(),
            BlobError::ShapeMismatch { layer: 1 }
        );
        assert_eq!(
            Small::from_parts(&[(1, 1)], Activation::Relu, &[f32::NAN, 0.0]).unwrap_err(),
            BlobError::NonFinite { index: 0 }
        );
    }

    #[test]
    fn forward_checks_its_slices() {
        let net = Small::from_parts(&[(2, 2), (2, 1)], Activation::Relu, &TWO_TWO_ONE).unwrap();
        let mut y = [0.0f32; 1];
        assert_eq!(net.forward(&[1.0], &mut y), Err(MlpError::InputWidth { expected: 2, found: 1 }));
        assert_eq!(net.forward(&[1.0, 2.0], &mut [0.0; 2]), Err(MlpError::OutputWidth { expected: 1, found: 2 }));
        assert_eq!(net.forward(&[1.0, f32::NAN], &mut y), Err(MlpError::NonFiniteInput { index: 1 }));
    }

    #[test]
    fn epymarl_agent_shape_fits_an_agent_mlp() {
        use crate::capacity::{MAX_ACTIONS, MAX_AGENT_NET_INPUT};
        // Obs 4 + 5 * 16 + 5 * 18 + 1 = 175, plus the 19-ally id one-hot = 194 inputs;
        // 194 * 64 + 64 + 64 * 64 + 64 + 64 * 22 + 22 = 12,480 + 4,160 + 1,430 = 18,070.
        assert_eq!((MAX_AGENT_NET_INPUT, MAX_ACTIONS), (194, 22));
        let layers = [(194, 64), (64, 64), (64, 22)];
        let mut params = std::vec![0.0f32; 18_070];
        // Last-layer bias k = k, all weights 0: the greedy action is the last one, 21.
        params[18_070 - 22..].iter_mut().enumerate().for_each(|(k, b)| *b = k as f32);
        let net = AgentMlp::from_parts(&layers, Activation::Relu, &params).unwrap();
        let mut q = [0.0f32; 22];
        net.forward(&[0.5; 194], &mut q).unwrap();
        assert_eq!(masked_argmax(&q, &[true; 22]), Ok(21));
        let mut mask = [true; 22];
        mask[21] = false;
        assert_eq!(masked_argmax(&q, &mask), Ok(20));
    }
}

#[cfg(test)]
mod forward_tests {
    use rand_core::SeedableRng;

    use super::*;
    use crate::rng::KernelRng;

    extern crate std;
    use std::vec::Vec;

    /// A batched pass gives every row exactly the bits of a single pass, for any row count
    /// and sparse inputs (zeros are skipped).
    #[test]
    fn forward_batch_is_bit_identical_to_forward() {
        let layers = [(20u16, 16u16), (16, 16), (16, 5)];
        let count: usize = layers.iter().map(|&(i, o)| (usize::from(i) + 1) * usize::from(o)).sum();
        let mut rng = KernelRng::seed_from_u64(4);
        let params: Vec<f32> = (0..count).map(|_| rng.unit_f32() * 2.0 - 1.0).collect();
        let net = AgentMlp::from_parts(&layers, Activation::Relu, &params).unwrap();
        for rows in [1usize, 7, 8, 13] {
            let inputs: Vec<f32> =
                (0..rows * 20).map(|_| if rng.below(3) == 0 { 0.0 } else { rng.unit_f32() - 0.5 }).collect();
            let mut batched = std::vec![0.0f32; rows * 5];
            net.forward_batch(&inputs, &mut batched, rows).unwrap();
            for (input, out) in inputs.chunks(20).zip(batched.chunks(5)) {
                let mut single = [0.0f32; 5];
                net.forward(input, &mut single).unwrap();
                assert_eq!(single.map(f32::to_bits), [out[0], out[1], out[2], out[3], out[4]].map(f32::to_bits));
            }
        }
        let mut out = [0.0f32; 10];
        assert!(net.forward_batch(&[0.0; 39], &mut out, 2).is_err());
        assert!(net.forward_batch(&[0.0; 40], &mut out[..9], 2).is_err());
    }

    /// The plain definition: each output's sum over every input (zeros included) in input
    /// order from 0.0, the bias added last, ReLU between layers.
    fn reference_forward(layers: &[(u16, u16)], params: &[f32], input: &[f32]) -> Vec<f32> {
        let mut x = input.to_vec();
        let mut at = 0;
        for (k, &(n_in, n_out)) in layers.iter().enumerate() {
            let (n_in, n_out) = (usize::from(n_in), usize::from(n_out));
            let (weights, biases) = (&params[at..at + n_in * n_out], &params[at + n_in * n_out..]);
            let y = (0..n_out)
                .map(|o| {
                    let mut sum = 0.0f32;
                    for (i, &xi) in x.iter().enumerate() {
                        sum += weights[o * n_in + i] * xi;
                    }
                    let pre = sum + biases[o];
                    let relu = if pre > 0.0 { pre } else { 0.0 };
                    if k + 1 < layers.len() {
                        relu
                    } else {
                        pre
                    }
                })
                .collect();
            at += (n_in + 1) * n_out;
            x = y;
        }
        x
    }

    /// The tiled, zero-skipping pass gives the plain definition's bits for every output
    /// width up to 70 (each tile size and remainder), sparse and negative inputs, and a
    /// scratch reused across networks of different shapes.
    #[test]
    fn forward_is_bit_identical_to_the_plain_definition() {
        let mut rng = KernelRng::seed_from_u64(8);
        let mut scratch = ForwardScratch::new();
        for width in 1..=70u16 {
            let layers = [(23u16, 40u16), (40, width), (width, width)];
            let count: usize = layers.iter().map(|&(i, o)| (usize::from(i) + 1) * usize::from(o)).sum();
            let params: Vec<f32> = (0..count).map(|_| rng.unit_f32() * 2.0 - 1.0).collect();
            let net = AgentMlp::from_parts(&layers, Activation::Relu, &params).unwrap();
            for _ in 0..4 {
                let input: Vec<f32> =
                    (0..23).map(|_| if rng.below(2) == 0 { 0.0 } else { rng.unit_f32() * 4.0 - 2.0 }).collect();
                let expected = reference_forward(&layers, &params, &input);
                let mut out = std::vec![0.0f32; usize::from(width)];
                net.forward_with_scratch(&mut scratch, &input, &mut out).unwrap();
                assert_eq!(
                    out.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                    expected.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                    "width {width}"
                );
            }
        }
    }
}
