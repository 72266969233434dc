//! The shared per-agent network (EPyMARL's agent with `use_rnn: False`): observation plus
//! agent-id one-hot -> 64 -> ReLU -> 64 -> ReLU -> one value per action.
//!
//! No GRU: the kernel's frozen victim policy is a plain MLP, and SMAC's marine maps are
//! learnt well without recurrence, so the trained network exports to the kernel blob as is.

use anyhow::Result;
use candle_core::Tensor;
use turncoat_kernel::blob::Activation;
use turncoat_kernel::capacity::MAX_BLOB_BYTES;
use turncoat_kernel::mlp::AgentMlp;
use turncoat_kernel::rng::KernelRng;

use super::params::{Dense, ParamSet};

/// Width of both hidden layers (EPyMARL's `hidden_dim`).
pub const AGENT_HIDDEN: usize = 64;

/// The agent MLP and its parameters.
#[derive(Clone, Debug)]
pub struct AgentNet {
    pub params: ParamSet,
    layers: [Dense; 3],
}

impl AgentNet {
    /// A freshly initialised network `inputs -> 64 -> 64 -> outputs`.
    pub fn new(inputs: usize, outputs: usize, rng: &mut KernelRng) -> Result<Self> {
        let mut params = ParamSet::new();
        let layers = [
            Dense::new(&mut params, "fc1", inputs, AGENT_HIDDEN, rng)?,
            Dense::new(&mut params, "fc2", AGENT_HIDDEN, AGENT_HIDDEN, rng)?,
            Dense::new(&mut params, "fc3", AGENT_HIDDEN, outputs, rng)?,
        ];
        Ok(Self { params, layers })
    }

    pub fn inputs(&self) -> usize {
        self.layers[0].inputs()
    }
    pub fn outputs(&self) -> usize {
        self.layers[2].outputs()
    }

    /// `x` is `[rows, inputs]`; returns `[rows, outputs]`.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let h = self.layers[0].forward(x)?.relu()?;
        let h = self.layers[1].forward(&h)?.relu()?;
        self.layers[2].forward(&h)
    }

    /// Layer shapes as the kernel blob writes them.
    pub fn blob_layers(&self) -> Vec<(u16, u16)> {
        self.layers.iter().map(|l| (l.inputs() as u16, l.outputs() as u16)).collect()
    }

    /// Parameters in kernel blob order (a straight copy: candle's layout is the blob's).
    pub fn blob_params(&self) -> Result<Vec<f32>> {
        let mut out = Vec::with_capacity(self.params.scalar_count());
        for layer in &self.layers {
            layer.append_blob_params(&mut out)?;
        }
        Ok(out)
    }

    /// The kernel weight blob of this network (what `turncoat play --victim-policy` loads).
    pub fn to_blob(&self) -> Result<Vec<u8>> {
        let mut out = vec![0u8; MAX_BLOB_BYTES];
        let len =
            turncoat_kernel::blob::encode_mlp(&self.blob_layers(), Activation::Relu, &self.blob_params()?, &mut out)
                .map_err(anyhow::Error::msg)?;
        out.truncate(len);
        Ok(out)
    }

    /// The same network as the kernel runs it, on the heap (it is ~150 KiB inline).
    pub fn to_kernel(&self) -> Result<Box<AgentMlp>> {
        let params = self.blob_params()?;
        let layers = self.blob_layers();
        let net = AgentMlp::from_parts(&layers, Activation::Relu, &params).map_err(anyhow::Error::msg)?;
        Ok(Box::new(net))
    }
}
