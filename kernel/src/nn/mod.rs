//! Inference-only networks: the MLPs and the recurrent agent that the host trains and hands
//! over as weight blobs, run in the kernel allocation-free and bit-identically on every
//! target.
//!
//! [`blob`] is the wire format, [`mlp`] the MLP type, [`gru`] EPyMARL's recurrent agent
//! (fc1, GRU cell, fc2), `forward` the tuned layer code both run on (internal) and
//! [`select`] the masked action choice that reads a network's outputs.

pub mod blob;
mod forward;
pub mod gru;
pub mod mlp;
pub mod select;
