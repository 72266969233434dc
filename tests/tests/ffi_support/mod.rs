//! Fixed networks for the C ABI tests: weight blobs with deterministic pseudo-random
//! weights, encoded by the kernel's own encoder.

#![allow(dead_code)]

use turncoat_host::fixture::{
    gru_blob, mlp_blob, param_count, random_params, random_rnd_blobs, recurrent_victim_shape, victim_layers,
};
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

/// EPyMARL's recurrent victim for `scenario` (obs + id -> fc1 64 -> GRU 64 -> n_actions),
/// a GRU blob of format version 2, whose fc2 biases favour attacking, then moving east, as
/// [`victim_blob`]'s do.
pub fn gru_victim_blob(scenario: &Scenario) -> Vec<u8> {
    let shape = recurrent_victim_shape(scenario);
    let n = shape.param_count() as usize;
    let mut params = random_params(n, 1, 0.3);
    let biases = n - usize::from(shape.outputs);
    params[biases + 4] = 5.0;
    for attack in 6..usize::from(shape.outputs) {
        params[biases + attack] = 10.0;
    }
    gru_blob(shape.inputs, shape.hidden, shape.outputs, &params)
}

/// RND target and predictor for `victims` victims (2V -> 128 -> 128 -> 64).
pub fn rnd_blobs(victims: usize) -> (Vec<u8>, Vec<u8>) {
    random_rnd_blobs(victims, 2, 0.2)
}
