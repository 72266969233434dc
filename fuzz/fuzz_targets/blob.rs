//! Weight-blob parse and forward: any bytes are refused with an error, or load as a victim
//! policy (MLP or GRU) whose greedy actions are available ones, or as an RND predictor whose
//! potential is finite and non-negative (or a typed error).
#![no_main]

use libfuzzer_sys::fuzz_target;
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::tmdp::policy::{AgentMemory, AgentPolicy};
use turncoat_kernel::tmdp::rnd::{Rnd, VictimPosition};
use turncoat_kernel::{Scenario, Team, World};

fuzz_target!(|data: &[u8]| {
    for map in ["6m", "8m"] {
        let scenario = Scenario::from_map(map, 0).unwrap();
        if let Ok(policy) = AgentPolicy::from_blob(data, &scenario, Team::Victims) {
            let world = World::new(scenario, 1);
            let mut memory = AgentMemory::new();
            let mut actions = [0u8; 8];
            let actions = &mut actions[..scenario.victims()];
            for _ in 0..2 {
                if policy.act(&world, Team::Victims, &mut KernelRng::new(0, 0), &mut memory, actions).is_ok() {
                    for (v, &a) in actions.iter().enumerate() {
                        assert!(world.is_available(v, a));
                    }
                }
            }
        }
    }
    // As the predictor of a one-victim RND module whose target is the same bytes.
    if let Ok(rnd) = Rnd::from_blobs(data, data, 1) {
        for (x, y) in [(8.0, 16.0), (31.0, 23.9), (0.0, 8.0)] {
            if let Ok(phi) = rnd.potential_at(&[VictimPosition { x, y, alive: true }]) {
                assert!(phi.is_finite() && phi >= 0.0);
            }
        }
    }
});
