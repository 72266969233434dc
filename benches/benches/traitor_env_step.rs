//! The (8+2)m traitor-environment step with 8m victims (an MLP, or EPyMARL's recurrent agent)
//! and the RND module inside, and its parts: the victims' forward passes and the RND
//! potential.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use turncoat_benches::{recurrent_victim_policy, rnd_module, victim_policy};
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::sim::heuristic::random_action;
use turncoat_kernel::tmdp::policy::{AgentMemory, AgentPolicy};
use turncoat_kernel::tmdp::rnd::{Rnd, VictimPosition};
use turncoat_kernel::tmdp::shaping::{ShapingConfig, TraitorRewardMode};
use turncoat_kernel::tmdp::traitor_env::TraitorEnv;
use turncoat_kernel::{Scenario, Team, World};

/// The step of an (8+2)m cuda2 environment with `policy` as victims, random traitors, and
/// everything a learner reads after each step.
fn bench_step(c: &mut Criterion, name: &str, scenario: Scenario, policy: &AgentPolicy, rnd: &Rnd) {
    let mut env = Box::new(
        TraitorEnv::new(
            scenario,
            0,
            policy.clone(),
            Some(rnd.clone()),
            TraitorRewardMode::Cuda2,
            ShapingConfig::default(),
        )
        .unwrap(),
    );
    let mut rng = KernelRng::new(3, 4);
    let mut obs = vec![0.0f32; scenario.obs_size(turncoat_kernel::Team::Traitors) * 2];
    let mut state = vec![0.0f32; scenario.state_size(turncoat_kernel::Team::Traitors)];
    let mut masks = vec![false; scenario.n_actions() * 2];
    let mut episode = 0;
    c.bench_function(name, |b| {
        b.iter(|| {
            if env.world().outcome().is_done() {
                episode += 1;
                env.reset(episode).unwrap();
            }
            let actions = [random_action(env.world(), 8, &mut rng), random_action(env.world(), 9, &mut rng)];
            let step = env.step(black_box(&actions)).expect("valid");
            env.observations(&mut obs).unwrap();
            env.state(&mut state).unwrap();
            env.avail_masks(&mut masks).unwrap();
            black_box((step, &obs, &state, &masks));
        })
    });
}

/// The victims' decisions alone on a fixed world (a recurrent policy's hidden states carry
/// over from pass to pass, as in an episode).
fn bench_victims(c: &mut Criterion, name: &str, world: &World, policy: &AgentPolicy) {
    let mut rng = KernelRng::new(3, 4);
    let mut memory = AgentMemory::new();
    let mut victim_actions = [0u8; 8];
    c.bench_function(name, |b| {
        b.iter(|| {
            policy.act(black_box(world), Team::Victims, &mut rng, &mut memory, &mut victim_actions).unwrap();
            black_box(&victim_actions);
        })
    });
}

fn traitor_env_step(c: &mut Criterion) {
    let scenario = Scenario::from_map("8m", 2).unwrap();
    let policy = victim_policy(&scenario, 1);
    let recurrent = recurrent_victim_policy(&scenario, 1);
    let rnd = rnd_module(scenario.victims(), 2);
    bench_step(c, "traitor_env_step/(8+2)m cuda2", scenario, &policy, &rnd);
    bench_step(c, "traitor_env_step/(8+2)m cuda2 GRU victims", scenario, &recurrent, &rnd);

    let world = World::new(scenario, 5);
    bench_victims(c, "victim_policy_forward/8 victims", &world, &policy);
    bench_victims(c, "victim_policy_forward/8 GRU victims", &world, &recurrent);
    let positions: Vec<VictimPosition> = world.units()[..8]
        .iter()
        .map(|u| VictimPosition { x: u.pos.x.to_num(), y: u.pos.y.to_num(), alive: true })
        .collect();
    c.bench_function("rnd_potential/8 victims", |b| {
        b.iter(|| black_box(rnd.potential_at(black_box(&positions)).unwrap()))
    });
}

criterion_group!(benches, traitor_env_step);
criterion_main!(benches);
