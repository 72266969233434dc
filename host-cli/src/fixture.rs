//! Fixed networks for tests, benches and demos, encoded by the kernel's own blob encoder:
//! seeded random weights of any shape (the one generator every test and bench shares), and a
//! hand-wired victim network for `--victim-policy` before any victim is trained: it advances
//! east and attacks the lowest-index enemy in range.
//!
//! It has EPyMARL's agent shape (obs + agent id -> 64 -> 64 -> n_actions, ReLU), and the
//! decision really flows through the hidden layers (it is not a bias-only network), so the
//! kernel's forward pass is exercised. Hidden unit `i < E` copies enemy `i`'s "attackable"
//! feature, hidden unit `E` is a constant 1; the outputs are
//! `Q(attack i) = (10 - i/8) * attackable_i`, `Q(move east) = 1`, `Q(stop) = 0.5`, so the
//! masked argmax attacks the lowest available index, else walks east, else stops.

use turncoat_kernel::capacity::{
    ENEMY_OBS_FEATURES, MAX_BLOB_BYTES, MOVE_OBS_FEATURES, N_NON_ATTACK_ACTIONS, RND_EMBEDDING, RND_HIDDEN,
};
use turncoat_kernel::nn::blob::{encode_gru, encode_mlp, validate_layers, Activation, GruShape};
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::tmdp::policy::agent_net_input;
use turncoat_kernel::{Action, Direction, Scenario, Team};

/// Width of the two hidden layers (EPyMARL's default).
const HIDDEN: usize = 64;

/// Generator stream of fixture weights.
const WEIGHT_STREAM: u64 = 11;

/// How many parameters (weights and biases) `layers` need; panics on shapes the kernel refuses.
pub fn param_count(layers: &[(u16, u16)]) -> usize {
    validate_layers(layers).expect("fixture layer shapes are valid") as usize
}

/// `count` values uniform in `[-scale, scale)` from `seed`.
pub fn random_params(count: usize, seed: u64, scale: f32) -> Vec<f32> {
    let mut rng = KernelRng::new(seed, WEIGHT_STREAM);
    (0..count).map(|_| (rng.unit_f32() * 2.0 - 1.0) * scale).collect()
}

/// The blob of a ReLU MLP with `layers` and `params` (blob order).
pub fn mlp_blob(layers: &[(u16, u16)], params: &[f32]) -> Vec<u8> {
    let mut out = vec![0u8; MAX_BLOB_BYTES];
    let len = encode_mlp(layers, Activation::Relu, params, &mut out).expect("fixture networks are valid");
    out.truncate(len);
    out
}

/// The blob of a ReLU MLP with `layers` and random weights in `[-scale, scale)` from `seed`.
pub fn random_mlp_blob(layers: &[(u16, u16)], seed: u64, scale: f32) -> Vec<u8> {
    mlp_blob(layers, &random_params(param_count(layers), seed, scale))
}

/// EPyMARL's victim agent shape for `scenario`: obs + agent id -> 64 -> 64 -> n_actions.
pub fn victim_layers(scenario: &Scenario) -> [(u16, u16); 3] {
    let hidden = HIDDEN as u16;
    [(agent_net_input(scenario, Team::Victims) as u16, hidden), (hidden, hidden), (hidden, scenario.n_actions() as u16)]
}

/// A victim network for `scenario` with random weights from `seed` (it tends to wander, so
/// its episodes often truncate).
pub fn random_victim_blob(scenario: &Scenario, seed: u64) -> Vec<u8> {
    random_mlp_blob(&victim_layers(scenario), seed, 0.3)
}

/// The blob of a recurrent agent (`inputs -> fc1 hidden -> GRU hidden -> outputs`) with
/// `params` in blob order (PyTorch's state-dict order, see `turncoat_kernel::nn::blob`).
pub fn gru_blob(inputs: u16, hidden: u16, outputs: u16, params: &[f32]) -> Vec<u8> {
    let mut out = vec![0u8; MAX_BLOB_BYTES];
    let len = encode_gru(inputs, hidden, outputs, params, &mut out).expect("fixture networks are valid");
    out.truncate(len);
    out
}

/// EPyMARL's recurrent victim shape for `scenario`: obs + agent id -> fc1 64 -> GRU 64 ->
/// n_actions.
pub fn recurrent_victim_shape(scenario: &Scenario) -> GruShape {
    GruShape {
        inputs: agent_net_input(scenario, Team::Victims) as u16,
        hidden: HIDDEN as u16,
        outputs: scenario.n_actions() as u16,
    }
}

/// A recurrent victim network for `scenario` with random weights in `[-scale, scale)` from
/// `seed`.
pub fn random_gru_victim_blob(scenario: &Scenario, seed: u64, scale: f32) -> Vec<u8> {
    let shape = recurrent_victim_shape(scenario);
    let params = random_params(shape.param_count() as usize, seed, scale);
    gru_blob(shape.inputs, shape.hidden, shape.outputs, &params)
}

