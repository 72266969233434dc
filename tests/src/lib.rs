//! Integration tests live in tests/tests/*.rs; what several of them share lives here.

use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::sim::heuristic::random_action;
use turncoat_kernel::tmdp::traitor_env::{TraitorEnv, TraitorStep};

/// Plays `env` to the end of its episode with uniformly random valid traitor actions drawn
/// from `KernelRng::new(seed, 7)`; returns every step.
pub fn random_traitor_episode(env: &mut TraitorEnv, seed: u64) -> Vec<TraitorStep> {
    let mut rng = KernelRng::new(seed, 7);
    let victims = env.scenario().victims();
    let mut steps = Vec::new();
    while !env.world().outcome().is_done() {
        let actions: Vec<u8> =
            (0..env.scenario().traitors()).map(|k| random_action(env.world(), victims + k, &mut rng)).collect();
        steps.push(env.step(&actions).expect("random valid actions"));
    }
    steps
}
