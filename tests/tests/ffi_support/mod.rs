//! Fixed networks for the C ABI tests: weight blobs with deterministic pseudo-random
//! weights, encoded by the kernel's own encoder.

#![allow(dead_code)]

use turncoat_host::fixture::{mlp_blob, param_count, random_params, random_rnd_blobs, victim_layers};
use turncoat_kernel::Scenario;

/// An EPyMARL-shaped victim network for `scenario` (obs + id -> 64 -> 64 -> n_actions)
/// whose output biases favour attacking, then moving east: the victims advance and fight,
/// so episodes end in a terminal state rather than by truncation.
pub fn victim_blob(scenario: &Scenario) -> Vec<u8> {
    let n_actions = scenario.n_actions();
    let layers = victim_layers(scenario);
    let n = param_count(&layers);
    let mut params = random_params(n, 1, 0.3);
    let biases = n - n_actions;
    params[biases + 4] = 5.0; // move east, towards the enemies
    for attack in 6..n_actions {
        params[biases + attack] = 10.0;
    }
    mlp_blob(&layers, &params)
}

/// RND target and predictor for `victims` victims (2V -> 128 -> 128 -> 64).
pub fn rnd_blobs(victims: usize) -> (Vec<u8>, Vec<u8>) {
    random_rnd_blobs(victims, 2, 0.2)
}
