//! Fixed-capacity multilayer perceptrons and masked action selection.
//!
//! The traitor environment runs the frozen victim policy and the RND networks inside the
//! kernel, so their forward pass must be allocation-free and give the same bits on every
//! target. [`Mlp`] holds its parameters in a buffer sized at compile time; a forward pass
//! keeps each layer's nonzero inputs in a stack buffer of [`MAX_LAYER_WIDTH`] entries. Each
//! output is accumulated as `((0 + w[o][0] x[0]) + w[o][1] x[1]) + ...` in input order, and
//! the bias is added last, which is the order of candle's `Linear` (matmul, then broadcast
//! add of the bias).
//!
//! Action selection is here too because it reads network outputs: [`masked_argmax`] for
//! greedy policies, [`sample_masked`] for stochastic ones, both refusing to return an action
//! the mask forbids.

use core::fmt;

use crate::blob::{self, Activation, BlobError, BlobView};
use crate::capacity::{AGENT_MLP_PARAMS, MAX_LAYERS, MAX_LAYER_WIDTH, RND_MLP_PARAMS};
use crate::rng::KernelRng;

/// An MLP of at most `P` parameters, validated on construction.
#[derive(Clone, PartialEq)]
pub struct Mlp<const P: usize> {
    layers: heapless::Vec<(u16, u16), MAX_LAYERS>,
    activation: Activation,
    /// The parameters, per layer: the weight matrix stored `[inputs][outputs]` (the blob's
    /// transpose, so that the forward pass runs along contiguous memory), then the biases.
    columns: heapless::Vec<f32, P>,
}

/// An agent (victim or traitor) policy network.
pub type AgentMlp = Mlp<AGENT_MLP_PARAMS>;
/// An RND target or predictor network.
pub type RndMlp = Mlp<RND_MLP_PARAMS>;

