//! The shared per-agent network, in EPyMARL's two kinds (input: observation plus agent-id
//! one-hot, output: one value or logit per action):
//!
//! - `rnn` (EPyMARL's `RNNAgent`, its benchmark default): input -> 64 -> ReLU -> GRU cell
//!   (64) -> actions, carrying a hidden state through the episode;
//! - `mlp` (`use_rnn: False`): input -> 64 -> ReLU -> 64 -> ReLU -> actions.
//!
//! Both export to the kernel weight blob the victim policy and the traitor env load.

use anyhow::{bail, Result};
use candle_core::{Device, Tensor};
use serde::{Deserialize, Serialize};
use turncoat_kernel::capacity::MAX_BLOB_BYTES;
use turncoat_kernel::nn::blob::Activation;
use turncoat_kernel::rng::KernelRng;

use super::gru::GruCell;
use super::params::{Dense, ParamSet};
use crate::train::experience::episode::EpisodeBatch;

/// Width of the hidden layers and of the GRU state (EPyMARL's `hidden_dim`).
pub const AGENT_HIDDEN: usize = 64;

/// Which agent network.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum AgentKind {
    /// Feed-forward: two ReLU layers of 64.
    #[default]
    Mlp,
    /// Recurrent: a ReLU layer of 64, then a GRU cell of 64 (EPyMARL's default agent).
    Rnn,
}

impl AgentKind {
    pub fn name(self) -> &'static str {
        match self {
            Self::Mlp => "mlp",
            Self::Rnn => "rnn",
        }
    }
}

/// What sits between the first layer and the output layer.
#[derive(Clone, Debug)]
enum Core {
    /// A second ReLU layer.
    Dense(Dense),
    /// A GRU cell.
    Gru(GruCell),
}

/// The agent network and its parameters.
#[derive(Clone, Debug)]
pub struct AgentNet {
    pub params: ParamSet,
    fc1: Dense,
    core: Core,
    head: Dense,
}

impl AgentNet {
    /// A freshly initialised network of `kind` from `inputs` to `outputs`. Parameter names
    /// are EPyMARL's: `fc1`, `fc2`, `fc3` for the MLP; `fc1`, `rnn`, `fc2` for the RNN.
    pub fn new(kind: AgentKind, inputs: usize, outputs: usize, rng: &mut KernelRng) -> Result<Self> {
        let mut params = ParamSet::new();
        let fc1 = Dense::new(&mut params, "fc1", inputs, AGENT_HIDDEN, rng)?;
        let (core, head) = match kind {
            AgentKind::Mlp => {
                let fc2 = Dense::new(&mut params, "fc2", AGENT_HIDDEN, AGENT_HIDDEN, rng)?;
                (Core::Dense(fc2), Dense::new(&mut params, "fc3", AGENT_HIDDEN, outputs, rng)?)
            }
            AgentKind::Rnn => {
                let rnn = GruCell::new(&mut params, "rnn", AGENT_HIDDEN, AGENT_HIDDEN, rng)?;
                (Core::Gru(rnn), Dense::new(&mut params, "fc2", AGENT_HIDDEN, outputs, rng)?)
            }
        };
        Ok(Self { params, fc1, core, head })
    }

    pub fn kind(&self) -> AgentKind {
        match self.core {
            Core::Dense(_) => AgentKind::Mlp,
            Core::Gru(_) => AgentKind::Rnn,
        }
    }
    pub fn inputs(&self) -> usize {
        self.fc1.inputs()
    }
    pub fn outputs(&self) -> usize {
        self.head.outputs()
    }

    /// Width of the hidden state an agent carries between steps (0: none).
    pub fn hidden_width(&self) -> usize {
        match &self.core {
            Core::Dense(_) => 0,
            Core::Gru(gru) => gru.hidden(),
        }
    }

