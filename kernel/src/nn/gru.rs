//! EPyMARL's recurrent agent (`RNNAgent`), inference only: the paper's victims.
//!
//! One pass maps an input `a` (observation plus agent-id one-hot) and the hidden state `h`
//! to the new hidden state `h'` and one value (or logit) per action:
//!
//! ```text
//! x  = relu(W1 a + b1)                                  fc1, H outputs
//! gi = W_ih x + b_ih        gh = W_hh h + b_hh          3H each, rows r, z, n
//! r  = sigmoid(gi_r + gh_r)
//! z  = sigmoid(gi_z + gh_z)
//! n  = tanh(gi_n + r * gh_n)
//! h' = (1 - z) * n + z * h
//! y  = W2 h' + b2                                       fc2, one output per action
//! ```
//!
//! which is PyTorch's `GRUCell` (gate order r, z, n; `b_hn` inside the reset gate's product)
//! between EPyMARL's two linear layers. Every float operation is IEEE single precision,
//! evaluated exactly as written here:
//!
//! - each linear map (`W1 a + b1`, `W_ih x + b_ih`, `W_hh h + b_hh`, `W2 h' + b2`) sums
//!   `w[o][i] * v[i]` in input order from `+0.0` and adds the bias last (candle's `Linear`
//!   order), through the MLP's layer code (`nn::forward`), which skips zero inputs and tiles
//!   the outputs without reordering any sum;
//! - `sigmoid(v) = 1.0 / (1.0 + libm::expf(-v))`, `tanh` is `libm::tanhf`;
//! - the gate sums are `gi_r + gh_r` (input side first), then `r * gh_n` added to `gi_n`;
//! - `h'` is `((1.0 - z) * n) + (z * h)`, the two products rounded before the sum.
//!
//! Nothing uses `mul_add`, so the bits are the same on every target, in debug and release.
//! A pass whose new hidden state would not be finite (only possible when fc1 overflows) is
//! refused and leaves the hidden state as it was, so a hidden state is always finite.
//!
//! Parameters arrive in PyTorch's state-dict order (the blob order, see [`super::blob`]):
//! `fc1.weight [H][inputs]`, `fc1.bias [H]`, `weight_ih [3H][H]`, `weight_hh [3H][H]`,
//! `bias_ih [3H]`, `bias_hh [3H]`, `fc2.weight [outputs][H]`, `fc2.bias [outputs]`.

use core::fmt;

use super::blob::{self, BlobError, BlobView, GruShape, NetShape};
use super::forward::{ForwardScratch, Layer, SparseInput, SparseRow};
use super::mlp::{len_u32, MlpError};
use crate::capacity::{AGENT_GRU_PARAMS, MAX_GRU_HIDDEN};

/// EPyMARL's recurrent agent network, its parameters held inline, validated on
/// construction.
#[derive(Clone, PartialEq)]
pub struct AgentGru {
    shape: GruShape,
    /// Four blocks, each a weight matrix stored `[inputs][outputs]` (the transpose of the
    /// blob's, so that the forward pass runs along contiguous memory) followed by its
    /// biases: fc1 (`inputs x H`, `b1`), the input side of the gates (`H x 3H`, `bias_ih`),
    /// the hidden side (`H x 3H`, `bias_hh`), fc2 (`H x outputs`, `b2`).
    columns: heapless::Vec<f32, AGENT_GRU_PARAMS>,
}

impl fmt::Debug for AgentGru {
    // The parameters are left out: tens of thousands of floats help no one reading a panic.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("AgentGru").field("shape", &self.shape).field("params", &self.columns.len()).finish()
    }
}

/// `sigmoid(v) = 1 / (1 + e^-v)`; `expf` overflows to infinity for `v < -88.7`, which gives
/// exactly 0.
#[inline(always)]
fn sigmoid(v: f32) -> f32 {
    1.0 / (1.0 + libm::expf(-v))
}

/// Where each block starts in the column layout.
#[derive(Clone, Copy)]
struct Blocks {
    fc1: usize,
    ih: usize,
    hh: usize,
    fc2: usize,
}

impl AgentGru {
    /// A network with no parameters, only to be filled by `load` (every pass on it is
    /// refused or does nothing).
    pub(crate) const EMPTY: Self =
        Self { shape: GruShape { inputs: 0, hidden: 0, outputs: 0 }, columns: heapless::Vec::new() };

