//! Profiling driver for the `env_step/(8+2)m` bench: the same loop (`RandomPlay`: random
//! actions drawn from the previous step's masks, step, every observation, the state, every
//! mask) without criterion, so that callgrind counts instructions per step of exactly that
//! work.
//!
//! ```sh
//! cargo build --release -p turncoat-benches --example profile_step
//! valgrind --tool=callgrind target/release/examples/profile_step 20000 [MAP] [TRAITORS]
//! ```

use turncoat_benches::RandomPlay;
use turncoat_kernel::Scenario;

fn main() {
    let mut args = std::env::args().skip(1);
    let steps: u64 = args.next().map_or(200_000, |s| s.parse().expect("steps"));
    let map = args.next().unwrap_or_else(|| "8m".into());
    let traitors: usize = args.next().map_or(2, |s| s.parse().expect("traitors"));
    let scenario = Scenario::from_map(&map, traitors).expect("scenario");
    let mut play = RandomPlay::new(scenario);
    let start = std::time::Instant::now();
    for _ in 0..steps {
        std::hint::black_box(play.step());
    }
    let micros = start.elapsed().as_secs_f64() * 1e6 / steps as f64;
    eprintln!("{steps} steps, {} episodes, {micros:.3} us/step", play.episodes());
}
