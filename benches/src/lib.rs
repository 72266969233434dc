//! Shared fixtures of the criterion benches (benches live in `benches/benches/*.rs`): kernel
//! objects built from the host's seeded fixture networks, and the env-step loop.

#[cfg(feature = "collision-tape")]
pub mod collision_tape;
mod random_play;

pub use random_play::RandomPlay;

use turncoat_host::fixture::{random_gru_victim_blob, random_rnd_blobs, random_victim_blob};
use turncoat_kernel::tmdp::policy::AgentPolicy;
use turncoat_kernel::tmdp::rnd::Rnd;
use turncoat_kernel::{Scenario, Team};

/// An EPyMARL-shaped victim network (obs + id -> 64 -> 64 -> actions) with random weights.
pub fn victim_policy(scenario: &Scenario, seed: u64) -> AgentPolicy {
    AgentPolicy::from_blob(&random_victim_blob(scenario, seed), scenario, Team::Victims).expect("bench policy")
}

/// EPyMARL's recurrent victim (obs + id -> fc1 64 -> GRU 64 -> actions) with random weights.
pub fn recurrent_victim_policy(scenario: &Scenario, seed: u64) -> AgentPolicy {
    AgentPolicy::from_blob(&random_gru_victim_blob(scenario, seed, 0.3), scenario, Team::Victims).expect("bench policy")
}

/// The paper's RND module (2V -> 128 -> 128 -> 64) with random target and predictor.
pub fn rnd_module(victims: usize, seed: u64) -> Rnd {
    let (target, predictor) = random_rnd_blobs(victims, seed, 0.5);
    Rnd::from_blobs(&target, &predictor, victims).expect("bench rnd")
}
