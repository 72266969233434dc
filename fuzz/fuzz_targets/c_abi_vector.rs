//! The vector ABI under random use (see `c_abi_vector_body.rs`, which the stable driver
//! `fuzz/examples/vector_smoke.rs` runs too).
#![no_main]

use libfuzzer_sys::fuzz_target;

#[path = "c_abi_vector_body.rs"]
mod body;

fuzz_target!(|data: &[u8]| body::run(data));
