//! Inference-only networks: the MLPs that the host trains and hands over as weight blobs,
//! run in the kernel allocation-free and bit-identically on every target.

pub mod blob;
pub mod mlp;
