//! The kernel's recurrent agent against a reference written here with plain candle tensor
//! ops from PyTorch's `GRUCell` equations (gate order r, z, n):
//!
//! ```text
//! x = relu(a W1^T + b1); gi = x W_ih^T + b_ih; gh = h W_hh^T + b_hh
//! r = sigmoid(gi_r + gh_r); z = sigmoid(gi_z + gh_z); n = tanh(gi_n + r * gh_n)
//! h' = (1 - z) * n + z * h; y = h' W2^T + b2
//! ```
//!
//! with the parameters sliced from the blob-order vector the host would copy its tensors
//! into (fc1.weight, fc1.bias, weight_ih, weight_hh, bias_ih, bias_hh, fc2.weight,
//! fc2.bias). Outputs and hidden states agree within 1e-5 over batches and carried hidden
//! states, and the masked greedy actions are the same.

use candle_core::{Device, Result, Tensor};
use turncoat_host::fixture::{gru_blob, random_params, recurrent_victim_shape};
use turncoat_kernel::nn::blob::GruShape;
use turncoat_kernel::nn::gru::AgentGru;
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::tmdp::policy::{AgentMemory, AgentPolicy};
use turncoat_kernel::{Scenario, Team, World};

/// The reference network: candle tensors in PyTorch's layouts.
struct CandleGru {
    w1: Tensor,
    b1: Tensor,
    w_ih: Tensor,
    w_hh: Tensor,
    b_ih: Tensor,
    b_hh: Tensor,
    w2: Tensor,
    b2: Tensor,
    hidden: usize,
}

impl CandleGru {
    /// Slices `params` (blob order) into the eight tensors.
    fn new(shape: GruShape, params: &[f32]) -> Result<Self> {
        let (i, h, o) = (usize::from(shape.inputs), usize::from(shape.hidden), usize::from(shape.outputs));
        let mut at = 0;
        let mut take = |dims: &[usize]| {
            let n: usize = dims.iter().product();
            let t = Tensor::from_slice(&params[at..at + n], dims, &Device::Cpu);
            at += n;
            t
        };
        let net = Self {
            w1: take(&[h, i])?,
            b1: take(&[h])?,
            w_ih: take(&[3 * h, h])?,
            w_hh: take(&[3 * h, h])?,
            b_ih: take(&[3 * h])?,
            b_hh: take(&[3 * h])?,
            w2: take(&[o, h])?,
            b2: take(&[o])?,
            hidden: h,
        };
        assert_eq!(at, params.len());
        Ok(net)
    }

    /// One step of a batch: `a` is `[rows, inputs]`, `h` `[rows, H]`; returns `(y, h')`.
    fn step(&self, a: &Tensor, h: &Tensor) -> Result<(Tensor, Tensor)> {
        let sigmoid = |v: &Tensor| (v.neg()?.exp()? + 1.0)?.recip();
        let hs = self.hidden;
        let x = a.matmul(&self.w1.t()?)?.broadcast_add(&self.b1)?.relu()?;
        let gi = x.matmul(&self.w_ih.t()?)?.broadcast_add(&self.b_ih)?;
        let gh = h.matmul(&self.w_hh.t()?)?.broadcast_add(&self.b_hh)?;
        let gate = |t: &Tensor, k: usize| t.narrow(1, k * hs, hs);
        let r = sigmoid(&(gate(&gi, 0)? + gate(&gh, 0)?)?)?;
        let z = sigmoid(&(gate(&gi, 1)? + gate(&gh, 1)?)?)?;
        let n = (gate(&gi, 2)? + (&r * gate(&gh, 2)?)?)?.tanh()?;
        let next = ((z.affine(-1.0, 1.0)? * &n)? + (&z * h)?)?;
        let y = next.matmul(&self.w2.t()?)?.broadcast_add(&self.b2)?;
        Ok((y, next))
    }
}

