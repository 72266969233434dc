//! Env step latency: one step with random valid actions, then every agent's observation, the
//! global state and every mask (what a learner reads each step). Episodes reset when done.
//!
//! The random actions are drawn as a learner draws them: uniformly over the masks of the
//! previous step (`heuristic::random_from_mask`, the same `KernelRng` draw and the same action
//! as `random_action` would give), so the bench does not compute availability twice.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use turncoat_kernel::heuristic::{random_action, random_from_mask};
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::{Scenario, Team, World};

fn bench_scenario(c: &mut Criterion, name: &str, scenario: Scenario) {
    let agents = scenario.allies();
    let mut world = World::new(scenario, 0);
    let mut rng = KernelRng::new(1, 2);
    let mut obs = vec![0.0f32; scenario.obs_size(Team::Allies) * agents];
    let mut state = vec![0.0f32; scenario.state_size(Team::Allies)];
    let mut masks = vec![false; scenario.n_actions() * agents];
    let mut actions = vec![0u8; agents];
    let mut episode = 0;
    let n_actions = scenario.n_actions();
    world.avail_masks(Team::Allies, &mut masks).expect("sized");
    c.bench_function(&format!("env_step/{name}"), |b| {
        b.iter(|| {
            if world.outcome().is_done() {
                episode += 1;
                world.reset(episode);
                world.avail_masks(Team::Allies, &mut masks).expect("sized");
            }
            for (slot, mask) in actions.iter_mut().zip(masks.chunks_exact(n_actions)) {
                *slot = random_from_mask(mask, &mut rng);
            }
            let report = world.step(black_box(&actions)).expect("valid actions");
            world.observations(Team::Allies, &mut obs).expect("sized");
            world.state(Team::Allies, &mut state).expect("sized");
            world.avail_masks(Team::Allies, &mut masks).expect("sized");
            black_box((report, &obs, &state, &masks));
        })
    });
    // The world step alone (same random actions), to separate simulation from encoding.
    c.bench_function(&format!("world_step_only/{name}"), |b| {
        b.iter(|| {
            if world.outcome().is_done() {
                episode += 1;
                world.reset(episode);
            }
            for (ally, slot) in actions.iter_mut().enumerate() {
                *slot = random_action(&world, ally, &mut rng);
            }
            black_box(world.step(black_box(&actions)).expect("valid actions"));
        })
    });
}

fn env_step(c: &mut Criterion) {
    bench_scenario(c, "6m", Scenario::from_map("6m", 0).unwrap());
    bench_scenario(c, "8m", Scenario::from_map("8m", 0).unwrap());
    bench_scenario(c, "(8+2)m", Scenario::from_map("8m", 2).unwrap());
}

criterion_group!(benches, env_step);
criterion_main!(benches);
