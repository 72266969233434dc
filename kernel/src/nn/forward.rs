//! The tuned forward pass of a stack of dense layers, which the MLP (`super::mlp`) and the
//! recurrent agent (`super::gru`) both run on: each layer's nonzero inputs in a stack
//! buffer, and outputs computed a register tile at a time. This file knows no network type.
//!
//! The result is the plain definition's, bit for bit: each output is accumulated as
//! `((0 + w[o][0] x[0]) + w[o][1] x[1]) + ...` in input order and the bias is added last,
//! which is the order of candle's `Linear` (matmul, then broadcast add of the bias). Leaving
//! out zero inputs and tiling the outputs reorder no sum (see [`SparseRow`] and
//! [`Layer::run`]).

use core::fmt;

use super::blob::Activation;
use crate::capacity::MAX_LAYER_WIDTH;

/// A stack of dense layers stored back to back, as an MLP holds them: each layer's
/// `(inputs, outputs)`, the activation after every layer but the last, and the parameters
/// layer by layer (weights `[inputs][outputs]`, then the biases), exactly as many as the
/// shapes need.
#[derive(Clone, Copy)]
pub(super) struct LayerStack<'a> {
    pub(super) layers: &'a [(u16, u16)],
    pub(super) activation: Activation,
    pub(super) columns: &'a [f32],
}

impl LayerStack<'_> {
    /// Each layer's input entries hold where their weight column starts, so the stride is
    /// the width of the layer that reads them.
    pub(super) fn stride(&self, layer: usize) -> usize {
        self.layers.get(layer).map_or(0, |&(_, outputs)| usize::from(outputs))
    }

    /// Every layer, from the first layer's nonzero inputs in `scratch.current`; the last
    /// layer's outputs go to `output`.
    // Inlined into each network's caller, as the pass was when it was a method of the
    // generic `Mlp<P>`: compiled on its own (one non-generic function) the same loop takes
    // about twice the instructions (RND potential 7.2 -> 14.2 us, benches/rnd_potential).
    #[inline(always)]
    pub(super) fn run(&self, scratch: &mut ForwardScratch, output: &mut [f32]) {
        let ForwardScratch { ref mut current, ref mut next } = *scratch;
        let mut remaining: &[f32] = self.columns;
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

/// The first layer's input of a sparse forward pass, filled entry by entry.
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
