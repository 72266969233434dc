//! Profiling driver for the `qmix_update` bench: the same batch (32 random-play `8m`
//! episodes) and QMIX learner, with the agent network of choice, updated `N` times without
//! criterion, so that callgrind counts instructions per update (run it with
//! `RAYON_NUM_THREADS=1`: the matrix products then run on one thread, and the count repeats).
//!
//! ```sh
//! cargo build --release -p turncoat-benches --example profile_update
//! RAYON_NUM_THREADS=1 valgrind --tool=callgrind target/release/examples/profile_update 3 [rnn|mlp]
//! ```

use turncoat_host::train::agent_net::AgentKind;
use turncoat_host::train::chooser::RandomChooser;
use turncoat_host::train::episode::{Episode, EpisodeShape};
use turncoat_host::train::q_learner::{QConfig, QLearner, ValueMixer};
use turncoat_host::train::runner::EpisodeRunner;
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::Scenario;

fn main() {
    let mut args = std::env::args().skip(1);
    let updates: u64 = args.next().map_or(20, |s| s.parse().expect("updates"));
    let agent = match args.next().as_deref() {
        None | Some("rnn") => AgentKind::Rnn,
        Some("mlp") => AgentKind::Mlp,
        Some(other) => panic!("agent must be rnn or mlp, got {other}"),
    };
    let scenario = Scenario::from_map("8m", 0).expect("scenario");
    let mut runner = EpisodeRunner::new(scenario, 32);
    let mut rng = KernelRng::new(1, 0);
    let seeds: Vec<u64> = (0..32).collect();
    let mut chooser = RandomChooser { actions: scenario.n_actions(), rng: &mut rng };
    let episodes: Vec<Episode> = runner.run(&seeds, &mut chooser).expect("episodes");
    let refs: Vec<&Episode> = episodes.iter().collect();
    let config = QConfig { agent, ..QConfig::default() };
    let shape = EpisodeShape::victims(&scenario);
    let mut learner = QLearner::new(ValueMixer::Qmix, shape, config, &mut KernelRng::new(1, 1)).expect("learner");
    let start = std::time::Instant::now();
    for _ in 0..updates {
        std::hint::black_box(learner.train(&refs, 1).expect("update"));
    }
    let ms = start.elapsed().as_secs_f64() * 1e3 / updates as f64;
    let transitions: usize = refs.iter().map(|e| e.len).sum();
    eprintln!("{updates} {} updates of 32 episodes ({transitions} transitions), {ms:.1} ms/update", agent.name());
}