/// Index of the largest allowed value, ties to the lower index (written here, so that the
/// kernel's own choice is not the reference).
fn greedy(values: &[f32], mask: &[bool]) -> usize {
    let mut best: Option<usize> = None;
    for (k, (&v, &ok)) in values.iter().zip(mask).enumerate() {
        if ok && best.is_none_or(|b| v > values[b]) {
            best = Some(k);
        }
    }
    best.expect("some action is allowed")
}

fn rows(t: &Tensor) -> Vec<Vec<f32>> {
    t.to_vec2::<f32>().unwrap()
}

fn assert_close(kernel: &[f32], candle: &[f32], what: &str) {
    assert_eq!(kernel.len(), candle.len());
    for (k, (a, b)) in kernel.iter().zip(candle).enumerate() {
        assert!((a - b).abs() <= 1e-5, "{what}[{k}]: kernel {a}, candle {b}");
    }
}

/// 32 rows of sparse random inputs over 6 steps, the hidden state carried from step to
/// step (from zero), for EPyMARL's victim shape on 6m and a small odd shape.
#[test]
fn kernel_gru_matches_the_candle_reference_over_carried_hidden_states() {
    let six = recurrent_victim_shape(&Scenario::from_map("6m", 0).unwrap());
    assert_eq!((six.inputs, six.hidden, six.outputs), (66, 64, 12));
    for (shape, seed) in [(six, 1u64), (GruShape { inputs: 13, hidden: 7, outputs: 5 }, 2)] {
        let (i, h, o) = (usize::from(shape.inputs), usize::from(shape.hidden), usize::from(shape.outputs));
        let params = random_params(shape.param_count() as usize, seed, 0.3);
        let kernel = Box::new(AgentGru::from_parts(shape.inputs, shape.hidden, shape.outputs, &params).unwrap());
        // The same network through its blob, as a victim would load it.
        let blob = gru_blob(shape.inputs, shape.hidden, shape.outputs, &params);
        assert_eq!(*Box::new(AgentGru::from_blob(&blob).unwrap()), *kernel);
        let candle = CandleGru::new(shape, &params).unwrap();
        let batch = 32;
        let mut rng = KernelRng::new(seed, 7);
        let mut kernel_hidden = vec![0.0f32; batch * h];
        let mut candle_hidden = Tensor::zeros((batch, h), candle_core::DType::F32, &Device::Cpu).unwrap();
        let mut compared = 0;
        for step in 0..6 {
            let inputs: Vec<f32> =
                (0..batch * i).map(|_| if rng.below(3) == 0 { 0.0 } else { rng.unit_f32() * 2.0 - 1.0 }).collect();
            let masks: Vec<bool> = (0..batch * o).map(|k| k % o == 0 || rng.below(2) == 0).collect();
            let mut kernel_out = vec![0.0f32; batch * o];
            kernel.forward_batch(&inputs, &mut kernel_hidden, &mut kernel_out, batch).unwrap();
            let a = Tensor::from_slice(&inputs, (batch, i), &Device::Cpu).unwrap();
            let (y, next) = candle.step(&a, &candle_hidden).unwrap();
            candle_hidden = next;
            let (y, hs) = (rows(&y), rows(&candle_hidden));
            for row in 0..batch {
                let what = format!("{shape:?} step {step} row {row}");
                assert_close(&kernel_out[row * o..(row + 1) * o], &y[row], &format!("{what} output"));
                assert_close(&kernel_hidden[row * h..(row + 1) * h], &hs[row], &format!("{what} hidden"));
                let mask = &masks[row * o..(row + 1) * o];
                assert_eq!(greedy(&kernel_out[row * o..(row + 1) * o], mask), greedy(&y[row], mask), "{what}");
                compared += 1;
            }
            // Carried, not reset: the hidden state moves from step to step.
            assert!(kernel_hidden.iter().any(|&v| v != 0.0));
        }
        assert_eq!(compared, 6 * batch);
        // The outputs really depend on the carried state: the last step again from zero
        // hidden states differs.
        let a = Tensor::zeros((1, i), candle_core::DType::F32, &Device::Cpu).unwrap();
        let zero = Tensor::zeros((1, h), candle_core::DType::F32, &Device::Cpu).unwrap();
        let carried = Tensor::from_slice(&kernel_hidden[..h], (1, h), &Device::Cpu).unwrap();
        let from_zero = candle.step(&a, &zero).unwrap().0.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let from_carried = candle.step(&a, &carried).unwrap().0.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        assert!(from_zero.iter().zip(&from_carried).any(|(a, b)| (a - b).abs() > 1e-3));
    }
}

