//! A QMIX run on a tiny 2-vs-1 battle learns to win in CI time: the best greedy policy the
//! run exported (`victim-best.blob`, what the traitor study would load) beats random play by
//! a wide margin on the same test seeds.
//!
//! The best policy rather than the last: on this tiny map both sides are blind to each other
//! beyond sight range, and a greedy policy that wanders off is never found by the scripted
//! enemy, so single evaluations of a young Q-learner swing between winning nearly every
//! battle and timing out of most.

use std::path::PathBuf;

use turncoat_host::stack::on_large_stack;
use turncoat_host::train::agent_net::AgentKind;
use turncoat_host::train::session::Session;
use turncoat_host::train::victim_evaluation::{evaluate, load_policy};
use turncoat_host::train::{contract::Algo, options::TrainOptions};
use turncoat_kernel::tmdp::policy::AgentPolicy;
use turncoat_kernel::{Behaviour, Scenario};

#[test]
fn qmix_beats_random_on_two_versus_one() {
    qmix_beats_random(AgentKind::Mlp, "train-smoke");
}

/// The same with EPyMARL's recurrent agent (the default of `train-victims`), trained on whole
/// episodes with its hidden state unrolled, evaluated through the kernel's GRU.
#[test]
fn recurrent_qmix_beats_random_on_two_versus_one() {
    qmix_beats_random(AgentKind::Rnn, "train-smoke-rnn");
}

fn qmix_beats_random(agent: AgentKind, folder: &str) {
    on_large_stack(move || {
        let scenario = Scenario::new(2, 0, 1).unwrap();
        let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(folder);
        let _ = std::fs::remove_dir_all(&out);
        let mut opts = TrainOptions::new(scenario, Algo::Qmix, 40_000, 1, out.clone());
        opts.set_agent(agent);
        opts.eval_every = 5_000;
        opts.eval_episodes = 100;
        // EPyMARL's episode-runner ratio: a short run needs every update it can get.
        opts.updates_per_episode = 1.0;
        // A short exploration phase for a short run (EPyMARL's is 50k steps).
        opts.q_config.epsilon_anneal_steps = 5_000;
        let summary = Session::new(opts).unwrap().run().unwrap();
        let random = evaluate(&AgentPolicy::Scripted(Behaviour::Random), &scenario, 100).unwrap();
        let best = load_policy(&std::fs::read(out.join("victim-best.blob")).unwrap(), &scenario).unwrap();
        let trained = evaluate(&best, &scenario, 100).unwrap();
        let curve: Vec<(u64, f64)> = summary.metrics.iter().map(|r| (r.steps, r.test.win_rate)).collect();
        eprintln!("{agent:?}: random {:.2}, best trained {:.2}, curve {curve:?}", random.win_rate, trained.win_rate);
        assert_eq!(trained.win_rate, summary.best_score, "the best blob is the best evaluation");
        assert!(trained.win_rate >= random.win_rate + 0.5, "random {random:?}, trained {trained:?}");
    });
}
