//! A hand-wired victim network, for tests and demos of `--victim-policy` before any victim
//! is trained: it advances east and attacks the lowest-index enemy in range.
//!
//! It has EPyMARL's agent shape (obs + agent id -> 64 -> 64 -> n_actions, ReLU), and the
//! decision really flows through the hidden layers (it is not a bias-only network), so the
//! kernel's forward pass is exercised. Hidden unit `i < E` copies enemy `i`'s "attackable"
//! feature, hidden unit `E` is a constant 1; the outputs are
//! `Q(attack i) = (10 - i/8) * attackable_i`, `Q(move east) = 1`, `Q(stop) = 0.5`, so the
//! masked argmax attacks the lowest available index, else walks east, else stops.

use turncoat_kernel::blob::{encode_mlp, Activation};
use turncoat_kernel::capacity::{ENEMY_OBS_FEATURES, MAX_BLOB_BYTES, MOVE_OBS_FEATURES, N_NON_ATTACK_ACTIONS};
use turncoat_kernel::victim_policy::victim_net_input;
use turncoat_kernel::{Action, Direction, Scenario};

/// Width of the two hidden layers (EPyMARL's default).
const HIDDEN: usize = 64;

/// The blob of the attack-lowest-index victim network for `scenario`.
pub fn attack_lowest_victim_blob(scenario: &Scenario) -> Vec<u8> {
    let inputs = victim_net_input(scenario);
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
            None if row == east && col == constant => 1.0,
            _ => 0.0,
        },
        &|row| if row == stop { 0.5 } else { 0.0 },
    );

    let shapes = layers.map(|(i, o)| (i as u16, o as u16));
    let mut out = vec![0u8; MAX_BLOB_BYTES];
    // The shapes follow from a checked scenario and fit the kernel's capacities.
    let len = encode_mlp(&shapes, Activation::Relu, &params, &mut out).expect("the fixture network is valid");
    out.truncate(len);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use turncoat_kernel::rng::KernelRng;
    use turncoat_kernel::victim_policy::VictimPolicy;
    use turncoat_kernel::World;

    /// At the start nothing is in range, so every victim walks east.
    #[test]
    fn loads_and_advances_east() {
        for (map, traitors) in [("6m", 0), ("8m", 3)] {
            let scenario = Scenario::from_map(map, traitors).unwrap();
            let policy = VictimPolicy::from_blob(&attack_lowest_victim_blob(&scenario), &scenario).unwrap();
            let world = World::new(scenario, 1);
            let mut actions = vec![0; scenario.victims()];
            policy.act(&world, &mut KernelRng::new(0, 0), &mut actions).unwrap();
            assert!(actions.iter().all(|&a| a == Action::Move(Direction::East).index()), "{actions:?}");
        }
    }
}
