//! Shared fixtures of the criterion benches (benches live in `benches/benches/*.rs`).

use turncoat_kernel::blob::{encode_mlp, Activation};
use turncoat_kernel::capacity::{MAX_BLOB_BYTES, RND_EMBEDDING, RND_HIDDEN};
use turncoat_kernel::rnd::Rnd;
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::victim_policy::{victim_net_input, VictimPolicy};
use turncoat_kernel::Scenario;

/// An MLP blob with weights uniform in [-scale, scale) from `seed`.
pub fn random_blob(layers: &[(u16, u16)], seed: u64, scale: f32) -> Vec<u8> {
    let mut rng = KernelRng::new(seed, 11);
    let count: usize = layers.iter().map(|&(i, o)| (usize::from(i) + 1) * usize::from(o)).sum();
    let params: Vec<f32> = (0..count).map(|_| (rng.unit_f32() * 2.0 - 1.0) * scale).collect();
    let mut out = vec![0u8; MAX_BLOB_BYTES];
    let len = encode_mlp(layers, Activation::Relu, &params, &mut out).expect("bench blob");
    out.truncate(len);
    out
}

/// An EPyMARL-shaped victim network (obs + id -> 64 -> 64 -> actions) with random weights.
pub fn victim_policy(scenario: &Scenario, seed: u64) -> VictimPolicy {
    let input = victim_net_input(scenario) as u16;
    let blob = random_blob(&[(input, 64), (64, 64), (64, scenario.n_actions() as u16)], seed, 0.3);
    VictimPolicy::from_blob(&blob, scenario).expect("bench policy")
}

/// The paper's RND module (2V -> 128 -> 128 -> 64) with random target and predictor.
pub fn rnd_module(victims: usize, seed: u64) -> Rnd {
    let shape = [((2 * victims) as u16, RND_HIDDEN as u16), (128, 128), (128, RND_EMBEDDING as u16)];
    Rnd::from_blobs(&random_blob(&shape, seed, 0.5), &random_blob(&shape, seed + 1, 0.5), victims)
        .expect("bench rnd")
}
