//! The tuned forward pass of [`Mlp`]: each layer's nonzero inputs in a stack buffer, and
//! outputs computed a register tile at a time.
//!
//! The result is the plain definition's, bit for bit: each output is accumulated as
//! `((0 + w[o][0] x[0]) + w[o][1] x[1]) + ...` in input order and the bias is added last,
//! which is the order of candle's `Linear` (matmul, then broadcast add of the bias). Leaving
//! out zero inputs and tiling the outputs reorder no sum (see [`SparseRow`] and
//! [`Layer::run`]).

use core::fmt;

use super::blob::Activation;
use super::mlp::{len_u32, Mlp, MlpError};
use crate::capacity::MAX_LAYER_WIDTH;

impl<const P: usize> Mlp<P> {
    /// The forward pass of checked rows, one row at a time.
    pub(super) fn run_rows(&self, scratch: &mut ForwardScratch, inputs: &[f32], outputs: &mut [f32]) {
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
        scratch.current.clear();
        fill(&mut SparseInput { row: &mut scratch.current, stride: self.stride(0), width: self.input_width() });
        debug_assert!(scratch.current.values().iter().all(|x| x.is_finite()));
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
}

/// The first layer's input of [`Mlp::forward_sparse_with_scratch`], filled entry by entry.
pub(crate) struct SparseInput<'a> {
    pub(super) row: &'a mut SparseRow,
    pub(super) stride: usize,
    pub(super) width: usize,
}

impl SparseInput<'_> {
    /// Input `index` is `value` (after every index pushed so far).
    #[inline(always)]
    pub(crate) fn push(&mut self, index: usize, value: f32) {
        debug_assert!(
            index < self.width
                && (self.row.len == 0 || usize::from(self.row.offsets[self.row.len - 1]) < index * self.stride)
        );
        self.row.push(index * self.stride, value);
    }
}

/// Scratch space of a forward pass: the nonzero inputs of the layer being computed and of
/// the next one.
#[derive(Clone)]
pub(crate) struct ForwardScratch {
    pub(super) current: SparseRow,
    pub(super) next: SparseRow,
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
pub(super) struct SparseRow {
    offsets: [u16; MAX_LAYER_WIDTH],
    values: [f32; MAX_LAYER_WIDTH],
    len: usize,
}

impl SparseRow {
    const EMPTY: Self = Self { offsets: [0; MAX_LAYER_WIDTH], values: [0.0; MAX_LAYER_WIDTH], len: 0 };

    /// The nonzero entries of a dense row of at most [`MAX_LAYER_WIDTH`] values, for a layer
    /// `stride` outputs wide.
    pub(super) fn gather(&mut self, dense: &[f32], stride: usize) {
        self.clear();
        for (index, &value) in dense.iter().enumerate() {
            self.push(index * stride, value);
        }
    }

    pub(super) fn clear(&mut self) {
        self.len = 0;
    }

    /// The values held, in input order.
    pub(super) fn values(&self) -> &[f32] {
        &self.values[..self.len]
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
    pub(super) fn push_if(&mut self, offset: usize, value: f32, keep: bool) {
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
pub(super) struct Layer<'a> {
    /// The weights and every parameter after them (the biases at least), so that a
    /// rounded-up tile may read past the last column.
    pub(super) columns: &'a [f32],
    pub(super) biases: &'a [f32],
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
    pub(super) fn run(&self, x: &SparseRow, mut emit: impl FnMut(usize, f32)) {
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
    fn rounded_tile<const T: usize>(
        &self,
        x: &SparseRow,
        first: usize,
        used: usize,
        emit: &mut impl FnMut(usize, f32),
    ) {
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

#[cfg(test)]
mod tests {
    use rand_core::SeedableRng;

    use super::*;
    use crate::mlp::AgentMlp;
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