    /// The network of widths `inputs -> hidden -> outputs` and `params` in blob order, after
    /// the blob's checks (widths, parameter count, finite values).
    pub fn from_parts(inputs: u16, hidden: u16, outputs: u16, params: &[f32]) -> Result<Self, BlobError> {
        let shape = GruShape { inputs, hidden, outputs };
        let needed = blob::validate_gru_parts(shape, params)?;
        check_capacity(needed)?;
        // Filled in place, so that the network is not copied through the stack again.
        let mut built = Ok(Self::EMPTY);
        if let Ok(gru) = &mut built {
            gru.shape = shape;
            gru.store(params.iter().copied());
        }
        built
    }

    /// The network a weight blob describes ([`BlobError::WrongKind`] for an MLP blob).
    pub fn from_blob(bytes: &[u8]) -> Result<Self, BlobError> {
        let view = blob::parse_blob(bytes)?;
        let mut built = Ok(Self::EMPTY);
        if let Ok(gru) = &mut built {
            gru.load(&view)?;
        }
        built
    }

    /// Replaces this network by a parsed blob; on error (an MLP blob) the network is left
    /// as it was.
    pub fn load(&mut self, view: &BlobView<'_>) -> Result<(), BlobError> {
        let shape = view.gru()?;
        check_capacity(u32::try_from(view.param_count()).unwrap_or(u32::MAX))?;
        self.shape = shape;
        self.store(view.params());
        Ok(())
    }

    /// Writes this network's blob (format version 2) into `out`; returns its length.
    pub fn to_blob(&self, out: &mut [u8]) -> Result<usize, BlobError> {
        blob::encode_values(NetShape::Gru(self.shape), self.columns.len(), self.params(), out)
    }

    /// Width of the input (observation plus agent id).
    pub fn input_width(&self) -> usize {
        usize::from(self.shape.inputs)
    }

    /// Width of the hidden state (and of fc1's output).
    pub fn hidden_width(&self) -> usize {
        usize::from(self.shape.hidden)
    }

    /// Width of the output (one value per action).
    pub fn output_width(&self) -> usize {
        usize::from(self.shape.outputs)
    }

    /// The three widths.
    pub fn shape(&self) -> GruShape {
        self.shape
    }

