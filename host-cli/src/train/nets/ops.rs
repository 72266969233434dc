//! Three of candle's compositions as one node each of its graph, with the same bits.
//!
//! - `x + bias`, the bias repeated over the rows: from candle's own ops three nodes
//!   (`broadcast_as`, `contiguous`, `add`), whose backward sums the gradient over the rows
//!   with candle's generic reduction, dividing twice per element to find where it goes (about
//!   a fifth of a QMIX update's instructions, `docs/PERFORMANCE.md`). Here the forward is the
//!   same single `f32` add per element, the bias gradient the same sums, column by column from
//!   `0.0` in row order, read a row at a time.
//! - ReLU: candle's backward builds the mask in three passes with three buffers (zeros, a
//!   `u8` comparison, its conversion to `f32`) before the product; here the same product of
//!   the gradient and the same `0.0`/`1.0` mask (`x >= 0`) in one pass.
//! - `x W^T` for an `x` that needs no gradient (observations, states): candle's backward of a
//!   product computes the gradient of both factors, and adds each into a zeroed buffer, even
//!   for a factor that is data (a sixth of a traitor QMIX update's arithmetic). Here the same
//!   product forward, and only the weight's gradient, by candle's own expression.

use anyhow::Result;
use candle_core::backend::BackendStorage;
use candle_core::{CpuStorage, CustomOp1, CustomOp2, Layout, Shape, Storage, Tensor};

/// `x + bias` with `bias` (`[outputs]`) added to every row of `x` (`[.., outputs]`); the
/// gradient of `x` is the incoming gradient, that of `bias` its sum over the rows.
pub fn add_bias(x: &Tensor, bias: &Tensor) -> Result<Tensor> {
    Ok(x.contiguous()?.apply_op2(&bias.contiguous()?, BiasAdd)?)
}

struct BiasAdd;

impl CustomOp2 for BiasAdd {
    fn name(&self) -> &'static str {
        "bias-add"
    }

    fn cpu_fwd(
        &self,
        x: &CpuStorage,
        x_layout: &Layout,
        bias: &CpuStorage,
        bias_layout: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let x = contiguous_f32(x, x_layout)?;
        let bias = contiguous_f32(bias, bias_layout)?;
        let outputs = bias.len();
        if bias_layout.dims().len() != 1 || x_layout.dims().last() != Some(&outputs) {
            candle_core::bail!(
                "bias-add: bias {:?} does not match the rows of x {:?}",
                bias_layout.dims(),
                x_layout.dims()
            );
        }
        let mut sum = Vec::with_capacity(x.len());
        // (`max(1)`: a zero-width layer has no elements, and `chunks_exact` no zero width.)
        for row in x.chunks_exact(outputs.max(1)) {
            sum.extend(row.iter().zip(bias).map(|(x, b)| x + b));
        }
        Ok((CpuStorage::F32(sum), x_layout.shape().clone()))
    }

    fn bwd(
        &self,
        _x: &Tensor,
        bias: &Tensor,
        _sum: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>)> {
        Ok((Some(grad.clone()), Some(row_sums(grad, bias)?)))
    }
}

/// `max(x, 0)` per element; its gradient passes where `x >= 0` (candle's convention at 0).
pub fn relu(x: &Tensor) -> Result<Tensor> {
    Ok(x.contiguous()?.apply_op1(Relu)?)
}

struct Relu;

impl CustomOp1 for Relu {
    fn name(&self) -> &'static str {
        "relu"
    }

    fn cpu_fwd(&self, x: &CpuStorage, layout: &Layout) -> candle_core::Result<(CpuStorage, Shape)> {
        let x = contiguous_f32(x, layout)?;
        Ok((CpuStorage::F32(x.iter().map(|v| v.max(0f32)).collect()), layout.shape().clone()))
    }

    fn bwd(&self, x: &Tensor, _out: &Tensor, grad: &Tensor) -> candle_core::Result<Option<Tensor>> {
        let passed = with_f32(x, |x| {
            with_f32(grad, |grad| {
                grad.iter().zip(x).map(|(g, &x)| g * if x >= 0.0 { 1.0 } else { 0.0 }).collect::<Vec<f32>>()
            })
        })??;
        Ok(Some(Tensor::from_vec(passed, x.shape(), x.device())?))
    }
}

