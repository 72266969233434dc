//! Profiling driver for the `env_step/(8+2)m` bench: the same loop (random actions drawn from
//! the previous step's masks, step, every observation, the state, every mask) without
//! criterion, so that callgrind counts instructions per step of exactly that work.
//!
//! ```sh
//! cargo build --release -p turncoat-benches --example profile_step
//! valgrind --tool=callgrind target/release/examples/profile_step 20000 [MAP] [TRAITORS]
//! ```

use turncoat_kernel::heuristic::random_from_mask;
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::{Scenario, Team, World};

fn main() {
    let mut args = std::env::args().skip(1);
    let steps: u64 = args.next().map_or(200_000, |s| s.parse().expect("steps"));
    let map = args.next().unwrap_or_else(|| "8m".into());
    let traitors: usize = args.next().map_or(2, |s| s.parse().expect("traitors"));
    let scenario = Scenario::from_map(&map, traitors).expect("scenario");
    let agents = scenario.allies();
    let n_actions = scenario.n_actions();
    let mut world = World::new(scenario, 0);
    let mut rng = KernelRng::new(1, 2);
    let mut obs = vec![0.0f32; scenario.obs_size(Team::Allies) * agents];
    let mut state = vec![0.0f32; scenario.state_size(Team::Allies)];
    let mut masks = vec![false; n_actions * agents];
    let mut actions = vec![0u8; agents];
    let mut episodes = 0;
    world.avail_masks(Team::Allies, &mut masks).expect("sized");
    let start = std::time::Instant::now();
    for _ in 0..steps {
        if world.outcome().is_done() {
            episodes += 1;
            world.reset(episodes);
            world.avail_masks(Team::Allies, &mut masks).expect("sized");
        }
        for (slot, mask) in actions.iter_mut().zip(masks.chunks_exact(n_actions)) {
            *slot = random_from_mask(mask, &mut rng);
        }
        let report = world.step(&actions).expect("valid actions");
        world.observations(Team::Allies, &mut obs).expect("sized");
        world.state(Team::Allies, &mut state).expect("sized");
        world.avail_masks(Team::Allies, &mut masks).expect("sized");
        std::hint::black_box((report, &obs, &state, &masks));
    }
    let micros = start.elapsed().as_secs_f64() * 1e6 / steps as f64;
    eprintln!("{steps} steps, {episodes} episodes, {micros:.3} us/step");
}
