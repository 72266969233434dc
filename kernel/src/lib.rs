#![no_std]
#![forbid(unsafe_code)]
pub mod capacity;
pub mod rng;
pub mod blob;
pub mod mlp;
pub mod rnd;
pub mod shaping;