/// `x W^T` (`x` `[rows, inputs]`, `weight` `[outputs, inputs]`), where no gradient reaches
/// `x`: only for an `x` outside the graph (`!x.track_op()`), which is checked, so a caller
/// cannot lose a gradient by mistake.
pub fn data_times_transposed(x: &Tensor, weight: &Tensor) -> Result<Tensor> {
    anyhow::ensure!(!x.track_op(), "data_times_transposed: x is part of the graph and needs its gradient");
    Ok(x.apply_op2(weight, DataProduct)?)
}

struct DataProduct;

impl CustomOp2 for DataProduct {
    fn name(&self) -> &'static str {
        "data-product"
    }

    fn cpu_fwd(
        &self,
        x: &CpuStorage,
        x_layout: &Layout,
        weight: &CpuStorage,
        weight_layout: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let (rows, inputs) = x_layout.shape().dims2()?;
        let (outputs, weight_inputs) = weight_layout.shape().dims2()?;
        if inputs != weight_inputs {
            candle_core::bail!("data-product: x {:?} against a weight {:?}", x_layout.dims(), weight_layout.dims());
        }
        if rows == 0 || inputs == 0 || outputs == 0 {
            return Ok((CpuStorage::F32(vec![0.0; rows * outputs]), Shape::from((rows, outputs))));
        }
        // `Tensor::matmul(x, weight.t())`'s own call: the transposed view of the weight.
        let product = x.matmul(weight, (1, rows, outputs, inputs), x_layout, &weight_layout.transpose(0, 1)?)?;
        Ok((product, Shape::from((rows, outputs))))
    }

    fn bwd(
        &self,
        x: &Tensor,
        _weight: &Tensor,
        _out: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>)> {
        // candle's gradient of the right factor `W^T` (`x^T grad`), transposed back to `W`.
        Ok((None, Some(x.t()?.matmul(grad)?.t()?)))
    }
}

/// The sum of `grad`'s rows, shaped like `bias`: per column, from `0.0`, in row order (the
/// order of candle's reduction over the leading dimensions, so the same bits).
fn row_sums(grad: &Tensor, bias: &Tensor) -> candle_core::Result<Tensor> {
    let sums = with_f32(grad, |values| {
        let mut sums = vec![0.0f32; bias.elem_count()];
        for row in values.chunks_exact(sums.len().max(1)) {
            for (sum, g) in sums.iter_mut().zip(row) {
                *sum += g;
            }
        }
        sums
    })?;
    Tensor::from_vec(sums, bias.shape(), bias.device())
}

/// `f` of the `f32` values of `t` in row-major order (copied out first if `t` is strided).
fn with_f32<R>(t: &Tensor, f: impl FnOnce(&[f32]) -> R) -> candle_core::Result<R> {
    let t = t.contiguous()?;
    let (storage, layout) = t.storage_and_layout();
    let Storage::Cpu(cpu) = &*storage else {
        candle_core::bail!("a tensor of shape {:?} is not on the CPU", t.dims());
    };
    Ok(f(contiguous_f32(cpu, layout)?))
}

/// The `f32` values of a contiguous storage, or an error naming what it is instead.
fn contiguous_f32<'a>(storage: &'a CpuStorage, layout: &Layout) -> candle_core::Result<&'a [f32]> {
    let Some((start, end)) = layout.contiguous_offsets() else {
        candle_core::bail!("a strided operand ({:?})", layout.stride());
    };
    Ok(&storage.as_slice::<f32>()?[start..end])
}

#[cfg(test)]
mod tests {
    use candle_core::{Device, Var};
    use turncoat_kernel::rng::KernelRng;