    /// All parameters in blob order (the module docs' list).
    pub fn params(&self) -> impl Iterator<Item = f32> + Clone + '_ {
        (0..self.columns.len()).map(move |k| self.columns[self.column_of(k)])
    }

    fn blocks(&self) -> Blocks {
        let (i, h, o) = (self.input_width(), self.hidden_width(), self.output_width());
        let fc1 = 0;
        let ih = fc1 + (i + 1) * h;
        let hh = ih + (h + 1) * 3 * h;
        let fc2 = hh + (h + 1) * 3 * h;
        debug_assert!(fc2 + (h + 1) * o == self.columns.len() || self.columns.is_empty());
        Blocks { fc1, ih, hh, fc2 }
    }

    /// Where parameter `k` (blob order) lives in the column layout.
    fn column_of(&self, k: usize) -> usize {
        let (i, h, o) = (self.input_width(), self.hidden_width(), self.output_width());
        let g = 3 * h;
        let b = self.blocks();
        // A row-major `[rows][cols]` matrix entry k, stored `[cols][rows]` from `at`.
        let transposed = |at: usize, k: usize, rows: usize, cols: usize| at + (k % cols) * rows + k / cols;
        let mut k = k;
        for (len, place) in [
            (h * i, 0u8), // fc1.weight [H][inputs]
            (h, 1),       // fc1.bias
            (g * h, 2),   // weight_ih [3H][H]
            (g * h, 3),   // weight_hh [3H][H]
            (g, 4),       // bias_ih
            (g, 5),       // bias_hh
            (o * h, 6),   // fc2.weight [outputs][H]
        ] {
            if k < len {
                return match place {
                    0 => transposed(b.fc1, k, h, i),
                    1 => b.fc1 + i * h + k,
                    2 => transposed(b.ih, k, g, h),
                    3 => transposed(b.hh, k, g, h),
                    4 => b.ih + h * g + k,
                    5 => b.hh + h * g + k,
                    _ => transposed(b.fc2, k, o, h),
                };
            }
            k -= len;
        }
        b.fc2 + h * o + k // fc2.bias
    }

    /// Stores `values`, given in blob order, as columns. The shape is set and the count is
    /// checked against it and the capacity.
    fn store(&mut self, mut values: impl Iterator<Item = f32>) {
        self.columns.clear();
        let count = self.shape.param_count() as usize;
        // Checked by the callers: `count <= AGENT_GRU_PARAMS`.
        let resized = self.columns.resize(count, 0.0);
        debug_assert!(resized.is_ok(), "{count} parameters past the capacity {AGENT_GRU_PARAMS}");
        for k in 0..count {
            let at = self.column_of(k);
            self.columns[at] = blob::canonical_zero(values.next().unwrap_or(0.0));
        }
    }

    /// The linear map whose block starts at `at`, `n_in -> n_out`. Its columns run to the
    /// end of the parameters, so that a rounded-up tile may read past the block.
    fn layer(&self, at: usize, n_in: usize, n_out: usize) -> Layer<'_> {
        let biases = at + n_in * n_out;
        Layer { columns: &self.columns[at..], biases: &self.columns[biases..biases + n_out] }
    }

    /// One pass: updates `hidden` in place and writes `output`, from `input`.
    ///
    /// Errors: a slice of the wrong width, a non-finite input or hidden value, or a new
    /// hidden state that is not finite; on error `hidden` and `output` are unchanged.
    pub fn forward(&self, input: &[f32], hidden: &mut [f32], output: &mut [f32]) -> Result<(), MlpError> {
        self.forward_with_scratch(&mut ForwardScratch::new(), input, hidden, output)
    }

    /// `forward` with caller-held scratch space.
    pub(crate) fn forward_with_scratch(
        &self,
        scratch: &mut ForwardScratch,
        input: &[f32],
        hidden: &mut [f32],
        output: &mut [f32],
    ) -> Result<(), MlpError> {
        self.check_rows(input, hidden, output, 1)?;
        scratch.current.gather(input, self.hidden_width());
        self.run_cell(scratch, hidden, output)
    }

    /// Runs `rows` independent passes: row `k` reads `inputs[k * I..]` and `hidden[k * H..]`,
    /// updates that hidden state and writes `outputs[k * O..]`; each row gives exactly the
    /// bits of `forward`. Slice lengths and finiteness are checked first; a row whose new
    /// hidden state is not finite stops the batch there (the rows before it are updated).
    pub fn forward_batch(
        &self,
        inputs: &[f32],
        hidden: &mut [f32],
        outputs: &mut [f32],
        rows: usize,
    ) -> Result<(), MlpError> {
        self.check_rows(inputs, hidden, outputs, rows)?;
        let (i, h, o) = (self.input_width(), self.hidden_width(), self.output_width());
        if i == 0 || h == 0 || o == 0 {
            return Ok(()); // Only `EMPTY`, whose checks let nothing but empty slices through.
        }
        let mut scratch = ForwardScratch::new();
        for ((input, state), output) in
            inputs.chunks_exact(i).zip(hidden.chunks_exact_mut(h)).zip(outputs.chunks_exact_mut(o))
        {
            scratch.current.gather(input, h);
            self.run_cell(&mut scratch, state, output)?;
        }
        Ok(())
    }

    /// The pass of one row whose nonzero inputs `fill` gives, as `input.push(index, value)`
    /// in increasing index order below the input width (zero values may be pushed). The
    /// values must be finite, as `forward` checks. Bit-identical to `forward` on the dense
    /// row.
    pub(crate) fn forward_sparse_with_scratch(
        &self,
        scratch: &mut ForwardScratch,
        fill: impl FnOnce(&mut SparseInput<'_>),
        hidden: &mut [f32],
        output: &mut [f32],
    ) -> Result<(), MlpError> {
        self.check_state(hidden, output, 1)?;
        scratch.current.clear();
        fill(&mut SparseInput { row: &mut scratch.current, stride: self.hidden_width(), width: self.input_width() });
        debug_assert!(scratch.current.values().iter().all(|x| x.is_finite()));
        self.run_cell(scratch, hidden, output)
    }

    fn check_rows(&self, inputs: &[f32], hidden: &[f32], outputs: &[f32], rows: usize) -> Result<(), MlpError> {
        if inputs.len() != self.input_width() * rows {
            return Err(MlpError::InputWidth { expected: self.shape.inputs, found: len_u32(inputs) });
        }
        self.check_state(hidden, outputs, rows)?;
        if let Some(index) = inputs.iter().position(|x| !x.is_finite()) {
            return Err(MlpError::NonFiniteInput { index: index as u32 });
        }
        Ok(())
    }

    fn check_state(&self, hidden: &[f32], outputs: &[f32], rows: usize) -> Result<(), MlpError> {
        if hidden.len() != self.hidden_width() * rows {
            return Err(MlpError::HiddenWidth { expected: self.shape.hidden, found: len_u32(hidden) });
        }
        if outputs.len() != self.output_width() * rows {
            return Err(MlpError::OutputWidth { expected: self.shape.outputs, found: len_u32(outputs) });
        }
        if let Some(index) = hidden.iter().position(|x| !x.is_finite()) {
            return Err(MlpError::NonFiniteHidden { index: index as u32 });
        }
        Ok(())
    }

    /// The cell from fc1's nonzero inputs in `scratch.current` (offsets for a layer `H`
    /// wide); `hidden` and `output` are of checked widths.
    fn run_cell(&self, scratch: &mut ForwardScratch, hidden: &mut [f32], output: &mut [f32]) -> Result<(), MlpError> {
        let (i, h, o) = (self.input_width(), self.hidden_width(), self.output_width());
        if self.columns.is_empty() {
            return Ok(()); // Only `EMPTY`, whose widths are 0.
        }
        let g = 3 * h;
        let blocks = self.blocks();
        let ForwardScratch { ref mut current, ref mut next } = *scratch;

        // x = relu(fc1(a)): ReLU keeps exactly the entries with `pre > 0` (-0.0 and NaN give
        // +0.0, which the next sums would skip anyway), at offsets for the 3H-wide gates.
        next.clear();
        self.layer(blocks.fc1, i, h).run(current, |j, pre| next.push_if(j * g, pre, pre > 0.0));
        let mut gi = [0.0f32; 3 * MAX_GRU_HIDDEN];
        self.layer(blocks.ih, h, g).run(next, |k, pre| gi[k] = pre);
        let gathered: &mut SparseRow = current;
        gathered.gather(hidden, g);
        let mut gh = [0.0f32; 3 * MAX_GRU_HIDDEN];
        self.layer(blocks.hh, h, g).run(gathered, |k, pre| gh[k] = pre);

        let mut next_hidden = [0.0f32; MAX_GRU_HIDDEN];
        for (j, (slot, &previous)) in next_hidden.iter_mut().zip(hidden.iter()).enumerate() {
            let r = sigmoid(gi[j] + gh[j]);
            let z = sigmoid(gi[h + j] + gh[h + j]);
            let n = libm::tanhf(gi[2 * h + j] + r * gh[2 * h + j]);
            *slot = (1.0 - z) * n + z * previous;
        }
        let next_hidden = &next_hidden[..h];
        if let Some(index) = next_hidden.iter().position(|v| !v.is_finite()) {
            return Err(MlpError::NonFiniteHidden { index: index as u32 });
        }
        hidden.copy_from_slice(next_hidden);

        gathered.gather(hidden, o);
        self.layer(blocks.fc2, h, o).run(gathered, |k, pre| output[k] = pre);
        Ok(())
    }
}

