//! Env step latency: one step with random valid actions, then every agent's observation, the
//! global state and every mask (what a learner reads each step). Episodes reset when done.
//! The loop is `turncoat_benches::RandomPlay`, which the profiling examples share.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use turncoat_benches::RandomPlay;
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::sim::heuristic::random_action;
use turncoat_kernel::{Scenario, World};

fn bench_scenario(c: &mut Criterion, name: &str, scenario: Scenario) {
    let mut play = RandomPlay::new(scenario);
    c.bench_function(&format!("env_step/{name}"), |b| b.iter(|| black_box(play.step())));
    // The world step alone (random valid actions), to separate simulation from encoding.
    let mut world = World::new(scenario, 0);
    let mut rng = KernelRng::new(1, 2);
    let mut actions = vec![0u8; scenario.allies()];
    let mut episode = 0;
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