/// Why a forward pass or an action selection was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MlpError {
    /// The input slice is not the network's input width.
    InputWidth { expected: u16, found: u32 },
    /// The output slice is not the network's output width.
    OutputWidth { expected: u16, found: u32 },
    /// An input value is NaN or infinite.
    NonFiniteInput { index: u32 },
    /// Values (or logits) and mask differ in length.
    LengthMismatch { values: u32, mask: u32 },
    /// The mask allows no action.
    NoActionAvailable,
    /// Every available value is NaN.
    AllNaN,
    /// An available logit is NaN or infinite.
    NonFiniteLogit { index: u32 },
    /// More actions than [`MAX_LAYER_WIDTH`] (the widest network output).
    TooManyActions { found: u32 },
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
            Self::NonFiniteInput { index } => write!(f, "network input {index} is not finite"),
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
    pub fn from_parts(
        layers: &[(u16, u16)],
        activation: Activation,
        params: &[f32],
    ) -> Result<Self, BlobError> {
        let needed = blob::validate_parts(layers, params)?;
        check_capacity::<P>(needed)?;
        // Filled in place, so that a large network is not copied through the stack again.
        let mut built = Ok(Self::EMPTY);
        if let Ok(mlp) = &mut built {
            mlp.activation = activation;
            mlp.layers.extend_from_slice(layers).map_err(|()| BlobError::TooManyLayers {
                found: u32::try_from(layers.len()).unwrap_or(u32::MAX),
            })?;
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

    /// Replaces this network by a parsed blob; on error the network is left as it was.
    pub fn load(&mut self, view: &BlobView<'_>) -> Result<(), BlobError> {
        let needed = u32::try_from(view.param_count()).unwrap_or(u32::MAX);
        check_capacity::<P>(needed)?;
        // From here nothing can fail: the view is checked and the capacity suffices.
        self.layers.clone_from(&view.header().layers);
        self.activation = view.header().activation;
        self.store(view.params());
        Ok(())
    }

    /// Stores `values`, given in blob order, as columns. The layers are set and the count is
    /// checked against them and the capacity.
    fn store(&mut self, mut values: impl Iterator<Item = f32>) {
        self.columns.clear();
        let layers = self.layers.clone();
        let count = layer_spans(&layers).map(|(_, n_in, n_out)| (n_in + 1) * n_out).sum();
        // Checked by the callers: `count <= P`.
        let _ = self.columns.resize(count, 0.0);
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
        blob::encode_values(&self.layers, self.activation, self.columns.len(), self.params(), out)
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
        self.forward_in(&mut ForwardScratch::new(), input, output)
    }

    /// `forward` with caller-held scratch space, for callers that run many passes: the
    /// scratch is a few KiB that would otherwise be zeroed again for every pass.
    pub(crate) fn forward_in(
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

    /// The forward pass of checked rows, one row at a time.
    fn run_rows(&self, scratch: &mut ForwardScratch, inputs: &[f32], outputs: &mut [f32]) {
        let (n_in, n_out) = (self.input_width(), self.output_width());
        if self.layers.is_empty() {
            return; // Only `EMPTY`, whose checks let nothing but empty slices through.
        }
        for (input, output) in inputs.chunks_exact(n_in).zip(outputs.chunks_exact_mut(n_out)) {
            scratch.current.gather(input, self.stride(0));
            self.run_layers(scratch, output);
        }
    }

    /// The forward pass of one row whose nonzero inputs `fill` gives, as
    /// `input.push(index, value)` in increasing index order below the input width (zero
    /// values may be pushed: they are left out as `forward` leaves them out). The values
    /// must be finite, as `forward` checks. Bit-identical to `forward` on the dense row.
    pub(crate) fn forward_sparse_in(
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
        scratch.current.clear();
        fill(&mut SparseInput { row: &mut scratch.current, stride: self.stride(0), width: self.input_width() });
        debug_assert!(scratch.current.values[..scratch.current.len].iter().all(|x| x.is_finite()));
        self.run_layers(scratch, output);
        Ok(())
    }

    /// Each layer's input entries hold where their weight column starts, so the stride is
    /// the width of the layer that reads them.
    fn stride(&self, layer: usize) -> usize {
        self.layers.get(layer).map_or(0, |&(_, outputs)| usize::from(outputs))
    }

    /// Every layer, from the first layer's nonzero inputs in `scratch.current`.
    fn run_layers(&self, scratch: &mut ForwardScratch, output: &mut [f32]) {
        let ForwardScratch { ref mut current, ref mut next } = *scratch;
        let mut remaining: &[f32] = &self.columns;
        let last = self.layers.len().saturating_sub(1);
        for (index, &(layer_inputs, layer_outputs)) in self.layers.iter().enumerate() {
            let n_out = usize::from(layer_outputs);
            // Construction guarantees the parameters hold every layer exactly.
            let (biases, rest) = remaining[usize::from(layer_inputs) * n_out..].split_at(n_out);
            let layer = Layer { columns: remaining, biases };
            remaining = rest;
            if index == last {
                layer.run(current, |o, pre| output[o] = pre);
            } else {
                next.clear();
                let next_stride = self.stride(index + 1);
                match self.activation {
                    // ReLU gives `pre` where `pre > 0` and +0.0 elsewhere (for -0.0 and NaN
                    // too), so exactly the entries with `pre > 0` are kept.
                    Activation::Relu => layer.run(current, |o, pre| next.push_if(o * next_stride, pre, pre > 0.0)),
                    Activation::Tanh => layer.run(current, |o, pre| next.push(o * next_stride, libm::tanhf(pre))),
                }
                core::mem::swap(current, next);
            }
        }
    }

    /// A network with no layers, only to be filled by `load` (forward on it gives errors).
    pub(crate) const EMPTY: Self = Self {
        layers: heapless::Vec::new(),
        activation: Activation::Relu,
        columns: heapless::Vec::new(),
    };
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

/// The first layer's input of [`Mlp::forward_sparse_in`], filled entry by entry.
pub(crate) struct SparseInput<'a> {
    row: &'a mut SparseRow,
    stride: usize,
    width: usize,
}

impl SparseInput<'_> {
    /// Input `index` is `value` (after every index pushed so far).
    #[inline(always)]
    pub(crate) fn push(&mut self, index: usize, value: f32) {
        debug_assert!(index < self.width && (self.row.len == 0 || usize::from(self.row.offsets[self.row.len - 1]) < index * self.stride));
        self.row.push(index * self.stride, value);
    }
}

/// Scratch space of a forward pass: the nonzero inputs of the layer being computed and of
/// the next one.
#[derive(Clone)]
pub(crate) struct ForwardScratch {
    current: SparseRow,
    next: SparseRow,
}

impl fmt::Debug for ForwardScratch {
    // Contents between passes mean nothing.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("ForwardScratch")
    }
}

