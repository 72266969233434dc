//! One RND network in candle: `2V -> 128 -> ReLU -> 128 -> ReLU -> 64`, the kernel's
//! `RndMlp` shape, exported to the kernel's MLP blob.

use anyhow::Result;
use candle_core::Tensor;
use turncoat_kernel::blob::Activation;
use turncoat_kernel::capacity::{MAX_BLOB_BYTES, RND_EMBEDDING};
use turncoat_kernel::rng::KernelRng;

use crate::train::params::{Dense, ParamSet};

/// Width of both hidden layers.
pub const RND_HIDDEN: usize = 128;

/// A target or predictor network.
#[derive(Clone, Debug)]
pub struct RndNet {
    pub params: ParamSet,
    layers: [Dense; 3],
}

impl RndNet {
    /// A network for `victims` victims with torch's default initialisation drawn from `rng`.
    pub fn new(victims: usize, rng: &mut KernelRng) -> Result<Self> {
        let mut params = ParamSet::new();
        let layers = [
            Dense::new(&mut params, "fc1", 2 * victims, RND_HIDDEN, rng)?,
            Dense::new(&mut params, "fc2", RND_HIDDEN, RND_HIDDEN, rng)?,
            Dense::new(&mut params, "fc3", RND_HIDDEN, RND_EMBEDDING, rng)?,
        ];
        Ok(Self { params, layers })
    }

    pub fn inputs(&self) -> usize {
        self.layers[0].inputs()
    }

    /// `x` `[rows, 2V]` -> `[rows, 64]`.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let h = self.layers[0].forward(x)?.relu()?;
        let h = self.layers[1].forward(&h)?.relu()?;
        self.layers[2].forward(&h)
    }

    /// The kernel's blob of this network.
    pub fn to_blob(&self) -> Result<Vec<u8>> {
        let shapes: Vec<(u16, u16)> = self.layers.iter().map(|l| (l.inputs() as u16, l.outputs() as u16)).collect();
        let mut params = Vec::with_capacity(self.params.scalar_count());
        for layer in &self.layers {
            layer.append_blob_params(&mut params)?;
        }
        let mut out = vec![0u8; MAX_BLOB_BYTES];
        let len = turncoat_kernel::blob::encode_mlp(&shapes, Activation::Relu, &params, &mut out)
            .map_err(anyhow::Error::msg)?;
        out.truncate(len);
        Ok(out)
    }
}