    use super::*;

    /// candle's own three-node sum, the reference.
    fn reference(x: &Tensor, bias: &Tensor) -> Result<Tensor> {
        Ok((x + bias.broadcast_as(x.shape())?.contiguous()?)?)
    }

    fn random(rng: &mut KernelRng, shape: &[usize]) -> Result<Var> {
        let n = shape.iter().product();
        let values: Vec<f32> = (0..n).map(|_| rng.unit_f32() * 4.0 - 2.0).collect();
        Ok(Var::from_tensor(&Tensor::from_vec(values, shape, &Device::Cpu)?)?)
    }

    fn bits(t: &Tensor) -> Result<Vec<u32>> {
        Ok(t.flatten_all()?.to_vec1::<f32>()?.into_iter().map(f32::to_bits).collect())
    }

    type Add = dyn Fn(&Tensor, &Tensor) -> Result<Tensor>;
    type Activation = dyn Fn(&Tensor) -> Result<Tensor>;
    /// The bits of the forward result and of the gradients of x, the weight and the bias.
    type Bits = (Vec<u32>, Vec<u32>, Vec<u32>, Vec<u32>);

    /// The same forward values and gradients, bit for bit, as candle's broadcast sum and
    /// ReLU, on a loss that uses the sum twice (the bias reused, as a recurrent cell reuses
    /// it).
    #[test]
    fn matches_candles_broadcast_sum_bit_for_bit() -> Result<()> {
        let mut rng = KernelRng::new(7, 0);
        for rows in [1, 3, 677, 1408] {
            let x = random(&mut rng, &[rows, 64])?;
            let w = random(&mut rng, &[64, 64])?;
            let bias = random(&mut rng, &[64])?;
            let run = |add: &Add, activation: &Activation| -> Result<Bits> {
                let first = activation(&add(x.as_tensor(), bias.as_tensor())?)?;
                let second = add(&first.matmul(w.as_tensor())?, bias.as_tensor())?;
                let loss = (second.sqr()?.sum_all()? + first.sum_all()?)?;
                let grads = loss.backward()?;
                let grad = |v: &Var| bits(grads.get(v.as_tensor()).expect("a gradient"));
                Ok((bits(&second)?, grad(&x)?, grad(&w)?, grad(&bias)?))
            };
            let expected = run(&reference, &|t| Ok(t.relu()?))?;
            let actual = run(&add_bias, &relu)?;
            assert_eq!(actual.0, expected.0, "forward, {rows} rows");
            assert_eq!(actual.1, expected.1, "x gradient, {rows} rows");
            assert_eq!(actual.2, expected.2, "weight gradient, {rows} rows");
            assert_eq!(actual.3, expected.3, "bias gradient, {rows} rows");
        }
        Ok(())
    }

    /// The row sums by hand: 1 + 2 + 3 per column, and a three-dimensional `x`.
    #[test]
    fn bias_gradient_is_the_sum_over_every_leading_row() -> Result<()> {
        let x = Var::from_tensor(&Tensor::zeros((2, 3, 2), candle_core::DType::F32, &Device::Cpu)?)?;
        let bias = Var::from_tensor(&Tensor::new(&[0.5f32, -1.0], &Device::Cpu)?)?;
        let sum = add_bias(x.as_tensor(), bias.as_tensor())?;
        assert_eq!(sum.flatten_all()?.to_vec1::<f32>()?, [0.5, -1.0].repeat(6));
        let weights = Tensor::new(
            &[[[1.0f32, 10.0], [2.0, 20.0], [3.0, 30.0]], [[1.0, 10.0], [2.0, 20.0], [3.0, 30.0]]],
            &Device::Cpu,
        )?;
        let grads = (sum * weights)?.sum_all()?.backward()?;
        assert_eq!(grads.get(bias.as_tensor()).expect("bias gradient").to_vec1::<f32>()?, [12.0, 120.0]);
        Ok(())
    }

