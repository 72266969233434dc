//! One RND network in candle: `2V -> H -> ReLU -> H -> ReLU -> 64` (H = 128 in the paper's
//! recipe, 124 in the released code's), the kernel's `RndMlp` shape, exported to the kernel's
//! MLP blob.

use anyhow::Result;
use candle_core::Tensor;
use turncoat_kernel::capacity::{MAX_BLOB_BYTES, RND_EMBEDDING};
use turncoat_kernel::nn::blob::Activation;
use turncoat_kernel::rng::KernelRng;

use crate::train::params::{Dense, ParamSet};

/// A target or predictor network.
#[derive(Clone, Debug)]
pub struct RndNet {
    pub params: ParamSet,
    layers: [Dense; 3],
}

impl RndNet {
    /// A network for `victims` victims, hidden layers `hidden` wide, with torch's default
    /// initialisation drawn from `rng`.
    pub fn new(victims: usize, hidden: usize, rng: &mut KernelRng) -> Result<Self> {
        let mut params = ParamSet::new();
        let layers = [
            Dense::new(&mut params, "fc1", 2 * victims, hidden, rng)?,
            Dense::new(&mut params, "fc2", hidden, hidden, rng)?,
            Dense::new(&mut params, "fc3", hidden, RND_EMBEDDING, rng)?,
        ];
        Ok(Self { params, layers })
    }

    pub fn inputs(&self) -> usize {
        self.layers[0].inputs()
    }

    /// Width of the hidden layers.
    pub fn hidden(&self) -> usize {
        self.layers[0].outputs()
    }

    /// `x` `[rows, 2V]` -> `[rows, 64]`.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let h = self.layers[0].forward_relu(x)?;
        let h = self.layers[1].forward_relu(&h)?;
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
        let len = turncoat_kernel::nn::blob::encode_mlp(&shapes, Activation::Relu, &params, &mut out)?;
        out.truncate(len);
        Ok(out)
    }
}
