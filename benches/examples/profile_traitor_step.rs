//! Steps the bench's (8+2)m cuda2 traitor environment `n` times (default 20,000) for
//! profiling, e.g. under `valgrind --tool=callgrind`. Prints a hash of every result so that
//! a change can be checked to keep every bit. `victims` / `rnd` as the first argument run
//! only that part, on the bench's fixed world; `observe` only the victims' observations and
//! masks (the part of `victims` that is not the network).

use turncoat_benches::{rnd_module, victim_policy};
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::sim::heuristic::random_action;
use turncoat_kernel::tmdp::policy::AgentMemory;
use turncoat_kernel::tmdp::rnd::VictimPosition;
use turncoat_kernel::tmdp::shaping::{ShapingConfig, TraitorRewardMode};
use turncoat_kernel::tmdp::traitor_env::TraitorEnv;
use turncoat_kernel::{Scenario, Team, World};

fn mix(hash: &mut u64, bits: u64) {
    *hash = (*hash ^ bits).wrapping_mul(0x0100_0000_01b3);
}

fn main() {
    let mut args = std::env::args().skip(1);
    let part = args.next().unwrap_or_else(|| "env".into());
    let n: usize = args.next().map(|s| s.parse().unwrap()).unwrap_or(20_000);
    let scenario = Scenario::from_map("8m", 2).unwrap();
    let policy = victim_policy(&scenario, 1);
    let rnd = rnd_module(scenario.victims(), 2);
    let mut rng = KernelRng::new(3, 4);
    let mut hash = 0xcbf2_9ce4_8422_2325u64;
    let t = std::time::Instant::now();
    match part.as_str() {
        "victims" => {
            let world = World::new(scenario, 5);
            let mut actions = [0u8; 8];
            let mut memory = AgentMemory::new();
            for _ in 0..n {
                policy.act(std::hint::black_box(&world), Team::Victims, &mut rng, &mut memory, &mut actions).unwrap();
            }
            actions.iter().for_each(|&a| mix(&mut hash, a.into()));
        }
        "observe" => {
            let world = World::new(scenario, 5);
            let mut obs = [0.0f32; 80];
            let mut mask = [false; 14];
            for _ in 0..n {
                for victim in 0..8 {
                    std::hint::black_box(&world).observation(Team::Victims, victim, &mut obs).unwrap();
                    world.avail_actions(Team::Victims, victim, &mut mask).unwrap();
                    mix(&mut hash, obs.iter().map(|v| u64::from(v.to_bits())).sum::<u64>());
                    mix(&mut hash, mask.iter().map(|&m| u64::from(m)).sum::<u64>());
                }
            }
        }
        "rnd" => {
            let world = World::new(scenario, 5);
            let positions: Vec<VictimPosition> = world.units()[..8]
                .iter()
                .map(|u| VictimPosition { x: u.pos.x.to_num(), y: u.pos.y.to_num(), alive: true })
                .collect();
            for _ in 0..n {
                let phi = rnd.potential_at(std::hint::black_box(&positions)).unwrap();
                mix(&mut hash, phi.to_bits().into());
            }
        }
        _ => {
            let mut env = Box::new(
                TraitorEnv::new(scenario, 0, policy, Some(rnd), TraitorRewardMode::Cuda2, ShapingConfig::default())
                    .unwrap(),
            );
            let mut obs = vec![0.0f32; scenario.obs_size(Team::Traitors) * 2];
            let mut state = vec![0.0f32; scenario.state_size(Team::Traitors)];
            let mut masks = vec![false; scenario.n_actions() * 2];
            let mut episode = 0;
            for _ in 0..n {
                if env.world().outcome().is_done() {
                    episode += 1;
                    env.reset(episode).unwrap();
                }
                let actions = [random_action(env.world(), 8, &mut rng), random_action(env.world(), 9, &mut rng)];
                let step = env.step(std::hint::black_box(&actions)).expect("valid");
                env.observations(&mut obs).unwrap();
                env.state(&mut state).unwrap();
                env.avail_masks(&mut masks).unwrap();
                for value in [step.traitor_reward, step.victim_reward, step.phi, step.phi_next, step.shaping] {
                    mix(&mut hash, value.to_bits().into());
                }
                obs.iter().chain(&state).for_each(|v| mix(&mut hash, v.to_bits().into()));
                mix(&mut hash, env.hash());
            }
        }
    }
    eprintln!(
        "{part}: {n} iterations, {:.3} us each, result hash {hash:016x}",
        t.elapsed().as_secs_f64() * 1e6 / n as f64
    );
}