    /// The product with data: the same forward and weight gradient, bit for bit, as candle's
    /// `x.matmul(w.t())`, behind a layer that uses it (a bias and ReLU, then a second product).
    #[test]
    fn product_with_data_matches_candles_product_bit_for_bit() -> Result<()> {
        let mut rng = KernelRng::new(8, 0);
        for (rows, inputs) in [(1, 7), (672, 146), (1408, 72)] {
            let data: Vec<f32> = (0..rows * inputs).map(|_| rng.unit_f32() * 2.0 - 1.0).collect();
            let x = Tensor::from_vec(data, (rows, inputs), &Device::Cpu)?;
            let w = random(&mut rng, &[64, inputs])?;
            let w2 = random(&mut rng, &[64, 64])?;
            let bias = random(&mut rng, &[64])?;
            let run = |product: &Add| -> Result<(Vec<u32>, Vec<u32>, Vec<u32>)> {
                let hidden = relu(&add_bias(&product(&x, w.as_tensor())?, bias.as_tensor())?)?;
                let loss = hidden.matmul(w2.as_tensor())?.sqr()?.sum_all()?;
                let grads = loss.backward()?;
                let grad = |v: &Var| bits(grads.get(v.as_tensor()).expect("a gradient"));
                Ok((bits(&hidden)?, grad(&w)?, grad(&bias)?))
            };
            let expected = run(&|x, w| Ok(x.matmul(&w.t()?)?))?;
            let actual = run(&data_times_transposed)?;
            assert_eq!(actual.0, expected.0, "forward, {rows} x {inputs}");
            assert_eq!(actual.1, expected.1, "weight gradient, {rows} x {inputs}");
            assert_eq!(actual.2, expected.2, "bias gradient, {rows} x {inputs}");
        }
        Ok(())
    }

    /// An `x` inside the graph needs its gradient: refused, not silently dropped.
    #[test]
    fn product_with_data_refuses_a_tensor_of_the_graph() -> Result<()> {
        let x = Var::from_tensor(&Tensor::ones((2, 3), candle_core::DType::F32, &Device::Cpu)?)?;
        let w = Tensor::ones((4, 3), candle_core::DType::F32, &Device::Cpu)?;
        let err = data_times_transposed(x.as_tensor(), &w).expect_err("a variable x");
        assert!(err.to_string().contains("needs its gradient"), "{err}");
        let mid = (x.as_tensor() * 2.0)?;
        assert!(data_times_transposed(&mid, &w).is_err(), "a computed x");
        Ok(())
    }

    /// ReLU and its gradient by hand, at zero too (the gradient passes there, as in candle).
    #[test]
    fn relu_passes_the_gradient_where_its_input_is_not_negative() -> Result<()> {
        let x = Var::from_tensor(&Tensor::new(&[-2.0f32, -0.0, 0.0, 3.0], &Device::Cpu)?)?;
        let y = relu(x.as_tensor())?;
        assert_eq!(y.to_vec1::<f32>()?, [0.0, 0.0, 0.0, 3.0]);
        let weights = Tensor::new(&[5.0f32, 6.0, 7.0, 8.0], &Device::Cpu)?;
        let grads = (y * weights)?.sum_all()?.backward()?;
        assert_eq!(grads.get(x.as_tensor()).expect("x gradient").to_vec1::<f32>()?, [0.0, 6.0, 7.0, 8.0]);
        Ok(())
    }

    #[test]
    fn a_bias_of_the_wrong_width_is_refused() -> Result<()> {
        let x = Tensor::zeros((4, 3), candle_core::DType::F32, &Device::Cpu)?;
        let bias = Tensor::zeros(2, candle_core::DType::F32, &Device::Cpu)?;
        let err = add_bias(&x, &bias).expect_err("a 2-wide bias on 3 columns");
        assert!(err.to_string().contains("does not match"), "{err}");
        Ok(())
    }
}
