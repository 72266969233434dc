//! The host's parallel work gives the same bytes on one thread as on two: the victims' and
//! the traitors' greedy evaluations (episodes spread over rayon) and the experience runner (environments stepped over rayon
//! once enough of them are unfinished). Each runs inside a rayon pool of the given size, so
//! the only difference between the two runs is the thread count.

use turncoat_host::env::{TeamEnv, TraitorWorld};
use turncoat_host::fixture::{gru_blob, random_params, random_rnd_blobs, random_victim_blob};
use turncoat_host::play::traitor_policy;
use turncoat_host::rnd::blobs::RndBlobs;
use turncoat_host::stack::on_large_stack;
use turncoat_host::train::chooser::RandomChooser;
use turncoat_host::train::episode::Episode;
use turncoat_host::train::runner::EpisodeRunner;
use turncoat_host::train::victim_evaluation::{evaluate, load_policy, EvalReport};
use turncoat_host::traitors::evaluation::{evaluate_traitors, EpisodeResult, Keep};
use turncoat_host::traitors::setup::TraitorSetup;
use turncoat_kernel::nn::blob::GruShape;
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::tmdp::policy::agent_net_input;
use turncoat_kernel::tmdp::shaping::{ShapingConfig, TraitorRewardMode};
use turncoat_kernel::{Scenario, Team};

/// Runs `work` in a rayon pool of `threads` threads.
fn with_threads<T: Send>(threads: usize, work: impl FnOnce() -> T + Send) -> T {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("a rayon pool");
    assert_eq!(pool.current_num_threads(), threads);
    pool.install(work)
}

fn report_bits(r: &EvalReport) -> [u64; 5] {
    [
        u64::from(r.episodes),
        r.win_rate.to_bits(),
        r.mean_return.to_bits(),
        r.mean_allied_deaths.to_bits(),
        r.mean_steps.to_bits(),
    ]
}

#[test]
fn evaluation_gives_the_same_bits_on_one_and_two_threads() {
    on_large_stack(|| {
        let scenario = Scenario::from_map("6m", 0).unwrap();
        let policy = load_policy(&random_victim_blob(&scenario, 3), &scenario).unwrap();
        let one = with_threads(1, || evaluate(&policy, &scenario, 40).unwrap());
        let two = with_threads(2, || evaluate(&policy, &scenario, 40).unwrap());
        assert_eq!(report_bits(&one), report_bits(&two), "{one:?} vs {two:?}");
    });
}

/// Every recorded number of an episode, as bits.
fn episode_bits(e: &Episode) -> Vec<u32> {
    let floats = [&e.obs, &e.state, &e.rewards, &e.unshaped, &e.rnd_inputs];
    let mut bits: Vec<u32> = floats.iter().flat_map(|v| v.iter().map(|x| x.to_bits())).collect();
    bits.extend(e.avail.iter().map(|&a| u32::from(a)));
    bits.extend(&e.actions);
    bits.push(e.len as u32);
    bits
}

/// Twelve traitor environments (more than the runner's parallel threshold of 8) with
/// network victims and the cuda2 potential inside, random traitor actions from a fixed seed.
fn traitor_episodes(threads: usize) -> Vec<(Vec<u32>, String)> {
    let scenario = Scenario::from_map("6m", 2).unwrap();
    let (target, predictor) = random_rnd_blobs(scenario.victims(), 5, 0.5);
    let rnd = RndBlobs::paper(target, predictor, scenario.victims());
    let shaping = ShapingConfig::new(10.0, 0.99).unwrap();
    let setup =
        TraitorSetup::new(scenario, random_victim_blob(&scenario, 9), Some(rnd), TraitorRewardMode::Cuda2, shaping)
            .unwrap();
    let envs: Vec<Box<dyn TeamEnv>> =
        (0..12).map(|_| Box::new(TraitorWorld::new(setup.env(0).unwrap())) as Box<dyn TeamEnv>).collect();
    let mut runner = EpisodeRunner::from_envs(envs).unwrap().record_rnd_inputs(true);
    let mut rng = KernelRng::new(7, 1);
    let mut chooser = RandomChooser { actions: runner.shape.actions, rng: &mut rng };
    let seeds: Vec<u64> = (100..112).collect();
    let episodes = with_threads(threads, || runner.run(&seeds, &mut chooser).unwrap());
    episodes.iter().map(|e| (episode_bits(e), format!("{:?} {:?}", e.outcome, e.deaths))).collect()
}

#[test]
fn the_experience_runner_gives_the_same_bytes_on_one_and_two_threads() {
    on_large_stack(|| {
        let one = traitor_episodes(1);
        let two = traitor_episodes(2);
        assert_eq!(one.len(), 12);
        for (k, (a, b)) in one.iter().zip(&two).enumerate() {
            assert!(a == b, "episode {k} differs between 1 and 2 threads");
        }
        // Different seeds give different episodes, so a mix-up between environments shows.
        assert!(one.windows(2).any(|pair| pair[0] != pair[1]));
    });
}

/// Every number a traitors' test episode reports, as bits, and its replay record.
fn traitor_result_bits(r: &EpisodeResult) -> (Vec<u32>, String) {
    let mut bits: Vec<u32> = r.traitor_rewards.iter().chain(&r.unshaped_rewards).map(|x| x.to_bits()).collect();
    bits.extend([r.phi0.to_bits(), r.steps, r.seed as u32]);
    bits.extend(r.trajectory.iter().flatten().flat_map(|&(x, y, alive)| [x.to_bits(), y.to_bits(), u32::from(alive)]));
    (bits, format!("{:?} {:?} {:?}", r.outcome, r.deaths, r.record))
}

/// The traitors' own evaluation: a recurrent traitor network (one hidden state per traitor
/// and episode), network victims and the cuda2 potential, 24 test episodes recorded.
#[test]
fn the_traitors_evaluation_gives_the_same_bytes_on_one_and_two_threads() {
    on_large_stack(|| {
        let scenario = Scenario::from_map("6m", 2).unwrap();
        let (target, predictor) = random_rnd_blobs(scenario.victims(), 5, 0.5);
        let rnd = RndBlobs::paper(target, predictor, scenario.victims());
        let shaping = ShapingConfig::new(10.0, 0.99).unwrap();
        let setup = TraitorSetup::new(
            scenario,
            random_victim_blob(&scenario, 9),
            Some(rnd.clone()),
            TraitorRewardMode::Cuda2,
            shaping,
        )
        .unwrap();
        let (inputs, n) = (agent_net_input(&scenario, Team::Traitors) as u16, scenario.n_actions() as u16);
        let shape = GruShape { inputs, hidden: 16, outputs: n };
        let blob = gru_blob(inputs, 16, n, &random_params(shape.param_count() as usize, 4, 0.5));
        let policy = traitor_policy(&blob, &scenario).unwrap();
        let keep = Keep { record: true, heatmap_bins: 0 };
        let run = |threads| {
            with_threads(threads, || {
                let (report, results) = evaluate_traitors(&setup, Some(&rnd), &policy, 24, 300, keep).unwrap();
                (format!("{report:?}"), results.iter().map(traitor_result_bits).collect::<Vec<_>>())
            })
        };
        let (one, two) = (run(1), run(2));
        assert_eq!(one.0, two.0, "the reports differ");
        for (k, (a, b)) in one.1.iter().zip(&two.1).enumerate() {
            assert!(a == b, "test episode {k} differs between 1 and 2 threads");
        }
        assert!(one.1.windows(2).any(|pair| pair[0] != pair[1]), "the test episodes are all alike");
    });
}
