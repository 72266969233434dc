//! Fixed networks for the C ABI tests: weight blobs with deterministic pseudo-random
//! weights, encoded by the kernel's own encoder.

#![allow(dead_code)]

use turncoat_kernel::blob::{encode_mlp, Activation};
use turncoat_kernel::capacity::{MAX_BLOB_BYTES, RND_EMBEDDING, RND_HIDDEN};
use turncoat_kernel::victim_policy::victim_net_input;
use turncoat_kernel::Scenario;

/// `n` weights in `[-scale, scale]` from an integer hash of `(salt, index)`.
pub fn fixed_params(n: usize, salt: u32, scale: f32) -> Vec<f32> {
    (0..n as u32)
        .map(|i| {
            let mut x = i.wrapping_mul(0x9E37_79B9) ^ salt.wrapping_mul(0x85EB_CA6B);
            x ^= x >> 15;
            x = x.wrapping_mul(0x2C1B_3C6D);
            x ^= x >> 12;
            ((x % 2001) as f32 / 1000.0 - 1.0) * scale
        })
        .collect()
}

/// The blob of a ReLU MLP with `layers` and fixed weights.
pub fn mlp_blob(layers: &[(u16, u16)], salt: u32, scale: f32) -> Vec<u8> {
    let n: usize = layers
        .iter()
        .map(|&(i, o)| usize::from(i) * usize::from(o) + usize::from(o))
        .sum();
    let params = fixed_params(n, salt, scale);
    let mut out = vec![0u8; MAX_BLOB_BYTES];
    let len = encode_mlp(layers, Activation::Relu, &params, &mut out).expect("fixed blob encodes");
    out.truncate(len);
    out
}

/// An EPyMARL-shaped victim network for `scenario` (obs + id -> 64 -> 64 -> n_actions)
/// whose output biases favour attacking, then moving east: the victims advance and fight,
/// so episodes end in a terminal state rather than by truncation.
pub fn victim_blob(scenario: &Scenario) -> Vec<u8> {
    let inputs = victim_net_input(scenario) as u16;
    let n_actions = scenario.n_actions();
    let layers = [(inputs, 64), (64, 64), (64, n_actions as u16)];
    let n: usize = layers
        .iter()
        .map(|&(i, o)| usize::from(i) * usize::from(o) + usize::from(o))
        .sum();
    let mut params = fixed_params(n, 1, 0.3);
    let biases = n - n_actions;
    params[biases + 4] = 5.0; // move east, towards the enemies
    for attack in 6..n_actions {
        params[biases + attack] = 10.0;
    }
    let mut out = vec![0u8; MAX_BLOB_BYTES];
    let len =
        encode_mlp(&layers, Activation::Relu, &params, &mut out).expect("victim blob encodes");
    out.truncate(len);
    out
}

/// RND target and predictor for `victims` victims (2V -> 128 -> 128 -> 64).
pub fn rnd_blobs(victims: usize) -> (Vec<u8>, Vec<u8>) {
    let h = RND_HIDDEN as u16;
    let layers = [((2 * victims) as u16, h), (h, h), (h, RND_EMBEDDING as u16)];
    (mlp_blob(&layers, 2, 0.2), mlp_blob(&layers, 3, 0.2))
}