/// A whole 6m episode played by the kernel's recurrent victim policy (one `AgentMemory`,
/// zeroed at the start): at every step its actions are the reference's masked greedy
/// actions on the victims' observations plus agent id, the reference carrying each living
/// victim's hidden state and freezing a dead one's, as the kernel documents; the kernel's
/// hidden states agree within 1e-5. fc2's biases favour attacking (10), then walking east
/// (5), so that the victims fight and some die; which enemy to attack, and when, is the
/// network's.
#[test]
fn the_recurrent_victim_policy_plays_the_reference_gru() {
    let scenario = Scenario::from_map("6m", 0).unwrap();
    let shape = recurrent_victim_shape(&scenario);
    let (i, h, o) = (usize::from(shape.inputs), usize::from(shape.hidden), usize::from(shape.outputs));
    let mut params = random_params(shape.param_count() as usize, 4, 0.3);
    let biases = params.len() - o;
    params[biases + 4] = 5.0;
    params[biases + 6..].iter_mut().for_each(|b| *b = 10.0);
    let policy = Box::new(
        AgentPolicy::from_blob(&gru_blob(shape.inputs, shape.hidden, shape.outputs, &params), &scenario, Team::Victims)
            .unwrap(),
    );
    let candle = CandleGru::new(shape, &params).unwrap();
    let victims = scenario.victims();
    let obs_size = scenario.obs_size(Team::Victims);
    let mut world = World::new(scenario, 3);
    let mut memory = AgentMemory::new();
    let mut reference_hidden = vec![vec![0.0f32; h]; victims];
    let mut rng = KernelRng::new(3, 2);
    let (mut steps, mut deaths_seen) = (0, false);
    while !world.outcome().is_done() {
        let mut obs = vec![0.0f32; victims * obs_size];
        world.observations(Team::Victims, &mut obs).unwrap();
        let mut masks = vec![false; victims * o];
        world.avail_masks(Team::Victims, &mut masks).unwrap();
        let mut actions = vec![0u8; victims];
        policy.act(&world, Team::Victims, &mut rng, &mut memory, &mut actions).unwrap();
        for v in 0..victims {
            if !world.units()[v].is_alive() {
                deaths_seen = true;
                assert_eq!(actions[v], 0, "a dead victim no-ops");
                // Frozen: the kernel's state is the reference's, which did not move either.
                assert_close(&memory.hidden(v)[..h], &reference_hidden[v], "frozen hidden");
                continue;
            }
            let mut input = obs[v * obs_size..(v + 1) * obs_size].to_vec();
            input.extend((0..victims).map(|k| f32::from(u8::from(k == v))));
            assert_eq!(input.len(), i);
            let a = Tensor::from_slice(&input, (1, i), &Device::Cpu).unwrap();
            let hv = Tensor::from_slice(&reference_hidden[v], (1, h), &Device::Cpu).unwrap();
            let (y, next) = candle.step(&a, &hv).unwrap();
            reference_hidden[v] = next.flatten_all().unwrap().to_vec1().unwrap();
            let y: Vec<f32> = y.flatten_all().unwrap().to_vec1().unwrap();
            assert_eq!(usize::from(actions[v]), greedy(&y, &masks[v * o..(v + 1) * o]), "step {steps} victim {v}");
            assert_close(&memory.hidden(v)[..h], &reference_hidden[v], &format!("step {steps} victim {v}"));
            assert!(memory.hidden(v)[h..].iter().all(|&x| x == 0.0), "only the first H values are used");
        }
        world.step(&actions).unwrap();
        steps += 1;
    }
    assert!(steps > 10, "{steps} steps");
    assert!(deaths_seen, "the episode should have dead victims, whose states stay frozen");
}