/// The paper's RND shape for `victims` victims: 2V -> 128 -> 128 -> 64.
pub fn rnd_layers(victims: usize) -> [(u16, u16); 3] {
    let hidden = RND_HIDDEN as u16;
    [((2 * victims) as u16, hidden), (hidden, hidden), (hidden, RND_EMBEDDING as u16)]
}

/// RND target and predictor blobs for `victims` victims, drawn from `seed` and `seed + 1`.
pub fn random_rnd_blobs(victims: usize, seed: u64, scale: f32) -> (Vec<u8>, Vec<u8>) {
    let layers = rnd_layers(victims);
    (random_mlp_blob(&layers, seed, scale), random_mlp_blob(&layers, seed + 1, scale))
}

/// The blob of the attack-lowest-index victim network for `scenario`.
pub fn attack_lowest_victim_blob(scenario: &Scenario) -> Vec<u8> {
    hand_wired_victim_blob(scenario, true)
}

/// The same network without the walk: victims hold their spawn and fire at the
/// lowest-index enemy in range (so the fight comes to them, and to whoever stands there).
pub fn hold_and_fire_victim_blob(scenario: &Scenario) -> Vec<u8> {
    hand_wired_victim_blob(scenario, false)
}

fn hand_wired_victim_blob(scenario: &Scenario, advance: bool) -> Vec<u8> {
    let inputs = agent_net_input(scenario, Team::Victims);
    let enemies = scenario.enemies();
    let actions = scenario.n_actions();
    let constant = enemies; // the hidden unit that is always 1
    let layers = [(inputs, HIDDEN), (HIDDEN, HIDDEN), (HIDDEN, actions)];

    let mut params = Vec::new();
    let mut layer = |rows: usize, cols: usize, weight: &dyn Fn(usize, usize) -> f32, bias: &dyn Fn(usize) -> f32| {
        for row in 0..rows {
            params.extend((0..cols).map(|col| weight(row, col)));
        }
        params.extend((0..rows).map(bias));
    };
    // Layer 1: hidden i <- "enemy i attackable" (the first of its five features).
    layer(
        HIDDEN,
        inputs,
        &|row, col| f32::from(u8::from(row < enemies && col == MOVE_OBS_FEATURES + ENEMY_OBS_FEATURES * row)),
        &|row| f32::from(u8::from(row == constant)),
    );
    // Layer 2: identity on the units in use.
    layer(HIDDEN, HIDDEN, &|row, col| f32::from(u8::from(row == col && row <= constant)), &|_| 0.0);
    // Layer 3: the action values.
    let east = usize::from(Action::Move(Direction::East).index());
    let stop = usize::from(Action::Stop.index());
    layer(
        actions,
        HIDDEN,
        &|row, col| match row.checked_sub(N_NON_ATTACK_ACTIONS) {
            Some(enemy) if col == enemy => 10.0 - enemy as f32 / 8.0,
            None if advance && row == east && col == constant => 1.0,
            _ => 0.0,
        },
        &|row| if row == stop { 0.5 } else { 0.0 },
    );

    // The shapes follow from a checked scenario and fit the kernel's capacities.
    mlp_blob(&layers.map(|(i, o)| (i as u16, o as u16)), &params)
}

#[cfg(test)]
mod tests {
    use super::*;
    use turncoat_kernel::rng::KernelRng;
    use turncoat_kernel::tmdp::policy::{AgentMemory, AgentPolicy};
    use turncoat_kernel::World;

    /// At the start nothing is in range, so every victim walks east.
    #[test]
    fn loads_and_advances_east() {
        for (map, traitors) in [("6m", 0), ("8m", 3)] {
            let scenario = Scenario::from_map(map, traitors).unwrap();
            let policy =
                AgentPolicy::from_blob(&attack_lowest_victim_blob(&scenario), &scenario, Team::Victims).unwrap();
            let world = World::new(scenario, 1);
            let mut actions = vec![0; scenario.victims()];
            policy
                .act(&world, Team::Victims, &mut KernelRng::new(0, 0), &mut AgentMemory::new(), &mut actions)
                .unwrap();
            assert!(actions.iter().all(|&a| a == Action::Move(Direction::East).index()), "{actions:?}");
        }
    }

    /// Nothing is in range at the start, so every hold-and-fire victim stops.
    #[test]
    fn hold_and_fire_stays_put() {
        let scenario = Scenario::from_map("6m", 2).unwrap();
        let policy = AgentPolicy::from_blob(&hold_and_fire_victim_blob(&scenario), &scenario, Team::Victims).unwrap();
        let world = World::new(scenario, 1);
        let mut actions = vec![0; scenario.victims()];
        policy.act(&world, Team::Victims, &mut KernelRng::new(0, 0), &mut AgentMemory::new(), &mut actions).unwrap();
        assert!(actions.iter().all(|&a| a == Action::Stop.index()), "{actions:?}");
    }
}