impl ForwardScratch {
    pub(crate) fn new() -> Self {
        Self { current: SparseRow::EMPTY, next: SparseRow::EMPTY }
    }
}

/// One row's nonzero inputs to a layer, in input order, each with the offset of its weight
/// column (input index times the layer's width).
///
/// Zero inputs (absent units in an observation, ReLU-silenced hidden units) are left out:
/// adding `w * 0.0 = ±0.0` never changes a sum that starts from `+0.0` (such a sum is never
/// `-0.0` under round-to-nearest, and `s + ±0.0 = s` for every other `s`; weights are finite,
/// so no `inf * 0` arises), so the result is bit-identical to the dense loop.
#[derive(Clone)]
struct SparseRow {
    offsets: [u16; MAX_LAYER_WIDTH],
    values: [f32; MAX_LAYER_WIDTH],
    len: usize,
}

impl SparseRow {
    const EMPTY: Self = Self { offsets: [0; MAX_LAYER_WIDTH], values: [0.0; MAX_LAYER_WIDTH], len: 0 };

    /// The nonzero entries of a dense row of at most [`MAX_LAYER_WIDTH`] values, for a layer
    /// `stride` outputs wide.
    fn gather(&mut self, dense: &[f32], stride: usize) {
        self.clear();
        for (index, &value) in dense.iter().enumerate() {
            self.push(index * stride, value);
        }
    }

    fn clear(&mut self) {
        self.len = 0;
    }

    /// Appends the input whose column starts at `offset` (after every input held so far)
    /// unless `value` is zero.
    ///
    /// Branch-free: the slot is written either way and kept only for a nonzero value, since
    /// which inputs are zero follows no pattern a branch predictor could learn.
    #[inline(always)]
    fn push(&mut self, offset: usize, value: f32) {
        self.push_if(offset, value, value != 0.0);
    }

    /// `push` for a caller that knows whether `value` is nonzero (`keep`).
    #[inline(always)]
    fn push_if(&mut self, offset: usize, value: f32, keep: bool) {
        // `len` is at most the input's index, below MAX_LAYER_WIDTH (the widest layer), so
        // the remainder is `len` itself; taking it spares a bounds check per entry. Offsets
        // are at most 255 * 256, so they fit 16 bits.
        let slot = self.len % MAX_LAYER_WIDTH;
        self.offsets[slot] = offset as u16;
        self.values[slot] = value;
        self.len += usize::from(keep);
    }

    fn entries(&self) -> impl Iterator<Item = (usize, f32)> + '_ {
        self.offsets[..self.len].iter().map(|&offset| usize::from(offset)).zip(self.values[..self.len].iter().copied())
    }
}

/// One dense layer: weights stored `[inputs][outputs]`, then the biases.
struct Layer<'a> {
    /// The weights and every parameter after them (the biases at least), so that a
    /// rounded-up tile may read past the last column.
    columns: &'a [f32],
    biases: &'a [f32],
}

