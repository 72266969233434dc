//! Inference-only networks: the MLPs that the host trains and hands over as weight blobs,
//! run in the kernel allocation-free and bit-identically on every target.
//!
//! [`blob`] is the wire format, [`mlp`] the network type, `forward` the tuned forward pass
//! (internal) and [`select`] the masked action choice that reads a network's outputs.

pub mod blob;
mod forward;
pub mod mlp;
pub mod select;