    /// The outputs for `x` (`[rows, inputs]`) from a zero hidden state: the MLP's forward
    /// pass, the RNN's first step of an episode.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        Ok(self.step(x, None)?.0)
    }

    /// One step of `rows` agents: `x` is `[rows, inputs]`, `hidden` their states
    /// `[rows, hidden_width]` (ignored by the MLP); returns the outputs `[rows, outputs]` and
    /// the new states (the RNN's; `None` for the MLP).
    pub fn step(&self, x: &Tensor, hidden: Option<&Tensor>) -> Result<(Tensor, Option<Tensor>)> {
        let h1 = self.fc1.forward_relu(x)?;
        match &self.core {
            Core::Dense(fc2) => Ok((self.head.forward(&fc2.forward_relu(&h1)?)?, None)),
            Core::Gru(gru) => {
                let zeros;
                let h = match hidden {
                    Some(h) => h,
                    None => {
                        zeros = Tensor::zeros((x.dims()[0], gru.hidden()), candle_core::DType::F32, &Device::Cpu)?;
                        &zeros
                    }
                };
                let gates = gru.gates()?;
                let next = gates.step(&gates.inputs(&h1)?, h)?;
                Ok((self.head.forward(&next)?, Some(next)))
            }
        }
    }

    /// The outputs of every agent row of `batch` (`[rows, outputs]`, in the batch's row
    /// order): [`Self::unroll`] of the batch's inputs and step rows.
    pub fn forward_batch(&self, batch: &EpisodeBatch) -> Result<Tensor> {
        self.unroll(&batch.inputs, &batch.step_rows)
    }

    /// The outputs of sequences laid out time-major (`[rows, outputs]`, in row order):
    /// `inputs` holds the rows of step 0, then of step 1, ..., `step_rows[t]` of them at step
    /// `t`, non-increasing, the sequences still running at `t` a prefix of those of `t - 1`
    /// (the longest sequences first). The RNN unrolls them from a zero state, one GRU step
    /// per `t` for every sequence; the MLP reads each row alone.
    pub fn unroll(&self, inputs: &Tensor, step_rows: &[usize]) -> Result<Tensor> {
        match &self.core {
            Core::Dense(fc2) => self.head.forward(&fc2.forward_relu(&self.fc1.forward_relu(inputs)?)?),
            Core::Gru(gru) => {
                // Each step slices the inputs (which carry no gradient) rather than a product
                // of all the rows: the backward pass of a slice of a tracked tensor writes a
                // zero tensor of the whole, once per step.
                let gates = gru.gates()?;
                let mut states = Vec::with_capacity(step_rows.len());
                let mut h = Tensor::zeros((step_rows[0], gru.hidden()), candle_core::DType::F32, &Device::Cpu)?;
                let mut start = 0;
                for &rows in step_rows {
                    let x = inputs.narrow(0, start, rows)?;
                    let gate_inputs = gates.inputs(&self.fc1.forward_relu(&x)?)?;
                    let alive = if h.dims()[0] == rows { h } else { h.narrow(0, 0, rows)? };
                    h = gates.step(&gate_inputs, &alive)?;
                    states.push(h.clone());
                    start += rows;
                }
                self.head.forward(&Tensor::cat(&states, 0)?)
            }
        }
    }

    /// The MLP's layer shapes as the kernel blob writes them.
    fn mlp_layers(&self, fc2: &Dense) -> Vec<(u16, u16)> {
        [&self.fc1, fc2, &self.head].iter().map(|l| (l.inputs() as u16, l.outputs() as u16)).collect()
    }

    /// Parameters in kernel blob order (a straight copy: candle's layout is the blob's).
    pub fn blob_params(&self) -> Result<Vec<f32>> {
        let mut out = Vec::with_capacity(self.params.scalar_count());
        self.fc1.append_blob_params(&mut out)?;
        match &self.core {
            Core::Dense(fc2) => fc2.append_blob_params(&mut out)?,
            Core::Gru(gru) => gru.append_blob_params(&mut out)?,
        }
        self.head.append_blob_params(&mut out)?;
        Ok(out)
    }

    /// The kernel weight blob of this network (what `turncoat play --victim-policy` loads).
    pub fn to_blob(&self) -> Result<Vec<u8>> {
        let mut out = vec![0u8; MAX_BLOB_BYTES];
        let params = self.blob_params()?;
        let len = match &self.core {
            Core::Dense(fc2) => {
                turncoat_kernel::nn::blob::encode_mlp(&self.mlp_layers(fc2), Activation::Relu, &params, &mut out)
            }
            Core::Gru(gru) => turncoat_kernel::nn::blob::encode_gru(
                self.inputs() as u16,
                gru.hidden() as u16,
                self.outputs() as u16,
                &params,
                &mut out,
            ),
        }?;
        out.truncate(len);
        Ok(out)
    }

    /// Sets every parameter from a kernel weight blob of the same network (kind and widths):
    /// the inverse of [`Self::to_blob`], so training can start from an exported policy. The
    /// blob's parameter order is this network's creation order (`fc1`, the core, the head;
    /// within a layer the weight before the bias, the GRU's `weight_ih`, `weight_hh`,
    /// `bias_ih`, `bias_hh`), which is the order [`Self::blob_params`] writes.
    pub fn load_blob(&self, blob: &[u8]) -> Result<()> {
        let theirs = turncoat_kernel::nn::blob::parse_blob(blob).map_err(|e| anyhow::anyhow!("{e}"))?;
        let ours_bytes = self.to_blob()?;
        let ours = turncoat_kernel::nn::blob::parse_blob(&ours_bytes).map_err(|e| anyhow::anyhow!("{e}"))?;
        if theirs.header().shape != ours.header().shape {
            bail!(
                "the policy blob holds {:?}, this {} network is {:?}",
                theirs.header().shape,
                self.kind().name(),
                ours.header().shape
            );
        }
        let mut values = theirs.params();
        for var in self.params.vars() {
            let chunk: Vec<f32> = values.by_ref().take(var.elem_count()).collect();
            var.set(&Tensor::from_vec(chunk, var.shape(), &Device::Cpu)?)?;
        }
        Ok(())
    }

    /// The MLP as the kernel runs it, on the heap (it is ~150 KiB inline).
    pub fn to_kernel_mlp(&self) -> Result<Box<turncoat_kernel::nn::mlp::AgentMlp>> {
        let Core::Dense(fc2) = &self.core else { bail!("the recurrent agent has no kernel MLP") };
        let net = turncoat_kernel::nn::mlp::AgentMlp::from_parts(
            &self.mlp_layers(fc2),
            Activation::Relu,
            &self.blob_params()?,
        )?;
        Ok(Box::new(net))
    }
}
