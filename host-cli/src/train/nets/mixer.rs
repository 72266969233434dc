//! Value-decomposition mixers: VDN's sum and QMIX's monotonic hypernetwork mixer.
//!
//! QMIX follows EPyMARL's `QMixer` with `hypernet_layers: 2`: the state feeds hypernetworks
//! whose absolute outputs are the mixing weights, so `dQ_tot/dQ_i >= 0` for every input;
//! the hidden layer is ELU and a state-value head adds a state-dependent bias. The per-agent
//! products are broadcast multiplies and sums rather than batched `[1 x n] x [n x e]`
//! matmuls, which on candle's CPU backend dispatch one tiny gemm per row.

use anyhow::Result;
use candle_core::{Tensor, D};
use turncoat_kernel::rng::KernelRng;

use super::params::{Dense, ParamSet};

/// Width of QMIX's mixing layer (`mixing_embed_dim`).
pub const MIXING_EMBED: usize = 32;
/// Width of the hypernetworks' hidden layer (`hypernet_embed`).
pub const HYPERNET_EMBED: usize = 64;

/// Which mixer a value-decomposition learner uses.
#[derive(Clone, Debug)]
pub enum Mixer {
    /// `Q_tot = sum_i Q_i`.
    Vdn,
    Qmix(QMixer),
}

impl Mixer {
    /// `agent_qs` `[rows, agents]`, `states` `[rows, state]` -> `Q_tot` `[rows]`.
    pub fn forward(&self, agent_qs: &Tensor, states: &Tensor) -> Result<Tensor> {
        match self {
            Self::Vdn => Ok(agent_qs.sum(D::Minus1)?),
            Self::Qmix(mixer) => mixer.forward(agent_qs, states),
        }
    }

    /// The mixer's parameters (none for VDN).
    pub fn params(&self) -> Option<&ParamSet> {
        match self {
            Self::Vdn => None,
            Self::Qmix(mixer) => Some(&mixer.params),
        }
    }
}

/// QMIX's mixing network for `agents` agents and a global state of `state` values.
#[derive(Clone, Debug)]
pub struct QMixer {
    pub params: ParamSet,
    agents: usize,
    hyper_w1: [Dense; 2],
    hyper_b1: Dense,
    hyper_w_final: [Dense; 2],
    value: [Dense; 2],
}

impl QMixer {
    pub fn new(agents: usize, state: usize, rng: &mut KernelRng) -> Result<Self> {
        let mut p = ParamSet::new();
        let hyper_w1 = [
            Dense::new(&mut p, "hyper_w1.0", state, HYPERNET_EMBED, rng)?,
            Dense::new(&mut p, "hyper_w1.1", HYPERNET_EMBED, MIXING_EMBED * agents, rng)?,
        ];
        let hyper_b1 = Dense::new(&mut p, "hyper_b1", state, MIXING_EMBED, rng)?;
        let hyper_w_final = [
            Dense::new(&mut p, "hyper_w_final.0", state, HYPERNET_EMBED, rng)?,
            Dense::new(&mut p, "hyper_w_final.1", HYPERNET_EMBED, MIXING_EMBED, rng)?,
        ];
        let value = [
            Dense::new(&mut p, "value.0", state, MIXING_EMBED, rng)?,
            Dense::new(&mut p, "value.1", MIXING_EMBED, 1, rng)?,
        ];
        Ok(Self { params: p, agents, hyper_w1, hyper_b1, hyper_w_final, value })
    }

    pub fn forward(&self, agent_qs: &Tensor, states: &Tensor) -> Result<Tensor> {
        let rows = agent_qs.dims()[0];
        let two_layer = |net: &[Dense; 2]| -> Result<Tensor> { net[1].forward(&net[0].forward_relu(states)?) };
        let w1 = two_layer(&self.hyper_w1)?.abs()?.reshape((rows, self.agents, MIXING_EMBED))?;
        let b1 = self.hyper_b1.forward(states)?;
        let mixed = agent_qs.unsqueeze(2)?.broadcast_mul(&w1)?.sum(1)?;
        let hidden = (mixed + b1)?.elu(1.0)?;
        let w_final = two_layer(&self.hyper_w_final)?.abs()?;
        let v = two_layer(&self.value)?.squeeze(1)?;
        Ok(((hidden * w_final)?.sum(1)? + v)?)
    }
}