impl Layer<'_> {
    /// Calls `emit(o, bias[o] + sum_i w[o][i] * x[i])` for every output `o` in order. Each
    /// sum is taken in input order from 0.0 and the bias is added last, the order of candle's
    /// `Linear` (matmul, then broadcast add of the bias).
    ///
    /// Outputs are computed a tile at a time, the tile's sums held in registers over every
    /// input, so each multiply-add costs one weight load instead of loading and storing a sum
    /// too; a tile's sums are independent, so tiling reorders no sum. The outputs left over
    /// after the 32-wide tiles take one pass of a tile rounded up to a power of two, whose
    /// extra lanes read the next column's weights (or the biases) and are thrown away.
    #[inline(always)]
    fn run(&self, x: &SparseRow, mut emit: impl FnMut(usize, f32)) {
        let n_out = self.biases.len();
        let mut first = 0;
        while n_out - first >= 32 {
            self.tile::<32>(x, first, &mut emit);
            first += 32;
        }
        if n_out - first >= 16 {
            self.tile::<16>(x, first, &mut emit);
            first += 16;
        }
        // The last input's column ends `n_out` before the end of the biases, and a rounded-up
        // tile of `left` outputs reads fewer than `left <= n_out` values past its column's
        // end: every read stays within `columns`.
        match n_out - first {
            0 => {}
            1 => self.tile::<1>(x, first, &mut emit),
            2 => self.tile::<2>(x, first, &mut emit),
            left @ 3..=4 => self.rounded_tile::<4>(x, first, left, &mut emit),
            left @ 5..=8 => self.rounded_tile::<8>(x, first, left, &mut emit),
            left => self.rounded_tile::<16>(x, first, left, &mut emit),
        }
    }

    /// Outputs `first..first + T`.
    #[inline(always)]
    fn tile<const T: usize>(&self, x: &SparseRow, first: usize, emit: &mut impl FnMut(usize, f32)) {
        let mut sums = self.tile_sums::<T>(x, first);
        for (sum, &bias) in sums.iter_mut().zip(&self.biases[first..first + T]) {
            *sum += bias;
        }
        for (t, &pre) in sums.iter().enumerate() {
            emit(first + t, pre);
        }
    }

    /// Outputs `first..first + used`, computed in a tile of `T > used` lanes.
    #[inline(always)]
    fn rounded_tile<const T: usize>(&self, x: &SparseRow, first: usize, used: usize, emit: &mut impl FnMut(usize, f32)) {
        let sums = self.tile_sums::<T>(x, first);
        for (t, (&sum, &bias)) in sums.iter().zip(&self.biases[first..first + used]).enumerate() {
            emit(first + t, sum + bias);
        }
    }

    /// `sum_i w[o][i] * x[i]` for the `T` outputs from `first`.
    #[inline(always)]
    fn tile_sums<const T: usize>(&self, x: &SparseRow, first: usize) -> [f32; T] {
        let mut sums = [0.0f32; T];
        let columns = self.columns.get(first..).unwrap_or_default();
        // Every column's tile lies within `columns`, so the clamp never changes an offset;
        // it lets the compiler drop the bounds check of each weight read.
        let Some(last_start) = columns.len().checked_sub(T) else { return sums };
        for (offset, xi) in x.entries() {
            let start = offset.min(last_start);
            for (sum, &w) in sums.iter_mut().zip(&columns[start..start + T]) {
                *sum += w * xi;
            }
        }
        sums
    }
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

fn len_u32<T>(slice: &[T]) -> u32 {
    u32::try_from(slice.len()).unwrap_or(u32::MAX)
}

fn check_mask(values: &[f32], mask: &[bool]) -> Result<(), MlpError> {
    if values.len() != mask.len() {
        return Err(MlpError::LengthMismatch { values: len_u32(values), mask: len_u32(mask) });
    }
    if !mask.contains(&true) {
        return Err(MlpError::NoActionAvailable);
    }
    Ok(())
}

/// Index of the largest available value; ties go to the lower index and NaN is never chosen.
pub fn masked_argmax(values: &[f32], mask: &[bool]) -> Result<usize, MlpError> {
    check_mask(values, mask)?;
    let mut best: Option<(usize, f32)> = None;
    for (index, (&value, &available)) in values.iter().zip(mask).enumerate() {
        if !available || value.is_nan() {
            continue;
        }
        // Strictly greater, so an equal later value never displaces an earlier one.
        match best {
            Some((_, best_value)) if value <= best_value => {}
            _ => best = Some((index, value)),
        }
    }
    best.map(|(index, _)| index).ok_or(MlpError::AllNaN)
}

/// Softmax weights `exp(l - max)` of the available logits (0 where masked); returns their
/// sum, which is at least 1 because the largest logit has weight 1.
fn softmax_weights(logits: &[f32], mask: &[bool], weights: &mut [f32]) -> Result<f32, MlpError> {
    check_mask(logits, mask)?;
    let mut max = f32::NEG_INFINITY;
    for (index, (&logit, &available)) in logits.iter().zip(mask).enumerate() {
        if available {
            if !logit.is_finite() {
                return Err(MlpError::NonFiniteLogit { index: index as u32 });
            }
            if logit > max {
                max = logit;
            }
        }
    }
    let mut total = 0.0f32;
    for ((weight, &logit), &available) in weights.iter_mut().zip(logits).zip(mask) {
        *weight = if available { libm::expf(logit - max) } else { 0.0 };
        total += *weight;
    }
    Ok(total)
}