fn check_capacity(needed: u32) -> Result<(), BlobError> {
    if needed as usize > AGENT_GRU_PARAMS {
        return Err(BlobError::CapacityExceeded { needed, capacity: AGENT_GRU_PARAMS as u32 });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use rand_core::SeedableRng;

    use super::*;
    use crate::nn::blob::{encode_gru, encode_mlp, Activation, NetKind};
    use crate::rng::KernelRng;

    extern crate std;
    use std::vec::Vec;

    /// 2 -> 1 -> 2, in blob order: fc1.weight [[1, -1]], fc1.bias [0.5]; weight_ih
    /// [[0.2], [-0.4], [1.0]] (r, z, n), weight_hh [[0.5], [0.25], [-2.0]], bias_ih
    /// [0.1, 0, -0.5], bias_hh [0, 0.3, 0.25]; fc2.weight [[2], [-1]], fc2.bias [0, 0.5].
    const HAND: [f32; 19] =
        [1.0, -1.0, 0.5, 0.2, -0.4, 1.0, 0.5, 0.25, -2.0, 0.1, 0.0, -0.5, 0.0, 0.3, 0.25, 2.0, -1.0, 0.0, 0.5];

    /// The cell's equations worked by hand (in f64 and rounded here), two steps from
    /// h = 0.4 with input [2, 1]:
    ///
    /// step 1: x = relu(2 - 1 + 0.5) = 1.5; gi = [0.3 + 0.1, -0.6, 1.5 - 0.5] = [0.4, -0.6, 1];
    /// gh = [0.2, 0.1 + 0.3, -0.8 + 0.25] = [0.2, 0.4, -0.55];
    /// r = sigmoid(0.6) = 0.645656306, z = sigmoid(-0.2) = 0.450166003,
    /// n = tanh(1 - 0.55 r) = tanh(0.644889032) = 0.568219243,
    /// h' = (1 - z) n + 0.4 z = 0.312427644 + 0.180066401 = 0.492492659;
    /// y = [2 h', 0.5 - h'] = [0.984985318, 0.007507341].
    ///
    /// step 2 (h = 0.492492659): gh = [0.246246330, 0.423123165, -0.734985318];
    /// r = sigmoid(0.646246330) = 0.656164084, z = sigmoid(-0.176876835) = 0.455895716,
    /// n = tanh(1 - 0.734985318 r) = tanh(0.517729032) = 0.475945373,
    /// h' = 0.544104284 n + 0.455895716 h = 0.483489210; y = [0.966978419, 0.016510790].
    #[test]
    fn hand_worked_two_steps() {
        let net = AgentGru::from_parts(2, 1, 2, &HAND).unwrap();
        let mut hidden = [0.4f32];
        let mut y = [0.0f32; 2];
        net.forward(&[2.0, 1.0], &mut hidden, &mut y).unwrap();
        assert!((hidden[0] - 0.492_492_66).abs() < 1e-6, "{hidden:?}");
        assert!((y[0] - 0.984_985_3).abs() < 1e-6 && (y[1] - 0.007_507_341).abs() < 1e-6, "{y:?}");
        net.forward(&[2.0, 1.0], &mut hidden, &mut y).unwrap();
        assert!((hidden[0] - 0.483_489_2).abs() < 1e-6, "{hidden:?}");
        assert!((y[0] - 0.966_978_4).abs() < 1e-6 && (y[1] - 0.016_510_79).abs() < 1e-6, "{y:?}");
    }

    /// From a zero hidden state the hidden side is its biases alone: with the weights of
    /// [`HAND`], h = 0 gives gh = bias_hh = [0, 0.3, 0.25], r = sigmoid(0.4) = 0.598687660,
    /// z = sigmoid(-0.3) = 0.425557483, n = tanh(1 + 0.25 r) = tanh(1.149671915) =
    /// 0.817645361, h' = (1 - z) n = 0.469690259.
    #[test]
    fn a_zero_hidden_state_reads_only_the_hidden_biases() {
        let net = AgentGru::from_parts(2, 1, 2, &HAND).unwrap();
        let mut hidden = [0.0f32];
        let mut y = [0.0f32; 2];
        net.forward(&[2.0, 1.0], &mut hidden, &mut y).unwrap();
        let n = libm::tanh(1.0 + 0.25 / (1.0 + libm::exp(-0.4)));
        let z = 1.0 / (1.0 + libm::exp(0.3));
        let expected = ((1.0 - z) * n) as f32;
        assert!((hidden[0] - expected).abs() < 1e-6 && (hidden[0] - 0.469_690_26).abs() < 1e-6, "{hidden:?}");
    }

    /// The plain definition, read straight from blob-order parameters with dense loops:
    /// each sum in input order from 0.0, the bias last, then the gate formulas of the
    /// module docs.
    fn reference(shape: GruShape, p: &[f32], input: &[f32], hidden: &mut [f32]) -> Vec<f32> {
        let (i, h, o) = (usize::from(shape.inputs), usize::from(shape.hidden), usize::from(shape.outputs));
        let linear = |w: &[f32], b: &[f32], x: &[f32], rows: usize| -> Vec<f32> {
            (0..rows)
                .map(|r| {
                    let mut sum = 0.0f32;
                    for (c, &xc) in x.iter().enumerate() {
                        sum += w[r * x.len() + c] * xc;
                    }
                    sum + b[r]
                })
                .collect()
        };
        let mut at = 0;
        let mut take = |n: usize| {
            let s = &p[at..at + n];
            at += n;
            s
        };
        let (w1, b1) = (take(h * i), take(h));
        let (w_ih, w_hh, b_ih, b_hh) = (take(3 * h * h), take(3 * h * h), take(3 * h), take(3 * h));
        let (w2, b2) = (take(o * h), take(o));
        let x: Vec<f32> = linear(w1, b1, input, h).into_iter().map(|v| if v > 0.0 { v } else { 0.0 }).collect();
        let gi = linear(w_ih, b_ih, &x, 3 * h);
        let gh = linear(w_hh, b_hh, hidden, 3 * h);
        let sig = |v: f32| 1.0 / (1.0 + libm::expf(-v));
        let next: Vec<f32> = (0..h)
            .map(|j| {
                let r = sig(gi[j] + gh[j]);
                let z = sig(gi[h + j] + gh[h + j]);
                let n = libm::tanhf(gi[2 * h + j] + r * gh[2 * h + j]);
                (1.0 - z) * n + z * hidden[j]
            })
            .collect();
        hidden.copy_from_slice(&next);
        linear(w2, b2, hidden, o)
    }

    fn random_params(shape: GruShape, rng: &mut KernelRng, scale: f32) -> Vec<f32> {
        (0..shape.param_count()).map(|_| (rng.unit_f32() * 2.0 - 1.0) * scale).collect()
    }

    fn bits(values: &[f32]) -> Vec<u32> {
        values.iter().map(|v| v.to_bits()).collect()
    }

    /// The tiled pass gives the plain definition's bits, over several widths (each tile
    /// size and remainder of the layer code), sparse inputs and five steps of carried
    /// hidden state; this also pins where every blob-order parameter goes.
    #[test]
    fn forward_is_bit_identical_to_the_plain_definition() {
        let mut rng = KernelRng::seed_from_u64(3);
        let mut scratch = ForwardScratch::new();
        for (inputs, hidden, outputs) in [(2, 2, 2), (3, 5, 7), (23, 11, 14), (88, 64, 14), (194, 64, 22), (5, 1, 1)] {
            let shape = GruShape { inputs, hidden, outputs };
            let params = random_params(shape, &mut rng, 0.5);
            let net = AgentGru::from_parts(inputs, hidden, outputs, &params).unwrap();
            let (i, h, o) = (usize::from(inputs), usize::from(hidden), usize::from(outputs));
            let mut state = std::vec![0.0f32; h];
            let mut expected_state = state.clone();
            for step in 0..5 {
                let input: Vec<f32> =
                    (0..i).map(|_| if rng.below(3) == 0 { 0.0 } else { rng.unit_f32() * 4.0 - 2.0 }).collect();
                let expected = reference(shape, &params, &input, &mut expected_state);
                let mut out = std::vec![0.0f32; o];
                net.forward_with_scratch(&mut scratch, &input, &mut state, &mut out).unwrap();
                assert_eq!(bits(&out), bits(&expected), "{shape:?} step {step}");
                assert_eq!(bits(&state), bits(&expected_state), "{shape:?} step {step}");
            }
        }
    }

    /// The sparse pass and a batch give `forward`'s bits.
    #[test]
    fn sparse_and_batched_passes_match_forward() {
        let mut rng = KernelRng::seed_from_u64(5);
        let shape = GruShape { inputs: 30, hidden: 16, outputs: 9 };
        let params = random_params(shape, &mut rng, 0.4);
        let net = AgentGru::from_parts(30, 16, 9, &params).unwrap();
        let rows = 6;
        let inputs: Vec<f32> =
            (0..rows * 30).map(|_| if rng.below(2) == 0 { 0.0 } else { rng.unit_f32() - 0.5 }).collect();
        let start: Vec<f32> = (0..rows * 16).map(|_| rng.unit_f32() - 0.5).collect();
        let mut batch_state = start.clone();
        let mut batch_out = std::vec![0.0f32; rows * 9];
        net.forward_batch(&inputs, &mut batch_state, &mut batch_out, rows).unwrap();
        let mut scratch = ForwardScratch::new();
        for k in 0..rows {
            let input = &inputs[k * 30..(k + 1) * 30];
            let mut dense_state = start[k * 16..(k + 1) * 16].to_vec();
            let mut dense_out = [0.0f32; 9];
            net.forward(input, &mut dense_state, &mut dense_out).unwrap();
            let mut sparse_state = start[k * 16..(k + 1) * 16].to_vec();
            let mut sparse_out = [0.0f32; 9];
            let fill = |row: &mut SparseInput<'_>| {
                for (index, &value) in input.iter().enumerate() {
                    row.push(index, value);
                }
            };
            net.forward_sparse_with_scratch(&mut scratch, fill, &mut sparse_state, &mut sparse_out).unwrap();
            assert_eq!(bits(&sparse_out), bits(&dense_out));
            assert_eq!(bits(&sparse_state), bits(&dense_state));
            assert_eq!(bits(&batch_out[k * 9..(k + 1) * 9]), bits(&dense_out));
            assert_eq!(bits(&batch_state[k * 16..(k + 1) * 16]), bits(&dense_state));
        }
    }

    #[test]
    fn blob_round_trip_keeps_the_network() {
        let mut rng = KernelRng::seed_from_u64(9);
        let shape = GruShape { inputs: 7, hidden: 4, outputs: 3 };
        let params = random_params(shape, &mut rng, 1.0);
        let net = AgentGru::from_parts(7, 4, 3, &params).unwrap();
        assert!(net.params().eq(params.iter().copied()));
        let mut bytes = [0u8; 2048];
        let n = net.to_blob(&mut bytes).unwrap();
        // fc1 28 + 4, the cell 2 * (48 + 12), fc2 12 + 3: 167 parameters. Header: magic 8,
        // version, kind, three widths, count (167 needs two bytes): 15; then 4 * 167.
        assert_eq!(shape.param_count(), 167);
        assert_eq!(n, 15 + 4 * 167);
        let mut direct = [0u8; 2048];
        assert_eq!(encode_gru(7, 4, 3, &params, &mut direct), Ok(n));
        assert_eq!(&direct[..n], &bytes[..n]);
        let back = AgentGru::from_blob(&bytes[..n]).unwrap();
        assert_eq!(back, net);
        assert_eq!((back.input_width(), back.hidden_width(), back.output_width()), (7, 4, 3));
        let (mut h1, mut h2) = ([0.1f32; 4], [0.1f32; 4]);
        let (mut y1, mut y2) = ([0.0f32; 3], [0.0f32; 3]);
        net.forward(&[0.5; 7], &mut h1, &mut y1).unwrap();
        back.forward(&[0.5; 7], &mut h2, &mut y2).unwrap();
        assert_eq!((bits(&y1), bits(&h1)), (bits(&y2), bits(&h2)));
    }

    #[test]
    fn non_finite_parameters_are_refused() {
        for (index, bad) in [(0usize, f32::NAN), (7, f32::INFINITY), (17, f32::NEG_INFINITY)] {
            let mut params = HAND;
            params[index] = bad;
            assert_eq!(AgentGru::from_parts(2, 1, 2, &params), Err(BlobError::NonFinite { index: index as u32 }));
        }
    }

    #[test]
    fn wrong_shapes_are_refused_with_their_own_errors() {
        // weight_hh given as H x H (4) instead of 3H x H (12) for 2 -> 2 -> 2: 40, not 48.
        let shape = GruShape { inputs: 2, hidden: 2, outputs: 2 };
        assert_eq!(
            AgentGru::from_parts(2, 2, 2, &[0.0; 40]),
            Err(BlobError::GruParamCount { shape, expected: 48, found: 40 })
        );
        assert_eq!(AgentGru::from_parts(2, 65, 2, &[]), Err(BlobError::GruWidth { inputs: 2, hidden: 65, outputs: 2 }));
        // An MLP blob where a GRU is needed.
        let mut out = [0u8; 64];
        let n = encode_mlp(&[(2, 1)], Activation::Relu, &[1.0, -2.0, 0.5], &mut out).unwrap();
        assert_eq!(
            AgentGru::from_blob(&out[..n]),
            Err(BlobError::WrongKind { expected: NetKind::Gru, found: NetKind::Mlp })
        );
        // And a GRU blob where an MLP is needed.
        let mut out = [0u8; 256];
        let n = encode_gru(2, 1, 2, &HAND, &mut out).unwrap();
        assert_eq!(
            crate::nn::mlp::AgentMlp::from_blob(&out[..n]).unwrap_err(),
            BlobError::WrongKind { expected: NetKind::Mlp, found: NetKind::Gru }
        );
    }

    #[test]
    fn forward_checks_its_slices() {
        let net = AgentGru::from_parts(2, 1, 2, &HAND).unwrap();
        let (mut h, mut y) = ([0.0f32; 1], [0.0f32; 2]);
        assert_eq!(net.forward(&[1.0], &mut h, &mut y), Err(MlpError::InputWidth { expected: 2, found: 1 }));
        assert_eq!(net.forward(&[1.0; 2], &mut [0.0; 2], &mut y), Err(MlpError::HiddenWidth { expected: 1, found: 2 }));
        assert_eq!(net.forward(&[1.0; 2], &mut h, &mut [0.0; 3]), Err(MlpError::OutputWidth { expected: 2, found: 3 }));
        assert_eq!(net.forward(&[1.0, f32::NAN], &mut h, &mut y), Err(MlpError::NonFiniteInput { index: 1 }));
        assert_eq!(net.forward(&[1.0; 2], &mut [f32::INFINITY], &mut y), Err(MlpError::NonFiniteHidden { index: 0 }));
    }

    /// fc1 overflows to +inf in both hidden units and the reset row [1, -1] meets
    /// inf - inf = NaN: the pass is refused and the hidden state and outputs are untouched.
    #[test]
    fn a_non_finite_new_hidden_state_is_refused_and_changes_nothing() {
        // 1 -> 2 -> 1: fc1 2 + 2, weight_ih 6 x 2, weight_hh 6 x 2, biases 6 + 6, fc2 2 + 1.
        let shape = GruShape { inputs: 1, hidden: 2, outputs: 1 };
        let mut params = std::vec![0.0f32; shape.param_count() as usize];
        params[0] = 3.0e38;
        params[1] = 3.0e38;
        params[4] = 1.0; // weight_ih row r0: [1, -1]
        params[5] = -1.0;
        let net = AgentGru::from_parts(1, 2, 1, &params).unwrap();
        let (mut h, mut y) = ([0.25f32, -0.5], [7.0f32]);
        assert_eq!(net.forward(&[10.0], &mut h, &mut y), Err(MlpError::NonFiniteHidden { index: 0 }));
        assert_eq!((h, y), ([0.25, -0.5], [7.0]));
    }

    #[test]
    fn the_largest_agent_fits() {
        // 194 -> 64 -> 22 is exactly AGENT_GRU_PARAMS = 38,870 parameters.
        let shape = GruShape { inputs: 194, hidden: 64, outputs: 22 };
        assert_eq!(shape.param_count(), 38_870);
        assert_eq!(AGENT_GRU_PARAMS, 38_870);
        let params = std::vec![0.01f32; 38_870];
        let net = std::boxed::Box::new(AgentGru::from_parts(194, 64, 22, &params).unwrap());
        let mut bytes = std::vec![0u8; crate::capacity::MAX_BLOB_BYTES];
        let n = net.to_blob(&mut bytes).unwrap();
        // Header: magic 8, version, kind, 194 (two bytes), 64, 22, count (three bytes): 17.
        assert_eq!(n, 17 + 4 * 38_870);
        assert!(n <= crate::capacity::MAX_BLOB_BYTES);
        let (mut h, mut y) = ([0.0f32; 64], [0.0f32; 22]);
        net.forward(&[1.0; 194], &mut h, &mut y).unwrap();
        assert!(h.iter().chain(&y).all(|v| v.is_finite()));
    }
}