/// Probabilities of the softmax over the available logits (0 where masked), into `probs`.
pub fn masked_softmax(logits: &[f32], mask: &[bool], probs: &mut [f32]) -> Result<(), MlpError> {
    if probs.len() != logits.len() {
        return Err(MlpError::LengthMismatch { values: len_u32(probs), mask: len_u32(logits) });
    }
    let total = softmax_weights(logits, mask, probs)?;
    for p in probs.iter_mut() {
        *p /= total;
    }
    Ok(())
}

/// Draws an available action from the softmax of `logits`, with one `rng.unit_f32()`.
pub fn sample_masked(
    logits: &[f32],
    mask: &[bool],
    rng: &mut KernelRng,
) -> Result<usize, MlpError> {
    let mut weights = [0.0f32; MAX_LAYER_WIDTH];
    let Some(weights) = weights.get_mut(..logits.len()) else {
        return Err(MlpError::TooManyActions { found: len_u32(logits) });
    };
    let total = softmax_weights(logits, mask, weights)?;
    let target = rng.unit_f32() * total;
    let mut cumulative = 0.0f32;
    let mut last_positive = None;
    for (index, &weight) in weights.iter().enumerate() {
        if weight > 0.0 {
            cumulative += weight;
            last_positive = Some(index);
            if target < cumulative {
                return Ok(index);
            }
        }
    }
    // Only reached when rounding puts the target on the total: take the last action with
    // positive weight, never a masked one. The largest logit has weight 1, so one exists.
    last_positive.ok_or(MlpError::NoActionAvailable)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_core::SeedableRng;

    extern crate std;
    use std::vec::Vec;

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
        let net =
            Small::from_parts(&[(1, 1), (1, 1)], Activation::Tanh, &[1.0, 0.0, 2.0, 0.0]).unwrap();
        let mut y = [0.0f32; 1];
        net.forward(&[0.5], &mut y).unwrap();
        assert!((y[0] - 0.924_234_3).abs() < 1e-6, "{}", y[0]);
    }

    #[test]
    fn blob_round_trip_keeps_the_network() {
        let net = Small::from_parts(&[(2, 2), (2, 1)], Activation::Relu, &TWO_TWO_ONE).unwrap();
        let mut bytes = [0u8; 128];
        let n = net.to_blob(&mut bytes).unwrap();
        // Header 8 + 1 + 1 + 1 + 2 * 2 = 15, count 1, nine floats 36.
        assert_eq!(n, 52);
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
        assert_eq!(
            net.forward(&[1.0], &mut y),
            Err(MlpError::InputWidth { expected: 2, found: 1 })
        );
        assert_eq!(
            net.forward(&[1.0, 2.0], &mut [0.0; 2]),
            Err(MlpError::OutputWidth { expected: 1, found: 2 })
        );
        assert_eq!(
            net.forward(&[1.0, f32::NAN], &mut y),
            Err(MlpError::NonFiniteInput { index: 1 })
        );
    }

    #[test]
    fn argmax_ties_go_low_masks_hold_and_errors_are_typed() {
        assert_eq!(masked_argmax(&[1.0, 3.0, 3.0, 2.0], &[true; 4]), Ok(1));
        assert_eq!(masked_argmax(&[1.0, 3.0, 3.0, 2.0], &[true, false, true, true]), Ok(2));
        assert_eq!(masked_argmax(&[9.0, 1.0], &[false, true]), Ok(1));
        assert_eq!(masked_argmax(&[f32::NAN, -4.0], &[true, true]), Ok(1));
        assert_eq!(masked_argmax(&[f32::NEG_INFINITY; 2], &[true, true]), Ok(0));
        assert_eq!(masked_argmax(&[1.0, 2.0], &[false, false]), Err(MlpError::NoActionAvailable));
        assert_eq!(
            masked_argmax(&[1.0, 2.0], &[true]),
            Err(MlpError::LengthMismatch { values: 2, mask: 1 })
        );
        assert_eq!(masked_argmax(&[f32::NAN, 0.0], &[true, false]), Err(MlpError::AllNaN));
        assert_eq!(masked_argmax(&[], &[]), Err(MlpError::NoActionAvailable));
    }

    #[test]
    fn softmax_of_log_one_two_three() {
        // exp(ln k) = k, so the probabilities are 1/6, 2/6, 3/6; the masked entry gets 0.
        let logits = [0.0, 50.0, libm::logf(2.0), libm::logf(3.0)];
        let mut probs = [0.0f32; 4];
        masked_softmax(&logits, &[true, false, true, true], &mut probs).unwrap();
        let expected = [1.0 / 6.0, 0.0, 2.0 / 6.0, 3.0 / 6.0];
        for (p, e) in probs.iter().zip(expected) {
            assert!((p - e).abs() < 1e-6, "{probs:?}");
        }
    }

    #[test]
    fn sampling_frequencies_follow_the_softmax() {
        // Same logits as above; 60,000 draws put each frequency within 0.01 of 1/6, 1/3, 1/2
        // (one standard deviation is at most sqrt(0.25 / 60000) = 0.002).
        let logits = [0.0, 50.0, libm::logf(2.0), libm::logf(3.0)];
        let mask = [true, false, true, true];
        let mut rng = KernelRng::seed_from_u64(11);
        let mut counts = [0u32; 4];
        let draws = 60_000;
        for _ in 0..draws {
            counts[sample_masked(&logits, &mask, &mut rng).unwrap()] += 1;
        }
        assert_eq!(counts[1], 0);
        let freq = |c: u32| c as f32 / draws as f32;
        assert!((freq(counts[0]) - 1.0 / 6.0).abs() < 0.01, "{counts:?}");
        assert!((freq(counts[2]) - 1.0 / 3.0).abs() < 0.01, "{counts:?}");
        assert!((freq(counts[3]) - 0.5).abs() < 0.01, "{counts:?}");
    }

    #[test]
    fn sampling_never_returns_masked_or_weightless_actions() {
        let mut rng = KernelRng::seed_from_u64(5);
        for _ in 0..2_000 {
            // The last action is masked; it is the edge an off-by-one in the CDF would hit.
            assert_eq!(sample_masked(&[0.0, 50.0], &[true, false], &mut rng), Ok(0));
            // exp(-200) underflows to 0 in f32, so action 1 can never be drawn.
            assert_eq!(sample_masked(&[0.0, -200.0], &[true, true], &mut rng), Ok(0));
        }
    }

    #[test]
    fn sampling_is_deterministic_and_uses_one_draw() {
        let logits = [0.1, 0.2, 0.3];
        let (mut a, mut b) = (KernelRng::seed_from_u64(9), KernelRng::seed_from_u64(9));
        for _ in 0..100 {
            let action = sample_masked(&logits, &[true; 3], &mut a).unwrap();
            assert_eq!(action, sample_masked(&logits, &[true; 3], &mut b).unwrap());
        }
        // One draw: the generator ends where a single unit_f32() leaves it.
        let (mut c, mut d) = (KernelRng::seed_from_u64(9), KernelRng::seed_from_u64(9));
        sample_masked(&logits, &[true; 3], &mut c).unwrap();
        d.unit_f32();
        assert_eq!(c, d);
    }

    #[test]
    fn sampling_errors() {
        let mut rng = KernelRng::seed_from_u64(1);
        assert_eq!(
            sample_masked(&[0.0, 1.0], &[true], &mut rng),
            Err(MlpError::LengthMismatch { values: 2, mask: 1 })
        );
        assert_eq!(
            sample_masked(&[0.0, 1.0], &[false, false], &mut rng),
            Err(MlpError::NoActionAvailable)
        );
        assert_eq!(
            sample_masked(&[0.0, f32::NAN], &[true, true], &mut rng),
            Err(MlpError::NonFiniteLogit { index: 1 })
        );
        // A masked NaN is ignored.
        assert_eq!(sample_masked(&[0.0, f32::NAN], &[true, false], &mut rng), Ok(0));
        assert_eq!(
            sample_masked(&[0.0; MAX_LAYER_WIDTH + 1], &[true; MAX_LAYER_WIDTH + 1], &mut rng),
            Err(MlpError::TooManyActions { found: 257 })
        );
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
            let inputs: Vec<f32> = (0..rows * 20)
                .map(|_| if rng.below(3) == 0 { 0.0 } else { rng.unit_f32() - 0.5 })
                .collect();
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
                    if k + 1 < layers.len() { relu } else { pre }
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
                net.forward_in(&mut scratch, &input, &mut out).unwrap();
                assert_eq!(
                    out.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                    expected.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                    "width {width}"
                );
            }
        }
    }
}
